"""FreeCAD geometry of the engine's results: points, Part shapes and Path tool paths.

In: engine data (numpy arrays in the scanner frame, mm; nominal surfaces and shapely regions in
their surface coordinates u, v; trimesh solids; robot weld passes; a robot model's collision
solids and torch). Out: FreeCAD ``Points.Points``, ``Part`` shapes, ``Path.Path`` objects and
``Mesh.Mesh`` solids in the document's frame, which is the scanner's (robot links: in their link's
frame), and ``FreeCAD.Placement`` values of 4x4 transforms.
Display only: nothing here changes a number the engine computed.
"""
from __future__ import annotations

import numpy as np

import FreeCAD
import Part
import Path
import Points

from ..engine.frames import Frame

#: At most this many scan points are drawn (every k-th point of the cleaned scan).
MAX_DISPLAY_POINTS = 200_000


def display_points(points: np.ndarray, max_points: int = MAX_DISPLAY_POINTS) -> np.ndarray:
    """Every k-th of (n, 3) points so that at most ``max_points`` remain."""
    step = max(1, -(-len(points) // max_points))
    return np.asarray(points)[::step]


def point_kernel(points: np.ndarray) -> Points.Points:
    return Points.Points([tuple(p) for p in np.asarray(points, float).tolist()])


def deviation_colors(deviation_mm: np.ndarray, limit_mm: float, band_mm: float) -> list[tuple]:
    """RGB per point: blue where material is missing (down to -``limit_mm``), red where it stands
    proud, light grey within +-``band_mm`` of the nominal."""
    d = np.clip(np.asarray(deviation_mm, float) / max(limit_mm, 1e-9), -1.0, 1.0)
    grey = np.array([0.82, 0.84, 0.86])
    blue, red = np.array([0.05, 0.2, 0.95]), np.array([0.9, 0.15, 0.1])
    t = np.abs(d)[:, None]
    rgb = np.where(d[:, None] < 0, grey + (blue - grey) * t, grey + (red - grey) * t)
    rgb[np.abs(deviation_mm) < band_mm] = grey
    return [tuple(c) for c in rgb.tolist()]


#: The 12 edges of a box as pairs of corner indices (:func:`box_corners`), -1 ending each polyline.
BOX_EDGES = (0, 1, 3, 2, 0, -1, 4, 5, 7, 6, 4, -1, 0, 4, -1, 1, 5, -1, 2, 6, -1, 3, 7, -1)


def box_corners(lower, upper) -> list[tuple]:
    """The 8 corners of the axis-aligned box ``lower``..``upper`` (mm), corner k taking x, y, z
    from ``upper`` where bit 0, 1, 2 of k is set."""
    lo, hi = np.minimum(lower, upper), np.maximum(lower, upper)
    return [tuple(float(v) for v in np.where([(k >> axis) & 1 for axis in range(3)], hi, lo)) for k in range(8)]


def _vector(p) -> FreeCAD.Vector:
    return FreeCAD.Vector(*(float(x) for x in p))


def nominal_shape(nominal, points: np.ndarray, margin_mm: float = 2.0, lines: int = 12) -> Part.Shape:
    """The nominal over the scanned area: a plane as a rectangle, a curved surface as a net of
    ``lines`` u and v lines (surface coordinates of ``points``, scanner frame, widened by
    ``margin_mm``)."""
    if getattr(nominal, "atlas", False):
        return _mesh_sections(nominal, lines)
    uv = nominal.to_surface(points)[:, :2]
    (u0, v0), (u1, v1) = uv.min(axis=0) - margin_mm, uv.max(axis=0) + margin_mm
    if nominal.kind == "plane":
        corners = nominal.from_surface(np.array([[u0, v0, 0], [u1, v0, 0], [u1, v1, 0], [u0, v1, 0], [u0, v0, 0]]))
        return Part.Face(Part.makePolygon([_vector(c) for c in corners]))
    t = np.linspace(0.0, 1.0, 48)
    net = [np.column_stack([np.full_like(t, u), v0 + (v1 - v0) * t, 0 * t]) for u in np.linspace(u0, u1, lines)]
    net += [np.column_stack([u0 + (u1 - u0) * t, np.full_like(t, v), 0 * t]) for v in np.linspace(v0, v1, lines)]
    return Part.makeCompound([Part.makePolygon([_vector(p) for p in nominal.from_surface(uvw)]) for uvw in net])


def _mesh_sections(nominal, count: int) -> Part.Shape:
    """A mesh nominal with no single (u, v) chart (a closed free-form part) drawn as ``count``
    sections across its longest extent (line segments, scanner frame)."""
    import trimesh

    surface = nominal.surface
    mesh = trimesh.Trimesh(surface.vertices, surface.triangles, process=False)
    extent = np.ptp(surface.vertices, axis=0)
    axis = np.eye(3)[int(np.argmax(extent))]
    low = surface.vertices @ axis
    heights = np.linspace(low.min(), low.max(), count + 2)[1:-1]
    segments = [seg for h in heights
                for seg in trimesh.intersections.mesh_plane(mesh, axis, axis * h)]
    edges = [Part.LineSegment(_vector(a), _vector(b)).toShape() for a, b in segments
             if np.linalg.norm(np.subtract(a, b)) > 1e-9]
    return Part.makeCompound(edges) if edges else Part.Shape()


def mesh_kernel(mesh):
    """A triangle mesh (trimesh, mm) as a FreeCAD Mesh.Mesh."""
    import Mesh

    facets = np.asarray(mesh.vertices, float)[np.asarray(mesh.faces)]
    return Mesh.Mesh([[tuple(v) for v in tri] for tri in facets.tolist()])


def solid_from_mesh(mesh) -> Part.Shape:
    """A closed triangle mesh (trimesh, mm) as Part solids (one per connected shell)."""
    fc_mesh = mesh_kernel(mesh)
    shape = Part.Shape()
    shape.makeShapeFromMesh(fc_mesh.Topology, 0.001, True)
    solids = [Part.Solid(shell) for shell in shape.Shells]
    solids = [s if s.Volume > 0 else s.reversed() for s in solids]
    return solids[0] if len(solids) == 1 else Part.makeCompound(solids)


def solids_shape(meshes) -> Part.Shape:
    """Closed triangle meshes (trimesh, mm) as one compound of Part solids (an empty shape for none)."""
    solids = [solid_from_mesh(mesh) for mesh in meshes]
    return Part.makeCompound(solids) if solids else Part.Shape()


def _rings(region):
    for polygon in getattr(region, "geoms", [region]):
        if polygon.is_empty:
            continue
        yield np.asarray(polygon.exterior.coords)
        for interior in polygon.interiors:
            yield np.asarray(interior.coords)


def _ring_points(nominal, ring_uv: np.ndarray, w_mm: float) -> np.ndarray:
    return nominal.from_surface(np.column_stack([ring_uv, np.full(len(ring_uv), w_mm)]))


def outline_shape(outlines) -> Part.Shape:
    """The outlines of (nominal, region, w_mm) triples (shapely (Multi)Polygons in the nominal's
    surface coordinates u, v, at offset w_mm; each defect's own map's nominal) as a compound of
    closed wires (an empty shape for none)."""
    wires = [Part.makePolygon([_vector(p) for p in _ring_points(nominal, ring, w_mm)])
             for nominal, region, w_mm in outlines for ring in _rings(region)]
    return Part.makeCompound(wires) if wires else Part.Shape()


def outline_path(outlines) -> Path.Path:
    """Tool path tracing each (nominal, region, w_mm) outline: a rapid to its first corner, then G1."""
    commands = []
    for nominal, region, w_mm in outlines:
        for ring in _rings(region):
            pts = _ring_points(nominal, ring, w_mm)
            commands.append(Path.Command("G0", dict(zip("XYZ", map(float, pts[0])))))
            commands += [Path.Command("G1", dict(zip("XYZ", map(float, p)))) for p in pts[1:]]
    return Path.Path(commands)


def _pose_command(name: str, pose, feed_mm_s: float | None = None) -> Path.Command:
    x, y, z, a, b, c = pose.to_kuka()
    values = {"X": x, "Y": y, "Z": z, "A": a, "B": b, "C": c}
    if feed_mm_s is not None:
        values["F"] = float(feed_mm_s)
    return Path.Command(name, values)


def weld_path(passes) -> Path.Path:
    """Robot weld passes as a tool path: G0 (air) to the approach pose and down to the first weld
    point, G1 at the weld speed through the others (the arc burns from the first to the last), G0
    to the retract pose. X, Y, Z is the TCP (mm), A, B, C its orientation (KUKA degrees: Path's
    Command.Placement reads them as yaw, pitch, roll), F the speed (mm/s, Path's own unit)."""
    commands = []
    for p in passes:
        commands += [_pose_command("G0", p.approach), _pose_command("G0", p.points[0])]
        commands += [_pose_command("G1", pose, p.weld_speed_mm_s) for pose in p.points[1:]]
        commands.append(_pose_command("G0", p.retract))
    return Path.Path(commands)


# --- the robot ------------------------------------------------------------------------------------------
#: The torch is drawn to this distance (mm) before the TCP (the collision torch stops earlier).
TORCH_TIP_MM = 0.5


def placement(matrix) -> FreeCAD.Placement:
    """A rigid (4, 4) transform (mm) as a FreeCAD placement."""
    return FreeCAD.Placement(FreeCAD.Matrix(*np.asarray(matrix, float).ravel().tolist()))


def frame_of(value) -> Frame:
    """A FreeCAD placement as an engine Frame."""
    return Frame(np.array(value.toMatrix().A, float).reshape(4, 4))


def _primitive(shape) -> Part.Shape:
    """A box, cylinder, sphere or capsule LinkShape as a Part solid centred on its origin's frame."""
    size = shape.size_mm
    if shape.kind == "box":
        return Part.makeBox(*size, FreeCAD.Vector(*(-0.5 * np.asarray(size))))
    if shape.kind == "sphere":
        return Part.makeSphere(size[0])
    radius, length = size
    cylinder = Part.makeCylinder(radius, length, FreeCAD.Vector(0, 0, -length / 2))
    if shape.kind == "cylinder":
        return cylinder
    ends = [Part.makeSphere(radius, FreeCAD.Vector(0, 0, z)) for z in (-length / 2, length / 2)]
    return Part.makeCompound([cylinder, *ends])


def link_mesh(shape):
    """One collision solid of a robot link (engine LinkShape) as a Mesh.Mesh in the link's frame, mm;
    a primitive drawn to 1 % of its size and 15 degrees."""
    import Mesh
    import MeshPart

    if shape.kind == "mesh":
        mesh = Mesh.Mesh(str(shape.mesh_path))
        scale = FreeCAD.Matrix()
        scale.scale(*shape.mesh_scale_to_mm)
        mesh.transform(scale)
    else:
        mesh = MeshPart.meshFromShape(Shape=_primitive(shape), LinearDeflection=max(shape.size_mm) / 100.0,
                                      AngularDeflection=np.radians(15.0))
    mesh.transform(placement(shape.origin.matrix).toMatrix())
    return mesh


def robot_meshes(model, tool) -> list[tuple[str, int, object]]:
    """The robot as drawn: (body name, link index into ``model.link_names``, Mesh.Mesh in that
    link's frame) for every collision solid of ``model`` and for its torch (on the flange,
    carrying ``tool``, the TCP in flange coordinates), mm."""
    from dataclasses import replace

    from ..engine.robot.collision import torch_mesh

    index = {name: k for k, name in enumerate(model.link_names)}
    bodies = [(shape.link, index[shape.link], link_mesh(shape)) for shape in model.link_shapes]
    torch = torch_mesh(tool, replace(model.torch, tip_exclusion_mm=TORCH_TIP_MM))
    if torch is not None:
        bodies.append(("torch", len(model.link_names) - 1, mesh_kernel(torch)))
    return bodies
