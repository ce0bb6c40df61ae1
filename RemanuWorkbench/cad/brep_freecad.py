"""CAD faces through FreeCAD's Part module: the B-rep kernel inside FreeCAD (the workbench,
``freecadcmd``). Never imported with OCP in the same process (``brep_ocp.py`` is the standalone
command line's twin: same input, same :class:`~RemanuWorkbench.engine.mesh_nominal.CadFace` out).

In: a STEP / IGES / BREP file (or a ``Part.Shape`` already in a document) and a face number,
1-based as FreeCAD names sub-elements (``Face6`` is ``shape.Faces[5]``). Out: the face finely
tessellated (vertices, triangles wound outward, exact outward normals, arc-length (u, v)), its
surface type, and the whole part's tessellation for registration, in the file's coordinates (mm).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..engine.errors import InputFileError, require_file
from ..engine.mesh_nominal import CadFace, TessellatedFace, arc_length_uv, merge_faces

SURFACE_TYPES = {"Plane": "plane", "Cylinder": "cylinder", "Cone": "cone", "Sphere": "sphere",
                 "Toroid": "torus", "BezierSurface": "bezier", "BSplineSurface": "bspline",
                 "SurfaceOfRevolution": "revolution", "SurfaceOfExtrusion": "extrusion",
                 "OffsetSurface": "offset"}


def read_face(path, number: int, deflection_mm: float = 0.005) -> CadFace:
    """Face ``number`` of the part in ``path`` (``Part.read``), tessellated within
    ``deflection_mm``, and the whole part (for registration)."""
    import Part

    path = require_file(path)
    try:
        shape = Part.read(str(path))
    except Exception as exc:  # FreeCAD raises Part.OCCError / RuntimeError with OCCT's message
        raise InputFileError(path, f"not a readable CAD file: {' '.join(str(exc).split())}") from None
    return face_of_shape(shape, number, deflection_mm, source=str(path))


def face_of_shape(shape, number: int, deflection_mm: float = 0.005, source: str = "") -> CadFace:
    """Face ``number`` (1-based) of a ``Part.Shape`` and the whole shape, tessellated."""
    faces = shape.Faces
    if not 1 <= number <= len(faces):
        raise InputFileError(source, f"Face{number} does not exist: the part has {len(faces)} faces "
                                     f"(Face1..Face{len(faces)})")
    meshes = [tessellate_face(f, deflection_mm, number=i + 1, source=f"{source}#Face{i + 1}")
              for i, f in enumerate(faces)]
    return CadFace(face=meshes[number - 1], part=merge_faces(meshes, source=source), face_count=len(faces))


def tessellate_face(face, deflection_mm: float, number: int = 0, source: str = "") -> TessellatedFace:
    """A ``Part.Face`` as a :class:`TessellatedFace`: ``Face.tessellate`` (triangles wound with
    the face's orientation), (u, v) of each node on the surface, the outward normal there
    (``Face.normalAt`` honours the orientation) and arc-length (u, v)."""
    points, triangles = face.tessellate(deflection_mm)
    if not triangles:
        raise InputFileError(source, "the face could not be tessellated")
    surface = face.Surface
    u0, u1, v0, v1 = face.ParameterRange
    merged = np.array([(p.x, p.y, p.z) for p in points])
    triangles = np.asarray(triangles, np.int64)
    corner_uv = _unwrapped_corner_uv(surface, np.array([surface.parameter(p) for p in points]),
                                     triangles, (u0, u1, v0, v1))
    # Tessellate welds the seam of a closed face; split it again so each side keeps its own (u, v).
    keys = np.column_stack([triangles.reshape(-1), np.round(corner_uv.reshape(-1, 2), 9)])
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    vertices = merged[unique[:, 0].astype(np.int64)]
    uv = unique[:, 1:]
    triangles = inverse.reshape(-1, 3)
    normals = np.array([tuple(face.normalAt(float(u), float(v))) for u, v in uv])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    def evaluate(us, vs):
        return np.array([tuple(surface.value(float(a), float(b))) for a, b in zip(us, vs)])

    uv_mm, (length_u, _) = arc_length_uv(uv, evaluate, (u0, u1), (v0, v1))
    closed = surface.isUPeriodic() and abs(u1 - u0 - surface.UPeriod()) < 1e-9
    kind = SURFACE_TYPES.get(type(surface).__name__, "other")
    return TessellatedFace(vertices, triangles, normals, uv_mm, kind, _analytic_params(surface, kind),
                           number, source, period_u_mm=length_u if closed else None)


def _unwrapped_corner_uv(surface, uv: np.ndarray, triangles: np.ndarray, ranges) -> np.ndarray:
    """(m, 3, 2) surface parameters of each triangle's corners, periodic directions unwrapped:
    ``Surface.parameter`` puts a seam point at the start of the period, so a triangle touching
    the seam from the far side gets its corner moved by one period."""
    corner = uv[triangles].copy()
    for axis, periodic, period in ((0, surface.isUPeriodic(), surface.UPeriod() if surface.isUPeriodic() else 0.0),
                                   (1, surface.isVPeriodic(), surface.VPeriod() if surface.isVPeriodic() else 0.0)):
        if not periodic:
            continue
        c = corner[:, :, axis]
        low, high = ranges[2 * axis], ranges[2 * axis + 1]
        c = np.where(c < low - 1e-9, c + period, np.where(c > high + 1e-9, c - period, c))
        across = (c.max(axis=1) - c.min(axis=1)) > period / 2
        c[across] = np.where(c[across] < c[across].max(axis=1, keepdims=True) - period / 2,
                             c[across] + period, c[across])
        corner[:, :, axis] = c
    return corner


def _analytic_params(surface, kind: str) -> dict:
    """Plane: origin and normal; cylinder / cone / sphere: axis, radius (cone: half angle)."""
    vec = lambda v: [float(v.x), float(v.y), float(v.z)]
    if kind == "plane":
        return {"origin": vec(surface.Position), "normal": vec(surface.Axis)}
    if kind == "cylinder":
        return {"axis_point": vec(surface.Center), "axis": vec(surface.Axis), "radius_mm": float(surface.Radius)}
    if kind == "cone":
        return {"apex": vec(surface.Apex), "axis": vec(surface.Axis),
                "half_angle_deg": float(np.degrees(surface.SemiAngle))}
    if kind == "sphere":
        return {"centre": vec(surface.Center), "radius_mm": float(surface.Radius)}
    return {}
