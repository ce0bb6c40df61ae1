"""Part segmentation: everything the scanner saw -> the points of the part alone.

In: a :class:`~.cloud.Cloud` (mm, scan frame) as it comes from the cell: the part, and also the
table or fixture plate it stands on, clamps, tooling balls, walls and stray returns; optionally a
crop box in scan coordinates. Out: a new cloud (same frame) of the part's points and a
:class:`Segmentation` report: the points kept and, for each group left out, how many and why
(``{"points_kept", "points_dropped", "parts": [{"points", "why"}]}`` in ``inspect --json``).

How, on a voxel-thinned copy (at most ``max_voxels`` voxels; labels carried back to every point):

1. Euclidean clustering (connected components of the graph joining voxels closer than
   ``cluster_tolerance``, two voxel edges). Clusters of fewer than ``min_cluster_size`` points
   are stray returns (spatter, dust, multipath, far background) unless they turn out to be the
   part's (step 3).
2. Support planes: the largest planes (RANSAC, Open3D), each taken as its largest connected
   patch. A patch is the table or fixture plate under the part only when it is flat, the scene's
   axis (through the middle of the scene along the plane's normal: a field of view is centred on
   what it was aimed at) passes through a hole in it, and the object filling that hole stands on
   one side of it, clearly off it, within the outline of the plane's points and big enough
   (``min_object_share`` of the patch), not on another support (and on the scanner's side when
   the file is plainly in the scanner's frame). A plate being repaired is also a dominant plane;
   it is kept because the axis meets its face, and what lies in a hole of it (a groove floor) is
   small next to it. A plane along the part's faces rather than across them is a wall behind it.
3. The part: clustering again without the supports; the part is the cluster nearest the axis
   through the middle of the largest support (or of the scene), the largest of those that come
   within a gap of it. Kept with it, when unsure: larger clusters (the aim may be off), pieces on
   its own plane, clusters within three gaps of it, inside its oriented bounding box, or seen
   through a gap in it (a groove floor whose walls the scanner did not see). Every other cluster
   is a separate object (clamp, fixture, tooling ball).

When unsure it keeps points: a fixture left in costs a warning from the nominal fit, a part cut
away is a wrong repair. What geometry alone cannot tell apart is left in: a plate with a deep
pocket over a fifth of its face, seen without knowing from which side, looks like a small table
with a plate standing in a hole of it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cloud import Cloud, open3d_quiet, to_open3d, voxel_grid
from .errors import DegenerateInputError, RemanuError

OUTSIDE_CROP = "outside the crop box"
STRAY = "stray returns (isolated points)"
SUPPORT = "support plane below the part (table/fixture)"
WALL = "plane behind the part (wall, fixture side)"


@dataclass(frozen=True)
class DroppedPart:
    """A group of scan points left out of the part and the reason."""

    points: int
    why: str

    def to_json(self) -> dict:
        return {"points": int(self.points), "why": self.why}


@dataclass(frozen=True)
class Segmentation:
    """What segmentation kept (``points_kept``) and what it left out (``parts``); ``up``: when a
    support plane was found, the unit vector (scan frame) from it towards the part, the air side
    of the part's faces that look away from the table."""

    points_kept: int
    parts: tuple = ()
    up: tuple | None = None

    @property
    def points_dropped(self) -> int:
        return int(sum(p.points for p in self.parts))

    def with_dropped_first(self, parts) -> "Segmentation":
        """The same report with ``parts`` (left out before segmentation ran) listed first."""
        return Segmentation(self.points_kept, tuple(parts) + self.parts, self.up)

    def to_json(self) -> dict:
        return {"points_kept": int(self.points_kept), "points_dropped": self.points_dropped,
                "parts": [p.to_json() for p in self.parts]}

    def summary_line(self) -> str:
        if not self.parts:
            return f"segmentation: kept all {self.points_kept} points"
        dropped = "; ".join(f"{p.points} {p.why}" for p in self.parts)
        return f"segmentation: kept {self.points_kept} points, left out {self.points_dropped}: {dropped}"


# --- options -------------------------------------------------------------------------------------
MODES = ("auto", "none")   # --segment: separate the part automatically, or keep every point


def check_mode(mode, what: str = "--segment") -> str:
    """``mode`` if it is one of :data:`MODES`, else a :class:`RemanuError` naming ``what``."""
    if mode not in MODES:
        raise RemanuError(f"{what}: expected {' or '.join(MODES)}, got {mode!r}")
    return mode


def parse_crop(value, what: str = "--crop") -> tuple[tuple, tuple]:
    """A crop box "X0,Y0,Z0,X1,Y1,Z1" (text, or six numbers, or two corners) as its (lower,
    upper) corners, mm; the corners may come in either order. Anything else raises a
    :class:`RemanuError` naming ``what``."""
    try:
        numbers = np.array([float(p) for p in value.split(",")] if isinstance(value, str)
                           else np.asarray(value, float).ravel(), float)
    except (TypeError, ValueError):
        numbers = np.array([])
    if numbers.shape != (6,) or not np.all(np.isfinite(numbers)):
        raise RemanuError(f"{what}: expected a box X0,Y0,Z0,X1,Y1,Z1 (six numbers, mm), got {value!r}")
    lower, upper = np.minimum(numbers[:3], numbers[3:]), np.maximum(numbers[:3], numbers[3:])
    if np.any(upper <= lower):
        raise RemanuError(f"{what}: the box {value!r} has no volume (two corners share a coordinate)")
    return tuple(lower.tolist()), tuple(upper.tolist())


def inside_box(points: np.ndarray, lower, upper) -> np.ndarray:
    """(n,) bool: the (n, 3) points with ``lower`` <= p <= ``upper`` (mm)."""
    return np.all((points >= np.asarray(lower, float)) & (points <= np.asarray(upper, float)), axis=1)


# --- the whole stage -------------------------------------------------------------------------------
def separate_part(cloud: Cloud, crop=None, auto: bool = True, source: str = "scan",
                  **parameters) -> tuple[Cloud, Segmentation]:
    """The part's points of ``cloud`` and the report: first the ``crop`` box ((lower, upper),
    scan coordinates, mm) when given, then, with ``auto``, :func:`label_part` (``parameters``
    go to it). A crop box that holds no point raises :class:`DegenerateInputError` naming
    ``source``."""
    parts, keep, up = [], np.ones(len(cloud), bool), None
    if crop is not None:
        keep = inside_box(cloud.points, *crop)
        if not keep.any():
            lower, upper = (", ".join(f"{v:g}" for v in corner) for corner in crop)
            raise DegenerateInputError(f"{source}: no point lies inside the --crop box ({lower}) to ({upper}); "
                                       "the box is in scan coordinates, mm")
        if not keep.all():
            parts.append(DroppedPart(cloud.measured(~keep), OUTSIDE_CROP))
    if auto:
        index = np.flatnonzero(keep)
        found = label_part(cloud.points[index], **parameters)
        keep[index[found.labels >= 0]] = False
        left_out = found.labels >= 0
        weights = None if cloud.counts is None else cloud.counts[index][left_out]
        counts = np.bincount(found.labels[left_out], weights=weights, minlength=len(found.reasons))
        parts += [DroppedPart(int(c), why) for c, why in zip(counts, found.reasons) if c > 0]
        up = found.up
    return cloud.subset(keep), Segmentation(cloud.measured(keep), tuple(parts), up)


# --- automatic segmentation ------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PartLabels:
    """Per point of a scan (n,): ``labels`` -1 for the part, k >= 0 for left out for
    ``reasons[k]``; ``up``: unit vector from the largest support plane towards the part (scan
    frame), None when there is none; ``voxel_size``: the thinning voxels' edge (mm)."""

    labels: np.ndarray
    reasons: tuple
    up: tuple | None
    voxel_size: float


def label_part(points: np.ndarray, voxel_size: float | None = None, max_voxels: int = 60_000,
               cluster_tolerance: float | None = None, distance_threshold: float | None = None,
               min_cluster_size: int | None = None, max_planes: int = 6, min_plane_share: float = 0.05,
               one_side_ratio: float = 0.95, min_height: float | None = None, min_object_share: float = 0.2,
               viewpoint=(0.0, 0.0, 0.0), num_iterations: int = 1000, seed: int = 0) -> PartLabels:
    """Which of the (n, 3) ``points`` (mm, scan frame) are the part, as :class:`PartLabels`
    (the steps in the module's docstring).

    ``voxel_size``: edge of the thinning voxels (default: the point spacing, larger when the scan
    would fill more than ``max_voxels`` voxels); ``cluster_tolerance``: largest gap inside one
    object (default two voxel edges); ``distance_threshold``: half-thickness of a support plane
    (default two voxel edges); ``min_cluster_size``: fewer points than this make stray returns
    (default 0.1 % of the points, at least 10); ``max_planes``: planes tried; a support holds at
    least ``min_plane_share`` of the voxels, has ``one_side_ratio`` of the points in its hole on
    one side, ``min_height`` (default two ``distance_threshold``) of them off it, and the object
    in its hole holds ``min_object_share`` of its voxels; ``viewpoint``: the scanner's position
    if the file is in its frame (used only when the scene lies before it as a scanner sees it);
    ``num_iterations``, ``seed``: RANSAC's.
    """
    points = np.asarray(points, np.float64)
    if len(points) < 4:
        return PartLabels(np.full(len(points), -1, np.int64), (), None, 0.0)
    if voxel_size is None:
        voxel_size = _voxel_size(points, max_voxels, seed)
    centres, counts, voxel_of = _voxels(points, voxel_size)
    if len(centres) > 1.5 * max_voxels:   # a scene spread in depth rather than over a surface
        voxel_size *= float(np.sqrt(len(centres) / max_voxels))
        centres, counts, voxel_of = _voxels(points, voxel_size)
    tolerance = 2.0 * voxel_size if cluster_tolerance is None else float(cluster_tolerance)
    threshold = 2.0 * voxel_size if distance_threshold is None else float(distance_threshold)
    min_height = 2.0 * threshold if min_height is None else float(min_height)
    min_size = max(10, int(1e-3 * len(points))) if min_cluster_size is None else int(min_cluster_size)
    voxel_label = np.full(len(centres), -1, np.int64)   # -1: the part, so far
    reasons: list[str] = []
    supports = []   # (voxels, unit vector from the plane towards what stands on it, patch mask)

    def drop(mask, why, group=True):
        """Label the voxels of ``mask`` as left out for ``why`` (with the others left out for
        the same reason when ``group``, else as a group of their own)."""
        if mask.any():
            if not group or why not in reasons:
                reasons.append(why)
            voxel_label[mask] = len(reasons) - 1 if not group else reasons.index(why)

    def result(part=None):
        """The labels; a support plane across the part's thinnest direction (the way it faces)
        is under it, its normal the part's ``up``; one along it stands behind it, a wall."""
        up = None
        if supports and part is not None and part.sum() >= 3:
            facing = _principal_axes(centres[part])[2]
            under = [s for s in supports if abs(float(s[1] @ facing)) >= np.cos(np.radians(30.0))]
            for _, _, patch in supports:
                if not any(patch is s[2] for s in under):
                    drop(patch, WALL)
            up = max(under, key=lambda s: s[0])[1] if under else None
        used = np.unique(voxel_label[voxel_label >= 0])
        renumber = np.full(len(reasons) + 1, -1, np.int64)
        renumber[used] = np.arange(len(used))
        return PartLabels(renumber[voxel_label][voxel_of], tuple(reasons[k] for k in used),
                          None if up is None else tuple(up.tolist()), float(voxel_size))

    # 1. Clusters too small to be an object: stray returns, unless they turn out to be the part's.
    labels = _clusters(centres, tolerance)
    size = np.bincount(labels, weights=counts)
    small = size[labels] < min_size
    active = ~small
    if not active.any():
        drop(small, STRAY)
        return result()
    scene = centres[active]
    middle = 0.5 * (scene.min(axis=0) + scene.max(axis=0))   # a field of view is centred on its aim
    sees = _plausible_viewpoint(scene, np.asarray(viewpoint, float))

    # 2. Support planes.
    pool = active.copy()
    for _ in range(max_planes):
        plane = _largest_plane_patch(centres, pool, threshold, tolerance, num_iterations, seed)
        if plane is None or plane[1].sum() < min_plane_share * active.sum():
            break
        normal, patch, on_plane = plane
        side = _support_side(centres, counts, active & ~patch, patch, on_plane, normal, middle, tolerance,
                             threshold, one_side_ratio, min_height, min_object_share, sees,
                             supports[0][1:] if supports else None)
        if side:
            drop(patch, SUPPORT)
            active &= ~patch
            supports.append((int(patch.sum()), side * normal, patch))
        pool &= ~patch

    # 3. The part, and the other objects. The small clusters keep their own labels after the
    # objects' (and so do bits of objects that the supports' removal left too small).
    objects = np.full(len(centres), -1, np.int64)
    objects[active] = _clusters(centres[active], tolerance)
    objects[small] = objects.max() + 1 + labels[small]
    size = np.bincount(objects[objects >= 0], weights=counts[objects >= 0])
    small |= active & (size[objects] < min_size)
    active &= ~small
    if not active.any():
        drop(small, STRAY)
        return result()
    if supports:   # the part stands in the middle of the largest support, along its normal
        _, view, patch = max(supports, key=lambda s: s[0])
        middle = 0.5 * (centres[patch].min(axis=0) + centres[patch].max(axis=0))
    else:          # else in the middle of the scene, along its thinnest direction
        view = _principal_axes(scene)[2]
    part = _aimed_at(centres, objects, size, active, middle, view, tolerance)
    in_part = _with_pieces(centres, objects, active, small, part, threshold, tolerance)
    in_part |= active & (size[objects] > size[part])   # a larger cluster stays: the aim may be off
    drop(small & ~in_part, STRAY)
    others = active & ~in_part
    if others.any():
        from scipy.spatial import cKDTree

        gaps = cKDTree(centres[in_part]).query(centres[others], k=1)[0]
        for k in np.unique(objects[others]):
            member = objects == k
            drop(member, f"separate object (clamp/fixture), {_extent_text(centres[member])}, "
                         f"{gaps[objects[others] == k].min():.0f} mm from the part", group=False)
    return result(in_part)


# --- steps -----------------------------------------------------------------------------------------
def _principal_axes(points: np.ndarray) -> np.ndarray:
    """(3, 3) rows: the points' principal directions, widest first, thinnest last; always three,
    also for a scene of one or two distinct points (their scatter matrix is then singular)."""
    centred = np.asarray(points, float) - np.mean(points, axis=0)
    _, vectors = np.linalg.eigh(centred.T @ centred)
    return vectors[:, ::-1].T

def _voxel_size(points: np.ndarray, max_voxels: int, seed: int, k: int = 8) -> float:
    """The point spacing (mm): 1/sqrt(density) from the median distance to the ``k``-th nearest
    neighbour in a sample (scaled to the whole cloud as on a surface; the ``k``-th rather than
    the nearest, so that a laser-line scan's spacing between its lines counts), or larger when
    the scanned area would fill more than ``max_voxels`` voxels of that size."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    sample = points[rng.choice(len(points), min(len(points), 50_000), replace=False)]
    k = min(k, len(sample) - 1)
    distance, _ = cKDTree(sample).query(sample, k=k + 1, workers=-1)
    # Points spread over a surface at density rho: the k-th neighbour's median distance r has
    # pi·r²·rho = k - 1/3, so 1/sqrt(rho) = r·sqrt(pi / (k - 1/3)).
    spacing = float(np.median(distance[:, k])) * np.sqrt(np.pi / (k - 1.0 / 3.0) * len(sample) / len(points))
    spacing = max(spacing, 1e-6 * float(np.ptp(sample, axis=0).max()), 1e-9)
    # A surface cuts about 1.5 voxels per voxel face area: n·spacing² of area.
    return max(spacing, float(np.sqrt(1.5 * len(points) / max_voxels)) * spacing)


def _voxels(points: np.ndarray, size: float):
    """(centroids (m, 3), point counts (m,), voxel of each point (n,)) of the occupied voxels."""
    grid = voxel_grid(points, size)
    return grid.centres, grid.counts, grid.cell_of


def _clusters(centres: np.ndarray, tolerance: float) -> np.ndarray:
    """Euclidean clusters: connected components of the graph joining points closer than
    ``tolerance`` (scipy), labels 0.. in (m,)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(centres).query_pairs(tolerance, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(len(centres),) * 2)
    return connected_components(graph, directed=False)[1].astype(np.int64)


def _plausible_viewpoint(centres: np.ndarray, viewpoint: np.ndarray):
    """``viewpoint`` if the scene lies before it as in a scanner's own frame (at least half the
    scene's size away, every point within 45 deg of the mean viewing direction), else None: a
    file in a robot, world or part frame says nothing of where the scanner was."""
    rays = centres - viewpoint
    distance = np.linalg.norm(rays, axis=1)
    if distance.min() < 0.5 * float(np.linalg.norm(np.ptp(centres, axis=0))):
        return None
    mean = rays.sum(axis=0) / np.linalg.norm(rays.sum(axis=0))
    return viewpoint if np.quantile((rays @ mean) / distance, 0.01) > np.cos(np.radians(45.0)) else None


def _largest_plane_patch(centres, pool, threshold, tolerance, num_iterations, seed):
    """(unit normal, patch mask, inliers mask) of the plane with the most ``pool`` voxels within
    ``threshold`` (RANSAC, Open3D), the patch being their largest connected piece; None if there
    is no plane."""
    index = np.flatnonzero(pool)
    if len(index) < 3:
        return None
    o3d = open3d_quiet()
    o3d.utility.random.seed(seed)
    model, inliers = to_open3d(centres[index]).segment_plane(threshold, 3, num_iterations)
    inliers = index[np.asarray(inliers, np.int64)]
    if len(inliers) < 3:
        return None
    piece = _clusters(centres[inliers], tolerance)
    patch, on_plane = np.zeros(len(centres), bool), np.zeros(len(centres), bool)
    patch[inliers[piece == np.argmax(np.bincount(piece))]] = True
    on_plane[inliers] = True
    normal = np.asarray(model[:3], float)
    return normal / np.linalg.norm(normal), patch, on_plane


def _off_axis(points: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(n,) distances of ``points`` from the line through ``origin`` along unit ``direction``."""
    offset = points - origin
    return np.linalg.norm(offset - np.outer(offset @ direction, direction), axis=1)


def _aimed_at(centres, labels, size, mask, origin, direction, tolerance) -> int:
    """The cluster the scanner was aimed at: of the clusters of the ``mask`` voxels, those that
    come within ``tolerance`` of the nearest to the axis (through ``origin`` along
    ``direction``), the one holding the most points (``size``)."""
    nearest = np.full(len(size), np.inf)
    np.minimum.at(nearest, labels[mask], _off_axis(centres[mask], origin, direction))
    return int(np.argmax(np.where(nearest <= nearest.min() + tolerance, size, -1.0)))


def _support_side(centres, counts, rest, patch, on_plane, normal, middle, tolerance, threshold, one_side_ratio,
                  min_height, min_object_share, sees, first) -> int:
    """+1 or -1: the side of the plane (along ``normal``) that the object the scanner was aimed
    at stands on, when the ``patch`` is a support under it; 0 when it is not one.

    The aimed-at object fills the patch's hole around the scene's axis (through ``middle`` along
    the normal): a patch that reaches the axis is what the scanner looked at, the part's own
    face. The patch must be flat; the object's points in the hole must lie on one side of the
    plane, clearly off it, and be at least ``min_object_share`` of the patch's voxels; the
    object must stand within the outline of the plane's points (``on_plane``: a table reaches
    beyond what stands on it, a raised face's top does not). ``first``: (up, patch) of the
    support found first; a plane parallel to it must lie on its far side or level with it (no
    ceiling over the part, and no support on a support: the face of a plate lying on a fixture
    under walls deposited on it is the part's)."""
    from scipy.spatial import ConvexHull

    from .frames import plane_frame

    height = (centres - centres[patch].mean(axis=0)) @ normal
    if np.sqrt(np.mean(height[patch] ** 2)) > 0.5 * threshold:
        return 0   # curved: a surface cut by the band fills it evenly (RMS 0.58 of its half-width)
    r_hole = float(_off_axis(centres[patch], middle, normal).min())
    if r_hole <= 0.5 * tolerance or not rest.any():
        return 0
    labels = np.full(len(centres), -1, np.int64)
    labels[rest] = _clusters(centres[rest], tolerance)
    size = np.bincount(labels[rest], weights=counts[rest])
    standing = labels == _aimed_at(centres, labels, size, rest, middle, normal, tolerance)
    in_hole = standing & (_off_axis(centres, middle, normal) < r_hole)
    off = height[in_hole][np.abs(height[in_hole]) > threshold]
    if len(off) == 0 or standing.sum() < min_object_share * patch.sum():
        return 0
    share_up = float(np.mean(off > 0))
    side = 1 if share_up >= one_side_ratio else -1 if share_up <= 1.0 - one_side_ratio else 0
    if side == 0 or np.quantile(side * height[standing], 0.98) < min_height:
        return 0
    if first is not None:
        up, below = first
        level = float((centres[patch].mean(axis=0) - centres[below].mean(axis=0)) @ up)
        if abs(float(normal @ up)) > np.cos(np.radians(30.0)) and (side * float(normal @ up) < 0
                                                                  or level > min_height):
            return 0
    to_plane = plane_frame(centres[patch].mean(axis=0), normal).inverse()
    try:
        outline = ConvexHull(to_plane.apply(centres[on_plane])[:, :2]).equations
    except Exception:   # collinear plane points outline nothing
        return 0
    footprint = to_plane.apply(centres[standing])[:, :2]
    if np.mean(np.all(footprint @ outline[:, :2].T + outline[:, 2] <= tolerance, axis=1)) < 0.9:
        return 0
    if sees is not None and side * float(normal @ (sees - centres[patch].mean(axis=0))) < 0:
        return 0   # it stands behind the plane as the scanner saw it: the plane is the part's face
    return side


def _with_pieces(centres, labels, objects, small, part, threshold, tolerance) -> np.ndarray:
    """The part's voxels (m,) bool: its cluster (``labels == part``) and the clusters that are
    still the part's when unsure: (1) pieces of its face cut off by a gap in the scan (on its
    plane, when it is flat); (2) clusters within three gaps of it (a shadow between a wall and
    its base); (3) clusters inside its oriented bounding box; (4) ``objects`` (not the ``small``
    clusters, which stray returns make) seen through a gap in it: inside its outline where it has
    no points, as a groove floor whose walls the scanner did not see. A cluster joins when most
    of its voxels pass a test."""
    from scipy.spatial import ConvexHull, cKDTree

    in_part = labels == part
    candidates = (objects | small) & ~in_part
    if not candidates.any():
        return in_part
    ids, member = np.unique(labels[candidates], return_inverse=True)
    voxels = np.bincount(member)

    def share(passed):
        return np.bincount(member, weights=passed) / voxels

    def local_frame():
        middle = centres[in_part].mean(axis=0)
        axes = _principal_axes(centres[in_part])
        return middle, axes, (centres[in_part] - middle) @ axes.T

    middle, axes, own = local_frame()
    level = np.median(own[:, 2])
    joined = np.zeros(len(ids), bool)
    if np.mean(np.abs(own[:, 2] - level) <= threshold) >= 0.6:
        joined = share(np.abs((centres[candidates] - middle) @ axes[2] - level) <= threshold) >= 0.8
        in_part[np.flatnonzero(candidates)[joined[member]]] = True
        middle, axes, own = local_frame()
    local = (centres[candidates] - middle) @ axes.T
    gap = cKDTree(centres[in_part]).query(centres[candidates], k=1, distance_upper_bound=3 * tolerance)[0]
    nearest = np.full(len(ids), np.inf)
    np.minimum.at(nearest, member, gap)
    joined |= nearest < 3 * tolerance
    low, high = own.min(axis=0) - tolerance, own.max(axis=0) + tolerance
    joined |= share(np.all((local >= low) & (local <= high), axis=1)) >= 0.9
    try:
        outline = ConvexHull(own[:, :2]).equations
    except Exception:   # a part without extent in two directions has no outline
        outline = None
    if outline is not None:
        corner = own[:, :2].min(axis=0)

        def cells(uv):
            ij = np.floor((uv - corner) / tolerance).astype(np.int64)
            return ij[:, 0] * (1 << 32) + ij[:, 1]

        inside = np.all(local[:, :2] @ outline[:, :2].T + outline[:, 2] <= tolerance, axis=1)
        through_gap = ~np.isin(cells(local[:, :2]), np.unique(cells(own[:, :2])))
        joined |= (share(inside) >= 0.9) & (share(through_gap) >= 0.8) & (share(objects[candidates]) == 1.0)
    in_part[np.flatnonzero(candidates)[joined[member]]] = True
    return in_part


def _extent_text(points: np.ndarray) -> str:
    """An object's size along its principal axes, largest first: "60 x 40 x 35 mm"."""
    centred = points - points.mean(axis=0)
    axes = _principal_axes(points)
    extent = np.sort(np.ptp(centred @ axes.T, axis=0))[::-1]
    return " x ".join(f"{e:.0f}" for e in extent) + " mm"
