"""Scan-to-nominal registration: scan points (scanner frame) + a nominal mesh (part frame) -> the
rigid transform ``scan_to_nominal`` (scanner -> part coordinates) and how well it fits.

Coarse, from an unknown start: the pose given (markers measured in both frames, a fixture), or
global registration: FPFH features on voxel-thinned copies matched by RANSAC (Open3D), tried in
both directions (the scan into the nominal; the nominal into the scan, which finds a part in a
cluttered scene), each candidate refined and the one that puts the most scan points on the
surface kept.

Fine: trimmed point-to-plane ICP against the exact mesh (closest points on the triangles, not on
samples of them). Each round keeps the scan points within ``k_sigma`` robust standard deviations
of the surface and re-solves, so the missing material of a defect, clutter and the parts of the
scan beyond the nominal do not pull the fit; the band shrinks with the residuals until band and
pose settle. A fit that puts too few of the nearby scan points on the surface raises
:class:`DegenerateInputError`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .cloud import Cloud, estimate_normals, mean_spacing, open3d_quiet, to_open3d
from .errors import DegenerateInputError
from .frames import Frame
from .surface import MeshSurface

MIN_KEPT_POINTS = 30
COARSE_POINTS = 5000        # scan points each global candidate is judged on
GLOBAL_ATTEMPTS = 3         # RANSAC runs (other seeds) before the best candidate is taken
GOOD_COARSE_SHARE = 0.97    # a candidate putting this share of the points near the surface ends the search


@dataclass(frozen=True, eq=False)
class Registration:
    """``scan_to_nominal`` maps scanner coordinates to nominal (part) coordinates, mm.
    ``rms_mm``: RMS distance to the surface of the kept scan points; ``fitness``: the kept share
    of the scan points near the nominal (within ``near_mm``); ``band_mm``: the final trimming
    band; ``coarse``: how the start was found."""

    scan_to_nominal: Frame
    rms_mm: float
    fitness: float
    kept_points: int
    near_points: int
    band_mm: float
    near_mm: float
    coarse: str
    rounds: int

    @property
    def nominal_to_scan(self) -> Frame:
        return self.scan_to_nominal.inverse()

    def to_json(self) -> dict:
        return {"rms_mm": round(self.rms_mm, 5), "fitness": round(self.fitness, 4),
                "kept_points": self.kept_points, "band_mm": round(self.band_mm, 5), "coarse": self.coarse,
                "scan_to_nominal": [[round(float(x), 9) for x in row] for row in self.scan_to_nominal.matrix]}


def register(scan_points: np.ndarray, nominal, initial: Frame | None = None, scan_normals=None,
             voxel_mm: float | None = None, k_sigma: float = 3.0, min_fitness: float = 0.5,
             max_points: int = 100_000, source: str = "scan", seed: int = 0,
             check_pose: bool = True) -> Registration:
    """Register (n, 3) scan points (scanner frame, mm) to ``nominal`` (a :class:`MeshSurface` or
    ``trimesh.Trimesh`` in part coordinates).

    ``initial``: a known scanner -> part pose to start from (skips the global search);
    ``scan_normals``: (n, 3) outward normals if known (else estimated, towards the scanner);
    ``voxel_mm``: feature scale of the global search (default: 1/40 of the nominal's diagonal,
    at least twice the scan's point spacing); ``k_sigma``: trimming band in robust standard
    deviations; ``min_fitness``: least kept share of the nearby scan points; ``max_points``:
    scan points used in the fine fit (a random subset; the fit is as accurate as its noise);
    ``check_pose``: refuse a surface that does not fix all six degrees of freedom (turn it off
    for a cylinder or a plane started from a known pose: the fit then keeps that pose along the
    free directions).
    """
    surface = nominal if isinstance(nominal, MeshSurface) else MeshSurface.from_trimesh(nominal)
    scan_points = np.asarray(scan_points, np.float64)
    if len(scan_points) < MIN_KEPT_POINTS:
        raise DegenerateInputError(f"{source}: {len(scan_points)} points are too few to register")
    rng = np.random.default_rng(seed)
    subset = rng.choice(len(scan_points), min(max_points, len(scan_points)), replace=False)
    fine_points = scan_points[subset]
    spacing = mean_spacing(fine_points)
    if voxel_mm is None:
        voxel_mm = max(surface.diagonal / 40.0, 2.0 * spacing)
    # "Near" the nominal: the zone the fit is judged in. The trimming band starts at a third of
    # it, so points scattered evenly around the surface (no fit) keep at most about a third.
    near_mm = max(0.05 * surface.diagonal, 3.0 * spacing)
    start_band = min(3.0 * voxel_mm, near_mm / 3)
    if initial is not None:
        name, start = "initial", initial
    else:
        # Candidates compete on one yardstick, after a short ICP on a few thousand points: the
        # share of scan points they put close to the surface. A smooth part (a blade's airfoil)
        # gives FPFH few distinct features, so RANSAC is tried again with other seeds until a
        # candidate puts nearly every point on the surface.
        probe = fine_points[:COARSE_POINTS]
        best = None
        for candidates in global_candidates(scan_points, surface, voxel_mm, scan_normals,
                                            seeds=range(seed, seed + GLOBAL_ATTEMPTS)):
            for candidate in candidates:
                fit = _trimmed_icp(probe, surface, candidate[1], start_band, k_sigma, near_mm, max_rounds=30)
                score = float(np.mean(fit[6] < near_mm / 5))
                if best is None or score > best[0]:
                    best = (score, candidate[0], fit[0])
            if best[0] >= GOOD_COARSE_SHARE:
                break
        _, name, start = best
    frame, kept, rms, band, near, rounds, _ = _trimmed_icp(fine_points, surface, start, start_band, k_sigma, near_mm)
    n_kept, n_near = int(kept.sum()), int(near.sum())
    fitness = n_kept / max(n_near, 1)
    if n_kept < MIN_KEPT_POINTS or fitness < min_fitness:
        raise DegenerateInputError(
            f"{source}: registration to the nominal failed: {n_kept} of {n_near} scan points near the "
            f"nominal fit it (fitness {fitness:.2f}, at least {min_fitness:.2f} needed)")
    if check_pose:
        _check_constrained(fine_points[kept], surface, frame, source)
    return Registration(scan_to_nominal=frame, rms_mm=rms, fitness=fitness, kept_points=n_kept,
                        near_points=n_near, band_mm=band, near_mm=near_mm, coarse=name, rounds=rounds)


def global_candidates(scan_points, surface: MeshSurface, voxel_mm: float, scan_normals=None, seeds=(0,)):
    """Coarse scanner -> part poses from FPFH + RANSAC (Open3D), both ways round: for each of
    ``seeds`` (the nominal's sampling and RANSAC's), one list [("fpfh-ransac", Frame),
    ("fpfh-ransac-reverse", Frame)], made when asked for (a generator); the scan's features
    are computed once for all of them."""
    o3d = open3d_quiet()

    reg = o3d.pipelines.registration
    search = o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel_mm, max_nn=100)
    scan = _features_cloud(scan_points, scan_normals, voxel_mm)
    scan_features = reg.compute_fpfh_feature(scan, search)
    for seed in seeds:
        nominal_points, nominal_normals = surface.sample(voxel_mm / 4.0, seed)
        part = _features_cloud(nominal_points, nominal_normals, voxel_mm)
        features = {id(scan): scan_features, id(part): reg.compute_fpfh_feature(part, search)}
        out = []
        for name, a, b in (("fpfh-ransac", scan, part), ("fpfh-ransac-reverse", part, scan)):
            o3d.utility.random.seed(seed)
            result = reg.registration_ransac_based_on_feature_matching(
                a, b, features[id(a)], features[id(b)], True, 1.5 * voxel_mm,
                reg.TransformationEstimationPointToPoint(False), 3,
                [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
                 reg.CorrespondenceCheckerBasedOnDistance(1.5 * voxel_mm)],
                reg.RANSACConvergenceCriteria(200_000, 0.9995))
            frame = Frame(np.asarray(result.transformation))
            out.append((name, frame if a is scan else frame.inverse()))
        yield out


def _features_cloud(points, normals, voxel_mm):
    """Voxel-thinned copy with normals: given, or estimated within 2 voxels and oriented outward
    (:func:`cloud.estimate_normals`, ``auto``)."""
    pcd = to_open3d(points, normals).voxel_down_sample(voxel_mm)
    if pcd.has_normals():
        pcd.normalize_normals()
        return pcd
    thin = estimate_normals(Cloud(points=np.asarray(pcd.points)), k=30, radius_mm=2 * voxel_mm, orient="auto")
    return to_open3d(thin.points, thin.normals)


def _trimmed_icp(points, surface: MeshSurface, start: Frame, band: float, k_sigma: float, near_mm: float,
                 max_rounds: int = 60, band_floor: float = 1e-4):
    """Point-to-plane ICP on the points within ``band`` of the surface, the band re-estimated
    each round as ``k_sigma`` robust sigma of the kept residuals.
    Returns (frame, kept mask, rms, band, near mask, rounds, distances)."""
    frame = start
    rounds = 0
    for rounds in range(1, max_rounds + 1):
        moved = frame.apply(points)
        foot, triangle, _ = surface.closest(moved)
        offset = moved - foot
        distance = np.linalg.norm(offset, axis=1)
        kept = distance < band
        if kept.sum() < MIN_KEPT_POINTS:
            break
        normal = surface.face_normals[triangle[kept]]
        residual = np.einsum("ij,ij->i", offset[kept], normal)
        step = _point_to_plane_step(moved[kept], normal, residual)
        frame = step @ frame
        # Robust sigma from the lower quartile of |residual| (0.3186 sigma for Gaussian noise):
        # right while up to three quarters of the points in the band are clutter or defect.
        sigma = np.quantile(np.abs(residual), 0.25) / 0.3186
        new_band = min(band, max(k_sigma * sigma, band_floor))
        moved_by = (np.linalg.norm(step.translation)
                    + np.linalg.norm(Rotation.from_matrix(step.rotation).as_rotvec()) * surface.diagonal)
        settled = new_band > 0.99 * band and moved_by < 1e-3 * band
        band = new_band
        if settled:
            break
    moved = frame.apply(points)
    foot, _, _ = surface.closest(moved)
    distance = np.linalg.norm(moved - foot, axis=1)
    kept = distance < band
    rms = float(np.sqrt(np.mean(distance[kept] ** 2))) if kept.any() else float("inf")
    return frame, kept, rms, float(band), distance < near_mm, rounds, distance


def _point_to_plane_step(points, normals, residual) -> Frame:
    """The small rigid motion that best moves ``points`` onto the planes through their feet with
    ``normals`` (signed distances ``residual``): linearised least squares in the rotation vector
    and translation, about the points' centroid, applied as an exact rotation."""
    centroid = points.mean(axis=0)
    p = points - centroid
    a = np.hstack([np.cross(p, normals), normals])
    x, *_ = np.linalg.lstsq(a, -residual, rcond=None)
    rotation = Rotation.from_rotvec(x[:3]).as_matrix()
    return Frame.from_rt(rotation, centroid - rotation @ centroid + x[3:])


def _check_constrained(points, surface: MeshSurface, frame: Frame, source: str) -> None:
    """Refuse a fit that the surface does not pin down (a plane slides, a cylinder turns): the
    point-to-plane system then has a near-zero singular value."""
    moved = frame.apply(points)
    _, triangle, _ = surface.closest(moved)
    normals = surface.face_normals[triangle]
    p = (moved - moved.mean(axis=0)) / max(surface.diagonal, 1e-9)
    a = np.hstack([np.cross(p, normals), normals])
    s = np.linalg.svd(a / np.sqrt(len(a)), compute_uv=False)
    if s[-1] < 1e-3 * s[0]:
        raise DegenerateInputError(f"{source}: the scanned part of the nominal does not fix the scan's "
                                   "pose (a plane, a cylinder or a sphere alone can slide or turn): "
                                   "give the pose (markers) or a nominal with more faces")


@dataclass(frozen=True, eq=False)
class RescanRegistration:
    """A later scan of the same part brought into the first scan's frame: ``later_to_first`` maps
    the later scanner's coordinates to the first's (mm); ``method`` how ("markers": the tooling
    balls seen in both; "icp": global search and trimmed ICP on the first scan's surface);
    ``rms_mm`` the RMS distance to that surface of the later scan's points that lie on it (the
    sound surface: trimmed at ``k_sigma`` robust sigmas, so what was deposited is left out) and
    ``kept`` their share; ``marker_rms_mm`` the markers' fit residual (None without markers)."""

    later_to_first: Frame
    method: str
    rms_mm: float
    kept: float
    marker_rms_mm: float | None
    markers: int

    def to_json(self) -> dict:
        return {"method": self.method, "rms_mm": round(self.rms_mm, 5), "kept_share": round(self.kept, 4),
                "marker_rms_mm": None if self.marker_rms_mm is None else round(self.marker_rms_mm, 5),
                "markers": self.markers,
                "later_to_first": [[round(float(x), 9) for x in row] for row in self.later_to_first.matrix]}


def surface_residual(points: np.ndarray, surface, frame: Frame, k_sigma: float = 3.0) -> tuple[float, float]:
    """(RMS mm, share) of ``points`` moved by ``frame`` that lie on ``surface`` (a
    :class:`MeshSurface` or ``trimesh.Trimesh``): within ``k_sigma`` robust sigmas of it (the
    sigma from the lower quartile of the distances, as the trimmed ICP takes it)."""
    surface = surface if isinstance(surface, MeshSurface) else MeshSurface.from_trimesh(surface)
    moved = frame.apply(np.asarray(points, float))
    foot, _, _ = surface.closest(moved)
    distance = np.linalg.norm(moved - foot, axis=1)
    kept = distance < k_sigma * np.quantile(distance, 0.25) / 0.3186
    return float(np.sqrt(np.mean(distance[kept] ** 2))), float(kept.mean())


def register_rescan(points: np.ndarray, first_surface, later_markers=(), first_markers=None,
                    max_points: int = 20_000, source: str = "scan", seed: int = 0) -> RescanRegistration:
    """Register a later scan ``points`` ((n, 3), its scanner frame, mm) of a part to its first scan,
    given as that scan's surface (``first_surface``: a :class:`MeshSurface` or ``trimesh.Trimesh``,
    first scanner frame): on the tooling balls when at least three were found in the later scan
    (``later_markers``, :class:`markers.Marker`) and the first scan's centres ``first_markers``
    ((k, 3)) are known (the markers pin the pose where the surface would let a plate slide in its
    plane, and ICP on a surface that changed between the scans would); else by :func:`register`'s
    global search and trimmed ICP, which leaves out what changed (metal deposited in the defects):
    the sound surface around them carries the fit. ``max_points``: of the later scan, used for
    the ICP and the residual."""
    from .calibration import calibrate_frame, match_markers

    points = np.asarray(points, float)
    subset = points[np.random.default_rng(seed).choice(len(points), min(max_points, len(points)), replace=False)]
    if first_markers is not None and len(later_markers) >= 3 and len(first_markers) == len(later_markers):
        fit = calibrate_frame(later_markers, match_markers(later_markers, np.asarray(first_markers, float)))
        rms, kept = surface_residual(subset, first_surface, fit.frame)
        return RescanRegistration(fit.frame, "markers", rms, kept, float(fit.rms_mm), len(fit.ids))
    icp = register(points, first_surface, max_points=max_points, source=source, seed=seed)
    rms, kept = surface_residual(subset, first_surface, icp.scan_to_nominal)
    return RescanRegistration(icp.scan_to_nominal, "icp", rms, kept, None, 0)
