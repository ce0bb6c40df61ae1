"""Mesh nominals: the surface the part should have, given as triangles (a CAD face's tessellation
or a scan / STL of a good part), registered to the scan and measured against point by point.

In: a :class:`CadFace` (the face and the whole part, in part coordinates, mm) or a mesh file, and
the scan points (scanner frame). A CAD face is read by the ``brep_reader`` the caller hands in
(the faces pass ``cad.brep.read_face``: FreeCAD's Part inside FreeCAD, OCP outside); the engine
never imports a B-rep kernel.
Out: a :class:`MeshNominal` in the scanner frame, a :class:`~.nominal.Nominal` like the analytic
ones: ``to_surface(points) -> (u, v, w)``, ``from_surface(uvw)``, ``normal_at(uv)``,
``area_element(uv)``, ``volume_element(uv, w)``, ``signed_deviation(points)``, ``part_frame``,
``rms_mm``, ``to_json()``.

Surface coordinates: ``w`` is the signed distance to the nearest point of the face along its
outward normal (negative: material missing). ``u, v`` (mm) are the foot point's coordinates on
the face: for a CAD face its own (u, v) re-parametrised by arc length along the face's middle
iso-curves (exactly length- and area-true on planes, cylinders and extruded profiles such as a
blade's flanks; elsewhere ``area_element`` and ``volume_element``, computed per triangle, carry
the difference); for a mesh without (u, v), the foot's coordinates in the plane fitted to the
scanned part of the nominal (a height field: right for a scan of one side).

Thin walls (a blade's trailing edge): with the scan's outward normals, each point is measured
against the side of the surface that faces the way it does, found along its normal, instead of
the nearest side, which for a dent deeper than half the wall is the far one.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .errors import DegenerateInputError, InputFileError, RemanuError, require_file
from .frames import Frame, plane_frame
from .nominal import Nominal
from .surface import MeshSurface

CAD_SUFFIXES = {".step", ".stp", ".brep", ".iges", ".igs"}
MESH_SUFFIXES = {".stl", ".ply", ".obj", ".off"}
CHART_MAX_TURN_DEG = 70.0   # a local chart holds triangles turned less than this from its mean normal
ATLAS_FOLD_DEG = 80.0       # covered triangles turned further than this from the mean: no single chart
ATLAS_FOLD_SHARE = 0.01     # ... over more than this share of the covered area
FACE_REFERENCE = re.compile(r"^(?P<path>.+?)#Face(?P<number>\d+)$")


@dataclass(frozen=True, eq=False)
class TessellatedFace:
    """One B-rep face as triangles, in part coordinates (mm).

    ``vertices`` (n, 3); ``triangles`` (m, 3), wound so that their normals point out of the
    material; ``normals`` (n, 3) the exact outward surface normals at the vertices; ``uv_mm``
    (n, 2) the face's arc-length (u, v) at the vertices (None for a plain mesh);
    ``surface_type`` as OCCT names it (``plane``, ``cylinder``, ``cone``, ``sphere``, ``torus``,
    ``bspline``, ``bezier``, ``revolution``, ``extrusion``, ``offset``, ``other``; ``mesh`` for
    a mesh file); ``params``: the analytic surface (plane origin/normal, cylinder axis/radius, ...)
    when there is one; ``number``: the face's 1-based index in FreeCAD's ``Shape.Faces`` order;
    ``period_u_mm``: the arc length of u all round when the face closes on itself in u (a full
    cylinder or cone), else None.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    normals: np.ndarray
    uv_mm: np.ndarray | None = None
    surface_type: str = "mesh"
    params: dict = field(default_factory=dict)
    number: int = 0
    source: str = ""
    period_u_mm: float | None = None

    @property
    def area_mm2(self) -> float:
        return MeshSurface(self.vertices, self.triangles).area


@dataclass(frozen=True, eq=False)
class CadFace:
    """A face to measure against (``face``) and the whole part it belongs to (``part``, all faces
    as one mesh: what the scan is registered to); ``face_count`` faces in the part."""

    face: TessellatedFace
    part: TessellatedFace
    face_count: int


# --- reading ---------------------------------------------------------------------------------------
def parse_reference(reference: str):
    """``part.step#Face6`` -> (Path, 6); ``good.stl`` -> (Path, None)."""
    match = FACE_REFERENCE.match(str(reference))
    if match:
        return Path(match["path"]), int(match["number"])
    return Path(reference), None


def is_mesh_or_cad_reference(kind: str) -> bool:
    """True when ``--nominal KIND`` names a CAD face or a mesh file, not an analytic shape."""
    path, number = parse_reference(kind)
    return number is not None or path.suffix.lower() in MESH_SUFFIXES | CAD_SUFFIXES


#: Reads face ``number`` (1-based, FreeCAD's order) of the CAD file at ``path`` within
#: ``deflection_mm``: ``brep_reader(path, number, deflection_mm=...) -> CadFace``.
BrepReader = Callable[..., CadFace]


def read_reference(reference: str, deflection_mm: float = 0.005, brep_reader: BrepReader | None = None) -> CadFace:
    """The nominal that ``--nominal`` names: ``part.step#FaceN`` through ``brep_reader`` (the
    B-rep kernel of the calling face: ``cad.brep.read_face``), or a mesh file (``good.stl``,
    ``.ply``, ``.obj``, ``.off``), which is then both the face and the part."""
    path, number = parse_reference(reference)
    suffix = path.suffix.lower()
    if suffix in CAD_SUFFIXES:
        if number is None:
            raise InputFileError(path, "name the face to measure against: part.step#Face6 "
                                       "(1-based, as FreeCAD numbers faces)")
        path = require_file(path)
        if brep_reader is None:
            raise TypeError(f"--nominal {reference}: a CAD face is read by the caller's B-rep kernel; "
                            "pass brep_reader (RemanuWorkbench.cad.brep.read_face)")
        return brep_reader(path, number, deflection_mm=deflection_mm)
    if suffix in MESH_SUFFIXES:
        if number is not None:
            raise InputFileError(path, "a mesh has no numbered faces: give the file alone")
        from .cloud import read_mesh

        mesh = read_mesh(path)
        face = TessellatedFace(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64),
                               np.asarray(mesh.vertex_normals, float), source=str(path))
        return CadFace(face=face, part=face, face_count=1)
    raise RemanuError(f"--nominal {reference}: not a CAD face (part.step#Face6) nor a mesh "
                      "(.stl, .ply, .obj, .off)")


def arc_length_uv(uv: np.ndarray, evaluate, u_range, v_range, samples: int = 1025) -> tuple:
    """Re-parametrise surface parameters (n, 2) by arc length (mm): u by the length along the
    iso-v curve at the middle of ``v_range``, v along the iso-u curve at the middle of
    ``u_range``. ``evaluate(u, v)`` maps (k,) parameter arrays to (k, 3) points (mm); it is
    called twice with ``samples`` (odd) values. Lengths are chord sums on the samples and on
    every other sample, Richardson-extrapolated (error of order h^4). Returns the (n, 2)
    arc-length (u, v) and the two iso-curves' lengths (mm). Kernel-neutral: both CAD adapters
    use it."""
    u0, u1 = u_range
    v0, v1 = v_range
    us, vs = np.linspace(u0, u1, samples), np.linspace(v0, v1, samples)
    along_u = evaluate(us, np.full(samples, (v0 + v1) / 2))
    along_v = evaluate(np.full(samples, (u0 + u1) / 2), vs)

    def cumulative(points):
        fine = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])[::2]
        coarse = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points[::2], axis=0), axis=1))])
        return (4 * fine - coarse) / 3

    length_u, length_v = cumulative(along_u), cumulative(along_v)
    return (np.column_stack([np.interp(uv[:, 0], us[::2], length_u), np.interp(uv[:, 1], vs[::2], length_v)]),
            (float(length_u[-1]), float(length_v[-1])))


def merge_faces(faces: list[TessellatedFace], source: str = "") -> TessellatedFace:
    """All faces of a part as one mesh (shared edges not welded: registration needs no topology)."""
    offsets = np.cumsum([0] + [len(f.vertices) for f in faces[:-1]])
    return TessellatedFace(np.vstack([f.vertices for f in faces]),
                           np.vstack([f.triangles + o for f, o in zip(faces, offsets)]),
                           np.vstack([f.normals for f in faces]), surface_type="part", source=source)


# --- the nominal -----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class MeshNominal(Nominal):
    """A nominal surface given as triangles, in the scanner frame (see the module docstring).

    ``surface``: the face's triangles with their outward vertex normals (scanner frame);
    ``uv_mm``: (n, 2) per-vertex arc-length (u, v) or None (height field over ``part_frame``);
    ``part_frame``: part -> scanner, Z the face's mean outward normal, origin on the face;
    ``rms_mm``: RMS distance of the registration's kept points to the part (mm);
    ``inlier_fraction``: the registration's fitness (kept share of the scan points near it);
    ``registration``: how the scan was put on the nominal (None when it was already there);
    ``face_params``: the face's analytic surface in the CAD file's coordinates (plane, cylinder,
    cone, sphere), reported as ``cad_surface``;
    ``period_u``: the arc length of u all round a closed face (a full cylinder), else None;
    ``edge_tolerance_mm``: a point farther than this from the face whose foot lies within this
    of the face's open border is off the face (NaN coordinates: it belongs to a neighbouring
    face, such as the end of a shaft that noise puts just under its barrel's rim);
    ``atlas``: the part of the mesh the scan covers folds over (a closed free-form part: a blade
    seen round its edge), so no single (u, v) chart holds it: the deviation is measured point by
    point (:meth:`signed_deviation`) and each defect in a local :meth:`chart` of its own.
    """

    surface: MeshSurface
    uv_mm: np.ndarray | None
    part_frame: Frame
    rms_mm: float
    inlier_fraction: float = 1.0
    surface_type: str = "mesh"
    registration: object = None
    source: str = ""
    face_params: dict = field(default_factory=dict)
    period: float | None = None
    edge_tolerance_mm: float = 0.1
    kind: str = "mesh"
    atlas: bool = False

    @property
    def period_u(self) -> float | None:
        return self.period

    # -- surface coordinates --
    def to_surface(self, points: np.ndarray, normals: np.ndarray | None = None) -> np.ndarray:
        """(n, 3) scanner-frame points -> (n, 3) u, v, w (mm); rows of NaN for points off the
        face. With the scan's outward ``normals`` (n, 3), a point is measured against the side
        of the surface that faces the same way as it does (thin walls: its own side, not the
        nearest of the two)."""
        foot, triangle, weights, w = self._project(points, normals)
        return np.column_stack([self._uv_of(foot, triangle, weights), w])

    def signed_deviation(self, points: np.ndarray, normals: np.ndarray | None = None) -> np.ndarray:
        """(n,) signed distance (mm) along the outward normal: negative below (material
        missing); NaN off the face. ``normals`` as for :meth:`to_surface`."""
        return self._project(points, normals)[3]

    def from_surface(self, uvw: np.ndarray) -> np.ndarray:
        """(n, 3) surface coordinates u, v, w -> scanner-frame points; NaN outside the face."""
        uvw = np.atleast_2d(np.asarray(uvw, float))
        triangle, weights = self._locate_uv(uvw[:, :2])
        ok = triangle >= 0
        out = np.full((len(uvw), 3), np.nan)
        t, wt = triangle[ok], weights[ok]
        corners = self.surface.vertices[self.surface.triangles[t]]
        # Along the triangle's own normal: the exact inverse of to_surface, whose w is the
        # distance to the (flat) triangle.
        out[ok] = np.einsum("kj,kjd->kd", wt, corners) + uvw[ok, 2:3] * self.surface.face_normals[t]
        return out

    def normal_at(self, uv: np.ndarray) -> np.ndarray:
        """(n, 2) surface coordinates u, v -> (n, 3) outward unit normals (scanner frame), NaN
        outside the face."""
        triangle, weights = self._locate_uv(np.atleast_2d(np.asarray(uv, float))[:, :2])
        out = np.full((len(triangle), 3), np.nan)
        ok = triangle >= 0
        out[ok] = self.surface.normals_at(triangle[ok], weights[ok])
        return out

    def area_element(self, uv: np.ndarray) -> np.ndarray:
        """(n,) true area per mm² of (u, v): each triangle's area over its area in (u, v)
        (1 on planes, cylinders and extrusions in arc-length (u, v); 1 outside the face)."""
        return self.volume_element(uv, np.zeros(len(np.atleast_2d(uv))))

    def volume_element(self, uv: np.ndarray, w: np.ndarray) -> np.ndarray:
        """(n,) true volume per mm³ of (u, v, w): the area of the triangle offset by w along its
        vertex normals over its area in (u, v) (a cylinder's (R + w)/R; 1 outside the face)."""
        triangle, _ = self._locate_uv(np.atleast_2d(np.asarray(uv, float))[:, :2])
        w = np.broadcast_to(np.asarray(w, float), triangle.shape)
        ok = triangle >= 0
        out = np.ones(len(triangle))
        corners = self.surface.vertices[self.surface.triangles[triangle[ok]]]
        normals = self.surface.vertex_normals[self.surface.triangles[triangle[ok]]]
        offset = corners + w[ok, None, None] * normals
        area = np.linalg.norm(np.cross(offset[:, 1] - offset[:, 0], offset[:, 2] - offset[:, 0]), axis=1) / 2
        out[ok] = area / np.maximum(self._uv_areas()[triangle[ok]], 1e-300)
        return out

    def on_face(self, points: np.ndarray) -> np.ndarray:
        """(n,) True where the point lies over the face (not beside its border)."""
        return np.isfinite(self.signed_deviation(points))

    def params(self) -> dict:
        params = {"surface_type": self.surface_type, "source": self.source,
                  "area_mm2": round(self.surface.area, 3),
                  "origin": _r(self.part_frame.translation), "normal": _r(self.part_frame.rotation[:, 2], 8)}
        if self.face_params:            # the analytic surface, in the CAD file's coordinates
            params["cad_surface"] = self.face_params
        if self.registration is not None:
            params["registration"] = self.registration.to_json()
        return params

    def describe(self) -> str:
        what = f"CAD face ({self.surface_type})" if self.kind == "cad-face" else "mesh"
        fit = "" if self.registration is None else f", registered with rms {self.rms_mm:.4f} mm"
        return f"{what} {self.source}, {self.surface.area:.1f} mm2{fit}"

    # -- local charts --
    def chart(self, seed_triangles: np.ndarray, centre: np.ndarray, radius_mm: float,
              max_turn_deg: float = CHART_MAX_TURN_DEG) -> tuple["MeshNominal", np.ndarray]:
        """A local chart round a defect: the triangles within ``radius_mm`` of ``centre``
        (scanner frame) that are connected to ``seed_triangles`` (the defect's feet) and turned
        less than ``max_turn_deg`` from their mean normal, so that they flatten into a height
        field over the plane of that normal (a defect patch is small and flattens well; the
        whole part does not). Returns (the chart, a plain mesh nominal with (u, v) in that
        plane; (m,) bool, which of this mesh's triangles it holds)."""
        surface = self.surface
        seeds = np.unique(np.asarray(seed_triangles, np.int64))
        normal = (surface.face_normals[seeds] * surface.face_areas[seeds, None]).sum(axis=0)
        normal /= max(np.linalg.norm(normal), 1e-300)
        centroids = surface.vertices[surface.triangles].mean(axis=1)
        reach = float(np.linalg.norm(centroids[seeds] - centre, axis=1).max())
        # Another sheet facing the same way (a blade's platform under its flank) can lie under
        # the patch in its plane: then the chart overlaps itself; a smaller one does not.
        while True:
            chart, inside = self._chart(seeds, centroids, centre, normal, radius_mm, max_turn_deg)
            try:
                chart._uv_finder()
                return chart, inside
            except RuntimeError:
                radius_mm *= 0.75
                if radius_mm < reach:
                    raise DegenerateInputError(
                        f"{self.source}: the nominal folds over within the defect at {np.round(centre, 1).tolist()} "
                        "(it turns too far to be flattened into one chart)") from None

    def _chart(self, seeds, centroids, centre, normal, radius_mm, max_turn_deg):
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        surface = self.surface
        near = ((np.linalg.norm(centroids - centre, axis=1) <= radius_mm)
                & (surface.face_normals @ normal > np.cos(np.radians(max_turn_deg))))
        near[seeds] &= surface.face_normals[seeds] @ normal > 0
        chosen = np.flatnonzero(near)
        # Triangles sharing a vertex are neighbours; keep the pieces that hold a seed.
        incidence = coo_matrix((np.ones(3 * len(chosen)), (np.repeat(np.arange(len(chosen)), 3),
                                                           surface.triangles[chosen].ravel())),
                               shape=(len(chosen), len(surface.vertices))).tocsr()
        _, piece = connected_components(incidence @ incidence.T, directed=False)
        seeded = np.isin(piece, piece[np.isin(chosen, seeds)])
        chosen = chosen[seeded]
        inside = np.zeros(len(surface.triangles), bool)
        inside[chosen] = True
        used, local = np.unique(surface.triangles[chosen], return_inverse=True)
        patch = MeshSurface(surface.vertices[used], local.reshape(-1, 3), surface.vertex_normals[used])
        frame = _face_frame(patch, patch.vertices, np.ones(len(used)))
        return (MeshNominal(surface=patch, uv_mm=None, part_frame=frame, rms_mm=self.rms_mm,
                            inlier_fraction=self.inlier_fraction, surface_type=self.surface_type,
                            registration=self.registration, source=self.source, kind=self.kind),
                inside)

    def project(self, points: np.ndarray, normals: np.ndarray | None = None):
        """(n,) nominal triangle under each scanner-frame point and (n,) its signed deviation
        (mm; NaN off the face), ``normals`` as for :meth:`to_surface`."""
        _, triangle, _, w = self._project(points, normals)
        return triangle, w

    # -- geometry --
    def _project(self, points, normals=None):
        """Feet (n, 3), triangles (n,), barycentric weights (n, 3) and signed distances (n,)."""
        points = np.asarray(points, np.float64)
        foot, triangle, weights = self.surface.closest(points)
        normal = self.surface.normals_at(triangle, weights)
        offset = points - foot
        distance = np.linalg.norm(offset, axis=1)
        w = np.where(np.einsum("ij,ij->i", offset, normal) < 0, -distance, distance)
        if normals is not None:
            normals = np.asarray(normals, float)
            wrong_side = np.einsum("ij,ij->i", normals, normal) < 0
            if wrong_side.any():
                index = np.flatnonzero(wrong_side)
                f, t, b, d = self._facing_side(points[index], normals[index])
                found = np.isfinite(d)
                index = index[found]
                foot[index], triangle[index], weights[index], w[index] = f[found], t[found], b[found], d[found]
        # A foot on the face's open border: the point lies beside the face, not over it.
        beside = (self.surface.on_border(triangle, weights, self.edge_tolerance_mm)
                  & (np.abs(w) > self.edge_tolerance_mm))
        return foot, triangle, weights, np.where(beside, np.nan, w)

    def _facing_side(self, points, normals):
        """For points whose nearest surface faces away from them: the surface met along their
        own normal (either way) whose outward normal agrees with it; its foot, triangle,
        barycentric weights and the signed distance to it (NaN where there is none)."""
        best = np.full(len(points), np.inf)
        foot = np.full((len(points), 3), np.nan)
        triangle = np.zeros(len(points), np.int64)
        for sense in (1.0, -1.0):
            t_hit, tri = self.surface.cast(points, sense * normals)
            hit = np.isfinite(t_hit) & (tri >= 0) & (tri < len(self.surface.triangles))
            tri_safe = np.where(hit, tri, 0)
            agrees = np.einsum("ij,ij->i", self.surface.face_normals[tri_safe], normals) > 0
            better = hit & agrees & (t_hit < best)
            best[better] = t_hit[better]
            foot[better] = points[better] + sense * t_hit[better, None] * normals[better]
            triangle[better] = tri_safe[better]
        found = np.isfinite(best)
        weights = np.full((len(points), 3), 1 / 3)
        weights[found] = _barycentric(foot[found], self.surface.vertices[self.surface.triangles[triangle[found]]])
        w = np.full(len(points), np.nan)
        n_face = self.surface.normals_at(triangle[found], weights[found])
        w[found] = np.einsum("ij,ij->i", points[found] - foot[found], n_face)
        return foot, triangle, weights, w

    def _plane_uv(self) -> np.ndarray:
        """(n, 2) per-vertex (u, v): the face's own, or the part frame's x, y (height field)."""
        if self.uv_mm is not None:
            return self.uv_mm
        return self.part_frame.inverse().apply(self.surface.vertices)[:, :2]

    def _uv_of(self, foot, triangle, weights):
        if self.uv_mm is None:
            return self.part_frame.inverse().apply(foot)[:, :2]
        return np.einsum("kj,kjd->kd", weights, self.uv_mm[self.surface.triangles[triangle]])

    def _uv_areas(self) -> np.ndarray:
        uv = self._plane_uv()[self.surface.triangles]
        e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
        return np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) / 2

    def _locate_uv(self, uv):
        """Triangle (k,) holding each (u, v) (-1: none) and its barycentric weights (k, 3);
        u is taken round the period of a closed face."""
        finder, plane_uv = self._uv_finder()
        uv = np.array(uv, float)
        if self.period is not None:
            start = plane_uv[:, 0].min()
            uv[:, 0] = start + np.mod(uv[:, 0] - start, self.period)
        triangle = np.asarray(finder(uv[:, 0], uv[:, 1]), np.int64)
        weights = np.full((len(uv), 3), np.nan)
        ok = triangle >= 0
        corners = plane_uv[self.surface.triangles[triangle[ok]]]
        flat = np.zeros(corners.shape[:2] + (1,))
        weights[ok] = _barycentric(np.column_stack([uv[ok], np.zeros(ok.sum())]),
                                   np.concatenate([corners, flat], axis=2))
        return triangle, weights

    def _uv_finder(self):
        cached = self.__dict__.get("_finder")
        if cached is None:
            from matplotlib.tri import Triangulation

            plane_uv = self._plane_uv()
            # Drop triangles degenerate in (u, v) (a sphere's pole): the finder needs a valid mesh.
            valid = self._uv_areas() > 1e-12
            mapping = np.flatnonzero(valid)
            finder = Triangulation(plane_uv[:, 0], plane_uv[:, 1], self.surface.triangles[valid]).get_trifinder()

            def find(u, v):
                found = np.asarray(finder(u, v), np.int64)
                return np.where(found >= 0, mapping[np.maximum(found, 0)], -1)

            cached = (find, plane_uv)
            self.__dict__["_finder"] = cached
        return cached


def _barycentric(points, corners):
    """(k, 3) barycentric weights of (k, 3) points in the (k, 3, 3) triangles (least squares:
    points slightly off the plane project onto it)."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    v0, v1, v2 = b - a, c - a, points - a
    d00, d01, d11 = (np.einsum("ij,ij->i", x, y) for x, y in ((v0, v0), (v0, v1), (v1, v1)))
    d20, d21 = np.einsum("ij,ij->i", v2, v0), np.einsum("ij,ij->i", v2, v1)
    denominator = np.where(np.abs(d00 * d11 - d01 ** 2) > 1e-300, d00 * d11 - d01 ** 2, 1e-300)
    wb = (d11 * d20 - d01 * d21) / denominator
    wc = (d00 * d21 - d01 * d20) / denominator
    return np.column_stack([1 - wb - wc, wb, wc])


def _r(v, nd=4):
    return [round(float(x), nd) for x in v]


# --- fitting ---------------------------------------------------------------------------------------
def fit_mesh_nominal(points: np.ndarray, nominal: CadFace | str, normals: np.ndarray | None = None,
                     initial: Frame | None = None, registered: bool = False, source: str = "scan",
                     brep_reader: BrepReader | None = None, **register_options) -> MeshNominal:
    """The nominal ``nominal`` (a :class:`CadFace`, or a ``--nominal`` reference string) placed in
    the scan's frame: the scan (n, 3) points, scanner frame, is registered to the whole part
    (:func:`register.register`: from ``initial`` or a global search; trimmed, so the defect does
    not pull), and the face is carried into the scanner frame. ``registered=True``: the nominal
    is already in the scan's frame (no registration). A reference to a CAD face is read with
    ``brep_reader`` (:func:`read_reference`)."""
    from .register import register

    cad = read_reference(nominal, brep_reader=brep_reader) if isinstance(nominal, str) else nominal
    face = cad.face
    if registered:
        fit, to_scan, rms = None, Frame.identity(), float("nan")
    else:
        part = MeshSurface(cad.part.vertices, cad.part.triangles, cad.part.normals)
        fit = register(points, part, initial=initial, scan_normals=normals, source=source, **register_options)
        to_scan, rms = fit.nominal_to_scan, fit.rms_mm
    surface = MeshSurface(to_scan.apply(face.vertices), face.triangles, to_scan.apply_vector(face.normals))
    atlas = False
    if face.uv_mm is not None:
        frame = _face_frame(surface, surface.vertices, np.ones(len(surface.vertices)))
    else:
        # A mesh: the plane of the part of it the scan covers.
        sample = np.asarray(points)[:: max(1, len(points) // 50000)]
        foot, triangle, _ = surface.closest(sample)
        frame = _face_frame(surface, foot, np.ones(len(foot)), triangle)
        # Covered: under the scan points on the surface (not under clutter beside it).
        on = np.linalg.norm(sample - foot, axis=1) < max(1.0, 5 * rms if np.isfinite(rms) else 1.0)
        atlas = folds_over(surface, triangle[on], frame.rotation[:, 2])
    nominal_obj = MeshNominal(surface=surface, uv_mm=face.uv_mm, part_frame=frame, rms_mm=rms,
                              inlier_fraction=1.0 if fit is None else fit.fitness,
                              surface_type=face.surface_type, registration=fit, source=face.source,
                              face_params=dict(face.params), period=face.period_u_mm,
                              kind="cad-face" if face.uv_mm is not None else "mesh",
                              atlas=atlas)
    if registered:
        object.__setattr__(nominal_obj, "rms_mm", _rms_on_face(nominal_obj, points, normals))
    return nominal_obj


def folds_over(surface: MeshSurface, covered: np.ndarray, normal: np.ndarray) -> bool:
    """True when the ``covered`` triangles of a mesh (those under the scan) do not flatten into
    one height field over the plane of ``normal``: more than :data:`ATLAS_FOLD_SHARE` of their
    area is turned further than :data:`ATLAS_FOLD_DEG` from it (both flanks of a blade, the far
    side of a closed part)."""
    covered = np.unique(covered)
    area = surface.face_areas[covered]
    turned = surface.face_normals[covered] @ normal < np.cos(np.radians(ATLAS_FOLD_DEG))
    return bool(area[turned].sum() > ATLAS_FOLD_SHARE * max(area.sum(), 1e-300))


def _face_frame(surface: MeshSurface, where: np.ndarray, weights: np.ndarray, triangle=None) -> Frame:
    """Part frame of (a region of) a face: origin at the region's centroid, Z its mean outward
    normal, X its longest in-plane extent."""
    if triangle is None:
        normal = (surface.face_normals * surface.face_areas[:, None]).sum(axis=0)
        centroid = (surface.vertices[surface.triangles].mean(axis=1) * surface.face_areas[:, None]).sum(axis=0) / surface.area
    else:
        normal = surface.face_normals[triangle].sum(axis=0)
        centroid = np.average(where, axis=0, weights=weights)
    normal /= np.linalg.norm(normal)
    centred = where - centroid
    centred -= np.outer(centred @ normal, normal)
    _, vectors = np.linalg.eigh(centred.T @ centred)
    # The foot nearest the centroid puts the origin on the face.
    origin = where[np.argmin(np.linalg.norm(where - centroid, axis=1))]
    return plane_frame(origin, normal, x_hint=vectors[:, -1])


def _rms_on_face(nominal: MeshNominal, points, normals, sample: int = 200_000) -> float:
    """Robust RMS deviation (3 sigma inliers) of at most ``sample`` of the points on the face."""
    step = max(1, len(points) // sample)
    w = nominal.signed_deviation(np.asarray(points)[::step], None if normals is None else np.asarray(normals)[::step])
    w = w[np.isfinite(w)]
    if len(w) == 0:
        return float("nan")
    sigma = 1.4826 * np.median(np.abs(w))
    inliers = np.abs(w) < 3 * sigma
    return float(np.sqrt(np.mean(w[inliers] ** 2)))
