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

    ``deviation``: (ny, nx) mm, the mean deviation of each cell's points after a 3x3 median
    (robust against single noisy cells: used to segment), NaN where the scan saw nothing; ``raw``:
    the plain per-cell mean (unbiased on curved floors: used to integrate volumes and to fit the
    deepest point). Cell (i, j) covers u in [u0 + j*cell, u0 + (j+1)*cell), v in [v0 + i*cell, ...).
    ``counts``: points per cell.
    ``part_frame`` maps part coordinates to scanner coordinates.
    """

    part_frame: Frame
    u0: float
    v0: float
    cell_mm: float
    deviation: np.ndarray
    counts: np.ndarray
    raw: np.ndarray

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
    return DeviationMap(nominal.part_frame, float(u0), float(v0), cell_mm, deviation, counts, filled)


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
        volume = float(-dmap.raw[rows, cols].sum() * cell_area)
        area = float(np.count_nonzero(d > max(3 * noise, 0.25 * threshold_mm)) * cell_area)
        core = labels[rows, cols] == label
        deepest = np.argmax(np.where(core, d, -np.inf))
        max_depth = _peak_depth(dmap, rows[deepest], cols[deepest])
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


def _fill_pinches(cell: np.ndarray, cell_depth: np.ndarray) -> None:
    """Cells that touch only at a corner would make a non-manifold edge in the solid: fill one of
    the two empty cells of each such 2x2 block (depth: the mean of the diagonal pair), in place."""
    while True:
        a, b = cell[:-1, :-1], cell[:-1, 1:]
        c, d = cell[1:, :-1], cell[1:, 1:]
        main = a & d & ~b & ~c      # cells (i, j) and (i+1, j+1) set
        anti = b & c & ~a & ~d      # cells (i, j+1) and (i+1, j) set
        if not (main.any() or anti.any()):
            return
        i, j = np.nonzero(main)
        cell[i, j + 1] = True
        cell_depth[i, j + 1] = (cell_depth[i, j] + cell_depth[i + 1, j + 1]) / 2
        i, j = np.nonzero(anti & ~cell[:-1, :-1])
        cell[i, j] = True
        cell_depth[i, j] = (cell_depth[i, j + 1] + cell_depth[i + 1, j]) / 2


def _peak_depth(dmap: DeviationMap, row: int, col: int, half: int = 2) -> float:
    """Depth at the bottom of a defect: a quadratic surface fitted (weighted by point counts) to
    the raw cell means in a (2*half+1)² window around the deepest cell, evaluated at its deepest
    point inside the window. Unbiased on round floors (a filtered map is not) and on flat ones."""
    r0, r1 = max(0, row - half), min(dmap.shape[0], row + half + 1)
    c0, c1 = max(0, col - half), min(dmap.shape[1], col + half + 1)
    w = -dmap.raw[r0:r1, c0:c1]
    n = dmap.counts[r0:r1, c0:c1].astype(float)
    rr, cc = np.mgrid[r0:r1, c0:c1]
    y, x = (rr - row).ravel().astype(float), (cc - col).ravel().astype(float)
    ok = np.isfinite(w.ravel()) & (n.ravel() > 0)
    if ok.sum() < 6:
        return float(-dmap.deviation[row, col])
    a = np.column_stack([np.ones_like(x), x, y, x * x, x * y, y * y])[ok]
    sw = np.sqrt(n.ravel()[ok])
    coef, *_ = np.linalg.lstsq(a * sw[:, None], w.ravel()[ok] * sw, rcond=None)
    # A wall or an edge inside the window: the floor is not smooth there, keep the filtered value.
    residual = (a @ coef - w.ravel()[ok]) * sw
    if np.sqrt(np.mean(residual ** 2) / np.mean(sw ** 2)) > 0.05:
        return float(-dmap.deviation[row, col])
    fy, fx = np.mgrid[-half:half:41j, -half:half:41j]
    fit = coef[0] + coef[1] * fx + coef[2] * fy + coef[3] * fx * fx + coef[4] * fx * fy + coef[5] * fy * fy
    # Only trust the fit near the centre: within one cell of the deepest cell.
    near = (np.abs(fx) <= 1) & (np.abs(fy) <= 1)
    return float(fit[near].max())


def _box_corners(uv, cell, depth):
    lo, hi = uv.min(axis=0) - cell / 2, uv.max(axis=0) + cell / 2
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (0.0, -depth)])


def _renumber(defect: Defect, new_id: int) -> Defect:
    from dataclasses import replace

    return replace(defect, id=new_id)


def defect_solid(dmap: DeviationMap, defect: Defect):
    """The missing material of ``defect`` as a closed triangle mesh (trimesh.Trimesh, scanner
    frame, mm): the nominal surface on top, the scanned surface below, vertical sides along the
    outline of the defect's cells that lie below the nominal (core and rim). Corner heights average
    the depth of the cells around them."""
    import trimesh

    below = defect.depth > 0
    rows, cols = defect.rows[below], defect.cols[below]
    depth = defect.depth[below]
    r0, c0 = rows.min(), cols.min()
    ny, nx = rows.max() - r0 + 1, cols.max() - c0 + 1
    cell = np.zeros((ny + 2, nx + 2), bool)
    cell_depth = np.zeros((ny + 2, nx + 2))
    cell[rows - r0 + 1, cols - c0 + 1] = True
    cell_depth[rows - r0 + 1, cols - c0 + 1] = depth
    _fill_pinches(cell, cell_depth)
    # Corner (i, j) touches cells (i-1..i, j-1..j) of the padded grid.
    k = np.ones((2, 2))
    from scipy.signal import convolve2d

    n_around = convolve2d(cell.astype(float), k, mode="valid")
    corner_depth = np.where(n_around > 0, convolve2d(cell_depth, k, mode="valid") / np.maximum(n_around, 1), 0)
    cy, cx = corner_depth.shape
    index = np.arange(cy * cx).reshape(cy, cx)
    u = dmap.u0 + (c0 - 1 + 1 + np.arange(cx)) * dmap.cell_mm
    v = dmap.v0 + (r0 - 1 + 1 + np.arange(cy)) * dmap.cell_mm
    uu, vv = np.meshgrid(u, v)
    top = np.column_stack([uu.ravel(), vv.ravel(), np.zeros(uu.size)])
    bottom = np.column_stack([uu.ravel(), vv.ravel(), -corner_depth.ravel()])
    n = len(top)
    ci, cj = np.nonzero(cell[1:-1, 1:-1])
    a, b = index[ci, cj], index[ci, cj + 1]
    c, d = index[ci + 1, cj + 1], index[ci + 1, cj]
    faces = [np.column_stack([a, b, c]), np.column_stack([a, c, d]),             # top (normal +w)
             np.column_stack([a + n, c + n, b + n]), np.column_stack([a + n, d + n, c + n])]
    padded = cell
    # Side walls on each cell edge whose neighbour is not a core cell.
    for di, dj, e0, e1 in ((-1, 0, a, b), (0, 1, b, c), (1, 0, c, d), (0, -1, d, a)):
        open_edge = ~padded[ci + 1 + di, cj + 1 + dj]
        p, q = e0[open_edge], e1[open_edge]
        faces += [np.column_stack([p, q + n, q]), np.column_stack([p, p + n, q + n])]
    mesh = trimesh.Trimesh(vertices=np.vstack([top, bottom]), faces=np.vstack(faces), process=False)
    mesh.apply_transform(dmap.part_frame.matrix)
    return mesh
