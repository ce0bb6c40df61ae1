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

A bead runs along a polyline (a straight bead is its two ends; a contour ring closes on itself):
each cell goes with the stretch of the line nearest it, at the distance along the line of its
nearest point there, and the pool moves along that distance.

How it is computed: what a bead reaches and when (:class:`BeadTrack`, :class:`PoolSchedule`)
depends on the grid only, so it is found once per bead and kept (:class:`TrackCache`); the pool's
levels at all the arc's stops solve one lower-triangular system of piecewise-linear volume
balances, which Newton's method ends exactly in a few steps (:meth:`BeadTrack.levels`) where
filling the pool stop after stop would sort it at every stop.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.interpolate import RegularGridInterpolator
from scipy.linalg.lapack import dtrtrs

PROFILES = ("parabola", "cosine", "circular_arc", "gaussian")


# --------------------------------------------------------------------------- cross-sections

def profile(kind: str, x: np.ndarray, width: float, height: float, within: bool = False) -> np.ndarray:
    """Bead height (mm) at lateral offsets ``x`` (mm) from the centre line; 0 outside its
    support (|x| ≤ w/2; |x| ≤ w = 4σ for the Gaussian). ``within``: every |x| is known to lie
    inside the support (the test is skipped)."""
    x = np.asarray(x, float)
    if kind == "parabola":
        y = height - (4.0 * height / (width * width)) * (x * x)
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
    if within:
        return np.maximum(y, 0.0)
    return np.where(np.abs(x) <= support_half_width(kind, width), np.maximum(y, 0.0), 0.0)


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
    def u0(self) -> float:
        """u (mm) of the grid's first cell edge (its cells cover [u0 + j·cell, u0 + (j+1)·cell))."""
        return float(self.u[0] - self.cell_mm / 2)

    @property
    def v0(self) -> float:
        return float(self.v[0] - self.cell_mm / 2)

    @cached_property
    def on_part(self) -> np.ndarray:
        """(ny, nx) bool: the cells on the part (``scanned`` is a number there)."""
        return np.isfinite(self.scanned)

    @cached_property
    def all_on_part(self) -> bool:
        return bool(self.on_part.all())

    @cached_property
    def inside_cells(self) -> np.ndarray:
        """Flat (row-major) indices of the footprint's cells."""
        return np.flatnonzero(self.inside)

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


def centre_line(bead) -> np.ndarray:
    """A bead's centre line as a (k, d) polyline (part frame, mm; d = 2 or 3 as its points are):
    its ``path`` when it has one, else the straight line ``start`` -> ``end``."""
    path = getattr(bead, "path", None)
    return np.asarray(path, float) if path is not None else np.array([bead.start, bead.end], float)


def extend_ends(points: np.ndarray, before_mm: float, after_mm: float) -> np.ndarray:
    """The polyline ``points`` (k, d) started ``before_mm`` earlier and ended ``after_mm`` later
    (the arc's run-on and run-off): straight on along its first and last segments, or, for a
    closed ring (its last point its first), on along the ring, so that its ends overlap.
    Repeated points are no segment; a polyline of one point stays as it is."""
    if not (before_mm or after_mm):
        return np.asarray(points, float)
    points = np.array(points, float)
    steps = np.diff(points, axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    moving = np.flatnonzero(lengths > 0)
    if not len(moving):
        return points
    if len(points) > 2 and np.array_equal(points[0], points[-1]):
        tail = _head(points[::-1], before_mm)[::-1]           # the ring's last stretch, then itself
        return np.vstack([tail[:-1], points, _head(points, after_mm)[1:]])
    first, last = moving[0], moving[-1]
    points[0] = points[0] - steps[first] / lengths[first] * before_mm
    points[-1] = points[-1] + steps[last] / lengths[last] * after_mm
    return points


def _head(points: np.ndarray, length_mm: float) -> np.ndarray:
    """The first ``length_mm`` of the polyline ``points`` (k, d) (all of it if it is shorter)."""
    lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
    along = np.concatenate(([0.0], np.cumsum(lengths)))
    if length_mm <= 0:
        return points[:1]
    if length_mm >= along[-1]:
        return points
    k = int(np.searchsorted(along, length_mm, side="right"))    # the cut lies in segment k - 1
    t = (length_mm - along[k - 1]) / lengths[k - 1]
    return np.vstack([points[:k], points[k - 1] + t * (points[k] - points[k - 1])])


def path_length(points: np.ndarray) -> float:
    """Length (mm) of the polyline ``points`` (k, d)."""
    return float(np.linalg.norm(np.diff(np.asarray(points, float), axis=0), axis=1).sum())


@dataclass(frozen=True, eq=False)
class BeadTrack:
    """What the pool model needs of one bead on one :class:`SurfaceGrid`, whatever surface it is
    laid on: the cells it reaches and when its pool covers them.

    ``cells`` (n,): flat (row-major) indices of the on-part grid cells within the bead's support
    of its centre line, each with ``s`` (n,), the distance along the line of its nearest point
    on it (mm; up to half a cell past either end), and ``distance`` (n,) from that point (mm):
    its ``crown`` is the profile there. The arc stops every ``step_mm`` along the line
    (``length_mm`` long); the pools of those stops are :attr:`pools`."""

    cells: np.ndarray
    s: np.ndarray
    distance: np.ndarray
    length_mm: float
    bead: BeadShape
    pool_length_mm: float
    step_mm: float
    cell_mm: float
    last_laid: dict = field(default_factory=dict, repr=False)    # where :meth:`levels` starts again

    @cached_property
    def crown(self) -> np.ndarray:
        """(n,) mm: the bead's profile over each cell."""
        return profile(self.bead.kind, self.distance, self.bead.width_mm, self.bead.height_mm, within=True)

    @property
    def volume_mm3(self) -> float:
        """The metal the bead delivers (mm³): A times its length (half a cell at least)."""
        return self.bead.area_mm2 * max(self.length_mm, self.cell_mm / 2) if len(self.cells) else 0.0

    @cached_property
    def pools(self) -> "PoolSchedule":
        return PoolSchedule.of(self)

    def levels(self, floor: np.ndarray) -> np.ndarray:
        """The pool's level b_i at every stop (mm; the liquid's surface is b_i + crown) over
        ``floor`` (n,) mm: the surface under the cells less their crown.

        Stop i's pool holds what was delivered and has not frozen:
        Φ_i(b_i) + Σ_{j<i} G_j(b_j) = metal_i, with Φ_i(b) = Σ max(0, b − floor) over its pool
        and G_j the same sum over what froze at stop j. Each term is piecewise linear and convex
        and the system is lower triangular, so Newton's method over all stops at once (from
        every cell wet) ends after a few steps, when no cell turned wet or dry on the last one:
        the levels are then exact. The sums come from the floors sorted within each chunk (one
        sort for the bead, on keys chunk × width + floor, exact to ~1e-11 mm): a step costs a
        search per (stop, chunk), not a pass over the pool's cells.

        A track laid again (on a surface a little changed, as when a neighbouring pass moved)
        starts from its last order and levels: the sort has little left to do, and Newton's
        method a step or two."""
        p = self.pools
        m, n = p.stops, len(floor)
        floor_min, floor_max = float(floor.min()), float(floor.max())
        width = 2.0 ** math.ceil(math.log2(floor_max - floor_min + 1.0))
        key = p.chunk * width + floor             # by chunk, then by floor (width > the floors' span)
        last = self.last_laid
        if last:
            order = last["order"][np.argsort(key[last["order"]], kind="stable")]   # nearly sorted already
        else:
            order = np.argsort(key)
        key = np.append(key[order], np.inf)
        ordered = floor[order]
        cum = np.zeros(n + 1)
        np.cumsum(ordered, out=cum[1:])
        base = p.pair_chunk * width               # + a level (at most floor_max + 0.5): its key in the chunk
        cap = floor_max + 0.5
        cum_start = cum[p.chunk_start]
        lowest = None                 # each stop's lowest floor, found if a step goes below one
        pairs = len(p.pair_stop)
        terms = np.empty((2, pairs))                  # per pair: volume its wet cells hold, wet cells
        sums = np.zeros((2, pairs + 1))               # their running sums over the pairs
        if last:
            level = last["level"]
            at = level[p.pair_stop]
            wet_end = np.searchsorted(key, base + np.minimum(at, cap), "right")
        else:                                         # every cell wet, from level 0
            level, at, wet_end = np.zeros(m), np.zeros(pairs), p.chunk_end
        for _ in range(_NEWTON_STEPS):
            np.subtract(wet_end, p.chunk_start, out=terms[1])
            np.subtract(np.multiply(terms[1], at, out=terms[0]), cum[wet_end], out=terms[0])
            np.add(terms[0], cum_start, out=terms[0])
            np.cumsum(terms, axis=1, out=sums[:, 1:])
            ends = sums[:, p.ends]                 # at each stop's pairs' end, frozen end, first
            (held, wet_cells), (froze, freezing) = ends[:, :m] - ends[:, 2 * m:], ends[:, m:2 * m] - ends[:, 2 * m:]
            if not wet_cells.all():              # a level below all its pool's floors: raise it to the lowest
                if lowest is None:
                    lowest = np.minimum.reduceat(np.where(p.filled, ordered[np.minimum(p.chunk_start, n - 1)],
                                                          np.inf), p.first)
                level = np.maximum(level, lowest)
                at = level[p.pair_stop]
                wet_end = np.searchsorted(key, base + np.minimum(at, cap), "right")
                continue
            jacobian = p.below * freezing          # dG_j/db_j, j < i
            jacobian.flat[::m + 1] = wet_cells     # dΦ_i/db_i
            short = p.metal - held - np.cumsum(froze) + froze
            level = level + dtrtrs(jacobian.T, short, lower=0, trans=1)[0]
            at = level[p.pair_stop]
            taken_on, wet_end = wet_end, np.searchsorted(key, base + np.minimum(at, cap), "right")
            if np.array_equal(wet_end, taken_on):
                break                # no cell turned wet or dry: the linear model held all the way
        self.last_laid.update(order=order, level=level)
        return level


_NEWTON_STEPS = 100     # a guard: a handful are taken


@dataclass(frozen=True, eq=False)
class PoolSchedule:
    """When a :class:`BeadTrack`'s pool covers its cells. At stop i (every ``step_mm`` along the
    line) the pool covers the cells with s in (stop − pool length, stop + cell/2] (the last
    stop: all s past stop − pool length) and holds what was delivered so far, ``metal`` (m,)
    (mm³ per cell area, i.e. mm over one cell), less what froze. The bounds of those intervals
    cut the cells into chunks (``chunk`` (n,): each cell's); stop i's pool is
    chunks [pool_first_i, pool_end_i), of which [pool_first_i, freeze_end_i) freeze when the arc
    moves on. Only stops whose pool holds a cell are kept.

    The pools as (stop, chunk) pairs, stop after stop: ``pair_stop``, ``pair_chunk``; the
    chunk's cells lie in [``chunk_start``, ``chunk_end``) when sorted by chunk (``filled``: it
    has some); stop i's pairs are [first_i, end_i), the freezing ones [first_i, frozen_end_i)
    (``ends``: end, frozen_end and first end to end). ``below``: (m, m) ones under the
    diagonal. ``chunk_stop`` (chunks,): the stop each chunk freezes at (−1: no pool reaches it)."""

    chunk: np.ndarray
    metal: np.ndarray
    pair_stop: np.ndarray
    pair_chunk: np.ndarray
    chunk_start: np.ndarray
    chunk_end: np.ndarray
    filled: np.ndarray
    first: np.ndarray
    ends: np.ndarray
    below: np.ndarray
    chunk_stop: np.ndarray

    @property
    def stops(self) -> int:
        return len(self.metal)

    @classmethod
    def of(cls, track: BeadTrack) -> "PoolSchedule":
        half = track.cell_mm / 2.0
        length = track.length_mm
        count = max(1, int(math.ceil(length / track.step_mm)))
        stops = np.arange(1, count + 1) * (length / count)         # as np.linspace(0, length, ...)[1:]
        stops[-1] = length
        edges = np.empty(3 * count)                  # pool i: s in (lower_i, upper_i]; freezing up to freeze_i
        lower, upper, freeze = edges[:count], edges[count:2 * count], edges[2 * count:]
        np.subtract(stops, track.pool_length_mm, out=lower)
        np.add(stops, half, out=upper)
        upper[-1] = np.inf
        np.maximum(upper, lower, out=upper)
        freeze[:-1] = lower[1:]
        freeze[-1] = np.inf
        np.maximum(np.minimum(freeze, upper, out=freeze), lower, out=freeze)
        bounds = np.unique(edges)
        chunk = np.searchsorted(bounds, track.s, side="left")      # s in (bounds[k-1], bounds[k]]
        n_chunks = len(bounds) + 1
        starts = np.zeros(n_chunks + 1, np.int64)                 # cells before each chunk
        np.cumsum(np.bincount(chunk, minlength=n_chunks), out=starts[1:])
        pool_first, pool_end, freeze_end = (np.searchsorted(bounds, edges) + 1).reshape(3, count)
        active = starts[pool_end] > starts[pool_first]
        pool_first, pool_end, freeze_end = pool_first[active], pool_end[active], freeze_end[active]
        m = len(pool_first)
        sizes, freezing = pool_end - pool_first, freeze_end - pool_first
        first = np.zeros(m, np.int64)
        np.cumsum(sizes[:-1], out=first[1:])
        pair_chunk = _ranges(pool_first, sizes, first)
        chunk_stop = np.full(n_chunks, -1)
        chunk_stop[_ranges(pool_first, freezing)] = np.repeat(np.arange(m), freezing)
        chunk_start, chunk_end = starts[pair_chunk], starts[pair_chunk + 1]
        return cls(chunk=chunk, metal=(track.bead.area_mm2 / track.cell_mm ** 2) * np.maximum(stops[active], half),
                   pair_stop=np.repeat(np.arange(m), sizes), pair_chunk=pair_chunk.astype(float),
                   chunk_start=chunk_start, chunk_end=chunk_end, filled=chunk_end > chunk_start, first=first,
                   ends=np.concatenate((first + sizes, first + freezing, first)), below=np.tri(m, k=-1),
                   chunk_stop=chunk_stop)


def _ranges(firsts: np.ndarray, sizes: np.ndarray, offsets: np.ndarray | None = None) -> np.ndarray:
    """firsts[0], firsts[0] + 1, ... (sizes[0] of them), then the next range's, ...; ``offsets``:
    where each range starts in the result, when known."""
    if offsets is None:
        offsets = np.zeros(len(sizes), np.int64)
        np.cumsum(sizes[:-1], out=offsets[1:])
    return np.arange(int(sizes.sum())) - np.repeat(offsets - firsts, sizes)


def bead_track(grid: SurfaceGrid, path, bead: BeadShape, pool_length_mm: float,
               step_mm: float | None = None, band: "LineBand | None" = None) -> BeadTrack:
    """The :class:`BeadTrack` of a bead along ``path`` ((k, 2+) part-frame u, v mm: a polyline,
    a straight bead being its start and end) on ``grid``. ``step_mm``: how far the arc moves
    between two states of the pool (default a fifth of the pool, at most 1 mm, at least a
    cell). Cells off the part (NaN in ``grid.scanned``) are left out: no metal stays there.
    ``band``: a :class:`LineBand` of a straight bead's direction, to find its cells faster."""
    path = np.asarray(path, float)[:, :2]
    if band is not None:
        length = float(np.hypot(*(path[-1] - path[0])))
        cells, s, distance = band.corridor(path[0], path[-1], bead.half_support_mm, grid.cell_mm / 2)
    else:
        cells, s, distance, length = _corridor(grid, path, bead.half_support_mm)
    step = step_mm or max(grid.cell_mm, min(1.0, pool_length_mm / 5))
    return BeadTrack(cells, s, distance, length, bead, pool_length_mm, step, grid.cell_mm)


def _corridor(grid: SurfaceGrid, path: np.ndarray, half_width_mm: float):
    """The on-part cells within ``half_width_mm`` of the polyline ``path`` (k, 2) (past its two
    ends only up to half a cell, straight on), each with the distance along the path of its
    nearest point on it and its distance to that point (mm). Returns (flat cell indices, s,
    distance, path length)."""
    steps = np.diff(path, axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    moving = lengths > 0
    if not moving.any():                                # a point: a bead of no length, along u
        return _segment_cells(grid, path[0], np.array([1.0, 0.0]), 0.0, 0.0, half_width_mm, True, True) + (0.0,)
    vertices, steps, lengths = path[np.r_[True, moving]], steps[moving], lengths[moving]
    if len(lengths) == 1:
        return _segment_cells(grid, vertices[0], steps[0] / lengths[0], 0.0, float(lengths[0]),
                              half_width_mm, True, True) + (float(lengths[0]),)
    offsets = np.concatenate(([0.0], np.cumsum(lengths)))
    last = len(lengths) - 1
    # each cell goes with its nearest segment: keep, per grid cell, the nearest one's s so far
    nearest = np.full(grid.scanned.size, np.inf)
    s_of = np.empty(grid.scanned.size)
    for k in range(last + 1):
        flat, s, distance = _segment_cells(grid, vertices[k], steps[k] / lengths[k], offsets[k], offsets[k + 1],
                                           half_width_mm, k == 0, k == last)
        nearer = distance < nearest[flat]
        nearest[flat[nearer]], s_of[flat[nearer]] = distance[nearer], s[nearer]
    cells = np.flatnonzero(np.isfinite(nearest))
    return cells, s_of[cells], nearest[cells], float(offsets[-1])


def _segment_cells(grid: SurfaceGrid, origin: np.ndarray, along: np.ndarray, s0: float, s1: float,
                   half_width_mm: float, path_start: bool, path_end: bool):
    """The on-part cells of ``grid`` within ``half_width_mm`` of the segment from ``origin`` along
    the unit vector ``along``, which runs from s0 to s1 (mm) along its path, found through the
    grid's index ranges (no full scan); with their s and distance from the segment (mm). A path
    end reaches half a cell on, straight; at a bend the distance is from the vertex."""
    half = grid.cell_mm / 2.0
    length = s1 - s0
    lo = -half if path_start else -half_width_mm          # how far cells may lie before / after
    hi = length + (half if path_end else half_width_mm)
    (ou, ov), (au, av) = origin, along
    reach = half_width_mm + half
    corners_u = [ou + t * au - r * av for t in (lo, hi) for r in (reach, -reach)]
    corners_v = [ov + t * av + r * au for t in (lo, hi) for r in (reach, -reach)]
    j0, j1 = np.searchsorted(grid.u, (min(corners_u) - half, max(corners_u) + half))
    i0, i1 = np.searchsorted(grid.v, (min(corners_v) - half, max(corners_v) + half))
    if j1 <= j0 or i1 <= i0:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    du = grid.u[j0:j1] - ou
    dv = grid.v[i0:i1, None] - ov
    s = du * au + dv * av
    x = np.abs(dv * au - du * av)
    near = (x < half_width_mm) & (np.abs(s - (lo + hi) / 2) <= (hi - lo) / 2)
    if not grid.all_on_part:
        near &= grid.on_part[i0:i1, j0:j1]
    flat = (np.arange(i0 * len(grid.u), i1 * len(grid.u), len(grid.u))[:, None] + np.arange(j0, j1))[near]
    s, x = s[near], x[near]
    if path_start and path_end:                          # a straight bead: the line's own offsets
        return flat, s0 + s, x
    beyond = np.maximum(np.maximum(-s if not path_start else 0.0, s - length if not path_end else 0.0), 0.0)
    distance = np.hypot(beyond, x)                      # past a bend: from its vertex
    keep = distance < half_width_mm
    return flat[keep], s0 + np.clip(s[keep], lo if path_start else 0.0, hi if path_end else length), distance[keep]


@dataclass(frozen=True, eq=False)
class LineBand:
    """A grid's on-part cells in strips across one direction (``along``, a unit vector; part
    frame): the cells near any straight line in that direction are then a run of strips, found
    by two searches instead of a scan of the line's box. Within a strip the cells run along the
    line, so a bead's cells come out nearly in the order its pool passes them (what the pool's
    schedule is searched in). ``cells`` (k,): flat indices; ``s``, ``x`` (k,) mm: their place
    along and across, from the frame's origin; ``strip`` (k,): the strip of each (ascending, a
    strip being ``strip_mm`` wide across)."""

    along: np.ndarray
    cells: np.ndarray
    s: np.ndarray
    x: np.ndarray
    strip: np.ndarray
    strip_mm: float

    @classmethod
    def of(cls, grid: SurfaceGrid, along: np.ndarray) -> "LineBand":
        cells = np.flatnonzero(grid.on_part)
        points = grid.points[cells]
        x, s = points @ np.array([-along[1], along[0]]), points @ along
        strip_mm = grid.cell_mm
        strip = np.floor(x / strip_mm).astype(np.int64)
        order = np.lexsort((s, strip))
        return cls(along, cells[order], s[order], x[order], strip[order], strip_mm)

    def corridor(self, start: np.ndarray, end: np.ndarray, half_width_mm: float, half_cell_mm: float):
        """(cells, s, distance) of the straight bead ``start`` -> ``end`` (u, v mm, parallel to
        ``along``) as :func:`_corridor` gives them (in another order)."""
        length = float(np.hypot(*(end - start)))
        forward = float(np.dot(end - start, self.along)) >= 0.0
        s_start, x_start = float(start @ self.along), float(start[1] * self.along[0] - start[0] * self.along[1])
        i0 = np.searchsorted(self.strip, math.floor((x_start - half_width_mm) / self.strip_mm), "left")
        i1 = np.searchsorted(self.strip, math.floor((x_start + half_width_mm) / self.strip_mm), "right")
        s = self.s[i0:i1] - s_start if forward else s_start - self.s[i0:i1]
        x = np.abs(self.x[i0:i1] - x_start)
        keep = (s >= -half_cell_mm) & (s <= length + half_cell_mm) & (x < half_width_mm)
        return self.cells[i0:i1][keep], s[keep], x[keep]


class TrackCache:
    """The :class:`BeadTrack` of each bead laid on one grid, kept for when the same bead is laid
    again (a planner trying variants of a layer lays many beads many times): the ``size`` most
    recently used. Straight beads in a direction met before are traced through a
    :class:`LineBand` of that direction."""

    def __init__(self, grid: SurfaceGrid, size: int = 64):
        self.grid = grid
        self.size = size
        self._tracks: OrderedDict = OrderedDict()
        self._bands: dict = {}                 # direction -> LineBand, or a count of its beads

    def track(self, path: np.ndarray, bead: BeadShape, pool_length_mm: float) -> BeadTrack:
        path = np.ascontiguousarray(path, float)
        key = (path.shape, path.tobytes(), bead, pool_length_mm)
        found = self._tracks.get(key)
        if found is None:
            found = self._tracks[key] = bead_track(self.grid, path, bead, pool_length_mm, band=self._band(path))
            if len(self._tracks) > self.size:
                self._tracks.popitem(last=False)
        else:
            self._tracks.move_to_end(key)
        return found

    def _band(self, path: np.ndarray) -> LineBand | None:
        """The :class:`LineBand` of a straight ``path``'s direction, once a few beads ran that way."""
        step = path[-1] - path[0]
        length = float(np.hypot(*step))
        if len(path) != 2 or length == 0:
            return None
        along = step / length if (step[0], step[1]) > (0.0, 0.0) else -step / length
        direction = (round(float(along[0]), 12), round(float(along[1]), 12))
        band = self._bands.get(direction, 0)
        if isinstance(band, int):
            if band < 3:                       # not worth a band for a bead or two
                self._bands[direction] = band + 1
                return None
            band = self._bands[direction] = LineBand.of(self.grid, along)
        return band


def bead_paths(beads, bead: BeadShape, run_on_mm: float = 0.0, run_off_mm: float = 0.0) -> list:
    """(path, shape) of each of ``beads`` (objects with ``start``/``end``, optionally a polyline
    ``path`` and an ``area_mm2``; part-frame mm) as the arc runs it: its (k, 2) u, v centre line
    from ``run_on_mm`` before its start to ``run_off_mm`` past its end, and its cross-section
    (``bead``, or ``bead`` at the bead's own ``area_mm2``)."""
    found = []
    for b in beads:
        area = getattr(b, "area_mm2", None)
        found.append((extend_ends(centre_line(b)[:, :2], run_on_mm, run_off_mm),
                      bead if area is None else bead.scaled_area(area / bead.area_mm2)))
    return found


def bead_tracks(grid: SurfaceGrid, beads, bead: BeadShape, pool_length_mm: float, run_on_mm: float = 0.0,
                run_off_mm: float = 0.0, cache: TrackCache | None = None) -> list[BeadTrack]:
    """The :class:`BeadTrack` of each of ``beads`` (see :func:`bead_paths`) on ``grid``; from
    ``cache`` (of ``grid``) when given."""
    return [cache.track(path, shape, pool_length_mm) if cache is not None else
            bead_track(grid, path, shape, pool_length_mm)
            for path, shape in bead_paths(beads, bead, run_on_mm, run_off_mm)]


def reach_box(grid: SurfaceGrid, path: np.ndarray, bead: BeadShape) -> tuple[slice, slice]:
    """(rows, columns) of ``grid`` holding every cell a bead along ``path`` ((k, 2) u, v mm) may
    reach: a box a little wider than its track's."""
    margin = bead.half_support_mm + grid.cell_mm
    lo, hi = path.min(axis=0) - margin, path.max(axis=0) + margin
    (j0, j1), (i0, i1) = np.searchsorted(grid.u, (lo[0], hi[0])), np.searchsorted(grid.v, (lo[1], hi[1]))
    return slice(i0, i1), slice(j0, j1)


def lay_track(surface: np.ndarray, track: BeadTrack, journal: list | None = None) -> float:
    """Lay the bead of ``track`` onto ``surface`` (a C-contiguous height field on the track's
    grid, mm, NaN where the grid's is; changed in place) with the pool model of the module
    docstring. ``journal``: if given, (cells, their heights before) is appended to it, for
    :func:`unlay`. Returns the volume laid (mm³)."""
    if not surface.flags.c_contiguous:
        raise ValueError("the surface must be a C-contiguous array (it is changed in place)")
    flat = surface.reshape(-1)
    before = flat[track.cells]
    if journal is not None:
        journal.append((track.cells, before))
    pools = track.pools
    if pools.stops:
        level = track.levels(before - track.crown)
        # each cell freezes at its chunk's stop; a cell no pool reached keeps its height
        frozen_at = np.where(pools.chunk_stop >= 0, level[pools.chunk_stop], -np.inf)
        flat[track.cells] = np.maximum(before, frozen_at[pools.chunk] + track.crown)
    return track.volume_mm3


def unlay(surface: np.ndarray, journal: list) -> None:
    """Take ``surface`` back to before the beads whose entries ``journal`` holds (from
    :func:`lay_track`, in laying order)."""
    flat = surface.reshape(-1)
    for cells, before in reversed(journal):
        flat[cells] = before


def deposit(surface: np.ndarray, grid: SurfaceGrid, start, end, bead: BeadShape, pool_length_mm: float,
            step_mm: float | None = None) -> float:
    """Lay one straight bead from ``start`` to ``end`` (part-frame u, v; mm) onto ``surface`` (a
    height field on ``grid``, changed in place) with the pool model of the module docstring.
    Returns the volume laid (mm³): A times the length."""
    return deposit_along(surface, grid, np.array([np.asarray(start, float)[:2], np.asarray(end, float)[:2]]),
                         bead, pool_length_mm, step_mm)


def deposit_along(surface: np.ndarray, grid: SurfaceGrid, path, bead: BeadShape, pool_length_mm: float,
                  step_mm: float | None = None) -> float:
    """Lay one bead along the polyline ``path`` ((k, 2+) part-frame u, v; mm) onto ``surface`` (a
    height field on ``grid``, changed in place). Returns the volume laid (mm³)."""
    return lay_track(surface, bead_track(grid, path, bead, pool_length_mm, step_mm))


def lay_beads(surface: np.ndarray, grid: SurfaceGrid, beads, bead: BeadShape, pool_length_mm: float,
              run_on_mm: float = 0.0, run_off_mm: float = 0.0, tracks: TrackCache | None = None,
              journal: list | None = None) -> float:
    """Lay ``beads`` (see :func:`bead_tracks`) in order onto ``surface``; ``tracks``: a
    :class:`TrackCache` of ``grid`` to reuse; ``journal``: see :func:`lay_track`. Returns the
    volume laid (mm³)."""
    return sum(lay_track(surface, track, journal)
               for track in bead_tracks(grid, beads, bead, pool_length_mm, run_on_mm, run_off_mm, tracks))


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
    return FlatnessGauge(u, v, inside)(heights)


class FlatnessGauge:
    """The flatness of height fields over one footprint (``inside`` (ny, nx) of the cell centres
    ``u`` (nx,), ``v`` (ny,), mm): peak-to-valley (mm) from the best-fit plane, whose basis (an
    orthonormal one of the footprint's planes) is found once for all fields measured."""

    def __init__(self, u: np.ndarray, v: np.ndarray, inside: np.ndarray):
        self.inside = inside
        rows, cols = np.nonzero(inside)
        self.basis = None
        if len(rows) >= 3:
            uu, vv = u[cols], v[rows]
            design = np.column_stack([uu - uu.mean(), vv - vv.mean(), np.ones(len(rows))])
            left, singular, _ = np.linalg.svd(design, full_matrices=False)
            self.basis = left[:, singular > singular[0] * 1e-12]

    def __call__(self, heights: np.ndarray) -> float:
        z = heights[self.inside]
        if self.basis is None:
            return float(np.ptp(z)) if len(z) else 0.0
        residual = z - self.basis @ (self.basis.T @ z)
        return float(residual.max() - residual.min())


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
