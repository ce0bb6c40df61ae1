"""CAD faces through OCP (OpenCASCADE, as packaged for cadquery / build123d): the standalone
command line's B-rep kernel. Never imported in a process that has FreeCAD loaded (FreeCAD brings
its own OpenCASCADE: ``brep_freecad.py`` does the same there).

In: a STEP (or BREP / IGES) file and a face number. Out: a
:class:`~RemanuWorkbench.engine.mesh_nominal.CadFace`: the face finely tessellated (vertices,
triangles wound outward, exact outward normals from the surface, arc-length (u, v)) and its
surface type, plus the whole part's tessellation for registration, in the file's coordinates (mm).

Face numbering: ``FaceN`` is 1-based in the order of ``TopExp::MapShapes(shape, TopAbs_FACE)``
over the shape the STEP reader returns (``STEPControl_Reader::OneShape``): the order in which a
depth-first walk of the shape meets each distinct face. FreeCAD's ``Shape.Faces`` / ``FaceN``
sub-element names use that same map, so ``part.step#Face6`` names the face FreeCAD shows as
Face6 (tests/test_cad_nominal.py checks it against FreeCAD in a separate process).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..engine.errors import InputFileError, require_file
from ..engine.mesh_nominal import CadFace, TessellatedFace, arc_length_uv, merge_faces

SURFACE_TYPES = {"GeomAbs_Plane": "plane", "GeomAbs_Cylinder": "cylinder", "GeomAbs_Cone": "cone",
                 "GeomAbs_Sphere": "sphere", "GeomAbs_Torus": "torus", "GeomAbs_BezierSurface": "bezier",
                 "GeomAbs_BSplineSurface": "bspline", "GeomAbs_SurfaceOfRevolution": "revolution",
                 "GeomAbs_SurfaceOfExtrusion": "extrusion", "GeomAbs_OffsetSurface": "offset",
                 "GeomAbs_OtherSurface": "other"}


def read_shape(path):
    """The shape in a STEP / IGES / BREP file (lengths in mm, as the readers convert them)."""
    from OCP.BRep import BRep_Builder
    from OCP.BRepTools import BRepTools
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.TopoDS import TopoDS_Shape

    path = require_file(path)
    suffix = path.suffix.lower()
    if suffix == ".brep":
        shape = TopoDS_Shape()
        if not BRepTools.Read_s(shape, str(path), BRep_Builder()):
            raise InputFileError(path, "not a readable BREP file")
        return shape
    if suffix in (".step", ".stp"):
        from OCP.STEPControl import STEPControl_Reader as Reader
    elif suffix in (".iges", ".igs"):
        from OCP.IGESControl import IGESControl_Reader as Reader
    else:
        raise InputFileError(path, f"unknown CAD format {suffix}; use STEP, IGES or BREP")
    reader = Reader()
    if reader.ReadFile(str(path)) != IFSelect_RetDone:
        raise InputFileError(path, "not a readable STEP/IGES file (truncated or malformed)")
    reader.TransferRoots()
    shape = reader.OneShape()
    if shape.IsNull():
        raise InputFileError(path, "the file holds no shape")
    return shape


def faces_in_order(shape) -> list:
    """The distinct faces of ``shape`` in FreeCAD's ``Shape.Faces`` order (``TopExp::MapShapes``)."""
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp
    from OCP.TopoDS import TopoDS

    try:
        from OCP.TopTools import TopTools_IndexedMapOfShape
    except ImportError:  # OCP 8 exposes the NCollection map under its template name
        from OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as TopTools_IndexedMapOfShape
    faces = TopTools_IndexedMapOfShape()
    TopExp.MapShapes_s(shape, TopAbs_FACE, faces)
    as_face = getattr(TopoDS, "Face_s", None) or TopoDS.Face  # OCP 7 suffixes static methods, OCP 8 not always
    return [as_face(faces.FindKey(i)) for i in range(1, faces.Extent() + 1)]


def read_face(path, number: int, deflection_mm: float = 0.005, angular_deg: float = 5.0) -> CadFace:
    """Face ``number`` (1-based, FreeCAD's order) of the part in ``path``, tessellated within
    ``deflection_mm`` of the surface, and the whole part (for registration)."""
    from OCP.BRepMesh import BRepMesh_IncrementalMesh

    shape = read_shape(path)
    faces = faces_in_order(shape)
    if not 1 <= number <= len(faces):
        raise InputFileError(path, f"Face{number} does not exist: the part has {len(faces)} faces (Face1..Face{len(faces)})")
    BRepMesh_IncrementalMesh(shape, deflection_mm, False, np.radians(angular_deg), True)
    meshes = [tessellate_face(f, number=i + 1, source=f"{path}#Face{i + 1}") for i, f in enumerate(faces)]
    return CadFace(face=meshes[number - 1], part=merge_faces(meshes, source=str(path)), face_count=len(faces))


def tessellate_face(face, number: int = 0, source: str = "") -> TessellatedFace:
    """The (already meshed) face's triangulation as a :class:`TessellatedFace`: nodes placed by
    the face's location, triangles wound outward (reversed faces flipped), exact outward normals
    (``BRepGProp_Face``, which honours the orientation) and arc-length (u, v)."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.BRepGProp import BRepGProp_Face
    from OCP.gp import gp_Pnt, gp_Vec
    from OCP.TopAbs import TopAbs_REVERSED
    from OCP.TopLoc import TopLoc_Location

    location = TopLoc_Location()
    triangulation = BRep_Tool.Triangulation_s(face, location)
    if triangulation is None:
        raise InputFileError(source, "the face could not be tessellated")
    transform = location.Transformation()
    count = triangulation.NbNodes()
    nodes = np.array([_xyz(triangulation.Node(i).Transformed(transform)) for i in range(1, count + 1)])
    uv = np.array([_uv(triangulation.UVNode(i)) for i in range(1, count + 1)])
    triangles = np.array([triangulation.Triangle(i).Get() for i in range(1, triangulation.NbTriangles() + 1)],
                         np.int64) - 1
    if face.Orientation() == TopAbs_REVERSED:
        triangles = triangles[:, ::-1]
    props = BRepGProp_Face(face)
    point, vector = gp_Pnt(), gp_Vec()
    normals = np.empty((count, 3))
    for i, (u, v) in enumerate(uv):
        props.Normal(float(u), float(v), point, vector)   # global: BRepGProp_Face includes the location
        normals[i] = _xyz(vector)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    adaptor = BRepAdaptor_Surface(face)

    def evaluate(us, vs):
        return np.array([_xyz(adaptor.Value(float(a), float(b))) for a, b in zip(us, vs)])

    u_range = (adaptor.FirstUParameter(), adaptor.LastUParameter())
    uv_mm, (length_u, _) = arc_length_uv(uv, evaluate, u_range,
                                         (adaptor.FirstVParameter(), adaptor.LastVParameter()))
    closed = adaptor.IsUPeriodic() and abs(u_range[1] - u_range[0] - adaptor.UPeriod()) < 1e-9
    kind = SURFACE_TYPES.get(str(adaptor.GetType()).split(".")[-1], "other")
    return TessellatedFace(nodes, triangles, normals, uv_mm, kind, _analytic_params(adaptor, kind),
                           number, source, period_u_mm=length_u if closed else None)


def _analytic_params(adaptor, kind: str) -> dict:
    """Plane: origin and normal; cylinder / cone / sphere: axis, radius (cone: half angle)."""
    if kind == "plane":
        plane = adaptor.Plane()
        return {"origin": _xyz(plane.Location()).tolist(), "normal": _xyz(plane.Axis().Direction()).tolist()}
    if kind == "cylinder":
        c = adaptor.Cylinder()
        return {"axis_point": _xyz(c.Location()).tolist(), "axis": _xyz(c.Axis().Direction()).tolist(),
                "radius_mm": c.Radius()}
    if kind == "cone":
        c = adaptor.Cone()
        return {"apex": _xyz(c.Apex()).tolist(), "axis": _xyz(c.Axis().Direction()).tolist(),
                "half_angle_deg": float(np.degrees(c.SemiAngle()))}
    if kind == "sphere":
        s = adaptor.Sphere()
        return {"centre": _xyz(s.Location()).tolist(), "radius_mm": s.Radius()}
    return {}


def _xyz(p) -> np.ndarray:
    return np.array([p.X(), p.Y(), p.Z()])


def _uv(p) -> tuple[float, float]:
    return p.X(), p.Y()
