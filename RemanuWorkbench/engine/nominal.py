"""Nominal surface fitting: cleaned scan points -> the surface the part should have.

In: (n, 3) points in mm (scanner frame). Out: a :class:`PlaneNominal` whose ``part_frame`` maps
part coordinates to scanner coordinates: part Z is the outward surface normal (material below,
air above), part XY lies in the nominal surface. Robust fit: RANSAC (Open3D) for a first plane,
then least squares on the inliers, repeated with the inlier band re-estimated from the residuals,
so that a defect (material missing below the surface) is excluded from the fit.
Cylinders, spheres, cones and CAD faces come with the scan-to-defect issue.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cloud import to_open3d, voxel_down_sample
from .errors import DegenerateInputError, RemanuError
from .frames import Frame, plane_frame

MIN_PLANE_POINTS = 100


@dataclass(frozen=True, eq=False)
class PlaneNominal:
    """A fitted plane. ``part_frame``: part -> scanner; ``rms_mm``: RMS distance of the inliers;
    ``inlier_fraction`` of the points used in the final fit."""

    part_frame: Frame
    rms_mm: float
    inlier_fraction: float
    kind: str = "plane"

    @property
    def normal(self) -> np.ndarray:
        return self.part_frame.rotation[:, 2]

    @property
    def origin(self) -> np.ndarray:
        return self.part_frame.translation

    def signed_deviation(self, points: np.ndarray) -> np.ndarray:
        """(n,) signed distance along the outward normal, mm: negative below (material missing)."""
        return (np.asarray(points) - self.origin) @ self.normal

    def to_json(self) -> dict:
        return {"type": self.kind, "rms_mm": round(self.rms_mm, 5),
                "params": {"origin": _r(self.origin), "normal": _r(self.normal, 8),
                           "inlier_fraction": round(self.inlier_fraction, 4)}}


def _r(v, nd=4):
    return [round(float(x), nd) for x in v]


def fit_nominal(points: np.ndarray, kind: str = "plane", source: str = "scan",
                normals: np.ndarray | None = None) -> PlaneNominal:
    """Fit the nominal surface ``kind`` to (n, 3) points (mm)."""
    if kind not in ("plane", "auto"):
        raise RemanuError(f"--nominal {kind}: only 'plane' (and 'auto' for flat faces) is available "
                          "in this version")
    return fit_plane(points, source=source, normals=normals)


def fit_plane(points: np.ndarray, source: str = "scan", normals: np.ndarray | None = None,
              ransac_threshold_mm: float | None = None, iterations: int = 5) -> PlaneNominal:
    """Robust plane through (n, 3) points; see the module docstring."""
    points = np.asarray(points, float)
    if len(points) < MIN_PLANE_POINTS:
        raise DegenerateInputError(f"{source}: {len(points)} points are too few to fit a plane "
                                   f"(at least {MIN_PLANE_POINTS} needed)")
    extent = np.ptp(points, axis=0)
    _, s, _ = np.linalg.svd(points[:: max(1, len(points) // 20000)] - points.mean(axis=0),
                            full_matrices=False)
    if s[1] < 1e-6 * max(s[0], 1e-12):
        raise DegenerateInputError(f"{source}: the points lie on a line; no plane is defined")
    # RANSAC on a thinned copy: the plane is found from a few thousand points as well as from a million.
    diag = float(np.linalg.norm(extent))
    voxel = diag / 400.0
    coarse = voxel_down_sample(points, voxel) if len(points) > 50000 else points
    threshold = ransac_threshold_mm or max(0.05, voxel * 0.5)
    model, _ = to_open3d(coarse).segment_plane(distance_threshold=threshold, ransac_n=3,
                                               num_iterations=2000, probability=0.99999)
    normal = np.asarray(model[:3], float)
    normal /= np.linalg.norm(normal)
    origin = -model[3] * normal
    band = 3.0 * threshold
    inliers = np.abs((points - origin) @ normal) < band
    for _ in range(iterations):
        if inliers.sum() < MIN_PLANE_POINTS:
            raise DegenerateInputError(f"{source}: no plane fits enough of the points")
        centroid, axes = _principal_axes(points[inliers])
        normal = axes[2] if axes[2] @ normal >= 0 else -axes[2]
        d = (points - centroid) @ normal
        sigma = 1.4826 * np.median(np.abs(d[inliers] - np.median(d[inliers])))
        # Inlier band: 3 robust sigma, never narrower than what a scanner resolves.
        band = max(3.0 * sigma, 0.02)
        inliers = np.abs(d) < band
        origin = centroid
    d = (points - origin) @ normal
    rms = float(np.sqrt(np.mean(d[inliers] ** 2)))
    normal = _outward(normal, d, inliers, band, points, origin, normals)
    # Part frame: origin at the inliers' centroid, X along the surface's long extent.
    _, axes = _principal_axes(points[inliers])
    frame = plane_frame(origin, normal, x_hint=axes[0])
    return PlaneNominal(part_frame=frame, rms_mm=rms, inlier_fraction=float(inliers.mean()))


def _principal_axes(points: np.ndarray):
    """Centroid and principal directions (rows, largest spread first) of (n, 3) points, from the
    3x3 covariance (as exact as an SVD of the centred points, at a fraction of its cost)."""
    centroid = points.mean(axis=0)
    centred = points - centroid
    _, vectors = np.linalg.eigh(centred.T @ centred)
    return centroid, vectors[:, ::-1].T


def _outward(normal, d, inliers, band, points, origin, normals):
    """Orient the normal out of the material: from scan normals when the file has them; else so
    that the off-plane points lie mostly below (missing material); else towards the scanner
    (the origin of the scan's frame)."""
    if normals is not None and len(normals) == len(d):
        return normal if np.median(normals[inliers] @ normal) >= 0 else -normal
    off = ~inliers & (np.abs(d) > 2 * band)
    below, above = np.sum(d[off] < 0), np.sum(d[off] > 0)
    if below + above > 0.001 * len(d) and max(below, above) > 2 * min(below, above):
        return normal if below > above else -normal
    return normal if (np.zeros(3) - origin) @ normal >= 0 else -normal
