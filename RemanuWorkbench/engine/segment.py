"""Part segmentation: everything the scanner saw -> the points of the part alone.

In: a :class:`~.cloud.Cloud` (mm, scanner frame) as it comes from the cell: the part, and also the
table or fixture plate it stands on, clamps, tooling balls and stray returns; optionally a crop
box in scan coordinates. Out: a new cloud (same frame) of the part's points and a
:class:`Segmentation` report: the points kept and, for each group left out, how many and why
(``{"points_kept", "points_dropped", "parts": [{"points", "why"}]}`` in ``inspect --json``).

How, on a voxel-thinned copy (labels carried back to every point, so a million points take well
under a second):

1. Stray returns: Euclidean clustering (connected components of the graph joining voxels closer
   than ``cluster_tolerance``, a couple of voxel edges); clusters of fewer than
   ``min_cluster_size`` points are isolated returns (spatter, dust, multipath, far background).
2. Support planes: the largest planes (RANSAC, Open3D), each taken as its largest connected patch.
   A patch is the table or fixture plate under the part only when everything that lies over it
   (inside its convex outline) stands on one side of it, clearly off it (``min_height``) and in
   quantity, and that side faces the scanner when the scanner's position is known. A plate being
   repaired is also a dominant plane, but what lies over it is the groove bottoms: little, shallow,
   behind the face as the scanner sees it, and usually mixed with things above (clamps, balls), so
   it is kept.
3. The part: clustering again without the supports; the part is the cluster the scanner was aimed
   at, the one nearest the axis through the middle of the scene (along the support's normal, or
   the scene's thinnest direction), the largest of those that reach it. Another cluster is kept
   when it lies inside the part's outline (a pocket bottom whose walls were not seen) or on the
   part's own plane (a piece of the face cut off by a gap in the scan); every other is a separate
   object (clamp, fixture, tooling ball).

When unsure it keeps points: a fixture left in costs a warning from the nominal fit, a part cut
away is a wrong repair.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cloud import Cloud, open3d_quiet, to_open3d
from .errors import DegenerateInputError, RemanuError

OUTSIDE_CROP = "outside the crop box"
STRAY = "stray returns (isolated points)"
SUPPORT = "support plane below the part (table/fixture)"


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
            parts.append(DroppedPart(int((~keep).sum()), OUTSIDE_CROP))
    if auto:
        index = np.flatnonzero(keep)
        found = label_part(cloud.points[index], **parameters)
        keep[index[found.labels >= 0]] = False
        counts = np.bincount(found.labels[found.labels >= 0], minlength=len(found.reasons))
        parts += [DroppedPart(int(c), why) for c, why in zip(counts, found.reasons) if c > 0]
        up = found.up
    return cloud.subset(keep), Segmentation(int(keep.sum()), tuple(parts), up)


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
               one_side_ratio: float = 0.95, min_height: float | None = None, min_object_share: float = 0.05,
               viewpoint=(0.0, 0.0, 0.0), num_iterations: int = 1000, seed: int = 0):
    """Which of the (n, 3) ``points`` (mm, scan frame) are the part, as :class:`PartLabels`.

    ``voxel_size``: edge of the thinning voxels (default: the point spacing, larger when the scan
    would give more than ``max_voxels`` voxels); ``cluster_tolerance``: largest gap inside one
    object (default two voxel edges); ``distance_threshold``: half-thickness of a support plane
    (default two voxel edges); ``min_cluster_size``: fewer points than this make stray returns
    (default 0.1 % of the points, at least 10). A plane patch of at least ``min_plane_share`` of
    the voxels is a support when the object standing in its hole under the scene's middle has at
    least ``one_side_ratio`` of its points there on one side, reaches ``min_height`` off it
    (default three ``distance_threshold``), holds at least ``min_object_share`` of the patch's
    voxels and, when the scene lies in front of ``viewpoint`` as in a scanner's own frame, is on
    the scanner's side. ``num_iterations``, ``seed``: RANSAC's.
    """
    points = np.asarray(points, np.float64)
    reasons: list[str] = []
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
    supports = []   # (voxels, side * normal) of each support plane

    def result():
        up = max(supports, key=lambda s: s[0])[1] if supports else None
        return PartLabels(voxel_label[voxel_of], tuple(reasons), None if up is None else tuple(float(x) for x in up),
                          float(voxel_size))

    def drop(mask, why, group=True):
        """Label the voxels of ``mask`` as left out for ``why`` (with the others left out for
        the same reason when ``group``, else as a group of their own)."""
        if mask.any():
            if not group or why not in reasons:
                reasons.append(why)
            voxel_label[mask] = len(reasons) - 1 if not group else reasons.index(why)

    def objects(mask):
        """Euclidean clusters of the ``mask`` voxels ((m,) labels, -1 elsewhere) and the points
        each holds; clusters too small to be an object are dropped as stray returns."""
        labels = np.full(len(centres), -1, np.int64)
        labels[mask] = _clusters(centres[mask], tolerance)
        size = np.bincount(labels[mask], weights=counts[mask])
        small = mask & (size[labels] < min_size)
        drop(small, STRAY)
        labels[small] = -1
        return labels, size

    # 1. Stray returns.
    objects(np.ones(len(centres), bool))
    active = voxel_label < 0
    if not active.any():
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
        normal, patch = plane
        side = _support_side(centres, counts, active & ~patch, patch, normal, middle, tolerance, threshold,
                             one_side_ratio, min_height, min_object_share, sees)
        if side:
            drop(patch, SUPPORT)
            active &= ~patch
            supports.append((int(patch.sum()), side * normal))
        pool &= ~patch

    # 3. The part, and the other objects.
    labels, size = objects(active)
    active &= labels >= 0
    if not active.any():
        return result()
    # The view's direction: the first support's normal, else the scene's thinnest direction.
    view = supports[0][1] if supports else np.linalg.svd(scene - scene.mean(axis=0), full_matrices=False)[2][2]
    in_part = labels == _aimed_at(centres, labels, size, active, middle, view, tolerance)
    part_tree = None
    for k in np.unique(labels[active & ~in_part]):
        member = labels == k
        if _belongs_to_part(centres[member], centres[in_part], threshold, tolerance):
            continue
        if part_tree is None:
            from scipy.spatial import cKDTree

            part_tree = cKDTree(centres[in_part])
        gap = float(part_tree.query(centres[member], k=1)[0].min())
        drop(member, f"separate object (clamp/fixture), {_extent_text(centres[member])}, {gap:.0f} mm from the part",
             group=False)
    return result()


# --- steps -----------------------------------------------------------------------------------------
def _voxel_size(points: np.ndarray, max_voxels: int, seed: int) -> float:
    """The point spacing (median nearest-neighbour distance in a sample, scaled to the whole
    cloud), or larger when the scanned area (from the spacing, as for randomly spread points)
    would fill more than ``max_voxels`` voxels of that size."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    sample = points[rng.choice(len(points), min(len(points), 50_000), replace=False)]
    distance, _ = cKDTree(sample).query(sample, k=2, workers=-1)
    spacing = float(np.median(distance[:, 1])) * np.sqrt(len(sample) / len(points))
    spacing = max(spacing, 1e-6 * float(np.ptp(points, axis=0).max()), 1e-9)
    if len(points) <= max_voxels:
        return spacing
    # Poisson points: P(nearest > r) = exp(-density·pi·r²), so median² = ln 2 / (density·pi);
    # a surface cuts about 1.5 voxels per voxel face area.
    area = len(points) * np.pi * spacing ** 2 / np.log(2.0)
    return max(spacing, float(np.sqrt(1.5 * area / max_voxels)))


def _voxel_keys(points: np.ndarray, size: float) -> np.ndarray:
    cell = np.floor((points - points.min(axis=0)) / size).astype(np.int64)
    span = cell.max(axis=0) + 1
    return (cell[:, 0] * span[1] + cell[:, 1]) * span[2] + cell[:, 2]


def _voxels(points: np.ndarray, size: float):
    """(centroids (m, 3), point counts (m,), voxel of each point (n,)) of the occupied voxels."""
    _, voxel_of, counts = np.unique(_voxel_keys(points, size), return_inverse=True, return_counts=True)
    voxel_of = voxel_of.ravel()
    centres = np.column_stack([np.bincount(voxel_of, weights=points[:, k]) for k in range(3)]) / counts[:, None]
    return centres, counts, voxel_of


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
    """``viewpoint`` if the scene lies in front of it as in a scanner's own frame (every point
    within 75 deg of the mean viewing direction, none nearer than a quarter of the scene's size),
    else None: a file in a world or part frame says nothing of where the scanner was."""
    rays = centres - viewpoint
    distance = np.linalg.norm(rays, axis=1)
    size = float(np.linalg.norm(np.ptp(centres, axis=0)))
    if distance.min() < 0.25 * size:
        return None
    mean = rays.sum(axis=0) / np.linalg.norm(rays.sum(axis=0))
    return viewpoint if np.quantile((rays @ mean) / distance, 0.01) > np.cos(np.radians(75.0)) else None


def _largest_plane_patch(centres, pool, threshold, tolerance, num_iterations, seed):
    """(unit normal, patch mask) of the plane with the most ``pool`` voxels within ``threshold``
    (RANSAC, Open3D), the patch being its largest connected piece; None if there is no plane."""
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
    patch = np.zeros(len(centres), bool)
    patch[inliers[piece == np.argmax(np.bincount(piece))]] = True
    normal = np.asarray(model[:3], float)
    return normal / np.linalg.norm(normal), patch


def _off_axis(points: np.ndarray, middle: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(n,) distances of ``points`` from the line through ``middle`` along unit ``direction``."""
    offset = points - middle
    return np.linalg.norm(offset - np.outer(offset @ direction, direction), axis=1)


def _aimed_at(centres, labels, size, mask, middle, direction, tolerance) -> int:
    """The cluster the scanner was aimed at: of the clusters of the ``mask`` voxels, those that
    come within ``tolerance`` of the nearest to the axis through ``middle`` along ``direction``,
    the one holding the most points (``size``)."""
    nearest = np.full(len(size), np.inf)
    np.minimum.at(nearest, labels[mask], _off_axis(centres[mask], middle, direction))
    return int(np.argmax(np.where(nearest <= nearest.min() + tolerance, size, -1.0)))


def _support_side(centres, counts, rest, patch, normal, middle, tolerance, threshold, one_side_ratio,
                  min_height, min_object_share, sees) -> int:
    """+1 or -1: the side of the plane (along ``normal``) that the object the scanner was aimed
    at stands on, when the ``patch`` is a support under it; 0 when it is not one.

    The aimed-at object fills the patch's hole around the scene's axis (through ``middle`` along
    the normal): a patch that reaches the axis is what the scanner looked at, the part's own face.
    The object's points in the hole must lie on one side of the plane, clearly off it."""
    r_hole = float(_off_axis(centres[patch], middle, normal).min())
    if r_hole <= 0.5 * tolerance or not rest.any():
        return 0
    labels = np.full(len(centres), -1, np.int64)
    labels[rest] = _clusters(centres[rest], tolerance)
    size = np.bincount(labels[rest], weights=counts[rest])
    standing = labels == _aimed_at(centres, labels, size, rest, middle, normal, tolerance)
    in_hole = standing & (_off_axis(centres, middle, normal) < r_hole)
    height = (centres - centres[patch].mean(axis=0)) @ normal
    off = height[in_hole][np.abs(height[in_hole]) > threshold]
    if len(off) == 0 or standing.sum() < min_object_share * patch.sum():
        return 0
    share_up = float(np.mean(off > 0))
    side = 1 if share_up >= one_side_ratio else -1 if share_up <= 1.0 - one_side_ratio else 0
    if side == 0 or np.quantile(side * height[standing], 0.98) < min_height:
        return 0
    if sees is not None and side * float(normal @ (sees - centres[patch].mean(axis=0))) < 0:
        return 0   # it stands behind the plane as the scanner saw it: the plane is the part's face
    return side


def _belongs_to_part(member, part, threshold, tolerance) -> bool:
    """A cluster apart from the part that is still the part's: inside the part's oriented
    outline (a pocket bottom whose walls were not seen, an island of the face between holes)
    or on the part's own plane (a piece of the face cut off by a gap in the scan)."""
    middle = part.mean(axis=0)
    _, _, axes = np.linalg.svd(part - middle, full_matrices=False)
    local, own = (member - middle) @ axes.T, (part - middle) @ axes.T
    inside = np.all((local >= own.min(axis=0) - tolerance) & (local <= own.max(axis=0) + tolerance), axis=1)
    if np.mean(inside) >= 0.9:
        return True
    on_plane = np.abs(local[:, 2] - np.median(own[:, 2]))
    flat = np.mean(np.abs(own[:, 2] - np.median(own[:, 2])) <= threshold)
    return bool(flat >= 0.6 and np.mean(on_plane <= threshold) >= 0.8)


def _extent_text(points: np.ndarray) -> str:
    """An object's size along its principal axes, largest first: "60 x 40 x 35 mm"."""
    centred = points - points.mean(axis=0)
    axes = np.linalg.svd(centred, full_matrices=False)[2] if len(points) > 2 else np.eye(3)
    extent = np.sort(np.ptp(centred @ axes.T, axis=0))[::-1]
    return " x ".join(f"{e:.0f}" for e in extent) + " mm"
