"""Bead models and the deposition prediction.

In: a bead cross-section model (profile, width w, height h), planned bead centre lines (part
frame u, v, w mm) and the scanned surface of a defect. Out: closed-form bead figures (area,
flat-top spacing, overlap ripple) and a :class:`Prediction` of the repaired surface, from which
flatness, underfill and overbuild follow.

Cross-sections y(x) of a bead of width w and height h, x the lateral offset from the centre line
(REFERENCE.md, "Beads"): parabola h(1 − 4x²/w²), cosine h·cos(πx/w), circular arc of radius
R = (w²/4 + h²)/(2h), Gaussian h·exp(−x²/2σ²) with w = 4σ (its tails run past w/2; its area
hσ√(2π) is that of the whole curve).

Deposition model (the molten pool): a bead lays A mm² of metal per mm of travel. Behind the arc
lies a pool ``pool_length`` long; its liquid surface is one level b along the pool, shaped across
it by the profile: the surface is max(H, b + y(x)) over the pool's cells, H the solid surface
below, with b such that the liquid holds exactly the metal delivered and not yet frozen. As the
arc moves on, the pool's tail freezes at the level it has. So metal fills what lies below (a
bead next to a wall or in a valley runs into the low side), volume is conserved exactly, and a
bead ending at a wall ramp levels out along its last pool length instead of piling up.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import RegularGridInterpolator

PROFILES = ("parabola", "cosine", "circular_arc", "gaussian")


# --------------------------------------------------------------------------- cross-sections

def profile(kind: str, x: np.ndarray, width: float, height: float) -> np.ndarray:
    """Bead height (mm) at lateral offsets ``x`` (mm) from the centre line; 0 outside its
    support (|x| ≤ w/2; |x| ≤ w = 4σ for the Gaussian)."""
    x = np.asarray(x, float)
    if kind == "parabola":
        y = height * (1.0 - 4.0 * x * x / (width * width))
    elif kind == "cosine":
        y = height * np.cos(np.pi * np.clip(x / width, -0.5, 0.5))
    elif kind == "circular_arc":
        r = arc_radius(width, height)
        y = np.sqrt(np.clip(r * r - x * x, 0, None)) - (r - height)
    elif kind == "gaussian":
        sigma = width / 4.0
        y = height * np.exp(-x * x / (2 * sigma * sigma))
    else:
        raise ValueError(f"unknown bead profile {kind!r} (known: {', '.join(PROFILES)})")
    return np.where(np.abs(x) <= support_half_width(kind, width), np.clip(y, 0, None), 0.0)


def support_half_width(kind: str, width: float) -> float:
    """Half the lateral extent (mm) over which the profile is non-zero (Gaussian: 4σ = w)."""
    return width if kind == "gaussian" else width / 2.0


def arc_radius(width: float, height: float) -> float:
    """Radius (mm) of the circular arc through the bead's toes and crown."""
    return (width * width / 4.0 + height * height) / (2.0 * height)


def bead_area(kind: str, width: float, height: float) -> float:
    """Cross-section area (mm²) in closed form (REFERENCE.md table)."""
    if kind == "parabola":
        return 2.0 * width * height / 3.0
    if kind == "cosine":
        return 2.0 * width * height / math.pi
    if kind == "circular_arc":
        r = arc_radius(width, height)
        # circular segment of chord w and sagitta h; acos covers arcs beyond a half circle too
        return r * r * math.acos((r - height) / r) - (r - height) * (width / 2.0)
    if kind == "gaussian":
        return height * (width / 4.0) * math.sqrt(2.0 * math.pi)
    raise ValueError(f"unknown bead profile {kind!r} (known: {', '.join(PROFILES)})")


def bead_height_for_area(kind: str, width: float, area: float) -> float:
    """The bead height (mm) whose profile of ``width`` has cross-section ``area`` (mm²)."""
    if kind in ("parabola", "cosine", "gaussian"):
        return area / bead_area(kind, width, 1.0)           # linear in h
    lo, hi = 1e-9, max(area / width * 4.0, width)           # the arc's area grows with h
    for _ in range(100):
        mid = (lo + hi) / 2.0
        lo, hi = (mid, hi) if bead_area(kind, width, mid) < area else (lo, mid)
    return (lo + hi) / 2.0


@dataclass(frozen=True)
class BeadShape:
    """One bead's cross-section: ``kind`` of profile, ``width_mm`` w, ``height_mm`` h."""

    kind: str
    width_mm: float
    height_mm: float

    @classmethod
    def from_area(cls, kind: str, width_mm: float, area_mm2: float) -> "BeadShape":
        """The bead of given width that carries ``area_mm2`` per mm of travel."""
        return cls(kind, width_mm, bead_height_for_area(kind, width_mm, area_mm2))

    @property
    def area_mm2(self) -> float:
        return bead_area(self.kind, self.width_mm, self.height_mm)

    @property
    def half_support_mm(self) -> float:
        return support_half_width(self.kind, self.width_mm)

    @property
    def flat_top_spacing_mm(self) -> float:
        """Flat-top overlap model (FOM): the spacing d = A/h at which the overlap of two beads
        fills the valley between them up to the crown."""
        return self.area_mm2 / self.height_mm

    def y(self, x) -> np.ndarray:
        return profile(self.kind, x, self.width_mm, self.height_mm)

    def scaled_area(self, factor: float) -> "BeadShape":
        """The same bead at ``factor`` times the deposit per mm (faster or slower travel): the
        width is kept, the height scales."""
        return BeadShape(self.kind, self.width_mm, self.height_mm * factor) if self.kind != "circular_arc" \
            else BeadShape.from_area(self.kind, self.width_mm, self.area_mm2 * factor)


# ---------------------------------------------------------------------- process <-> bead

def wire_bead_area(wire_diameter_mm: float, wire_feed_speed: float, travel_speed: float,
                   deposition_efficiency: float = 1.0) -> float:
    """Metal laid per mm of travel (mm²): η_dep · (π d²/4) · WFS / TS (any one speed unit)."""
    return deposition_efficiency * math.pi * wire_diameter_mm ** 2 / 4.0 * wire_feed_speed / travel_speed


def bead_width_from_overlap(centre_spacing_mm: float, overlap_ratio: float) -> float:
    """w = L / (1 − η), from the overlap ratio η = (w − L)/w."""
    return centre_spacing_mm / (1.0 - overlap_ratio)


def spacing_from_overlap(bead_width_mm: float, overlap_ratio: float) -> float:
    """L = w (1 − η)."""
    return bead_width_mm * (1.0 - overlap_ratio)


def overlap_ratio(bead_width_mm: float, centre_spacing_mm: float) -> float:
    """η = (w − L)/w."""
    return (bead_width_mm - centre_spacing_mm) / bead_width_mm


def layer_height(area_mm2: float, centre_spacing_mm: float) -> float:
    """Height (mm) of a flat layer of beads of ``area_mm2`` laid ``centre_spacing_mm`` apart."""
    return area_mm2 / centre_spacing_mm


def process_bead(process) -> BeadShape:
    """The process's bead. Width, in order of preference: a measured single bead
    (``measured_bead_width_mm``), else w = L/(1 − η). Area: a measured bead's (width and height
    through its profile), else the wire's deposit when ``deposition_efficiency`` is given, else
    A = L·h, the area that builds Table 1's flat layer."""
    kind = process.bead_profile
    w_meas = getattr(process, "measured_bead_width_mm", 0.0)
    h_meas = getattr(process, "measured_bead_height_mm", 0.0)
    if w_meas > 0 and h_meas > 0:
        return BeadShape(kind, w_meas, h_meas)
    width = w_meas if w_meas > 0 else bead_width_from_overlap(process.centre_spacing_mm, process.overlap_ratio)
    eff = getattr(process, "deposition_efficiency", 0.0)
    if eff > 0:
        area = wire_bead_area(process.wire_diameter_mm, process.wire_feed_speed_m_min,
                              process.travel_speed_m_min, eff)
    else:
        area = process.centre_spacing_mm * process.layer_height_mm
    return BeadShape.from_area(kind, width, area)


def pool_length(process, bead: BeadShape) -> float:
    """Length (mm) of the liquid pool behind the arc: the process's ``pool_length_mm``, else one
    bead width (a round pool)."""
    value = getattr(process, "pool_length_mm", 0.0)
    return value if value > 0 else bead.width_mm


# -------------------------------------------------------------------- overlap of N beads

def superpose(bead: BeadShape, centre_spacing_mm: float, count: int, x: np.ndarray) -> np.ndarray:
    """Additive superposition (each bead's area kept, no flow) of ``count`` equal beads whose
    centres sit at 0, L, 2L, ...: the height (mm) at lateral positions ``x`` (mm)."""
    centres = np.arange(count) * centre_spacing_mm
    return bead.y(np.asarray(x, float)[..., None] - centres).sum(axis=-1)


def ripple(bead: BeadShape, centre_spacing_mm: float, samples: int = 4000) -> tuple[float, float]:
    """Peak-to-valley and mean height (mm) of the additive superposition of many equal beads
    ``centre_spacing_mm`` apart, over one period away from the row's ends. The mean is A/L."""
    reach = int(math.ceil(bead.half_support_mm / centre_spacing_mm))
    count = 2 * reach + 1
    x = reach * centre_spacing_mm + np.arange(samples) * (centre_spacing_mm / samples)
    z = superpose(bead, centre_spacing_mm, count + 1, x)
    return float(z.max() - z.min()), float(z.mean())


def envelope_valley_depth(bead: BeadShape, centre_spacing_mm: float) -> float:
    """Depth (mm) of the valley between two beads L apart when their profiles do not add but
    the higher one wins (no redistribution): h − y(L/2)."""
    return float(bead.height_mm - bead.y(centre_spacing_mm / 2.0))


# ----------------------------------------------------------------- surface and deposition

@dataclass(frozen=True, eq=False)
class SurfaceGrid:
    """A defect's surface as a fine height field in the part frame: cell centres ``u`` (nx,) and
    ``v`` (ny,) mm; ``scanned`` (ny, nx) mm, 0 = nominal, negative = material missing, NaN where
    there is no part (past a plate edge: no metal can stay there); ``inside`` (ny, nx) the
    defect's footprint (cells whose centre lies in one of the defect's map cells deeper than the
    detection threshold)."""

    u: np.ndarray
    v: np.ndarray
    scanned: np.ndarray
    inside: np.ndarray
    cell_mm: float

    @property
    def points(self) -> np.ndarray:
        """(ny*nx, 2) u, v of every cell centre, row-major like ``scanned.ravel()``."""
        uu, vv = np.meshgrid(self.u, self.v)
        return np.column_stack([uu.ravel(), vv.ravel()])


def surface_grid(dmap, defect, margin_mm: float, cell_mm: float = 0.2) -> SurfaceGrid:
    """The scanned surface of ``defect`` resampled (bilinear) on a ``cell_mm`` grid that covers
    its map region widened by ``margin_mm`` (beads reach past the defect's edge). Cells that fall
    in no scanned map cell (off the part, outside the map) are NaN."""
    uv_cells = dmap.cell_centres(defect.rows, defect.cols)
    lo = uv_cells.min(axis=0) - dmap.cell_mm / 2 - margin_mm
    hi = uv_cells.max(axis=0) + dmap.cell_mm / 2 + margin_mm
    u = np.arange(lo[0], hi[0], cell_mm) + cell_mm / 2
    v = np.arange(lo[1], hi[1], cell_mm) + cell_mm / 2
    grid_u = dmap.u0 + (np.arange(dmap.shape[1]) + 0.5) * dmap.cell_mm
    grid_v = dmap.v0 + (np.arange(dmap.shape[0]) + 0.5) * dmap.cell_mm
    field = np.nan_to_num(dmap.deviation, nan=0.0)
    # Bilinear over the known cells only: unknown neighbours neither pull the edge down to 0
    # nor spread NaN; a cell is part of the part if its own map cell was scanned.
    known = np.isfinite(dmap.deviation)
    interp = lambda f: RegularGridInterpolator((grid_v, grid_u), f, bounds_error=False, fill_value=None)
    vv, uu = np.meshgrid(v, u, indexing="ij")
    query = np.column_stack([vv.ravel(), uu.ravel()])
    weight = interp(known.astype(float))(query).reshape(vv.shape)
    summed = interp(np.where(known, dmap.deviation, 0.0))(query).reshape(vv.shape)
    ci = np.floor((uu - dmap.u0) / dmap.cell_mm).astype(int)
    ri = np.floor((vv - dmap.v0) / dmap.cell_mm).astype(int)
    valid = (ri >= 0) & (ri < dmap.shape[0]) & (ci >= 0) & (ci < dmap.shape[1])
    on_part = np.zeros(uu.shape, bool)
    on_part[valid] = known[ri[valid], ci[valid]]
    with np.errstate(invalid="ignore", divide="ignore"):
        scanned = np.where(on_part & (weight > 1e-9), summed / weight, np.nan)
    core = np.zeros(dmap.shape, bool)
    core[defect.rows[defect.core], defect.cols[defect.core]] = True
    inside = np.zeros(uu.shape, bool)
    inside[valid] = core[ri[valid], ci[valid]]
    return SurfaceGrid(u=u, v=v, scanned=scanned, inside=inside, cell_mm=cell_mm)


def deposit(surface: np.ndarray, grid: SurfaceGrid, start, end, bead: BeadShape, pool_length_mm: float,
            step_mm: float | None = None) -> float:
    """Lay one bead from ``start`` to ``end`` (part-frame u, v; mm) onto ``surface`` (a height
    field on ``grid``, changed in place) with the pool model of the module docstring. Returns the
    volume laid (mm³): A times the length."""
    start, end = np.asarray(start, float)[:2], np.asarray(end, float)[:2]
    length = float(np.linalg.norm(end - start))
    cell = grid.cell_mm
    half = cell / 2.0
    t = (end - start) / length if length > 0 else np.array([1.0, 0.0])
    n = np.array([-t[1], t[0]])
    # Candidate cells: the bead's corridor, found through the grid's index ranges (no full scan).
    reach = bead.half_support_mm + half
    corners = np.array([start + n * reach, start - n * reach, end + n * reach, end - n * reach])
    j0, i0 = np.searchsorted(grid.u, corners.min(axis=0)[0] - half), np.searchsorted(grid.v, corners.min(axis=0)[1] - half)
    j1, i1 = np.searchsorted(grid.u, corners.max(axis=0)[0] + half), np.searchsorted(grid.v, corners.max(axis=0)[1] + half)
    if j1 <= j0 or i1 <= i0:
        return 0.0
    jj, ii = np.meshgrid(np.arange(j0, j1), np.arange(i0, i1))
    rel = np.column_stack([grid.u[jj.ravel()], grid.v[ii.ravel()]]) - start
    s, x = rel @ t, rel @ n
    keep = (np.abs(x) < bead.half_support_mm) & (s >= -half) & (s <= length + half)
    keep &= np.isfinite(surface.reshape(-1)[ii.ravel() * len(grid.u) + jj.ravel()])   # no metal off the part
    if not keep.any():
        return 0.0
    flat_index = (ii.ravel() * len(grid.u) + jj.ravel())[keep]
    s, x = s[keep], x[keep]
    order = np.argsort(s, kind="stable")
    flat_index, s, crown = flat_index[order], s[order], bead.y(x[order])
    flat = surface.reshape(-1)
    height = flat[flat_index].copy()
    area_cells = bead.area_mm2 / (cell * cell)      # cell-heights of metal per mm of travel
    step = step_mm or max(cell, min(1.0, pool_length_mm / 5))
    stops = np.linspace(0.0, length, max(1, int(math.ceil(length / step))) + 1)[1:] if length > 0 else np.array([0.0])
    fronts = np.searchsorted(s, stops + half, side="right")
    fronts[-1] = len(s)                             # the last pool takes the bead's end cells
    backs = np.searchsorted(s, stops - pool_length_mm, side="right")
    next_backs = np.minimum(np.r_[backs[1:], len(s)], fronts)
    delivered = area_cells * np.maximum(stops, half)
    frozen_end = 0                                  # cells [0, frozen_end) have frozen
    frozen_volume = 0.0                             # cell-heights frozen so far above the old surface
    old = height.copy()
    for front, back, next_back, metal in zip(fronts, backs, next_backs, delivered):
        back = min(max(back, frozen_end), front)
        if front == back:
            continue
        pool = slice(back, front)
        level = _fill_level(old[pool] - crown[pool], metal - frozen_volume)
        height[pool] = np.maximum(old[pool], level + crown[pool])
        if next_back > back:
            frozen_volume += float((height[back:next_back] - old[back:next_back]).sum())
            frozen_end = next_back
    flat[flat_index] = height
    return bead.area_mm2 * max(length, half)


def _fill_level(floor: np.ndarray, volume: float) -> float:
    """The level b at which Σ max(0, b − floor) equals ``volume`` (exact: piecewise linear)."""
    if volume <= 0:
        return float(floor.min()) if len(floor) else 0.0
    g = np.sort(floor)
    below = np.cumsum(g)
    filled_below = np.arange(1, len(g) + 1) * g - below          # volume when the level is g[j]
    j = int(np.searchsorted(filled_below, volume, side="left"))  # the level lies above g[j-1]
    return float((volume + below[j - 1]) / j)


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
        return flatness(self.u, self.v, self.predicted, self.inside)

    @property
    def min_overbuild_mm(self) -> float:
        return float(self.predicted[self.inside].min())

    @property
    def max_overbuild_mm(self) -> float:
        return float(self.predicted[self.inside].max())

    @property
    def underfill_area_mm2(self) -> float:
        return float(np.count_nonzero(self.predicted[self.inside] < 0.0) * self.cell_mm ** 2)

    @property
    def overbuild_range_mm(self) -> float:
        """max − min of the predicted surface over the footprint: its flatness measured from the
        nominal rather than from a best-fit plane, so a tilted repair counts."""
        return self.max_overbuild_mm - self.min_overbuild_mm

    @property
    def excess_mm3(self) -> float:
        """Metal laid beyond what was missing (the overbuild and what landed off the defect)."""
        return self.deposited_mm3 - self.missing_mm3


def flatness(u: np.ndarray, v: np.ndarray, heights: np.ndarray, inside: np.ndarray) -> float:
    """Peak-to-valley (mm) of ``heights`` over the cells ``inside``, from their best-fit plane."""
    uu, vv = np.meshgrid(u, v)
    a = np.column_stack([uu[inside], vv[inside], np.ones(int(inside.sum()))])
    z = heights[inside]
    if len(z) < 3:
        return float(np.ptp(z)) if len(z) else 0.0
    coef, *_ = np.linalg.lstsq(a, z, rcond=None)
    r = z - a @ coef
    return float(r.max() - r.min())


def lay_beads(surface: np.ndarray, grid: SurfaceGrid, beads, bead: BeadShape, pool_length_mm: float,
              run_on_mm: float = 0.0, run_off_mm: float = 0.0) -> float:
    """Lay ``beads`` (objects with ``start``/``end`` and optionally ``area_mm2``) in order onto
    ``surface``; the arc runs ``run_on_mm`` before each start and ``run_off_mm`` past each end.
    Returns the volume laid (mm³)."""
    laid = 0.0
    for b in beads:
        start, end = np.asarray(b.start, float)[:2], np.asarray(b.end, float)[:2]
        along = end - start
        norm = np.linalg.norm(along)
        if norm > 0 and (run_on_mm or run_off_mm):
            start, end = start - along / norm * run_on_mm, end + along / norm * run_off_mm
        area = getattr(b, "area_mm2", None)
        shape = bead if area is None else bead.scaled_area(area / bead.area_mm2)
        laid += deposit(surface, grid, start, end, shape, pool_length_mm)
    return laid


def predict_deposition(dmap, defect, beads, process, cell_mm: float = 0.2) -> Prediction:
    """Lay ``beads`` (in order) onto the scanned surface of ``defect`` (see the module
    docstring); the bead and pool come from ``process`` (:func:`process_bead`)."""
    bead = process_bead(process)
    grid = surface_grid(dmap, defect, bead.width_mm, cell_mm)
    surface = grid.scanned.copy()
    lay_beads(surface, grid, beads, bead, pool_length(process, bead),
              getattr(process, "run_on_mm", 0.0), getattr(process, "run_off_mm", 0.0))
    deposited = float(np.nansum(surface - grid.scanned) * cell_mm ** 2)
    missing = float(np.clip(-grid.scanned[grid.inside], 0, None).sum() * cell_mm ** 2)
    return Prediction(u=grid.u, v=grid.v, scanned=grid.scanned, predicted=surface, inside=grid.inside,
                      cell_mm=cell_mm, deposited_mm3=deposited, missing_mm3=missing)
