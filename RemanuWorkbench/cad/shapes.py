"""FreeCAD geometry of the engine's results: points, Part shapes and Path tool paths.

In: engine data (numpy arrays in the scanner frame, mm; nominal surfaces and shapely regions in
their surface coordinates u, v; defect solids on their map's grid (engine ``SolidGrid``); trimesh
meshes; robot weld passes; a robot model's collision solids and torch). Out: FreeCAD
``Points.Points``, ``Part`` shapes, ``Path.Path`` objects and ``Mesh.Mesh`` solids in the
document's frame, which is the scanner's (robot links: in their link's frame), and
``FreeCAD.Placement`` values of 4x4 transforms.
Display only: nothing here changes a number the engine computed (a defect solid's scanned
surface is drawn within :data:`SURFACE_TOLERANCE_MM` of the engine's).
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


#: The kernels :func:`point_kernel` made last, by a digest of their points (a scan's points are
#: drawn by two objects, Scan and Deviation; the document's process makes them ahead).
_KERNELS: dict = {}


def point_kernel(points: np.ndarray) -> Points.Points:
    """(n, 3) points (mm) as a FreeCAD Points.Points (draw :func:`display_points` of a scan); the
    same points again give a copy of the kernel made the last times."""
    points = np.asarray(points, float)
    key = _digest(points)
    if key not in _KERNELS:
        if len(_KERNELS) >= 4:
            _KERNELS.clear()
        _KERNELS[key] = Points.Points(list(map(tuple, points.tolist())))
    return _KERNELS[key].copy()


def _digest(*arrays, tail: bytes = b"") -> bytes:
    """A digest of numpy arrays (their shapes and values) and ``tail``: what is made of them is kept under it."""
    import hashlib

    digest = hashlib.blake2b(digest_size=20)
    for array in arrays:
        digest.update(repr(array.shape).encode())
        digest.update(np.ascontiguousarray(array).tobytes())
    digest.update(tail)
    return digest.digest()


def deviation_colors(deviation_mm: np.ndarray, limit_mm: float, band_mm: float) -> list[int]:
    """Colour per point, as the packed 0xRRGGBBAA integers a colour list takes (8 bits a channel,
    what is drawn; a third of the time of RGB tuples): blue where material is missing (down to
    -``limit_mm``), red where it stands proud, light grey within +-``band_mm`` of the nominal."""
    d = np.clip(np.asarray(deviation_mm, float) / max(limit_mm, 1e-9), -1.0, 1.0)
    grey = np.array([0.82, 0.84, 0.86])
    blue, red = np.array([0.05, 0.2, 0.95]), np.array([0.9, 0.15, 0.1])
    t = np.abs(d)[:, None]
    rgb = np.where(d[:, None] < 0, grey + (blue - grey) * t, grey + (red - grey) * t)
    rgb[np.abs(deviation_mm) < band_mm] = grey
    q = np.rint(rgb * 255).astype(np.uint32)
    return ((q[:, 0] << 24) | (q[:, 1] << 16) | (q[:, 2] << 8)).tolist()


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
    """A triangle mesh (trimesh, mm) as a FreeCAD Mesh.Mesh: the same facets over the same points,
    in their order (a point no facet uses is left out, as Mesh's reader leaves it). Read by Mesh's
    own PLY reader from a binary file written here: a tenth of the time of handing Mesh Python
    lists of points and index triples (0.04 s against 0.47 s for the 118k triangles of the demo
    re-plan's as-built surface, in the process that writes its document after the plan). Mesh
    keeps its points in single precision, so the file's float32 coordinates lose nothing."""
    import os
    import tempfile

    import Mesh

    vertices = np.ascontiguousarray(mesh.vertices, "<f4")
    corners = np.asarray(mesh.faces).reshape(-1, 3)
    kernel = Mesh.Mesh()
    if not len(corners):
        return kernel
    faces = np.empty(len(corners), dtype=[("count", "u1"), ("corners", "<i4", (3,))])
    faces["count"] = 3
    faces["corners"] = corners
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(vertices)}\nproperty float x\n"
              f"property float y\nproperty float z\nelement face {len(faces)}\n"
              "property list uchar int vertex_indices\nend_header\n")
    fd, name = tempfile.mkstemp(prefix="remanu-mesh-", suffix=".ply")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(header.encode("ascii"))
            fh.write(vertices.tobytes())
            fh.write(faces.tobytes())
        kernel.read(name)
    finally:
        os.unlink(name)
    return kernel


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


# --- defect solids: a few faces each -----------------------------------------------------------------
#: Points within this distance (mm) of one plane make one planar face, of one line one straight
#: edge (OpenCASCADE's Precision::Confusion: a wire off its plane by more makes no planar face).
FLAT_MM = 1e-7
#: The drawn scanned surface of a solid (and a curved nominal on top) stays within this distance
#: (mm) of the engine's, cell corner by cell corner: where it is flatter it takes fewer triangles.
SURFACE_TOLERANCE_MM = 0.01

#: A cell's four sides as (first corner, last corner, the cell across) in (row, col) offsets from
#: the cell, in the order that keeps the cell on the left: an outline runs counter-clockwise in (u, v).
_SIDES = (((0, 0), (0, 1), (-1, 0)), ((0, 1), (1, 1), (0, 1)),
          ((1, 1), (1, 0), (1, 0)), ((1, 0), (0, 0), (0, -1)))


#: Solids made ahead of the document that shows them (:func:`make_ahead`), by :func:`grid_key`.
_AHEAD: dict = {}


def grid_key(grid) -> bytes:
    """A digest of everything a grid's solid (:func:`defect_shape`) is made from: its cells, its
    corners on the nominal and below it (scanner frame), whether it goes all round."""
    return _digest(grid.cell, grid.corners(False), grid.corners(True), tail=b"ring" if grid.ring else b"open")


def make_ahead(grids) -> None:
    """Make the solids of ``grids`` (engine ``SolidGrid``) now, for :func:`defect_shape` to take
    when the document asks for them: a process that writes a document makes them while the plan
    it waits for is still being made (``job.DocumentProcess.prepare``). Those made before are dropped."""
    _AHEAD.clear()
    for grid in grids:
        _AHEAD[grid_key(grid)] = defect_shape(grid)


def defect_shape(grid, tolerance_mm: float = SURFACE_TOLERANCE_MM) -> Part.Shape:
    """The solid of a defect or an overbuild region (engine ``SolidGrid``, scanner frame, mm) as
    Part solids with as few faces as its geometry allows: on the nominal one planar face (holes
    kept) where the nominal is a plane; one side wall a straight run of the outline (planar where
    the nominal's normals along it are parallel); the scanned surface (and a curved nominal) as
    triangles through the grid's corners, fewer where it is flat (:func:`thin_out`: each corner
    stays within ``tolerance_mm``, mm, of them; the outline keeps its shape, and its corners where
    it turns). The faces share their edges: a shell as built, no sewing. One Part solid per
    connected group of cells (a compound of several); an empty shape for no cell. A solid
    :func:`make_ahead` made of the same grid is taken as it is (a copy)."""
    from scipy import ndimage

    if _AHEAD and tolerance_mm == SURFACE_TOLERANCE_MM:
        made = _AHEAD.get(grid_key(grid))
        if made is not None:
            return made.copy()
    groups, count = ndimage.label(grid.cell)
    if count == 0:
        return Part.Shape()
    cy, cx = grid.depth.shape
    # A ring all round a closed surface: its outline's runs break half way round (a wall all
    # round would close on itself), and its last corner column is its first.
    loops = _outline(grid.cell, grid.beside(), cut=(cx - 1) // 2 if grid.ring else None)
    sheets = [_finite(grid.corners(bottom)).reshape(-1, 3) for bottom in (False, True)]
    ids = np.arange(cy * cx).reshape(cy, cx)
    if grid.ring:
        ids[:, -1] = ids[:, 0]
    topology = _Topology(np.vstack(sheets))
    faces = [[] for _ in range(count + 1)]
    # the nominal's side turns counter-clockwise in (u, v), the scanned surface the other way
    kept = [_sheet(topology, faces, points, side * cy * cx + ids, side == 1, grid.cell, loops, groups, count,
                   tolerance_mm) for side, points in enumerate(sheets)]
    for runs in loops:
        for chain, wall, left in runs:
            if wall:
                at_top, at_bottom = (np.flatnonzero(k[chain[:, 0], chain[:, 1]]) for k in kept)
                corner = ids[chain[:, 0], chain[:, 1]]
                faces[groups[left]] += _wall(topology, corner[at_top], at_top, corner[at_bottom] + cy * cx, at_bottom)
    solids = []
    for group_faces in faces[1:]:
        solid = Part.Solid(Part.Shell(group_faces))
        solids.append(solid if solid.Volume > 0 else solid.reversed())
    return solids[0] if len(solids) == 1 else Part.makeCompound(solids)


def defect_shapes(grids) -> Part.Shape:
    """Solids of several grids (:func:`defect_shape`) as one compound (an empty shape for none)."""
    solids = [defect_shape(grid) for grid in grids]
    return Part.makeCompound(solids) if solids else Part.Shape()


class _Topology:
    """The vertices and edges of one solid's faces, each made once and shared by the faces that
    meet there, so that the faces make a shell as they are (no sewing). ``points`` (n, 3) mm."""

    def __init__(self, points: np.ndarray):
        self.points = points
        self.vertices: dict[int, Part.Vertex] = {}
        self.edges: dict[tuple[int, int], Part.Edge] = {}

    def vertex(self, i: int) -> Part.Vertex:
        if i not in self.vertices:
            self.vertices[i] = Part.Vertex(_vector(self.points[i]))
        return self.vertices[i]

    def wire(self, loop: list) -> Part.Wire:
        edges = []
        for a, b in zip(loop, loop[1:] + loop[:1]):
            key = (a, b) if a < b else (b, a)
            if key not in self.edges:
                self.edges[key] = Part.Edge(self.vertex(key[0]), self.vertex(key[1]))
            edges.append(self.edges[key])
        return Part.Wire(edges)

    def face(self, loop, holes=(), normal=None) -> Part.Face:
        """The planar face bounded by the vertices ``loop`` (indices into ``points``), its normal
        the way the loop turns counter-clockwise (``normal``, when given, points that way);
        ``holes``: loops turning the other way."""
        loop = [int(i) for i in loop]
        if normal is None:
            ring = self.points[loop]
            normal = np.cross(ring, np.roll(ring, -1, axis=0)).sum(axis=0)      # Newell's normal
        # on its plane given (twice as fast as finding it from the wire), the wire bounding the inside
        face = Part.Face(Part.Plane(_vector(self.points[loop[0]]), _vector(normal)), self.wire(loop))
        if holes:
            face.cutHoles([self.wire([int(i) for i in hole]) for hole in holes])
        return face

    def triangles(self, triangles: np.ndarray) -> list:
        """Faces of (k, 3) vertex indices, normals by the right-hand rule."""
        a, b, c = (self.points[triangles[:, k]] for k in range(3))
        normals = np.cross(b - a, c - a).tolist()
        return [self.face(t, normal=n) for t, n in zip(triangles.tolist(), normals)]


def _finite(corners: np.ndarray) -> np.ndarray:
    """(ny + 1, nx + 1, 3) corners with those off the nominal (NaN: off a CAD face; never a corner
    of a cell) taken from the nearest one on it."""
    bad = ~np.isfinite(corners).all(axis=2)
    if not bad.any() or bad.all():
        return corners
    from scipy import ndimage

    _, (rows, cols) = ndimage.distance_transform_edt(bad, return_indices=True)
    return corners[rows, cols]


def _flat(points: np.ndarray, dims: int) -> bool:
    """Whether (k, 3) points lie within :data:`FLAT_MM` of one line (``dims`` 1) or plane (2)."""
    centred = points - points.mean(axis=0)
    if len(points) <= dims + 1:
        return True
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    off = centred - (centred @ axes[:dims].T) @ axes[:dims]
    return float(np.sqrt((off * off).sum(axis=1)).max()) <= FLAT_MM


def _outline(cells: np.ndarray, solid: np.ndarray, cut: int | None = None) -> list:
    """The outline of ``cells`` (ny, nx) bool as closed loops, cells on their left (outer loops
    counter-clockwise in (u, v), holes clockwise). A loop is a list of runs, straight stretches
    along one grid line with a wall or none: ((k + 1, 2) corner rows and cols, wall, the cell on
    the left of its first side). A side has a wall where the cell across is not one of ``solid``
    (the padded grid of :meth:`SolidGrid.beside`: on a ring, the cells across the seam). Runs along
    the rows also break at corner column ``cut``. Cells meet at sides, never at a corner only."""
    padded = np.pad(cells, 1)
    ci, cj = np.nonzero(cells)
    first, last, wall, left = [], [], [], []
    for (fi, fj), (li, lj), (ai, aj) in _SIDES:
        side = ~padded[ci + 1 + ai, cj + 1 + aj]
        i, j = ci[side], cj[side]
        first.append(np.column_stack([i + fi, j + fj]))
        last.append(np.column_stack([i + li, j + lj]))
        wall.append(~solid[i + 1 + ai, j + 1 + aj])
        left.append(np.column_stack([i, j]))
    first, last, wall, left = (np.concatenate(x) for x in (first, last, wall, left))
    width = cells.shape[1] + 1
    key = first[:, 0] * width + first[:, 1]
    order = np.argsort(key)
    following = order[np.searchsorted(key[order], last[:, 0] * width + last[:, 1])]
    step = last - first
    loops, seen = [], np.zeros(len(first), bool)
    for start in range(len(first)):
        if seen[start]:
            continue
        sides = [start]
        seen[start] = True
        while not seen[following[sides[-1]]]:
            sides.append(int(following[sides[-1]]))
            seen[sides[-1]] = True
        sides = np.array(sides)
        before = np.roll(sides, 1)
        turns = np.flatnonzero((step[sides] != step[before]).any(axis=1) | (wall[sides] != wall[before])
                               | ((first[sides, 1] == cut) & (step[sides, 0] == 0)))
        sides, turns = np.roll(sides, -turns[0]), turns - turns[0]
        loops.append([(np.vstack([first[sides[a:b]], last[sides[b - 1:b]]]), bool(wall[sides[a]]),
                       tuple(left[sides[a]])) for a, b in zip(turns, list(turns[1:]) + [len(sides)])])
    return loops


def _sheet(topology: _Topology, faces: list, points: np.ndarray, ids: np.ndarray, below: bool,
           cells: np.ndarray, loops: list, groups: np.ndarray, count: int, tolerance_mm: float) -> np.ndarray:
    """The faces through one sheet's corners (``points`` (n, 3) of the (ny + 1, nx + 1) grid, vertex
    indices ``ids``) over ``cells`` (connected groups ``groups`` 1..``count``, outline ``loops``),
    added to ``faces`` by group, their normals along +w (-w when ``below``). A group whose corners
    all lie in a plane is one planar face (holes cut; a straight run of its outline one edge), the
    others triangles (:func:`thin_out`). Returns the corners the faces keep, (ny + 1, nx + 1) bool
    (the side walls take the same on the outline)."""
    cy, cx = ids.shape
    grid_points = points.reshape(cy, cx, 3)
    ci, cj = np.nonzero(cells)
    group = groups[ci, cj]
    kept = np.zeros((cy, cx), bool)
    flat = np.zeros(count + 1, bool)
    turn = (lambda loop: loop[::-1]) if below else (lambda loop: loop)
    for g in range(1, count + 1):
        i, j = ci[group == g], cj[group == g]
        flat[g] = _flat(grid_points[np.r_[i, i, i + 1, i + 1], np.r_[j, j + 1, j, j + 1]], 2)
        if not flat[g]:
            continue
        rings = []
        for runs in sorted((runs for runs in loops if groups[runs[0][2]] == g), key=_loop_area, reverse=True):
            for chain, _, _ in runs:
                ends = chain[[0, -1]] if _flat(grid_points[chain[:, 0], chain[:, 1]], 1) else chain
                kept[ends[:, 0], ends[:, 1]] = True
            rings.append(turn(np.concatenate([ids[chain[:-1, 0], chain[:-1, 1]][kept[chain[:-1, 0], chain[:-1, 1]]]
                                              for chain, _, _ in runs]).tolist()))
        faces[g].append(topology.face(rings[0], rings[1:]))
    curved = ~flat[group]
    if curved.any():
        index = np.arange(cy * cx).reshape(cy, cx)
        # A corner inside a run with a wall may slide along the outline; run ends and the seam stay.
        locked, slides = np.zeros(cy * cx, bool), np.zeros(cy * cx, bool)
        for runs in loops:
            for chain, wall, _ in runs:
                (slides if wall else locked)[index[chain[1:-1, 0], chain[1:-1, 1]]] = True
                locked[index[chain[[0, -1], 0], chain[[0, -1], 1]]] = True
        slides &= ~locked
        i, j = ci[curved], cj[curved]
        a, b, c, d = index[i, j], index[i, j + 1], index[i + 1, j + 1], index[i + 1, j]
        rows, cols = np.divmod(np.arange(cy * cx), cx)
        uv = np.column_stack([cols, rows]).astype(float)
        triangles = thin_out(uv, points, np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])]),
                             locked, tolerance_mm, slides)
        kept.flat[triangles.ravel()] = True
        inside = np.floor(uv[triangles].mean(axis=1)).astype(int)        # a cell each triangle covers
        group_of = groups[inside[:, 1], inside[:, 0]]
        oriented = ids.ravel()[triangles][:, ::-1] if below else ids.ravel()[triangles]
        for g, face in zip(group_of, topology.triangles(oriented)):
            faces[g].append(face)
    return kept


def _loop_area(runs) -> float:
    """Signed area of a loop (runs as :func:`_outline` gives them) in cells, positive counter-clockwise."""
    ring = np.vstack([chain[:-1] for chain, _, _ in runs]).astype(float)
    rows, cols = ring[:, 0], ring[:, 1]
    return 0.5 * float(cols @ np.roll(rows, -1) - np.roll(cols, -1) @ rows)


def _wall(topology: _Topology, top: np.ndarray, at_top: np.ndarray, bottom: np.ndarray,
          at_bottom: np.ndarray) -> list:
    """The side wall along one run of the outline (cells on its left) between the vertices ``top``
    on the nominal and ``bottom`` below it, at positions ``at_top``, ``at_bottom`` along the run
    (each from its first corner to its last): one planar face where it is flat, else triangles
    between the two chains; normals out of the cells."""
    if _flat(topology.points[np.r_[top, bottom]], 2):
        return [topology.face([top[0], *bottom, *top[:0:-1]])]
    faces, i, j = [], 0, 0
    while i < len(top) - 1 or j < len(bottom) - 1:
        if j == len(bottom) - 1 or (i < len(top) - 1 and at_top[i + 1] <= at_bottom[j + 1]):
            faces.append(topology.face([top[i], bottom[j], top[i + 1]]))
            i += 1
        else:
            faces.append(topology.face([top[i], bottom[j], bottom[j + 1]]))
            j += 1
    return faces


def thin_out(uv: np.ndarray, points: np.ndarray, triangles: np.ndarray, locked: np.ndarray,
             tolerance_mm: float, slides: np.ndarray | None = None) -> np.ndarray:
    """Fewer triangles for a triangulated sheet: its vertices not ``locked`` are collapsed into a
    neighbour (half-edge collapses: every vertex left is one of the sheet's, unmoved) as long as
    each of the sheet's points stays within ``tolerance_mm`` (mm, 3D) of the triangles at its
    place in ``uv`` and no triangle folds over in ``uv``; in rounds of collapses that share no
    triangle, the least deviating first. ``uv`` (n, 2) the sheet's parameters, ``points`` (n, 3)
    mm, ``triangles`` (m, 3) indices counter-clockwise in ``uv``; a vertex where ``slides`` (n,)
    bool (inside a straight stretch of the sheet's border) collapses only along the border.
    Returns (k, 3) indices, k <= m, counter-clockwise, covering the same area of ``uv``."""
    n = len(uv)
    tri = np.array(triangles)
    alive = np.ones(len(tri), bool)
    owner = np.full(n, -1)                      # a triangle each point of the sheet lies in
    owner[tri.ravel()] = np.repeat(np.arange(len(tri)), 3)
    held = np.flatnonzero(owner >= 0)
    best_err, best_to = np.full(n, np.inf), np.full(n, -1)
    stale = np.zeros(n, bool)                   # vertices whose collapses are to be measured
    stale[held] = ~locked[held]
    failed = set()
    while True:
        tids = np.flatnonzero(alive)
        vertex = tri[tids].ravel()
        order = np.argsort(vertex, kind="stable")
        inc_v, inc_t = vertex[order], np.repeat(tids, 3)[order]
        inc_k = np.tile(np.arange(3), len(tids))[order]
        degree = np.bincount(inc_v, minlength=n)
        start = np.cumsum(degree) - degree
        rows = np.flatnonzero(stale[inc_v])
        if len(rows):       # each collapse v -> u along an edge, its v's deviation in the new triangles
            pv = np.repeat(inc_v[rows], 2)
            pu = np.column_stack([tri[inc_t[rows], (inc_k[rows] + 1) % 3],
                                  tri[inc_t[rows], (inc_k[rows] + 2) % 3]]).ravel()
            key = np.unique(pv.astype(np.int64) * n + pu)
            if failed:
                key = key[~np.isin(key, np.fromiter(failed, np.int64, len(failed)))]
            pv, pu = key // n, key % n
            if slides is not None and slides[pv].any():
                edge = np.sort(tri[tids][:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1).astype(np.int64)
                edge_key, uses = np.unique(edge[:, 0] * n + edge[:, 1], return_counts=True)
                along = np.isin(np.minimum(pv, pu) * n + np.maximum(pv, pu), edge_key[uses == 1])
                pv, pu = pv[~slides[pv] | along], pu[~slides[pv] | along]
            pair, pos = _ranges(start[pv], degree[pv])
            t, k = inc_t[pos], inc_k[pos]
            gone = (tri[t] == pu[pair][:, None]).any(axis=1)
            new = tri[t].copy()
            new[np.arange(len(t)), k] = pu[pair]
            folds = ~gone & ~(_area2(uv[new[:, 0]], uv[new[:, 1]], uv[new[:, 2]]) > 1e-9)
            err, inside = _deviation(uv, points, new, pv[pair])
            err = np.where(inside & ~gone, err, np.inf)
            err[np.isin(pair, pair[folds])] = np.inf
            pair_err = np.full(len(pv), np.inf)
            np.minimum.at(pair_err, pair, err)
            best_err[stale], best_to[stale] = np.inf, -1
            pick = np.lexsort((pair_err, pv))
            pick = pick[_firsts(pv[pick])]
            best_err[pv[pick]], best_to[pv[pick]] = pair_err[pick], pu[pick]
            stale[:] = False
        priority = np.where(best_err <= tolerance_mm, best_err + 1e-12 * np.arange(n) / n, np.inf)
        if not np.isfinite(priority).any():
            return tri[alive]
        # A maximal set of collapses of which no two touch one triangle, least deviating first.
        edges = tri[tids][:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
        chosen = np.zeros(n, bool)
        while np.isfinite(priority).any():
            lowest = priority.copy()
            np.minimum.at(lowest, edges[:, 0], priority[edges[:, 1]])
            np.minimum.at(lowest, edges[:, 1], priority[edges[:, 0]])
            pick = np.isfinite(priority) & (priority <= lowest)
            chosen |= pick
            pick[edges[:, 0][pick[edges[:, 1]]]] = True
            pick[edges[:, 1][pick[edges[:, 0]]]] = True
            priority[pick] = np.inf
        cv = np.flatnonzero(chosen)
        cu = best_to[cv]
        star, pos = _ranges(start[cv], degree[cv])
        t, k = inc_t[pos], inc_k[pos]
        old = tri[t]
        gone = (old == cu[star][:, None]).any(axis=1)
        tri[t[~gone], k[~gone]] = cu[star[~gone]]
        alive[t[gone]] = False
        star_of = np.full(len(tri), -1)
        star_of[t] = star
        # The points in the changed triangles move to the triangle of the new fan that holds them.
        moved = held[star_of[owner[held]] >= 0]
        mine = star_of[owner[moved]]
        fan_t, fan_s = t[~gone], star[~gone]
        o = np.argsort(fan_s, kind="stable")
        fan_t, fan_s = fan_t[o], fan_s[o]
        fan_n = np.bincount(fan_s, minlength=len(cv))
        which, fpos = _ranges((np.cumsum(fan_n) - fan_n)[mine], fan_n[mine])
        candidate = fan_t[fpos]
        dev, inside = _deviation(uv, points, tri[candidate], moved[which])
        hit = np.flatnonzero(inside)
        hit = hit[_firsts(which[hit])]
        worst = np.full(len(moved), np.inf)
        worst[which[hit]] = dev[hit]
        star_worst = np.zeros(len(cv))
        np.maximum.at(star_worst, mine, worst)
        bad = star_worst > tolerance_mm
        # Undo the collapses that moved a point too far (their points keep their old triangles).
        undo = bad[star]
        tri[t[undo]] = old[undo]
        alive[t[undo]] = True
        new_owner = np.full(len(moved), -1)
        new_owner[which[hit]] = candidate[hit]
        keep = ~bad[mine]
        owner[moved[keep]] = new_owner[keep]
        failed.update((cv[bad].astype(np.int64) * n + cu[bad]).tolist())
        stale[cv[bad]] = True
        stale[tri[t[~undo & ~gone]].ravel()] = True
        stale[locked] = False
        stale[cv[~bad]] = False
        best_err[cv] = np.inf


def _area2(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Twice the signed area of triangles with (k, 2) corners ``a``, ``b``, ``c`` (positive:
    counter-clockwise)."""
    return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])


def _ranges(starts: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For ragged ranges: (which, index), ``counts[k]`` rows of which = k, index = starts[k] + 0, 1, ..."""
    which = np.repeat(np.arange(len(counts)), counts)
    return which, np.repeat(starts - (np.cumsum(counts) - counts), counts) + np.arange(counts.sum())


def _firsts(keys: np.ndarray) -> np.ndarray:
    """Mask of the first of each run of equal (sorted) ``keys``."""
    return np.r_[True, keys[1:] != keys[:-1]][:len(keys)]


def _deviation(uv, points, corners, at) -> tuple[np.ndarray, np.ndarray]:
    """(k,) 3D distance of the sheet's points ``at`` (k,) from the triangles ``corners`` (k, 3) at
    their place in ``uv``, and whether that place lies in the triangle."""
    a, b, c, p = uv[corners[:, 0]], uv[corners[:, 1]], uv[corners[:, 2]], uv[at]
    with np.errstate(divide="ignore", invalid="ignore"):
        area = _area2(a, b, c)
        wa, wb = _area2(p, b, c) / area, _area2(a, p, c) / area
        wc = 1.0 - wa - wb
        inside = (area > 0) & (wa >= -1e-9) & (wb >= -1e-9) & (wc >= -1e-9)
        fit = (wa[:, None] * points[corners[:, 0]] + wb[:, None] * points[corners[:, 1]]
               + wc[:, None] * points[corners[:, 2]])
        return np.linalg.norm(points[at] - fit, axis=1), inside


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
