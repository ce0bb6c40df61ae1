"""Defects: scan points + nominal surface -> a deviation map and the separate defects in it.

In: (n, 3) points (scanner frame, mm) and a nominal whose ``part_frame`` has Z out of the material.
Out: a :class:`DeviationMap`, a regular grid over the nominal surface (part frame u, v; cell edge
``cell_mm``) of the scanned surface's signed deviation (negative: material missing), and a list of
:class:`Defect`, each a connected region deeper than ``threshold_mm`` and larger than
``min_area_mm2``, with its volume, area, max depth, centroid and bounding box.

Volume is the integral of the depth over the defect's region widened by a margin, so that the
shallow rim between the threshold and the nominal counts, while scanner noise (zero mean) cancels.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .frames import Frame


@dataclass(frozen=True, eq=False)
class DeviationMap:
    """Signed deviation on a grid in the part frame.

    ``deviation``: (ny, nx) mm, NaN where the scan saw nothing; cell (i, j) covers
    u in [u0 + j*cell, u0 + (j+1)*cell), v in [v0 + i*cell, ...). ``counts``: points per cell.
    ``part_frame`` maps part coordinates to scanner coordinates.
    """

    part_frame: Frame
    u0: float
    v0: float
    cell_mm: float
    deviation: np.ndarray
    counts: np.ndarray

    @property
    def shape(self):
        return self.deviation.shape

    def cell_centres(self, rows, cols) -> np.ndarray:
        """(k, 2) u, v of the given cells' centres."""
        return np.column_stack([self.u0 + (np.asarray(cols) + 0.5) * self.cell_mm,
                                self.v0 + (np.asarray(rows) + 0.5) * self.cell_mm])


@dataclass(frozen=True, eq=False)
class Defect:
    """One defect. Lengths mm, areas mm², volume mm³. ``centroid``/``bbox_*`` in the scanner frame;
    ``rows``/``cols`` index its region's cells in the map (the cells deeper than the threshold,
    ``core``, and a rim around them), ``depth`` (k,) their depth below the nominal (positive:
    material missing)."""

    id: int
    volume_mm3: float
    area_mm2: float
    max_depth_mm: float
    centroid: np.ndarray
    bbox_min: np.ndarray
    bbox_max: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    depth: np.ndarray
    core: np.ndarray

    def to_json(self) -> dict:
        r = lambda v: [round(float(x), 4) for x in v]
        return {"id": self.id, "volume_mm3": round(self.volume_mm3, 3),
                "max_depth_mm": round(self.max_depth_mm, 4), "area_mm2": round(self.area_mm2, 3),
                "centroid": r(self.centroid), "bbox_min": r(self.bbox_min), "bbox_max": r(self.bbox_max)}


def deviation_map(points: np.ndarray, nominal, cell_mm: float = 1.0) -> DeviationMap:
    """Grid the points' signed deviation over the nominal surface (mean per cell, then a 3x3
    median to suppress single-cell noise; empty cells inside the scanned area are filled from
    their neighbours, since a scanner sees steep groove walls sparsely)."""
    local = nominal.part_frame.inverse().apply(points)
    u, v, w = local.T
    u0, v0 = np.floor(u.min() / cell_mm) * cell_mm, np.floor(v.min() / cell_mm) * cell_mm
    cols = np.minimum(((u - u0) / cell_mm).astype(np.int64), int(np.ceil((u.max() - u0) / cell_mm)))
    rows = np.minimum(((v - v0) / cell_mm).astype(np.int64), int(np.ceil((v.max() - v0) / cell_mm)))
    ny, nx = rows.max() + 1, cols.max() + 1
    flat = rows * nx + cols
    counts = np.bincount(flat, minlength=ny * nx).reshape(ny, nx)
    sums = np.bincount(flat, weights=w, minlength=ny * nx).reshape(ny, nx)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(counts > 0, sums / counts, np.nan)
    covered = ndimage.binary_closing(counts > 0, structure=np.ones((3, 3)), iterations=2)
    covered &= ndimage.binary_fill_holes(counts > 0)
    filled = _fill_from_neighbours(mean, covered)
    smooth = ndimage.median_filter(np.nan_to_num(filled, nan=0.0), size=3, mode="nearest")
    deviation = np.where(covered, smooth, np.nan)
    return DeviationMap(nominal.part_frame, float(u0), float(v0), cell_mm, deviation, counts)


def _fill_from_neighbours(values: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Empty cells inside the scanned area take the value of the nearest cell that has points."""
    empty = np.isnan(values)
    if not empty.any():
        return values
    _, (ri, ci) = ndimage.distance_transform_edt(empty, return_indices=True)
    out = values[ri, ci]
    return np.where(inside, out, np.nan)


def find_defects(dmap: DeviationMap, threshold_mm: float = 0.2, min_area_mm2: float = 5.0,
                 rim_mm: float = 3.0) -> list[Defect]:
    """Connected regions (8-neighbourhood) deeper than ``threshold_mm`` and larger than
    ``min_area_mm2``, largest volume first. ``rim_mm`` widens each region for the volume integral."""
    depth = -dmap.deviation
    known = np.isfinite(depth)
    mask = known & (depth > threshold_mm)
    labels, count = ndimage.label(mask, structure=np.ones((3, 3)))
    if count == 0:
        return []
    cell_area = dmap.cell_mm ** 2
    sizes = np.bincount(labels.ravel(), minlength=count + 1) * cell_area
    keep = [k for k in range(1, count + 1) if sizes[k] >= min_area_mm2]
    if not keep:
        return []
    kept = np.where(np.isin(labels, keep), labels, 0)
    # Each cell within rim_mm of a kept region belongs to the nearest one.
    dist, (ri, ci) = ndimage.distance_transform_edt(kept == 0, return_indices=True)
    owner = np.where(known & (dist * dmap.cell_mm <= rim_mm), kept[ri, ci], 0)
    # Noise level of one cell: robust spread of the deviation where there is no defect.
    sound = known & (owner == 0)
    noise = 1.4826 * np.median(np.abs(dmap.deviation[sound])) if sound.any() else 0.0
    defects = []
    for label in keep:
        rows, cols = np.nonzero(owner == label)
        d = depth[rows, cols]
        volume = float(d.sum() * cell_area)
        area = float(np.count_nonzero(d > max(3 * noise, 0.25 * threshold_mm)) * cell_area)
        core = labels[rows, cols] == label
        max_depth = float(d[core].max())
        uv = dmap.cell_centres(rows, cols)
        weights = np.clip(d, 0, None)
        centroid_local = np.append(np.average(uv, axis=0, weights=weights),
                                   -np.average(d / 2, weights=weights))
        corners = _box_corners(uv[core], dmap.cell_mm, max_depth)
        corners_scan = dmap.part_frame.apply(corners)
        defects.append(Defect(
            id=0, volume_mm3=volume, area_mm2=area, max_depth_mm=max_depth,
            centroid=dmap.part_frame.apply(centroid_local),
            bbox_min=corners_scan.min(axis=0), bbox_max=corners_scan.max(axis=0),
            rows=rows, cols=cols, depth=d, core=core))
    defects.sort(key=lambda d: -d.volume_mm3)
    return [_renumber(d, i + 1) for i, d in enumerate(defects)]


def _box_corners(uv, cell, depth):
    lo, hi = uv.min(axis=0) - cell / 2, uv.max(axis=0) + cell / 2
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (0.0, -depth)])


def _renumber(defect: Defect, new_id: int) -> Defect:
    from dataclasses import replace

    return replace(defect, id=new_id)
