"""Marker centres from a scan: spherical tooling balls of known diameter, or a scanner's list.

In: a point cloud ((n, 3) mm, scanner frame) and the balls' diameter, or a scan file (a CSV with
header ``id,x,y,z`` is taken as the scanner's exported marker list and returned as it is). Out:
:class:`Marker` centres in the scan's frame, each with the residual of its sphere fit, a
free-radius fit as a check, and how much of the ball was seen.

How balls are found among plates, pins and clutter, with only a cap of each visible:
1. candidates by normal voting: every point of a ball, moved by the radius along its normal (both
   ways: normals are unoriented), lands near the ball's centre; planes and cylinders spread their
   votes over a sheet or a line, so dense vote clusters are sphere centres of that radius;
2. each candidate is refined on the full-resolution points by least squares with the radius fixed
   to the known value, inside a band around the sphere that shrinks to 4 robust sigmas of the
   residuals (so the plate under the ball and its stem drop out);
3. it is kept when enough points support it, they cover enough of the sphere, their RMS residual
   is small, and a fit with the radius free agrees with the known radius.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from .errors import DegenerateInputError, RemanuError


@dataclass(frozen=True, eq=False)
class Marker:
    """A marker centre (3,) mm in the frame of the scan it was found in.

    For a tooling ball: ``diameter_mm`` the known diameter the centre was fitted with,
    ``rms_mm`` the RMS radial residual of that fit, ``points`` the points it is from,
    ``radius_fit_mm`` the radius of a free-radius fit (a check), ``coverage`` the fraction of the
    sphere's surface seen (0..1), ``centre_std_mm`` (3,) the centre's standard deviation from the
    residuals. A marker from a scanner's list has only ``id`` and ``centre``.
    """

    id: str
    centre: np.ndarray
    diameter_mm: float | None = None
    radius_fit_mm: float | None = None
    rms_mm: float | None = None
    points: int = 0
    coverage: float | None = None
    centre_std_mm: np.ndarray | None = None

    @property
    def listed(self) -> bool:
        return self.diameter_mm is None


# --- sphere fitting -----------------------------------------------------------------------------
def fit_sphere(points: np.ndarray, centre, radius: float, fixed_radius: bool = True,
               iterations: int = 50) -> tuple[np.ndarray, float, np.ndarray]:
    """Geometric least-squares sphere: minimise sum (|p_i - c| - r)^2 by Gauss-Newton from
    ``centre`` (3,) and ``radius`` (mm), over c alone (``fixed_radius``) or over c and r.
    Returns (centre (3,), radius, residuals (n,) mm)."""
    points = np.asarray(points, float)
    centre = np.asarray(centre, float).copy()
    for _ in range(iterations):
        offsets = points - centre
        distances = np.linalg.norm(offsets, axis=1)
        directions = offsets / distances[:, None]
        residuals = distances - radius
        jacobian = directions if fixed_radius else np.column_stack([directions, np.ones(len(points))])
        # normal equations of 3 or 4 unknowns; lstsq copes with a degenerate patch
        step = np.linalg.lstsq(jacobian.T @ jacobian, jacobian.T @ residuals, rcond=None)[0]
        if not np.all(np.isfinite(step)):
            break
        centre += step[:3]
        if not fixed_radius:
            radius += step[3]
        if np.linalg.norm(step) < 1e-10 * max(radius, 1.0):
            break
    return centre, float(radius), np.linalg.norm(points - centre, axis=1) - radius


@dataclass(frozen=True)
class _SphereFit:
    centre: np.ndarray
    radius_fit_mm: float
    rms_mm: float
    points: int
    coverage: float
    centre_std_mm: np.ndarray


@dataclass(frozen=True)
class BallCriteria:
    """When a sphere fit counts as a tooling ball: >= ``min_points`` points on it, covering
    >= ``min_coverage`` of its surface, RMS radial residual <= ``max_rms_mm`` (None: 2 % of the
    radius), and a free-radius fit within ``radius_tolerance`` (relative) of the known radius."""

    min_points: int = 30
    min_coverage: float = 0.08
    max_rms_mm: float | None = None
    radius_tolerance: float = 0.1

    def problem(self, fit: "_SphereFit", radius: float) -> str | None:
        max_rms = 0.02 * radius if self.max_rms_mm is None else self.max_rms_mm
        if fit.points < self.min_points:
            return f"{fit.points} points (< {self.min_points})"
        if fit.coverage < self.min_coverage:
            return f"{fit.coverage:.0%} of the sphere seen (< {self.min_coverage:.0%})"
        if not fit.rms_mm <= max_rms:
            return f"RMS residual {fit.rms_mm:.3f} mm (> {max_rms:.3f})"
        if not abs(fit.radius_fit_mm - radius) <= self.radius_tolerance * radius:  # NaN: rejected
            return f"free-radius fit {fit.radius_fit_mm:.3f} mm (known radius {radius:.3f})"
        return None


def _refine_candidate(points: np.ndarray, tree: cKDTree, centre: np.ndarray,
                      radius: float) -> _SphereFit | None:
    """Fixed-radius fit in a band around the sphere that shrinks to 4 robust sigmas.

    The band is set from the median residual *before* each fit, so points of a stem or a plate
    near the ball (a minority in the band) cannot drag the centre and keep the band wide."""
    band = 0.2 * radius
    inliers = None
    local = np.empty((0, 3))
    for _ in range(30):
        local = points[tree.query_ball_point(centre, 1.5 * radius)]
        radial = np.abs(np.linalg.norm(local - centre, axis=1) - radius)
        if np.count_nonzero(radial < band) < 4:
            return None
        sigma = 1.4826 * np.median(radial[radial < band])
        band = min(band, max(4.0 * sigma, 1e-6 * radius))
        new_inliers = radial < band
        if new_inliers.sum() < 4:
            return None
        if inliers is not None and np.array_equal(inliers, new_inliers):
            break
        inliers = new_inliers
        centre, _, _ = fit_sphere(local[inliers], centre, radius)
    supporting = local[inliers]
    centre, _, residuals = fit_sphere(supporting, centre, radius)
    directions = (supporting - centre) / np.linalg.norm(supporting - centre, axis=1)[:, None]
    normal_matrix = directions.T @ directions
    if np.linalg.cond(normal_matrix) > 1e12:
        return None
    variance = np.sum(residuals ** 2) / max(len(supporting) - 3, 1)
    _, radius_fit, _ = fit_sphere(supporting, centre, radius, fixed_radius=False)
    return _SphereFit(centre=centre, radius_fit_mm=radius_fit,
                      rms_mm=float(np.sqrt(np.mean(residuals ** 2))), points=len(supporting),
                      coverage=float(1.0 - np.linalg.norm(directions.mean(axis=0))),  # uniform cap
                      centre_std_mm=np.sqrt(np.diag(np.linalg.inv(normal_matrix)) * variance))


# --- candidates by normal voting ------------------------------------------------------------------
def _unoriented_normals(points: np.ndarray, neighbours: int) -> tuple[np.ndarray, float]:
    """(n, 3) PCA normals of the ``neighbours`` nearest points, and the median point spacing."""
    k = min(neighbours, len(points))
    distances, index = cKDTree(points).query(points, k=k)
    patches = points[index] - points[index].mean(axis=1, keepdims=True)
    _, vectors = np.linalg.eigh(np.einsum("nki,nkj->nij", patches, patches))
    return vectors[:, :, 0], float(np.median(distances[:, 1])) if k > 1 else 0.0


#: The votes are cast from the points thinned to this share of the radius: a ball's cap still
#: gives some hundred votes (a sixth: 4π·36 ≈ 450 sample points over the whole sphere), each
#: normal is taken over a patch of the cap that is nearly flat, and the vote count per cluster
#: scales with it (:func:`_centre_candidates`). The candidates are refined, and judged, on the
#: full-resolution points (:func:`_refine_candidate`): the thinning only finds where to look.
VOTE_SPACING_SHARE = 1 / 6


def _centre_candidates(points: np.ndarray, radius: float, min_coverage: float,
                       max_candidates: int = 200) -> np.ndarray:
    """(k, 3) likely centres of spheres of ``radius``, densest vote clusters first."""
    from .cloud import voxel_down_sample

    sample = voxel_down_sample(points, VOTE_SPACING_SHARE * radius) if len(points) > 2000 else points
    if len(sample) < 10:
        return np.empty((0, 3))
    normals, spacing = _unoriented_normals(sample, 10)
    votes = np.concatenate([sample + radius * normals, sample - radius * normals])
    vote_tree = cKDTree(votes)
    cluster_radius = 0.2 * radius
    counts = np.asarray(vote_tree.query_ball_point(votes, cluster_radius, return_length=True), float)
    # a ball seen over min_coverage of its surface gives about that many sample points' votes
    spacing = max(spacing, 1e-9)
    threshold = max(6.0, 0.3 * min_coverage * 4.0 * np.pi * (radius / spacing) ** 2)
    counts[counts < threshold] = -1.0
    candidates = []
    while len(candidates) < max_candidates:
        best = int(np.argmax(counts))
        if counts[best] < 0:
            break
        cluster = vote_tree.query_ball_point(votes[best], cluster_radius)
        candidates.append(votes[cluster].mean(axis=0))
        counts[vote_tree.query_ball_point(votes[best], 0.5 * radius)] = -1.0
    return np.array(candidates).reshape(-1, 3)


def _search(points, diameter_mm: float, criteria: BallCriteria):
    """(accepted fits, [(rejected fit, why)]) for tooling balls of ``diameter_mm`` in ``points``."""
    points = np.asarray(points, float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise RemanuError(f"points must be an (n, 3) array, got shape {points.shape}")
    if not np.isfinite(diameter_mm) or diameter_mm <= 0:
        raise RemanuError(f"the marker diameter must be a positive number of mm, got {diameter_mm}")
    radius = diameter_mm / 2.0
    accepted: list[_SphereFit] = []
    rejected: list[tuple[_SphereFit, str]] = []
    if len(points) < max(criteria.min_points, 4):
        return accepted, rejected
    tree = cKDTree(points)
    for candidate in _centre_candidates(points, radius, criteria.min_coverage):
        if any(np.linalg.norm(candidate - f.centre) < radius for f in accepted):
            continue
        fit = _refine_candidate(points, tree, candidate, radius)
        if fit is None:
            continue
        problem = criteria.problem(fit, radius)
        if problem is not None:
            rejected.append((fit, problem))
        elif not any(np.linalg.norm(fit.centre - f.centre) < radius for f in accepted):
            accepted.append(fit)
    return accepted, rejected


def _numbered(fits, diameter_mm: float, id_prefix: str) -> list[Marker]:
    fits = sorted(fits, key=lambda f: tuple(np.round(f.centre)))
    return [Marker(id=f"{id_prefix}{k}", centre=f.centre, diameter_mm=float(diameter_mm),
                   radius_fit_mm=f.radius_fit_mm, rms_mm=f.rms_mm, points=f.points,
                   coverage=f.coverage, centre_std_mm=f.centre_std_mm)
            for k, f in enumerate(fits, 1)]


def find_markers(points, diameter_mm: float, criteria: BallCriteria = BallCriteria(),
                 id_prefix: str = "M") -> list[Marker]:
    """Tooling balls of ``diameter_mm`` in (n, 3) points (mm, scanner frame), as
    :class:`Marker` numbered ``M1``, ``M2``, ... in order of X, then Y, then Z (rounded to 1 mm);
    an empty list when none meets ``criteria``."""
    accepted, _ = _search(points, diameter_mm, criteria)
    return _numbered(accepted, diameter_mm, id_prefix)


def _is_marker_list(path: Path) -> bool:
    """A text file whose first non-comment line is a header naming an ``id`` column."""
    if path.suffix.lower() not in {".csv", ".txt"}:
        return False
    try:
        with open(path, encoding="utf-8-sig") as fh:
            for line in fh:
                if line.strip() and not line.lstrip().startswith("#"):
                    return "id" in (f.strip().lower() for f in line.replace(";", ",").split(","))
    except (OSError, UnicodeDecodeError):
        return False
    return False


def find_markers_in_file(path, diameter_mm: float, units: str | None = None,
                         criteria: BallCriteria = BallCriteria(),
                         id_prefix: str = "M", crop=None) -> list[Marker]:
    """Markers of a scan file: a scanner's marker list (CSV ``id,x,y,z``) as it is, or the
    tooling balls of ``diameter_mm`` found in any point cloud :func:`.cloud.read_cloud` reads
    (``units`` the file's length unit; centres in mm), among its points inside ``crop`` when
    given ((lower, upper) corners, scan frame, mm). Raises :class:`DegenerateInputError` when a
    cloud (or the box) holds no ball of that diameter."""
    from .cloud import UNIT_SCALE, read_cloud

    path = Path(path)
    if path.is_file() and _is_marker_list(path):
        from .calibration import read_markers_csv

        scale = UNIT_SCALE[units or "mm"]
        return [Marker(id=marker_id, centre=centre * scale)
                for marker_id, centre in read_markers_csv(path).items()]
    cloud = read_cloud(path, units=units)
    if crop is not None:
        from .segment import separate_part

        cloud, _ = separate_part(cloud, crop=crop, auto=False, source=str(path))
    accepted, rejected = _search(cloud.points, diameter_mm, criteria)
    if not accepted:
        extent = np.ptp(cloud.points, axis=0)
        closest = ""
        if rejected:
            fit, problem = min(rejected, key=lambda r: abs(r[0].radius_fit_mm - diameter_mm / 2))
            where = ", ".join(f"{v:.1f}" for v in fit.centre)
            closest = f"; the closest candidate, at ({where}), was rejected: {problem}"
        raise DegenerateInputError(
            f"{path}: no tooling ball of diameter {diameter_mm:g} mm found among "
            f"{len(cloud.points)} points{' inside the --crop box' if crop is not None else ''} spanning "
            f"{extent[0]:.1f} x {extent[1]:.1f} x {extent[2]:.1f} mm{closest}; "
            f"check --diameter{', --units and --crop' if crop is not None else ' and --units'}")
    return _numbered(accepted, diameter_mm, id_prefix)


# --- output ----------------------------------------------------------------------------------------
def markers_to_json(markers) -> dict:
    """{"markers": [{"id", "centre", "diameter_mm", "radius_fit_mm", "rms_mm", "points",
    "coverage", "centre_std_mm"}], "count"}; fields a listed marker lacks are null."""
    return {"count": len(markers), "markers": [
        {"id": m.id, "centre": [float(v) for v in m.centre], "diameter_mm": m.diameter_mm,
         "radius_fit_mm": m.radius_fit_mm, "rms_mm": m.rms_mm, "points": m.points,
         "coverage": m.coverage,
         "centre_std_mm": None if m.centre_std_mm is None else [float(v) for v in m.centre_std_mm]}
        for m in markers]}


def markers_summary_lines(markers) -> list[str]:
    """The markers as CSV (``id,x,y,z`` plus the fit's figures): usable as the scanner file of
    ``remanu calibrate frame`` (extra columns and ``#`` lines are ignored there)."""
    balls = [m for m in markers if not m.listed]
    what = (f"tooling balls of diameter {balls[0].diameter_mm:g} mm: centre, free-radius fit, "
            "RMS residual, points, coverage" if balls else "as listed by the scanner")
    lines = [f"# {len(markers)} markers, {what}",
             "id,x,y,z,radius_fit_mm,rms_mm,points,coverage"]
    for m in markers:
        fit = (",,," if m.listed else
               f"{m.radius_fit_mm:.4f},{m.rms_mm:.4f},{m.points},{m.coverage:.3f}")
        lines.append(f"{m.id},{m.centre[0]:.4f},{m.centre[1]:.4f},{m.centre[2]:.4f},{fit}")
    return lines
