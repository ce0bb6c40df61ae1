"""Bead cross-sections and the deposition prediction.

Profiles y(x) for |x| <= w/2 of a bead of width w and height h (REFERENCE.md): parabola
h(1 - 4x²/w²), cosine h·cos(pi x / w), circular arc, Gaussian (w = 4 sigma).

Deposition prediction: the scanned surface of a defect as a height field (part frame w over u, v),
beads added in the planned order. Each bead deposits its cross-section area A per unit length and
fills what lies below it: across the bead the new surface is max(H, b + p(x)), with the level b
found, per slice along the bead, so that the added area equals A (area conservation). The result
is the predicted surface, from which flatness, underfill and overbuild follow.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import RegularGridInterpolator

PROFILES = ("parabola", "cosine", "circular_arc", "gaussian")


def profile(kind: str, x: np.ndarray, width: float, height: float) -> np.ndarray:
    """Bead height (mm) at lateral offsets ``x`` (mm) from the centre line; 0 outside the bead."""
    x = np.asarray(x, float)
    u = np.abs(x) / (width / 2.0)
    inside = u <= 1.0
    if kind == "parabola":
        y = height * (1.0 - u ** 2)
    elif kind == "cosine":
        y = height * np.cos(np.pi * x / width)
    elif kind == "circular_arc":
        r = (width ** 2 / 4.0 + height ** 2) / (2.0 * height)
        y = np.sqrt(np.clip(r * r - x * x, 0, None)) - (r - height)
    elif kind == "gaussian":
        sigma = width / 4.0
        y = height * np.exp(-x * x / (2 * sigma * sigma))
    else:
        raise ValueError(f"unknown bead profile {kind!r} (known: {', '.join(PROFILES)})")
    return np.where(inside, np.clip(y, 0, None), 0.0)


def bead_area(kind: str, width: float, height: float) -> float:
    """Cross-section area (mm²) of the closed-form profile (the Gaussian truncated at w = 4 sigma)."""
    if kind == "parabola":
        return 2.0 * width * height / 3.0
    if kind == "cosine":
        return 2.0 * width * height / math.pi
    if kind == "circular_arc":
        r = (width ** 2 / 4.0 + height ** 2) / (2.0 * height)
        return r * r * math.asin(width / (2 * r)) - (width / 2.0) * (r - height)
    if kind == "gaussian":
        sigma = width / 4.0
        return height * sigma * math.sqrt(2 * math.pi) * math.erf(2.0 / math.sqrt(2.0))
    raise ValueError(f"unknown bead profile {kind!r}")


def bead_height_for_area(kind: str, width: float, area: float) -> float:
    """The bead height whose profile of ``width`` has cross-section ``area`` (bisection: the arc
    has no closed-form inverse; the others are linear in h)."""
    lo, hi = 1e-6, 10.0 * area / width
    for _ in range(80):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if bead_area(kind, width, mid) < area else (lo, mid)
    return (lo + hi) / 2


@dataclass(frozen=True, eq=False)
class Prediction:
    """The predicted surface of one defect after all its beads. Heights in the part frame (mm,
    0 = nominal); ``u``/``v`` the grid's cell centres; ``inside`` the defect's footprint."""

    u: np.ndarray
    v: np.ndarray
    scanned: np.ndarray
    predicted: np.ndarray
    inside: np.ndarray
    cell_mm: float
    deposited_mm3: float
    missing_mm3: float

    @property
    def flatness_mm(self) -> float:
        """Peak-to-valley of the predicted surface over the footprint, from its best-fit plane."""
        uu, vv = np.meshgrid(self.u, self.v)
        a = np.column_stack([uu[self.inside], vv[self.inside], np.ones(self.inside.sum())])
        z = self.predicted[self.inside]
        coef, *_ = np.linalg.lstsq(a, z, rcond=None)
        r = z - a @ coef
        return float(r.max() - r.min())

    @property
    def min_overbuild_mm(self) -> float:
        return float(self.predicted[self.inside].min())

    @property
    def max_overbuild_mm(self) -> float:
        return float(self.predicted[self.inside].max())

    @property
    def underfill_area_mm2(self) -> float:
        return float(np.count_nonzero(self.predicted[self.inside] < 0.0) * self.cell_mm ** 2)


def predict_deposition(dmap, defect, beads, process, cell_mm: float = 0.2) -> Prediction:
    """Add ``beads`` (in order) onto the scanned surface of ``defect``; see the module docstring."""
    width = process.bead_width_mm
    area = process.bead_area_mm2
    height = bead_height_for_area(process.bead_profile, width, area)
    uv_cells = dmap.cell_centres(defect.rows, defect.cols)
    lo = uv_cells.min(axis=0) - width
    hi = uv_cells.max(axis=0) + width
    u = np.arange(lo[0], hi[0], cell_mm) + cell_mm / 2
    v = np.arange(lo[1], hi[1], cell_mm) + cell_mm / 2
    grid_u = dmap.u0 + (np.arange(dmap.shape[1]) + 0.5) * dmap.cell_mm
    grid_v = dmap.v0 + (np.arange(dmap.shape[0]) + 0.5) * dmap.cell_mm
    field = np.nan_to_num(dmap.deviation, nan=0.0)
    interp = RegularGridInterpolator((grid_v, grid_u), field, bounds_error=False, fill_value=0.0)
    vv, uu = np.meshgrid(v, u, indexing="ij")
    scanned = interp(np.column_stack([vv.ravel(), uu.ravel()])).reshape(vv.shape)
    # The footprint: fine cells whose centre lies in one of the defect's core cells (deeper than
    # the detection threshold), so the prediction is judged on the defect as detected.
    core = np.zeros(dmap.shape, bool)
    core[defect.rows[defect.core], defect.cols[defect.core]] = True
    ci = np.floor((uu - dmap.u0) / dmap.cell_mm).astype(int)
    ri = np.floor((vv - dmap.v0) / dmap.cell_mm).astype(int)
    valid = (ri >= 0) & (ri < dmap.shape[0]) & (ci >= 0) & (ci < dmap.shape[1])
    inside = np.zeros(uu.shape, bool)
    inside[valid] = core[ri[valid], ci[valid]]
    surface = scanned.copy()
    pts = np.column_stack([uu.ravel(), vv.ravel()])
    for bead in beads:
        _deposit(surface, pts, bead, process.bead_profile, width, height, area, cell_mm)
    deposited = float((surface - scanned).sum() * cell_mm ** 2)
    missing = float(np.clip(-scanned[inside], 0, None).sum() * cell_mm ** 2)
    return Prediction(u=u, v=v, scanned=scanned, predicted=surface, inside=inside, cell_mm=cell_mm,
                      deposited_mm3=deposited, missing_mm3=missing)


def _deposit(surface, pts, bead, kind, width, height, area, cell_mm):
    """Add one bead onto ``surface`` in place (area-conserving per slice along the bead)."""
    start, end = bead.start[:2], bead.end[:2]
    length = float(np.linalg.norm(end - start))
    t = (end - start) / length
    n = np.array([-t[1], t[0]])
    rel = pts - start
    s = rel @ t
    x = rel @ n
    sel = np.flatnonzero((np.abs(x) < width / 2) & (s >= 0) & (s <= length))
    if len(sel) == 0:
        return
    flat = surface.ravel()
    h = flat[sel]
    p = profile(kind, x[sel], width, height)
    slices = np.minimum((s[sel] / cell_mm).astype(np.int64), int(length / cell_mm))
    n_slices = slices.max() + 1
    counts = np.bincount(slices, minlength=n_slices)
    # A slice one cell long receives area * cell_mm of material when the bead covers it whole;
    # a slice cut by the bead's end receives its share (sum of cell heights, mm).
    target = (area / width) * counts
    b_lo = np.full(n_slices, np.inf)
    np.minimum.at(b_lo, slices, h - p)
    b_hi = np.full(n_slices, -np.inf)
    np.maximum.at(b_hi, slices, h)
    b_hi = b_hi + area / (width * 0.25) + height
    b_lo[~np.isfinite(b_lo)] = 0.0
    b_hi[~np.isfinite(b_hi)] = 0.0
    for _ in range(40):
        b = (b_lo + b_hi) / 2
        filled = np.bincount(slices, weights=np.clip(b[slices] + p - h, 0, None), minlength=n_slices)
        low = filled < target
        b_lo = np.where(low, b, b_lo)
        b_hi = np.where(low, b_hi, b)
    b = (b_lo + b_hi) / 2
    flat[sel] = np.maximum(h, b[slices] + p)
