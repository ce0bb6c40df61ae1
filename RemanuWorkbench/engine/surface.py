"""Surfaces as triangle meshes: reconstruction from a scan, clean-up, and point-to-surface queries.

In: a :class:`~.cloud.Cloud` (mm, scanner frame) with or without normals, or a triangle mesh.
Out: ``trimesh.Trimesh`` display meshes in the same frame (Open3D screened Poisson with trimming of
the low-density, extrapolated parts; ball pivoting; a deviation map's grid), and
:class:`MeshSurface`, the exact closest-point and ray queries on a mesh (Open3D's BVH
``RaycastingScene``) that registration and mesh nominals measure against.
"""
from __future__ import annotations

import numpy as np

from .cloud import Cloud, estimate_normals, mean_spacing, open3d_quiet, to_open3d
from .errors import DegenerateInputError

QUERY_CHUNK = 500_000       # points per closest-point query: keeps a 5 M point scan's temporaries small


# --- reconstruction --------------------------------------------------------------------------------
def poisson_mesh(cloud: Cloud, depth: int = 9, density_drop: float = 0.5, max_gap: float = 4.0,
                 scale: float = 1.1):
    """Surface through the points (screened Poisson, Kazhdan & Hoppe 2013, Open3D) as a
    ``trimesh.Trimesh`` (mm, the cloud's frame). Poisson closes every hole and extends past open
    borders; those guesses are trimmed: vertices farther than ``max_gap`` times the median point
    spacing or the octree cell (whichever is larger) from every point, and vertices whose sample density (Open3D's, a log2 scale) is more than
    ``density_drop`` below the median. Normals are estimated (oriented outward) when the cloud
    has none; ``depth`` is the octree depth (2^depth cells across the points)."""
    o3d = open3d_quiet()
    from scipy.spatial import cKDTree

    cloud = _with_normals(cloud)
    pcd = to_open3d(cloud.points, cloud.normals)
    # One thread: Open3D's threaded Poisson is not deterministic (vertices differ run to run, and a
    # re-plan fitted to the surface then chose 4, 5 or 6 layers for one scan); the same scan must
    # give the same plan. On this product's 2-core reference machine it costs no measurable time.
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        mesh, densities = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
            pcd, depth=depth, scale=scale, linear_fit=False, n_threads=1)
    densities = np.asarray(densities)
    gap, _ = cKDTree(cloud.points).query(np.asarray(mesh.vertices), k=1, workers=-1)
    cell = scale * float(np.ptp(cloud.points, axis=0).max()) / 2 ** depth
    reach = max_gap * max(mean_spacing(cloud.points), cell)
    invented = (gap > reach) | (densities < np.median(densities) - density_drop)
    mesh.remove_vertices_by_mask(invented)
    return clean_mesh(mesh)


def map_mesh(dmap):
    """The surface a :class:`~.defect.DeviationMap` measured, as a ``trimesh.Trimesh`` (mm, the
    map's nominal's frame, the scanner's): a vertex at each cell's centre raised by its mean
    deviation (``raw``, the scan's own points averaged: no smoothing), two triangles between every
    four neighbouring cells that all have a height (a closed map's last column joins its first),
    turning counter-clockwise in (u, v) (normals to the part's outside). Cells the map leaves empty
    (beyond what the scan covered; inside it the map fills a cell from its neighbours) are holes.
    Where the map is what was measured (a re-plan's, against which the next re-scan is measured)
    this is the scan's surface at the map's resolution in a few milliseconds, without a
    reconstruction (Poisson: 3.6 s of CPU on the demo's re-scan) that rounds groove floors."""
    import trimesh

    height = np.asarray(dmap.raw, float)
    ny, nx = height.shape
    seen = np.isfinite(height)
    rows, cols = np.nonzero(seen)
    index = np.full((ny, nx), -1, np.int64)
    index[rows, cols] = np.arange(len(rows))
    vertices = dmap.nominal.from_surface(np.column_stack([dmap.cell_centres(rows, cols), height[rows, cols]]))
    if dmap.closed:
        index = np.hstack([index, index[:, :1]])          # the seam: column nx - 1 meets column 0
    a, b, c, d = index[:-1, :-1], index[:-1, 1:], index[1:, 1:], index[1:, :-1]
    whole = (a >= 0) & (b >= 0) & (c >= 0) & (d >= 0)
    a, b, c, d = a[whole], b[whole], c[whole], d[whole]
    faces = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    mesh = trimesh.Trimesh(vertices=np.asarray(vertices, float), faces=faces, process=False)
    mesh.remove_unreferenced_vertices()
    return mesh


def ball_pivoting_mesh(cloud: Cloud, radii_mm=None):
    """Interpolating surface through the points (ball pivoting, Bernardini et al. 1999, Open3D) as
    a ``trimesh.Trimesh``: keeps the measured points as vertices, leaves holes where the scan has
    none. ``radii_mm``: ball radii, default 1, 2 and 4 times the median point spacing."""
    o3d = open3d_quiet()

    cloud = _with_normals(cloud)
    if radii_mm is None:
        spacing = mean_spacing(cloud.points)
        radii_mm = [spacing, 2 * spacing, 4 * spacing]
    pcd = to_open3d(cloud.points, cloud.normals)
    mesh = o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(
        pcd, o3d.utility.DoubleVector([float(r) for r in radii_mm]))
    return clean_mesh(mesh)


def clean_mesh(mesh):
    """Open3D (or trimesh) mesh -> ``trimesh.Trimesh`` without duplicated, degenerate or
    unreferenced elements and non-manifold edges."""
    o3d = open3d_quiet()
    import trimesh

    if isinstance(mesh, trimesh.Trimesh):
        mesh = to_open3d_mesh(mesh)
    mesh = o3d.geometry.TriangleMesh(mesh)
    mesh.remove_duplicated_vertices()
    mesh.remove_duplicated_triangles()
    mesh.remove_degenerate_triangles()
    mesh.remove_non_manifold_edges()
    mesh.remove_unreferenced_vertices()
    if len(mesh.triangles) == 0:
        raise DegenerateInputError("the reconstruction produced no surface (too few or too scattered points)")
    return trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.triangles), process=False)


def to_open3d_mesh(mesh):
    """``trimesh.Trimesh`` -> ``open3d.geometry.TriangleMesh``."""
    o3d = open3d_quiet()

    return o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(mesh.vertices, np.float64)),
                                     o3d.utility.Vector3iVector(np.asarray(mesh.faces, np.int32)))


def _with_normals(cloud: Cloud) -> Cloud:
    return cloud if cloud.normals is not None else estimate_normals(cloud, orient="auto")


# --- queries ---------------------------------------------------------------------------------------
def closest_on_triangles(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(k, 3) barycentric weights of the point of each triangle (k, 3, 3) closest to each of the
    (k, 3) points: Ericson's Voronoi-region test (Real-Time Collision Detection, 5.1.5),
    vectorised, in float64."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    ab, ac = b - a, c - a
    dot = lambda x, y: np.einsum("ij,ij->i", x, y)
    ap, bp, cp = points - a, points - b, points - c
    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        total = va + vb + vc
        v_in, w_in = vb / total, vc / total
    zero = np.zeros(len(points))
    conditions = [(d1 <= 0) & (d2 <= 0), (d3 >= 0) & (d4 <= d3), (d6 >= 0) & (d5 <= d6),
                  (vc <= 0) & (d1 >= 0) & (d3 <= 0), (vb <= 0) & (d2 >= 0) & (d6 <= 0),
                  (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)]
    v = np.select(conditions, [zero, zero + 1, zero, t_ab, zero, 1 - t_bc], v_in)
    w = np.select(conditions, [zero, zero, zero + 1, zero, t_ac, t_bc], w_in)
    weights = np.column_stack([1 - v - w, v, w])
    return np.nan_to_num(weights, nan=1.0 / 3.0)

class MeshSurface:
    """Closest-point and ray queries on a triangle mesh (mm, the mesh's frame).

    ``vertices`` (n, 3), ``triangles`` (m, 3) with counter-clockwise winding seen from outside, so
    the face normals point out of the material; ``vertex_normals`` (n, 3) optional (exact surface
    normals, e.g. from the CAD surface), else area-weighted from the faces.
    """

    def __init__(self, vertices, triangles, vertex_normals=None):
        o3d = open3d_quiet()

        self.vertices = np.ascontiguousarray(vertices, np.float64)
        self.triangles = np.ascontiguousarray(triangles, np.int64)
        edge1 = self.vertices[self.triangles[:, 1]] - self.vertices[self.triangles[:, 0]]
        edge2 = self.vertices[self.triangles[:, 2]] - self.vertices[self.triangles[:, 0]]
        cross = np.cross(edge1, edge2)
        double_area = np.linalg.norm(cross, axis=1)
        self.face_areas = double_area / 2
        self.face_normals = cross / np.maximum(double_area, 1e-300)[:, None]
        if vertex_normals is None:
            vertex_normals = np.zeros_like(self.vertices)
            for corner in range(3):
                np.add.at(vertex_normals, self.triangles[:, corner], cross)
        length = np.linalg.norm(vertex_normals, axis=1, keepdims=True)
        self.vertex_normals = np.asarray(vertex_normals, np.float64) / np.maximum(length, 1e-300)
        # Open3D queries in float32: keep coordinates small by working relative to the centre.
        self._centre = self.vertices.mean(axis=0)
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.core.Tensor((self.vertices - self._centre).astype(np.float32)),
                                  o3d.core.Tensor(self.triangles.astype(np.uint32)))

    @property
    def border(self) -> np.ndarray:
        """(m, 3) bool: edge k of each triangle (the one opposite its vertex k) lies on the
        mesh's open border (used by that triangle alone; vertices welded by position first, so
        a closed face's seam is no border)."""
        cached = self.__dict__.get("_border")
        if cached is None:
            _, welded = np.unique(np.round(self.vertices, 6), axis=0, return_inverse=True)
            corners = welded.reshape(-1)[self.triangles]
            edges = np.stack([corners[:, [1, 2]], corners[:, [2, 0]], corners[:, [0, 1]]], axis=1)
            keys = np.sort(edges, axis=2).reshape(-1, 2)
            _, index, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
            cached = (counts[index.reshape(-1)] == 1).reshape(-1, 3)
            self.__dict__["_border"] = cached
        return cached

    def on_border(self, triangle: np.ndarray, weights: np.ndarray, tolerance_mm: float = 1e-3) -> np.ndarray:
        """(k,) True where the barycentric point lies within ``tolerance_mm`` of the mesh's open
        border (distance to edge k = weight k times the triangle's height over that edge)."""
        border = self.border[triangle]
        out = np.zeros(len(triangle), bool)
        near = np.flatnonzero(border.any(axis=1))         # only triangles that touch the border
        corners = self.vertices[self.triangles[triangle[near]]]
        edge_length = np.linalg.norm(corners[:, [2, 0, 1]] - corners[:, [1, 2, 0]], axis=2)
        height = 2 * self.face_areas[triangle[near], None] / np.maximum(edge_length, 1e-300)
        out[near] = np.any((weights[near] * height < tolerance_mm) & border[near], axis=1)
        return out

    @classmethod
    def from_trimesh(cls, mesh) -> "MeshSurface":
        return cls(mesh.vertices, mesh.faces)

    @property
    def area(self) -> float:
        return float(self.face_areas.sum())

    @property
    def diagonal(self) -> float:
        return float(np.linalg.norm(np.ptp(self.vertices, axis=0)))

    def transformed(self, frame) -> "MeshSurface":
        """The same surface with its vertices mapped by ``frame`` (a :class:`Frame`)."""
        return MeshSurface(frame.apply(self.vertices), self.triangles, frame.apply_vector(self.vertex_normals))

    def closest(self, points: np.ndarray):
        """For (k, 3) points: the closest surface point (k, 3), its triangle (k,) and barycentric
        weights (k, 3) of the triangle's three vertices."""
        o3d = open3d_quiet()

        points = np.asarray(points, np.float64)
        foot = np.empty_like(points)
        triangle = np.empty(len(points), np.int64)
        weights = np.empty((len(points), 3))
        for start in range(0, len(points), QUERY_CHUNK):     # bounded memory on large scans
            part = slice(start, start + QUERY_CHUNK)
            local = (points[part] - self._centre).astype(np.float32)
            result = self._scene.compute_closest_points(o3d.core.Tensor(local))
            triangle[part] = result["primitive_ids"].numpy()
            # Open3D finds the triangle; the point on it is recomputed in float64 (its float32
            # foot strays by hundredths of a mm along long, thin CAD triangles).
            corners = self.vertices[self.triangles[triangle[part]]]
            weights[part] = closest_on_triangles(points[part], corners)
            foot[part] = np.einsum("kj,kjd->kd", weights[part], corners)
        return foot, triangle, weights

    def normals_at(self, triangle: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """(k, 3) unit normals interpolated from the vertex normals at barycentric ``weights``."""
        n = np.einsum("kj,kjd->kd", weights, self.vertex_normals[self.triangles[triangle]])
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

    def cast(self, origins: np.ndarray, directions: np.ndarray):
        """First hit of each ray: distance along the unit direction (inf: none) and the triangle."""
        o3d = open3d_quiet()

        rays = np.hstack([np.asarray(origins) - self._centre, directions]).astype(np.float32)
        hit = self._scene.cast_rays(o3d.core.Tensor(rays))
        return hit["t_hit"].numpy().astype(np.float64), hit["primitive_ids"].numpy().astype(np.int64)

    def sample(self, spacing_mm: float, seed: int = 0):
        """Points spread over the surface about ``spacing_mm`` apart, with their face normals:
        ((k, 3), (k, 3))."""
        rng = np.random.default_rng(seed)
        count = int(np.clip(self.area / spacing_mm ** 2, 100, 2_000_000))
        triangle = rng.choice(len(self.triangles), count, p=self.face_areas / self.face_areas.sum())
        a, b = rng.random((2, count))
        flip = a + b > 1
        a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
        weights = np.column_stack([1 - a - b, a, b])
        points = np.einsum("kj,kjd->kd", weights, self.vertices[self.triangles[triangle]])
        return points, self.face_normals[triangle]


def virtual_scan(surface: MeshSurface, viewpoints, spacing_mm: float, noise_mm: float = 0.0, seed: int = 0):
    """What a scanner at each of ``viewpoints`` ((k, 3) mm, the mesh's frame) would measure: the
    first surface hit of rays aimed over the mesh's bounding sphere, about ``spacing_mm`` apart on
    the part, each displaced along its ray by Gaussian noise of sigma ``noise_mm``. Occluded
    surface is not seen. Returns (m, 3) points and (m,) the index of the view that saw each."""
    rng = np.random.default_rng(seed)
    centre = (surface.vertices.min(axis=0) + surface.vertices.max(axis=0)) / 2
    radius = surface.diagonal / 2
    points, views = [], []
    for index, eye in enumerate(np.atleast_2d(np.asarray(viewpoints, float))):
        axis = centre - eye
        distance = np.linalg.norm(axis)
        axis /= distance
        side = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
        side /= np.linalg.norm(side)
        up = np.cross(side, axis)
        half = radius / distance                      # tangent of the half field of view
        steps = int(np.ceil(2 * half * distance / spacing_mm)) + 1
        s, t = np.meshgrid(np.linspace(-half, half, steps), np.linspace(-half, half, steps))
        s = s.ravel() + rng.uniform(-0.5, 0.5, s.size) * (2 * half / steps)
        t = t.ravel() + rng.uniform(-0.5, 0.5, t.size) * (2 * half / steps)
        directions = axis + s[:, None] * side + t[:, None] * up
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        hit, _ = surface.cast(np.broadcast_to(eye, directions.shape), directions)
        seen = np.isfinite(hit)
        depth = hit[seen] + rng.normal(0.0, noise_mm, seen.sum())
        points.append(eye + depth[:, None] * directions[seen])
        views.append(np.full(seen.sum(), index))
    return np.vstack(points), np.concatenate(views)
