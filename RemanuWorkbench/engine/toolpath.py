"""Passes inside each layer: layers -> beads (straight passes and contour rings) -> robot weld passes.

In: a defect's :class:`Layer` objects (bottom first; part frame u, v, w mm) and the process (bead
model, minimum bead length, run-on/off). Out: :class:`Bead` centre lines in the part frame, in
welding order (straight lines, or polylines for contour passes), and :class:`WeldPass` objects
(engine/program.py) with TCP poses in the program's base frame.

Planning is closed-loop over the deposition model of beads.py: the layers are planned bottom
first against the surface predicted after the layers below them (the scanned surface for the
first), so what one layer leaves over or short is made up by the next, and the last layer is
matched to what really remains. For a layer, the metal missing up to its top is split into
islands (connected parts, planned one after the other). The pass pattern (``PATTERNS``):

* ``zigzag`` / ``one_way``: raster passes along the raster direction, and
  - their count is the island's missing cross-section (mm² per mm of pass) over the bead area A,
  - their lateral places split that cross-section into equal shares, so a pass against a wall
    sits where its share of the corner lies (the outer passes may be pulled towards the walls:
    see ``edge_share``), and the spacing follows the missing cross-section (narrower where
    deeper),
  - each pass runs where its strip still misses at least half a bead's cross-section, so it ends
    at an end wall or where a rounded end tapers off, and is never shorter than the minimum
    length;
* ``contour``: closed rings along the island's outline, offset inward by the spacing
  L = A / (mean depth missing) from a first one ``edge_share``·L inside the outline, until
  nothing is left (:func:`contour_rings`);
* ``contour_raster``: one such ring against the walls, then raster passes over what lies more
  than half a spacing inside it.

An island too narrow for a ring gets raster passes.

A shallow, roundish defect that one layer of rings can fill (:func:`level_rings_fit`) can also be
planned as *level rings* (:func:`plan_level_rings`): one layer of contour rings placed one by one
from the outline inward by the deposition model, their spacing following what is missing under
them (closer where deeper), so a cap is not stepped in layers; :func:`job.plan_defect_beads` (the
default ``zigzag``) and :func:`tune` keep them when they predict flatter.

Variants of each layer (:class:`RasterChoice`: a pass fewer or more, outer passes pulled to the
walls, the passes shifted across by part of a spacing, and in the wider search for a flatness
target, for the last two layers, passes added until no two neighbours are farther apart than
Ding's critical spacing, :data:`CRITICAL_SPACING_SHARE`) are laid on the predicted surface; an intermediate layer keeps
the one whose top is closest to its target. The last layer covers the
whole footprint (its passes run wherever anything is missing) and is chosen for no underfill
first, then the least unevenness (flatness and spread from the nominal together, so that a
surface tilted against the nominal is not preferred), then the least metal; the best few
variants of the layer below it (in the wider search also the best of each kind not among them:
capped spacing, lowered top) are each followed through it (``lookahead``), and its straight
passes are finally moved across one at a time while that helps (:meth:`_LayerPlanner.refine`).
:func:`tune` searches the layer count (hence the spacing) and travel speed within a process window
for a flatness target, each setting planned with a wider search of the last layer (``wide``); when
none meets it, its reason says where the flattest plan's surface peaks and dips
(:func:`flatness_limit`).

What makes this affordable (every variant is laid with the pool model): a bead's track on the
grid is traced once and reused whenever the same pass is laid again; a refinement move re-lays
only the passes from the first one it moves (the surface is taken back to before it); and a
variant of the last layer is given up as soon as more of the footprint is left below the nominal,
with no pass still to come over it, than the best variant so far leaves.

Layers run along the defect's long axis (or ``angle_deg``), zigzag or one way; between layers
(``ALTERNATIONS``) each layer is started from the other side (``reverse``), also turned 90°
(``cross``), or started from the other side with its passes (or rings) shifted by half a spacing,
its crests over the valleys of the layer below (``offset``). Islands are welded nearest first to
keep air moves short.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import shapely
from scipy import ndimage
from shapely import contains_xy
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient
from shapely.ops import unary_union

from . import beads as bead_model
from .errors import RemanuError
from .frames import Frame
from .layers import cells_to_region
from .program import WeldPass

RASTER_PATTERNS = ("zigzag", "one_way")
PATTERNS = RASTER_PATTERNS + ("contour", "contour_raster")
ALTERNATIONS = ("reverse", "cross", "none", "offset")


@dataclass(frozen=True, eq=False)
class Bead:
    """A bead centre line in the part frame: from ``start`` to ``end`` (u, v, w) mm, straight, or
    along ``path`` ((k, 3) u, v, w mm, a polyline from ``start`` to ``end``; a closed ring ends
    where it starts). ``area_mm2``: metal per mm of travel when it differs from the process's
    bead (the travel speed is scaled to lay it), else None."""

    layer: int
    defect: int
    index: int          # 1-based within its layer
    start: np.ndarray
    end: np.ndarray
    area_mm2: float | None = None
    path: np.ndarray | None = None

    @property
    def points(self) -> np.ndarray:
        """(k, 3) u, v, w mm: the centre line as a polyline (two points for a straight bead)."""
        return bead_model.centre_line(self)

    @property
    def length_mm(self) -> float:
        return bead_model.path_length(self.points)

    @property
    def direction(self) -> np.ndarray:
        """The unit travel direction at the start (part frame)."""
        steps = np.diff(self.points, axis=0)
        lengths = np.linalg.norm(steps, axis=1)
        first = int(np.argmax(lengths > 0))
        return steps[first] / lengths[first]

    @property
    def closed(self) -> bool:
        """A ring: a polyline that ends where it starts."""
        return self.path is not None and len(self.path) > 2 and bool(np.allclose(self.path[0], self.path[-1]))


def principal_angle(grid) -> float:
    """Angle (deg, from part u, in [0, 180)) of the long axis of a defect's footprint: the
    principal axis of its cells weighted by their depth."""
    uu, vv = np.meshgrid(grid.u, grid.v)
    weight = np.clip(-grid.scanned[grid.inside], 1e-6, None)
    uv = np.column_stack([uu[grid.inside], vv[grid.inside]])
    centred = uv - np.average(uv, axis=0, weights=weight)
    cov = (centred * weight[:, None]).T @ centred
    _, vectors = np.linalg.eigh(cov)
    major = vectors[:, -1]
    return math.degrees(math.atan2(major[1], major[0])) % 180.0


# ------------------------------------------------------------------------ the layer surface

def layer_surface(layers, margin_mm: float, cell_mm: float = 0.2) -> bead_model.SurfaceGrid:
    """The surface the layers were sliced from, on the deposition model's grid: the scanned
    surface when the layers carry their map and defect (the same grid the prediction uses),
    else the terraced floor the layers describe (each point at the base of the lowest layer
    whose region holds it, 0 outside them)."""
    first = layers[0]
    if first.dmap is not None and first.source is not None:
        return bead_model.surface_grid(first.dmap, first.source, margin_mm, cell_mm)
    footprint = unary_union([layer.region for layer in layers])
    lo_u, lo_v, hi_u, hi_v = footprint.bounds
    u = np.arange(lo_u - margin_mm, hi_u + margin_mm, cell_mm) + cell_mm / 2
    v = np.arange(lo_v - margin_mm, hi_v + margin_mm, cell_mm) + cell_mm / 2
    uu, vv = np.meshgrid(u, v)
    floor = np.zeros(uu.shape)
    for layer in layers:
        floor = np.where(contains_xy(layer.region, uu, vv), np.minimum(floor, layer.base_mm), floor)
    return bead_model.SurfaceGrid(u=u, v=v, scanned=floor, inside=contains_xy(footprint, uu, vv), cell_mm=cell_mm)


@dataclass(frozen=True, eq=False)
class _PassFrame:
    """Grid cell centres in the raster frame: ``s`` along the passes, ``x`` across (mm), about
    ``origin`` (u, v) with pass direction ``along`` and ``across`` = along turned +90°."""

    origin: np.ndarray
    along: np.ndarray
    across: np.ndarray
    s: np.ndarray
    x: np.ndarray

    @classmethod
    def of(cls, grid, origin, angle_deg: float) -> "_PassFrame":
        theta = math.radians(angle_deg)
        along = np.array([math.cos(theta), math.sin(theta)])
        across = np.array([-along[1], along[0]])
        rel = grid.points - origin
        return cls(np.asarray(origin, float), along, across, rel @ along, rel @ across)

    def to_uv(self, s, x) -> np.ndarray:
        return self.origin + np.outer(s, self.along) + np.outer(x, self.across)

    def to_sx(self, uv) -> np.ndarray:
        """(..., 2) raster-frame s, x (mm) of part-frame points ``uv`` (..., 2)."""
        rel = np.asarray(uv, float) - self.origin
        return np.stack([rel @ self.along, rel @ self.across], axis=-1)


# ------------------------------------------------------------------------ one layer's passes

@dataclass(frozen=True)
class RasterChoice:
    """A variant of a layer's passes: ``extra_passes`` added to the matched count (−1, 0, +1),
    ``edge_share`` the share of a pass's cross-section left outside the outer passes (0.5 puts
    each pass in the middle of its share; less pulls the outer passes towards the walls);
    ``end_share`` the share of a bead's cross-section its strip must still miss for the pass to
    run there (0.5 ends it where half a bead would fill what is left; 0 runs it over the whole
    strip, as the last layer must to leave nothing below the nominal); ``phase`` shifts every
    pass across by that share of a pass's cross-section (to set a layer's crests over the valleys
    of the one below); ``widen`` scales the passes' spread about the island's middle (above 1
    the outer passes reach past the last missing metal, so their flanks, not their toes, meet the
    defect's rim); ``target_offset_mm`` moves the layer's top (below the slice's top when
    negative: leaves room for a denser last layer).

    Contour rings read the same knobs: the first ring lies (edge_share + phase)·L / widen inside
    the outline and the spacing L is scaled by K / (K + extra_passes), K the rings that fit."""

    extra_passes: int = 0
    edge_share: float = 0.5
    end_share: float = 0.5
    phase: float = 0.0
    widen: float = 1.0
    target_offset_mm: float = 0.0
    max_spacing_share: float = 0.0      # > 0: passes added until no neighbours are farther apart
                                        # than this share of the bead width (0: no cap)


def _runs(mask: np.ndarray, max_gap: int) -> list[tuple[int, int]]:
    """(first, last + 1) of the runs of True in ``mask``, runs less than ``max_gap`` apart merged."""
    edges = np.diff(np.r_[0, mask.astype(np.int8), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    runs: list[tuple[int, int]] = []
    for a, b in zip(starts, ends):
        if runs and a - runs[-1][1] < max_gap:
            runs[-1] = (runs[-1][0], b)
        else:
            runs.append((a, b))
    return runs


def raster_island(s, x, missing, cell_mm: float, bead: bead_model.BeadShape, choice: RasterChoice,
                  min_length_mm: float, pool_length_mm: float) -> list[tuple[float, float, float]]:
    """Passes over one island, as (x, s_start, s_end) mm in the raster frame, ordered across.
    ``s``, ``x`` (k,) are the island's cells in the raster frame and ``missing`` (k,) the metal
    each misses up to the layer's top (mm). See the module docstring for the rules."""
    return IslandSection.of(s, x, missing, cell_mm).passes(bead, choice, min_length_mm, pool_length_mm)


@dataclass(frozen=True, eq=False)
class IslandSection:
    """An island's missing metal binned in the raster frame, what every variant of its raster
    reads: the cells sorted across (``x`` (k,) mm, ``s_bin`` their bin along, ``missing`` mm),
    the cross-section ``section`` (mm², per mm of pass) of each lateral bin, bins ``cell_mm``
    wide from ``x_lo`` across and from ``s_lo`` along (``n_s`` of them)."""

    x: np.ndarray
    s_bin: np.ndarray
    missing: np.ndarray
    section: np.ndarray
    x_lo: float
    s_lo: float
    n_s: int
    cell_mm: float

    @classmethod
    def of(cls, s, x, missing, cell_mm: float) -> "IslandSection":
        x_lo, s_lo = x.min() - cell_mm / 2, s.min() - cell_mm / 2
        order = np.argsort(x, kind="stable")
        x, s, missing = x[order], s[order], missing[order]
        xb = ((x - x_lo) / cell_mm).astype(np.int64)
        sb = ((s - s_lo) / cell_mm).astype(np.int64)
        n_x = int(xb[-1]) + 1
        volume = np.bincount(xb, weights=missing, minlength=n_x) * cell_mm ** 2
        firsts = np.flatnonzero(np.r_[True, xb[1:] != xb[:-1]])
        extent = np.ones(n_x)                    # the bin's run along the passes (mm)
        extent[xb[firsts]] = np.maximum.reduceat(s, firsts) - np.minimum.reduceat(s, firsts) + cell_mm
        return cls(x, sb, missing, volume / extent, x_lo, s_lo, int(sb.max()) + 1, cell_mm)

    def passes(self, bead: bead_model.BeadShape, choice: RasterChoice, min_length_mm: float,
               pool_length_mm: float) -> list[tuple[float, float, float]]:
        """The passes of raster variant ``choice`` (see :func:`raster_island`)."""
        area, cell = bead.area_mm2, self.cell_mm
        total = float(self.section.sum())
        count = max(1, int(round(total / area)) + choice.extra_passes)
        shares = np.r_[0.0, np.cumsum(self.section)] / total
        x_edges = self.x_lo + np.arange(len(self.section) + 1) * cell
        centres = self._centres(count, shares, x_edges, choice)
        if choice.max_spacing_share > 0:      # more passes until no neighbours are farther apart
            cap = choice.max_spacing_share * bead.width_mm
            limit = count + int(math.ceil((x_edges[-1] - x_edges[0]) / cap)) + 1
            while 1 < count < limit and np.diff(centres).max() > cap:
                count += 1
                centres = self._centres(count, shares, x_edges, choice)
        bounds = np.r_[x_edges[0], (centres[1:] + centres[:-1]) / 2, x_edges[-1] + cell]
        cuts = np.searchsorted(self.x, bounds)               # each strip's cells: a run across
        lo, hi = cuts[0], cuts[-1]
        strip = np.repeat(np.arange(count), np.diff(cuts))   # the strip of each cell in [lo, hi)
        per_mm = (np.bincount(strip * self.n_s + self.s_bin[lo:hi], weights=self.missing[lo:hi],
                              minlength=count * self.n_s) * cell).reshape(count, self.n_s)
        s_edges = self.s_lo + np.arange(self.n_s + 1) * cell
        max_gap = max(1, int(round(pool_length_mm / 2 / cell)))
        passes = []
        for centre, strip_per_mm, first_cell, end_cell in zip(centres, per_mm, cuts[:-1], cuts[1:]):
            if end_cell <= first_cell:
                continue
            threshold = choice.end_share and choice.end_share * min(
                area, _upper_quartile(strip_per_mm[strip_per_mm > 0]))
            for first, last in _runs(strip_per_mm > threshold, max_gap):
                a0, a1 = s_edges[first], s_edges[last]
                if a1 - a0 < min_length_mm:
                    mid = (a0 + a1) / 2
                    a0, a1 = mid - min_length_mm / 2, mid + min_length_mm / 2
                passes.append((float(centre), float(a0), float(a1)))
        return passes


    @staticmethod
    def _centres(count: int, shares: np.ndarray, x_edges: np.ndarray, choice: RasterChoice) -> np.ndarray:
        """Where ``count`` passes lie across (mm): at equal shares of the missing cross-section
        (``shares`` its cumulative share at ``x_edges``), the outer ones ``edge_share`` of a share
        from the ends, shifted by ``phase`` and spread by ``widen`` (:class:`RasterChoice`)."""
        a = choice.edge_share
        quantiles = np.array([0.5]) if count == 1 else (np.arange(count) + a) / (count - 1 + 2 * a)
        quantiles = np.clip(quantiles + choice.phase / count, 0.0, 1.0)
        centres = np.interp(quantiles, shares, x_edges)
        if count > 1 and choice.widen != 1.0:
            middle = np.interp(0.5, shares, x_edges)
            centres = middle + (centres - middle) * choice.widen
        return centres


def _upper_quartile(values: np.ndarray) -> float:
    """np.percentile(values, 75) (linear), from a partition rather than a sort."""
    position = 0.75 * (len(values) - 1)
    lo = int(position)
    hi = min(lo + 1, len(values) - 1)
    part = np.partition(values, (lo, hi))
    a, b, t = float(part[lo]), float(part[hi]), position - lo
    return a + (b - a) * t if t < 0.5 else b - (b - a) * (1 - t)


def order_passes(passes, reverse: bool, pattern: str) -> list[tuple[float, float, float]]:
    """Welding order of an island's passes (x, s_start, s_end): across the island from one side
    (the other when ``reverse``), every other pass run backwards for ``zigzag`` (the torch
    starts where the last one ended), all the same way for ``one_way``."""
    by_x = sorted(passes, key=lambda p: (p[0], p[1]), reverse=reverse)
    ordered, forward, last_x = [], True, None
    for x, a, b in by_x:
        if last_x is not None and x != last_x and pattern == "zigzag":
            forward = not forward
        last_x = x
        ordered.append((x, a, b) if forward else (x, b, a))
    return ordered


# ------------------------------------------------------------------------------ contour rings

def contour_rings(region, first_offset_mm: float, spacing_mm: float, count: int | None = None,
                  min_length_mm: float = 0.0, corner_radius_mm: float = 0.0) -> list[list[np.ndarray]]:
    """The centre lines of contour passes in ``region`` (a shapely (Multi)Polygon, part-frame
    u, v mm): its inward offsets at first_offset + k·spacing (mm), k = 0, 1, ... (``count`` of
    them, or until nothing is left), each with its corners rounded to at least
    ``corner_radius_mm`` (the offset opened by it). Per offset, the boundary rings of what is
    left, as closed (k, 2) polylines (first point repeated at the end): each part's outline
    counter-clockwise, then its holes clockwise; rings shorter than ``min_length_mm`` are left
    out."""
    rings = []
    k = 0
    r = corner_radius_mm
    while count is None or k < count:
        offset = first_offset_mm + k * spacing_mm
        inner = (region.buffer(-(offset + r), quad_segs=8).buffer(r, quad_segs=8) if r > 0
                 else region.buffer(-offset, quad_segs=4))
        if inner.is_empty:
            break
        found = []
        for part in getattr(inner, "geoms", [inner]):
            if not isinstance(part, Polygon) or part.is_empty:
                continue
            part = orient(part, sign=1.0)
            for line in [part.exterior, *part.interiors]:
                points = np.asarray(line.coords)[:, :2]
                if bead_model.path_length(points) >= min_length_mm:
                    found.append(points)
        rings.append(found)
        k += 1
    return rings


def _ring_from(ring: np.ndarray, near: np.ndarray, backwards: bool) -> np.ndarray:
    """The closed polyline ``ring`` (k, 2) started at its vertex nearest ``near`` (u, v) and run
    the other way round when ``backwards``."""
    open_ring = ring[:-1][::-1] if backwards else ring[:-1]
    first = int(np.argmin(np.linalg.norm(open_ring - near, axis=1)))
    open_ring = np.roll(open_ring, -first, axis=0)
    return np.vstack([open_ring, open_ring[:1]])


def _islands(missing: np.ndarray, cell_mm: float, min_volume_mm3: float) -> list[np.ndarray]:
    """Flat cell indices of each connected part (8-neighbourhood) of ``missing > 0``, the parts
    holding less than ``min_volume_mm3`` left out, largest first."""
    labels, count = ndimage.label(missing > 0, structure=np.ones((3, 3)))
    if count == 0:
        return []
    flat = labels.ravel()
    volume = np.bincount(flat, weights=missing.ravel(), minlength=count + 1) * cell_mm ** 2
    order = np.argsort(-volume[1:]) + 1
    by_label = np.argsort(flat, kind="stable")
    starts = np.searchsorted(flat[by_label], np.arange(count + 2))
    return [by_label[starts[k]:starts[k + 1]] for k in order if volume[k] >= min_volume_mm3]


@dataclass(frozen=True, eq=False)
class LayerNeed:
    """What a layer must add to reach its top: ``missing`` (ny*nx,) the metal (mm) short at each
    cell of the footprint (0 where less than the noise), and its ``islands``, the flat cell
    indices of each connected part, largest first (parts too small for a bead left out). What
    the variants of a layer read of an island (its section in a raster frame, its outline) is
    kept here once found."""

    missing: np.ndarray
    islands: list
    found: dict = field(default_factory=dict, repr=False)

    def section(self, cells: np.ndarray, frame: _PassFrame, cell_mm: float) -> IslandSection:
        """The :class:`IslandSection` of the island ``cells`` (one of ``islands``) in ``frame``."""
        key = ("section", id(cells), id(frame))
        if key not in self.found:
            self.found[key] = IslandSection.of(frame.s[cells], frame.x[cells], self.missing[cells], cell_mm)
        return self.found[key]

    def outline(self, cells: np.ndarray, grid, tolerance_mm: float) -> object:
        """The island ``cells`` as a polygon (part-frame u, v mm), to within ``tolerance_mm``
        (the steps of the grids it comes from smoothed out)."""
        key = ("outline", id(cells), tolerance_mm)
        if key not in self.found:
            rows, cols = np.divmod(cells, len(grid.u))
            self.found[key] = cells_to_region(grid, rows, cols).simplify(tolerance_mm)
        return self.found[key]


def layer_need(surface, grid, target_mm: float, bead, min_length_mm: float, noise_mm: float = 0.05) -> LayerNeed:
    """The :class:`LayerNeed` of raising ``surface`` to ``target_mm`` over the defect's footprint;
    cells short by less than ``noise_mm`` are not counted."""
    missing = np.where(grid.inside, target_mm - surface, 0.0)
    missing = np.where(missing > noise_mm, missing, 0.0)
    islands = _islands(missing, grid.cell_mm, min_volume_mm3=0.05 * bead.area_mm2 * min_length_mm)
    return LayerNeed(missing.ravel(), islands)


def plan_layer(surface, grid, frame: _PassFrame, target_mm: float, bead, choice: RasterChoice,
               min_length_mm: float, pool_length_mm: float, reverse: bool = False,
               pattern: str = "zigzag", noise_mm: float = 0.05, need: LayerNeed | None = None
               ) -> list[np.ndarray]:
    """Passes that raise ``surface`` to ``target_mm`` over the defect's footprint, as polylines
    ((k, 2) u, v mm; a straight pass is its start and end) in welding order. Cells short by less
    than ``noise_mm`` are not counted; ``need``: :func:`layer_need` of the same surface and
    target, when already known."""
    need = need or layer_need(surface, grid, target_mm, bead, min_length_mm, noise_mm)
    islands = list(need.islands)
    passes: list[np.ndarray] = []
    while islands:
        # the largest island first, then the one nearest to where the last pass ended
        here = frame.to_sx(passes[-1][-1]) if passes else None
        k = 0 if here is None else int(np.argmin([np.hypot(frame.s[c] - here[0], frame.x[c] - here[1]).min()
                                                   for c in islands]))
        cells = islands.pop(k)
        rings, raster_cells = [], cells
        if pattern in ("contour", "contour_raster"):
            rings, raster_cells = _island_rings(need, cells, grid, frame, bead, choice, min_length_mm, reverse,
                                                passes[-1][-1] if passes else None, pattern == "contour_raster")
        passes += rings
        if raster_cells is None or not len(raster_cells):
            continue
        section = need.section(cells, frame, grid.cell_mm) if raster_cells is cells else \
            IslandSection.of(frame.s[raster_cells], frame.x[raster_cells], need.missing[raster_cells], grid.cell_mm)
        raster = section.passes(bead, choice, min_length_mm, pool_length_mm)
        for x, a, b in order_passes(raster, reverse, pattern if pattern in RASTER_PATTERNS else "zigzag"):
            passes.append(frame.to_uv([a, b], [x, x]))
    return passes


def _island_rings(need: LayerNeed, cells, grid, frame: _PassFrame, bead, choice: RasterChoice,
                  min_length_mm: float, reverse: bool, torch, then_raster: bool):
    """The contour rings of one island (outside in, each started nearest the torch, counter-
    clockwise or, when ``reverse``, clockwise) and the island's cells left for raster passes:
    with ``then_raster`` one ring and the cells more than half a spacing inside it; else all the
    rings that fit and no cells (all of them when not even one ring fits)."""
    outline = need.outline(cells, grid, bead.width_mm / 10)      # the rings need no finer outline
    volume = float(need.missing[cells].sum()) * grid.cell_mm ** 2
    spacing = bead.area_mm2 * outline.area / volume             # rings that carry what is missing
    fitting = max(1, round(2 * outline.area / (outline.length * spacing)))
    if fitting + choice.extra_passes >= 1:
        spacing *= fitting / (fitting + choice.extra_passes)
    first = max((choice.edge_share + choice.phase) * spacing / choice.widen, grid.cell_mm)
    rings = []
    if torch is None:                            # start at the island's first corner in the raster
        torch = frame.to_uv([frame.s[cells].min()], [frame.x[cells].min()])[0]
    # all rings: corners no tighter than half a spacing (a ring turning tighter lays its metal twice
    # on the inside of the corner: on the demo's pocket 0.82 mm flat instead of 1.20); the one ring
    # of contour_raster follows the wall as it is
    corner = 0.0 if then_raster else spacing / 2
    for found in contour_rings(outline, first, spacing, 1 if then_raster else None, min_length_mm, corner):
        for ring in found:
            rings.append(_ring_from(ring, torch, reverse))
            torch = rings[-1][-1]
    if not rings:
        return [], cells
    if not then_raster:
        return rings, None
    inner = outline.buffer(-(first + spacing / 2))
    if inner.is_empty:
        return rings, None
    shapely.prepare(inner)
    rows, cols = np.divmod(cells, len(grid.u))
    return rings, cells[contains_xy(inner, grid.u[cols], grid.v[rows])]


def _layer_score(before, after, grid, target_mm: float, last: bool, gauge: bead_model.FlatnessGauge):
    """How well a laid layer did, smaller is better. The last layer: (underfilled cells, unevenness
    in 0.02 mm steps, metal laid to the mm³, the exact unevenness), the unevenness being the mean
    of the flatness (from the best-fit plane, as the paper measures it) and the spread max − min
    over the footprint (from the nominal: it also counts a tilt, as a staircase of passes riding
    up each other's flanks makes, which the flatness alone would forgive). The others:
    (0, RMS distance of the layer's new top from its target over where it added, metal). Steps
    and rounding keep equal plans equal: ties are not left to the last bits of a sum."""
    inside = grid.inside
    added = after - before
    metal = round(float(np.sum(added) if grid.all_on_part else np.nansum(added)) * grid.cell_mm ** 2)
    if last:
        top = after[inside]
        uneven = (gauge(after) + float(np.ptp(top))) / 2
        return (int(np.count_nonzero(top < 0.0)), round(uneven / 0.02), metal, round(uneven, 9))
    region = inside & (before < target_mm)
    dev = after[region] - target_mm
    return (0, round(float(np.sqrt(np.mean(dev * dev))), 9) if dev.size else 0.0, metal)


#: Ding et al.'s critical centre spacing of overlapping beads (tangent overlap model), as a share
#: of the bead width (REFERENCE.md, "Beads"): passes farther apart leave a valley between them
#: that the pool does not fill (ripple of the demo's bead: 0.21 mm at 0.738 w, 0.35 mm at 0.81 w,
#: 0.93 mm at 1.0 w). The variant :attr:`RasterChoice.max_spacing_share` caps the spacing at it.
CRITICAL_SPACING_SHARE = 0.738


#: The wider search of :func:`plan_beads` (``wide``, for a flatness target): the last layer also
#: with up to this many passes more than its cross-section holds (denser passes over a thin last
#: layer: less ripple for more overbuild), and at least this many variants of the layer below
#: followed through it. With it `--flatness-target 0.3` on benches/bench_defect_kinds.py's 4 mm
#: pit gives 0.38 mm instead of 0.44, on the 1.2 mm shallow wear 0.63 instead of 0.80.
WIDE_EXTRA_PASSES = 4
WIDE_LOOKAHEAD = 6


#: How many of the last layer's variants, found best over the first variant of the layer below,
#: are tried again over each other one followed through it (``lookahead``): their surfaces are
#: alike, so the same few variants win (a dozen keeps every result of the full search on the
#: paper's grooves, exact and scanned, at a third of its cost).
LOOKAHEAD_SHORTLIST = 12


def plan_beads(layers, process, pattern: str = "zigzag", angle_deg: float | None = None,
               alternate: str = "reverse", choices=None, cell_mm: float = 0.2,
               lookahead: int = 3, wide: bool = False) -> list[Bead]:
    """Beads for one defect's layers, bottom layer first, planned closed-loop (module docstring).

    ``pattern``: one of :data:`PATTERNS` (raster ``zigzag`` or ``one_way``, ``contour`` rings,
    or ``contour_raster``); ``angle_deg``: raster direction (deg from part u), default the long
    axis of the defect's footprint; ``alternate`` between layers (:data:`ALTERNATIONS`):
    ``reverse`` (start each layer from the other side), ``cross`` (also turn the raster 90°),
    ``offset`` (start from the other side, passes shifted by half a spacing) or ``none``;
    ``choices``: the :class:`RasterChoice` variants tried per layer (default: the search of
    :meth:`_LayerPlanner.search`); ``lookahead``: how many of the best variants of the
    last-but-one layer are followed through the last layer, whose result decides between them
    (1: none); ``wide``: a wider search, as :func:`job.tune_defects` asks for a flatness target:
    the last two layers also with their spacing capped at Ding's critical spacing
    (:data:`CRITICAL_SPACING_SHARE`), the last one also with up to :data:`WIDE_EXTRA_PASSES`
    passes more than its cross-section holds, and at least :data:`WIDE_LOOKAHEAD` variants of the
    layer below followed through it, with the best of each kind not among them
    (:func:`_lookahead_options`); ``cell_mm``: the deposition model's grid (the prediction's default is 0.2 mm, so
    that plan and prediction agree exactly). The last layer's straight passes are fine-tuned
    across (:meth:`_LayerPlanner.refine`)."""
    if not layers:
        return []
    if pattern not in PATTERNS:
        raise RemanuError(f"pass pattern {pattern!r} unknown (known: {', '.join(PATTERNS)})")
    if alternate not in ALTERNATIONS:
        raise RemanuError(f"layer alternation {alternate!r} unknown (known: {', '.join(ALTERNATIONS)})")
    planner = _LayerPlanner.of(layers, process, pattern, angle_deg, alternate, choices, cell_mm, wide)
    if wide:
        lookahead = max(lookahead, WIDE_LOOKAHEAD)
    if planner is None:
        return []
    surface = planner.grid.scanned.copy()
    plans = []
    count = len(layers)
    for k, layer in enumerate(layers):
        if k == count - 2 and lookahead > 1:
            finals, bar = [], None
            shortlist = None
            trials = planner.search(surface, k, room=True, keep=lookahead)
            for option in _lookahead_options(trials, lookahead) if wide else trials[:lookahead]:
                found = planner.search(option.surface, k + 1, bar=bar, shortlist=shortlist)
                final = found[0]
                if shortlist is None:
                    shortlist = list(dict.fromkeys(replace(t.choice, phase=0.0) for t in found))[:LOOKAHEAD_SHORTLIST]
                bar = final.score if bar is None else min(bar, final.score)
                finals.append((final, option))
            final, option = min(finals, key=lambda f: f[0].score)
            final = planner.refine(option.surface, k + 1, final)
            plans += [(layers[k], option.passes), (layers[k + 1], final.passes)]
            break
        best = planner.search(surface, k)[0]
        if k == count - 1:
            best = planner.refine(surface, k, best)
        surface = best.surface
        plans.append((layer, best.passes))
    return [_bead(layer, i + 1, path) for layer, passes in plans for i, path in enumerate(passes)]


def _lookahead_options(trials: list, lookahead: int) -> list:
    """The variants of the last-but-one layer followed through the last one: the best
    ``lookahead`` of ``trials`` (sorted best first) and the best of each kind of variant not among
    them (its spacing capped or not, its top lowered or not). Its own score (how near it comes to
    its top) does not tell how flat the last layer can lay over it: a layer whose passes spread
    wider than the critical spacing comes nearer its top on average than one capped, but leaves
    ridges the last layer cannot level (the 1.2 mm shallow wear: 0.81 mm flat over the former,
    0.51 over the latter)."""
    laid = [t for t in trials if t.surface is not None]
    options = laid[:lookahead]
    kinds = {(t.choice.max_spacing_share, t.choice.target_offset_mm != 0) for t in options}
    for t in laid[lookahead:]:
        kind = (t.choice.max_spacing_share, t.choice.target_offset_mm != 0)
        if kind not in kinds:
            kinds.add(kind)
            options.append(t)
    return options


def _bead(layer, index: int, path: np.ndarray) -> Bead:
    """The :class:`Bead` of a planned pass ``path`` ((k, 2) u, v mm) in ``layer``: on its base."""
    points = np.column_stack([path, np.full(len(path), layer.base_mm)])
    return Bead(layer=layer.index, defect=layer.defect, index=index, start=points[0], end=points[-1],
                path=points if len(points) > 2 else None)


@dataclass(frozen=True, eq=False)
class _Trial:
    """One variant of a layer laid on the predicted surface: its ``passes`` ((k, 2) polylines),
    the ``surface`` after them (None if the variant was given up) and the ``journal`` of what
    each pass covered before it was laid (:func:`beads.lay_track`), to take the surface back to
    before any of them."""

    score: tuple
    choice: RasterChoice
    passes: list
    surface: np.ndarray | None
    journal: list | None


@dataclass(frozen=True, eq=False)
class _LayerPlanner:
    """What the layers of one defect share while they are planned: the grid and its flatness
    gauge, the raster frames, and the tracks of the beads laid so far (a pass tried again in
    another variant is not traced again)."""

    layers: list
    process: object
    bead: bead_model.BeadShape
    pool_mm: float
    grid: bead_model.SurfaceGrid
    frames: dict
    base_angle: float
    pattern: str
    alternate: str
    choices: list | None
    tracks: bead_model.TrackCache
    gauge: bead_model.FlatnessGauge
    wide: bool = False

    @classmethod
    def of(cls, layers, process, pattern, angle_deg, alternate, choices, cell_mm, wide=False):
        bead = bead_model.process_bead(process)
        grid = layer_surface(layers, bead.width_mm, cell_mm)
        if not grid.inside.any():
            return None
        base_angle = principal_angle(grid) if angle_deg is None else angle_deg
        uu, vv = np.meshgrid(grid.u, grid.v)
        origin = np.array([uu[grid.inside].mean(), vv[grid.inside].mean()])
        frames = {a: _PassFrame.of(grid, origin, a) for a in {base_angle, (base_angle + 90.0) % 180.0}}
        return cls(list(layers), process, bead, bead_model.pool_length(process, bead), grid, frames,
                   base_angle, pattern, alternate, list(choices) if choices else None,
                   bead_model.TrackCache(grid), bead_model.FlatnessGauge(grid.u, grid.v, grid.inside), wide)

    def search(self, surface: np.ndarray, k: int, room: bool = False, bar: tuple | None = None,
               keep: int = 1, shortlist: list | None = None) -> list[_Trial]:
        """The variants of layer ``k`` laid on ``surface``, best first. The default search, for an
        intermediate layer: edge share, then pass count, then phase, each around the best so far;
        for the last layer: pass count, edge share and reach jointly (or only the variants of
        ``shortlist``), then phase. With ``room``
        also the layer with its top lowered by a third and by two thirds of its height (each
        variant scored against its own top), to leave room for a denser last layer.

        Only the best ``keep`` count: a variant is given up as soon as its score is sure to be
        worse than the ``keep``-th best so far (or than ``bar``, a score to beat); it then sorts
        after those, with a lower bound of its score (see :meth:`lay`)."""
        needs: dict = {}                    # the variants of one top share what they must fill
        tried: list[_Trial] = []

        def best_of(variants):
            for choice in variants:
                scores = sorted([t.score for t in tried if t.surface is not None] + ([bar] if bar else []))
                tried.append(self.attempt(surface, k, choice, needs, scores[keep - 1] if len(scores) >= keep else None))
            return min(tried, key=lambda t: t.score).choice

        if self.choices is not None:
            best_of(self.choices)
        else:
            if k == len(self.layers) - 1:
                # pass count and edge share jointly (they trade against each other at the rim), then
                # the cover's reach and the phase around the best
                extras = (0, 1, 2, -1) + (tuple(range(3, WIDE_EXTRA_PASSES + 1)) if self.wide else ())
                best = best_of(shortlist or [RasterChoice(e, a, 0.0, widen=f) for e in extras
                                             for a in (0.5, 0.3, 0.1) for f in (1.0, 1.12, 1.25)])
            else:
                best = best_of([RasterChoice(0, a) for a in (0.5, 0.3)])
                best = best_of([replace(best, extra_passes=e) for e in (-1, 1)])
            best_of([replace(best, phase=p) for p in (0.15, -0.15, 0.3, -0.3)])
            if self.wide and (room or k == len(self.layers) - 1):
                # neighbours no farther apart than Ding's critical spacing (passes added until none
                # are): where a thin share spreads the passes, the valleys between them show
                # through the layer above
                best_of([replace(best, max_spacing_share=c * CRITICAL_SPACING_SHARE) for c in (1,)])
            if room:
                h = self.layers[k].height_mm
                best_of([RasterChoice(target_offset_mm=-f * h) for f in (1 / 3, 2 / 3)])
        return sorted(tried, key=lambda t: t.score)

    def frame(self, k: int) -> _PassFrame:
        cross = self.alternate == "cross" and k % 2 == 1
        return self.frames[(self.base_angle + 90.0) % 180.0 if cross else self.base_angle]

    def attempt(self, surface: np.ndarray, k: int, choice: RasterChoice, needs: dict,
                bar: tuple | None = None) -> _Trial:
        """Plan variant ``choice`` of layer ``k`` on ``surface`` and lay it; ``needs``: the
        :class:`LayerNeed` of each top already met on this surface; ``bar``: see :meth:`lay`."""
        layer = self.layers[k]
        odd = k % 2 == 1
        reverse = self.alternate != "none" and odd
        top = layer.top_mm + choice.target_offset_mm
        if top not in needs:
            needs[top] = layer_need(surface, self.grid, top, self.bead, self.process.min_bead_length_mm)
        planned = replace(choice, phase=choice.phase + 0.5) if self.alternate == "offset" and odd else choice
        passes = plan_layer(surface, self.grid, self.frame(k), top, self.bead, planned,
                            self.process.min_bead_length_mm, self.pool_mm, reverse, self.pattern,
                            need=needs[top])
        return self.lay(surface, k, choice, passes, bar=bar)

    def lay(self, surface: np.ndarray, k: int, choice: RasterChoice, passes, after: _Trial | None = None,
            kept: int = 0, bar: tuple | None = None) -> _Trial:
        """Lay ``passes`` as layer ``k`` on ``surface``. With ``after``, a trial on the same
        surface whose first ``kept`` passes are these passes' first: only the rest are laid, on
        its surface taken back to before its pass ``kept``. With ``bar`` (a score), the trial is
        given up (no surface; its score a lower bound, above ``bar``) as soon as the cells no
        later pass reaches show it cannot do better: more of them below the nominal than
        ``bar`` has (the last layer), or their distance from the top alone making its RMS
        greater (the others)."""
        if after is None or kept == 0:
            trial, journal = surface.copy(), []
        else:
            trial, journal = after.surface.copy(), after.journal[:kept]
            bead_model.unlay(trial, after.journal[kept:])
        arcs = bead_model.bead_paths([_Pass(path) for path in passes], self.bead, self.process.run_on_mm,
                                     self.process.run_off_mm)
        last = k == len(self.layers) - 1
        top = self.layers[k].top_mm + choice.target_offset_mm
        bound = None if bar is None else _ScoreBound(self.grid, arcs, kept, surface, trial, top, last)
        for j in range(kept, len(arcs)):
            track = self.tracks.track(arcs[j][0], arcs[j][1], self.pool_mm)
            bead_model.lay_track(trial, track, journal)
            if bound is not None and bound.after(j, trial).beyond(bar):
                return _Trial(bound.score, choice, passes, None, None)
        score = _layer_score(surface, trial, self.grid, top, last, self.gauge)
        return _Trial(score, choice, passes, trial, journal)

    def refine(self, surface: np.ndarray, k: int, best: _Trial, steps_mm=(0.8, 0.4, 0.2)) -> _Trial:
        """Fine-tune the straight passes of layer ``k`` across: for each of ``steps_mm`` in turn,
        move each pass, then spread or gather them all about their middle, to the better of a
        step either way when that improves the layer's score. A move re-lays the passes from
        the first one it moves on (contour rings are not moved)."""
        across = self.frame(k).across
        for step in steps_mm:
            for i in range(len(best.passes) + 1):
                moves = []
                for sign in (1.0, -1.0):
                    offsets = _refine_offsets(best.passes, across, i, sign * step)
                    if not offsets.any():
                        continue
                    passes = [path + d * across for path, d in zip(best.passes, offsets)]
                    moves.append(self.lay(surface, k, best.choice, passes, best, int(np.argmax(offsets != 0)),
                                          bar=best.score))
                best = min([best] + moves, key=lambda t: t.score)
        return best


#: Level rings (:func:`plan_level_rings`): neighbouring rings from this share of the bead width
#: apart (each laid on the last one's flank: the thickest layer a ring plan can lay is A over this
#: spacing) out to Ding's critical spacing, placed in steps of ``LEVEL_RING_STEP_MM`` and then moved
#: by ``LEVEL_RING_REFINE_MM``; the layer's top tried at each of ``LEVEL_RING_TOP_SHARES`` of the
#: bead height over the nominal (which comes out flattest is not monotonic in it: tops 0.42,
#: 0.51, 0.60, 0.69 and 0.79 mm give 0.448, 0.449, 0.517, 0.475 and 0.490 mm flat on
#: test_flatness_kinds.py's 1.2 mm shallow wear, 0.975, 0.418, 0.433, 0.452 and 0.413 mm on
#: bench_defect_kinds.py's).
LEVEL_RING_MIN_SHARE = 0.3
LEVEL_RING_STEP_MM = 0.4
LEVEL_RING_REFINE_MM = (0.4, 0.2)
LEVEL_RING_TOP_SHARES = (0.45, 0.55, 0.65, 0.75, 0.85)
#: The longest footprint (long over short principal axis) level rings are tried on: rings are
#: inward offsets of the outline, which follow the depth only round a roundish defect. Paraboloid
#: wear 1.2 mm deep (tests/test_layers.py's maps), rings against two sliced layers: 60 x 60 mm
#: 0.40 against 0.78 mm (and underfill), 80 x 60 mm 0.74 against 0.88, 100 x 50 mm 1.15 against
#: 0.79, 120 x 40 mm 1.12 against 0.72.
LEVEL_RING_MAX_ASPECT = 1.5


def level_rings_fit(dmap, defect, process, pattern: str = "zigzag") -> bool:
    """Whether one layer of level rings (:func:`plan_level_rings`) is tried for ``defect``: only
    under the default ``pattern`` (zigzag; another is the user's choice), and only if it can fill
    the defect: its depth
    plus the overbuild no more than the thickest layer rings lay, and its footprint not all round
    a closed surface (a band round a shaft has no inside to ring towards), and roundish: no longer
    than :data:`LEVEL_RING_MAX_ASPECT` times its width."""
    bead = bead_model.process_bead(process)
    thickest = bead.area_mm2 / (LEVEL_RING_MIN_SHARE * bead.width_mm)
    if pattern != "zigzag" or defect.max_depth_mm + process.overbuild_mm > thickest or dmap.all_round(defect.cols):
        return False
    centres = dmap.cell_centres(defect.rows, dmap.contiguous_cols(defect.cols))
    if len(centres) < 3:
        return False
    spread = np.linalg.eigvalsh(np.cov(centres.T))              # squares of the principal half-axes, up to a factor
    return bool(spread[0] > 0 and math.sqrt(spread[1] / spread[0]) <= LEVEL_RING_MAX_ASPECT)


def plan_level_rings(dmap, defect, process, first_layer: int = 1, cell_mm: float = 0.2):
    """One layer of closed contour rings that fills a shallow, roundish defect (a worn cap or
    spot) level: ([layer], beads), or None when no ring fits.

    Straight passes of one bead lay the same thickness all along them, so a cap that needs 0.2 mm
    at its rim and 1.2 mm at its centre can only be stepped in layers, each step the height of a
    layer (0.69 mm flat on test_flatness_kinds.py's 1.2 mm wear, 0.80 on bench_defect_kinds.py's).
    Rings follow its iso-depth lines instead (on a roundish footprint, the outline's inward
    offsets), and their spacing L sets the thickness they lay, A / L: closer where deeper. They
    are placed one by one from the outline inward, each at the offset (from one
    :data:`LEVEL_RING_MIN_SHARE` bead width to Ding's critical spacing past the last) where the
    deposition model says the cells out to it come nearest the layer's top, the next ring laid
    provisionally at the same spacing (it covers them too); at the centre, what gives the whole
    layer the fewest cells below the nominal and then the least flatness is taken: no more ring,
    one more, or a bead of the minimum length where a ring would be too short. Then each ring is
    moved in and out while that improves the whole layer (fewer cells below the nominal, then
    flatter). The top is tried at each of :data:`LEVEL_RING_TOP_SHARES` of the bead height; the
    flattest without underfill is kept. Every ring follows the surface under it (its points at
    the predicted height there before it is laid), so the torch keeps its stand-off
    from rim to centre. No library plans by a deposition model, hence written here."""
    from .layers import slice_defect

    bead = bead_model.process_bead(process)
    total = defect.max_depth_mm + process.overbuild_mm
    sliced = slice_defect(dmap, defect, total, process.overbuild_mm, first_index=first_layer)    # one layer
    if not sliced:
        return None
    (layer,) = sliced
    rings = _LevelRings.of(layer, process, bead, cell_mm)
    if rings is None:
        return None
    best = None
    for share in LEVEL_RING_TOP_SHARES:
        found = rings.plan(share * bead.height_mm)
        if found is not None and (best is None or found[0] < best[0]):
            best = found
    if best is None:
        return None
    paths = best[2]
    beads = [Bead(layer=layer.index, defect=layer.defect, index=i + 1, start=p[0], end=p[-1], path=p)
             for i, p in enumerate(paths)]
    return [layer], beads


@dataclass(frozen=True, eq=False)
class _LevelRings:
    """What the level ring plans of one layer share (:func:`plan_level_rings`): the grid, the
    footprint's outline and each cell's distance inside it, and the tracks of the rings laid."""

    process: object
    bead: bead_model.BeadShape
    pool_mm: float
    grid: bead_model.SurfaceGrid
    region: object
    depth_in: np.ndarray            # (ny, nx) mm from the outline, 0 outside
    tracks: bead_model.TrackCache
    gauge: bead_model.FlatnessGauge
    found: dict = field(default_factory=dict, repr=False)

    @classmethod
    def of(cls, layer, process, bead, cell_mm):
        grid = layer_surface([layer], bead.width_mm, cell_mm)
        if not grid.inside.any():
            return None
        region = cells_to_region(grid, *np.nonzero(grid.inside)).simplify(cell_mm / 2)
        depth_in = ndimage.distance_transform_edt(grid.inside) * cell_mm
        return cls(process, bead, bead_model.pool_length(process, bead), grid, region, depth_in,
                   bead_model.TrackCache(grid, size=4096), bead_model.FlatnessGauge(grid.u, grid.v, grid.inside))

    def rings_at(self, offset: float) -> list:
        """The (k, 2) centre lines of the rings ``offset`` mm inside the outline (each part of
        what is left; a part too small for a ring of the minimum length: a straight bead of that
        length through its middle along u)."""
        key = round(offset, 6)
        if key not in self.found:
            inner = self.region.buffer(-offset, quad_segs=8)
            found = []
            least = self.process.min_bead_length_mm
            for part in [] if inner.is_empty else getattr(inner, "geoms", [inner]):
                if not isinstance(part, Polygon) or part.is_empty:
                    continue
                points = np.asarray(orient(part, sign=1.0).exterior.coords)[:, :2]
                if bead_model.path_length(points) >= least:
                    found.append(points)
                else:
                    middle = np.asarray(part.centroid.coords[0])
                    found.append(np.array([middle - (least / 2, 0.0), middle + (least / 2, 0.0)]))
            self.found[key] = found
        return self.found[key]

    def lay(self, surface: np.ndarray, offsets) -> np.ndarray:
        laid = surface.copy()
        for offset in offsets:
            for ring in self.rings_at(offset):
                bead_model.lay_track(laid, self.tracks.track(ring, self.bead, self.pool_mm))
        return laid

    def score(self, surface: np.ndarray) -> tuple:
        """(cells below the nominal, flatness to 0.1 µm) over the footprint: smaller is better."""
        return int(np.count_nonzero(surface[self.grid.inside] < 0.0)), round(self.gauge(surface), 4)

    def plan(self, top_mm: float):
        """(score, offsets, (k, 3) bead paths) of the rings for the layer's top at ``top_mm``
        over the nominal, or None when none fits."""
        grid, inside, depth_in = self.grid, self.grid.inside, self.depth_in
        deepest = float(depth_in[inside].max())
        closest = LEVEL_RING_MIN_SHARE * self.bead.width_mm
        farthest = CRITICAL_SPACING_SHARE * self.bead.width_mm
        step = LEVEL_RING_STEP_MM
        surface, offsets, last = grid.scanned.copy(), [], 0.0
        while True:
            first = last + closest if offsets else grid.cell_mm
            if last + farthest >= deepest - closest / 2:
                # the centre: no more ring, or one more anywhere inside, on the whole layer's score
                options = [(self.score(surface), None, surface)]
                for x in _grid_steps(first, deepest, step):
                    laid = self.lay(surface, [x])
                    options.append((self.score(laid), x, laid))
                _, x, surface = min(options, key=lambda o: o[0])
                if x is not None:
                    offsets.append(float(x))
                break
            best = None
            for x in _grid_steps(first, last + farthest + 1e-9, step):
                laid = self.lay(surface, [x])
                ahead = x + max(x - last, closest)
                judged = self.lay(laid, [ahead]) if ahead < deepest else laid
                band = inside & (depth_in <= x) & (depth_in > max(last - 1.0, 0.0))
                if not band.any():
                    continue
                dev = judged[band] - top_mm
                short = np.clip(-judged[band], 0.0, None)
                fit = float(np.sqrt(np.mean(dev * dev)) + 5.0 * np.mean(short))
                if best is None or fit < best[0]:
                    best = (fit, float(x), laid)
            if best is None:
                break
            _, last, surface = best
            offsets.append(last)
        if not offsets:
            return None
        # before[i]: the surface before ring i, so that a ring moved is laid again from there on
        before = [grid.scanned]
        for x in offsets[:-1]:
            before.append(self.lay(before[-1], [x]))
        score = self.score(surface)
        for move in LEVEL_RING_REFINE_MM:
            for i in range(len(offsets)):
                for sign in (1.0, -1.0):
                    trial = list(offsets)
                    trial[i] = round(trial[i] + sign * move, 6)
                    if not (0.0 < trial[i] < deepest) or trial != sorted(trial) or len(set(trial)) < len(trial):
                        continue
                    found = self.score(self.lay(before[i], trial[i:]))
                    if found < score:
                        score, offsets = found, trial
                        for j in range(i + 1, len(offsets)):
                            before[j] = self.lay(before[j - 1], [offsets[j - 1]])
        return score, offsets, self._paths(offsets)

    def _paths(self, offsets) -> list:
        """The rings of ``offsets`` as welded, outside in (as laid in planning: each from its own
        first point), their points at the predicted surface's height under them before each is
        laid."""
        surface = self.grid.scanned.copy()
        paths = []
        for offset in offsets:
            for ring in self.rings_at(offset):
                paths.append(np.column_stack([ring, _height_under(self.grid, surface, ring)]))
                bead_model.lay_track(surface, self.tracks.track(ring, self.bead, self.pool_mm))
        return paths


def _grid_steps(low: float, high: float, step: float) -> np.ndarray:
    """The multiples of ``step`` in [low, high): offsets on one grid, so that the rings of one
    offset are traced once whatever the top or the ring before."""
    return np.arange(math.ceil(low / step - 1e-9), math.ceil(high / step - 1e-9)) * step


def _height_under(grid, surface: np.ndarray, line: np.ndarray) -> np.ndarray:
    """The height of ``surface`` (on ``grid``) at the cells holding the points of ``line``
    (k, 2); off the part (NaN) the nominal's 0."""
    cols = np.clip(np.rint((line[:, 0] - grid.u[0]) / grid.cell_mm).astype(int), 0, len(grid.u) - 1)
    rows = np.clip(np.rint((line[:, 1] - grid.v[0]) / grid.cell_mm).astype(int), 0, len(grid.v) - 1)
    height = surface[rows, cols]
    return np.where(np.isfinite(height), height, 0.0)


class _ScoreBound:
    """A lower bound of a layer's score (:func:`_layer_score`) while its passes (``arcs``:
    (path, shape) as :func:`beads.bead_paths` gives them) are laid from pass ``kept`` on. A cell
    outside the reach of every pass still to come (:func:`beads.reach_box`) keeps its height, so
    the last layer leaves at least ``short`` cells of the footprint below the nominal, and an
    intermediate one's RMS distance from its top ``top_mm`` is at least that of those cells."""

    def __init__(self, grid, arcs, kept: int, before: np.ndarray, surface: np.ndarray, top_mm: float,
                 last: bool):
        self.boxes = [bead_model.reach_box(grid, path, shape) for path, shape in arcs]
        self.ahead = np.zeros(grid.scanned.shape, np.int16)      # passes still to come over each cell
        for rows, cols in self.boxes[kept:]:
            self.ahead[rows, cols] += 1
        self.scored = grid.inside if last else grid.inside & (before < top_mm)   # the cells the score reads
        self.count = int(np.count_nonzero(self.scored))
        self.top, self.last = top_mm, last
        self.short, self.squares = 0, 0.0
        self._add(surface[self.scored & (self.ahead == 0)])

    def _add(self, heights: np.ndarray) -> None:
        """Count the final ``heights`` of scored cells."""
        if self.last:
            self.short += int(np.count_nonzero(heights < 0.0))
        else:
            self.squares += float(np.sum((heights - self.top) ** 2))

    @property
    def score(self) -> tuple:
        if self.last:
            return (self.short, math.inf)
        return (0, round(math.sqrt(self.squares / self.count), 9) if self.count else 0.0, math.inf)

    def after(self, j: int, surface: np.ndarray) -> "_ScoreBound":
        """The bound once pass ``j`` is laid on ``surface``: the scored cells of its reach that no
        pass still to come reaches are final now."""
        box = self.boxes[j]
        self.ahead[box] -= 1
        self._add(surface[box][(self.ahead[box] == 0) & self.scored[box]])
        return self

    def beyond(self, bar: tuple) -> bool:
        """Whether the layer's score is sure to be worse than the score ``bar``: on the key that
        the bound bears on (underfill for the last layer, the RMS for the others)."""
        return self.score[0] > bar[0] if self.last else self.score[1] > bar[1]


def _refine_offsets(passes, across: np.ndarray, move: int, step_mm: float) -> np.ndarray:
    """Offsets (mm, along ``across``) of one refinement move of the straight ones of ``passes``:
    pass ``move`` by ``step_mm``, or for ``move`` = len(passes) all of them spread about their
    middle so the outermost move by it. Rings (more than two points) do not move."""
    straight = np.array([len(path) == 2 for path in passes])
    offsets = np.zeros(len(passes))
    if move < len(passes):
        offsets[move] = step_mm if straight[move] else 0.0
        return offsets
    if not straight.any():
        return offsets
    x = np.array([np.dot(path[0], across) for path in passes])[straight]
    middle = (x.max() + x.min()) / 2
    half = (x.max() - x.min()) / 2
    if half > 0:
        offsets[straight] = (x - middle) / half * step_mm
    return offsets


@dataclass(frozen=True, eq=False)
class _Pass:
    """A pass being planned, in the form :func:`beads.bead_tracks` reads: a (k, 2) polyline."""

    path: np.ndarray

    @property
    def start(self) -> np.ndarray:
        return self.path[0]

    @property
    def end(self) -> np.ndarray:
        return self.path[-1]


# ------------------------------------------------------------------------------ robot passes

def torch_pose(point: np.ndarray, travel: np.ndarray, normal: np.ndarray,
               travel_angle_deg: float = 0.0, work_angle_deg: float = 0.0) -> Frame:
    """TCP pose at ``point``: tool Z against the surface normal (torch pointing at the work),
    tool X along the travel direction; tilted by the travel (push > 0) and work angles."""
    z = -np.asarray(normal, float) / np.linalg.norm(normal)
    x = np.asarray(travel, float) - z * np.dot(travel, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    base = np.column_stack([x, y, z])
    from scipy.spatial.transform import Rotation

    tilt = Rotation.from_euler("yx", [-travel_angle_deg, work_angle_deg], degrees=True).as_matrix()
    return Frame.from_rt(base @ tilt, point)


#: Along a bent pass (a contour ring's corners), how far before and after each point its travel
#: direction is taken (mm) when the torch is tilted: a corner's tilt then turns over twice this
#: distance instead of at once, which the wrist could not follow.
CORNER_TURN_MM = 5.0


def pass_headings(points: np.ndarray, normals: np.ndarray, tilted: bool) -> np.ndarray:
    """Tool X at each of a pass's ``points`` (n, 3), the torch along ``-normals``: the direction
    of travel where the torch is ``tilted`` (a travel or work angle: its tilt must lean along the
    pass), taken over ±:data:`CORNER_TURN_MM` of the path; else -- an upright torch is the same
    turned about its axis -- the first point's travel direction carried along the pass (each
    point's the last one's, less its part along the new normal), so that the wrist does not spin
    at a ring's corners. A straight pass on a plane gets its travel direction either way."""
    travel = np.gradient(points, axis=0) if len(points) > 1 else np.array([[1.0, 0.0, 0.0]])
    if tilted and len(points) > 2:
        along = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))))

        def at(s):                                   # the path's points at distances s along it
            return np.column_stack([np.interp(s, along, points[:, k]) for k in range(points.shape[1])])

        return at(np.minimum(along + CORNER_TURN_MM, along[-1])) - at(np.maximum(along - CORNER_TURN_MM, 0.0))
    if tilted:
        return travel
    headings = np.empty_like(travel)
    heading = travel[0]
    for i, normal in enumerate(normals):
        n = normal / np.linalg.norm(normal)
        flat = heading - n * np.dot(heading, n)
        if np.linalg.norm(flat) < 1e-9 * np.linalg.norm(heading):       # along the normal: take the travel
            flat = travel[i] - n * np.dot(travel[i], n)
        heading = headings[i] = flat / np.linalg.norm(flat)
    return headings


def sample_path(points: np.ndarray, max_step_mm: float) -> np.ndarray:
    """The polyline ``points`` (k, d) with points added along each segment so that none are more
    than ``max_step_mm`` apart; its vertices are kept (repeated ones dropped)."""
    points = np.asarray(points, float)
    steps = np.diff(points, axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    moving = lengths > 0
    if not moving.any():
        return points[:1]
    starts, steps, lengths = points[:-1][moving], steps[moving], lengths[moving]
    pieces = np.maximum(1, np.ceil(lengths / max_step_mm)).astype(int)
    segment = np.repeat(np.arange(len(pieces)), pieces)
    fraction = (np.arange(pieces.sum()) - np.repeat(np.cumsum(pieces) - pieces, pieces)) / pieces[segment]
    return np.vstack([starts[segment] + fraction[:, None] * steps[segment], points[-1:]])


def weld_passes(beads: list[Bead], surface, scan_to_program: Frame, process,
                max_step_mm: float = 10.0) -> list[WeldPass]:
    """Robot weld passes for the beads: TCP poses in the program's base frame.

    ``surface`` is the nominal the beads' (u, v, w) coordinates belong to (its ``from_surface``
    and ``normal_at`` map them to scanner coordinates and outward normals: a plane, or coaxial
    layers on a shaft); ``scan_to_program`` maps scanner coordinates to the program's base frame.
    Each bead's centre line (its polyline, or its straight line) in (u, v) is sampled at most
    ``max_step_mm`` apart through its vertices (a bent one, with a tilted torch, at most half of
    :data:`CORNER_TURN_MM`), the torch along the local normal, its X as :func:`pass_headings`
    gives it; the arc runs ``run_on_mm`` before each bead and ``run_off_mm`` past it (on
    along a ring); a bead with its own ``area_mm2`` is welded at the travel speed that lays it
    (same wire feed). Approach and retract lie ``approach_height_mm`` out along the normal.
    """
    nominal_area = bead_model.process_bead(process).area_mm2
    tilted = bool(process.travel_angle_deg or process.work_angle_deg)
    passes = []
    for bead in beads:
        line = bead_model.extend_ends(bead_model.centre_line(bead), process.run_on_mm, process.run_off_mm)
        bent = len(line) > 2
        uvw = sample_path(line, min(max_step_mm, CORNER_TURN_MM / 2) if tilted and bent else max_step_mm)
        points = scan_to_program.apply(surface.from_surface(uvw))
        normals = scan_to_program.apply_vector(surface.normal_at(uvw[:, :2]))
        headings = pass_headings(points, normals, tilted)
        poses = [torch_pose(p, t, nrm, process.travel_angle_deg, process.work_angle_deg)
                 for p, t, nrm in zip(points, headings, normals)]
        up = process.approach_height_mm
        approach = Frame.from_rt(poses[0].rotation, points[0] + normals[0] * up)
        retract = Frame.from_rt(poses[-1].rotation, points[-1] + normals[-1] * up)
        speed = process.travel_speed_mm_s * (1.0 if bead.area_mm2 is None else nominal_area / bead.area_mm2)
        passes.append(WeldPass(layer=bead.layer, bead=bead.index, defect=bead.defect,
                               approach=approach, points=tuple(poses), retract=retract,
                               weld_speed_mm_s=speed,
                               label=f"defect {bead.defect} layer {bead.layer} bead {bead.index}"))
    return passes


# ------------------------------------------------------------------------------------ tuning

@dataclass(frozen=True)
class TuneCandidate:
    """One setting tried by :func:`tune` and what the deposition model predicts for it.
    ``centre_spacing_mm`` is the flat-layer spacing A/h the layer height implies (the planner
    spaces each layer's passes to its missing cross-section around it)."""

    layers: int
    layer_height_mm: float
    centre_spacing_mm: float
    travel_speed_m_min: float
    bead_area_mm2: float
    beads: int
    flatness_mm: float
    underfill_area_mm2: float
    min_overbuild_mm: float
    max_overbuild_mm: float
    deposited_mm3: float
    arc_time_s: float
    level_rings: bool = False       # one layer of level rings (:func:`plan_level_rings`)

    @property
    def described(self) -> str:
        if self.level_rings:
            return "1 layer of level rings"
        return f"{self.layers} layer{'' if self.layers == 1 else 's'}"

    def meets(self, flatness_target_mm: float) -> bool:
        return self.underfill_area_mm2 == 0.0 and self.flatness_mm <= flatness_target_mm

    def to_json(self) -> dict:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


@dataclass(frozen=True, eq=False)
class TuneResult:
    """The outcome of :func:`tune`: ``feasible`` when some candidate has no underfill and meets
    the flatness target; ``choice`` is then the one laying the least metal, else the flattest
    without underfill (None when every candidate underfills); ``reason`` says which in words;
    ``process`` is the process set to the choice, ``layers``/``beads`` its plan;
    ``candidate_plans`` the (process, layers, beads) of every candidate, in their order."""

    feasible: bool
    flatness_target_mm: float
    choice: TuneCandidate | None
    candidates: tuple
    reason: str
    process: object = None
    layers: list | None = None
    beads: list | None = None
    candidate_plans: tuple = ()

    def renumbered(self, offset: int) -> "TuneResult":
        """The same tuning with its layers numbered ``offset`` on (a defect tuned from layer 1
        apart from those before it: the plans do not depend on the numbers)."""
        def layers(of):
            return None if of is None else [replace(layer, index=layer.index + offset) for layer in of]

        def beads(of):
            return None if of is None else [replace(b, layer=b.layer + offset) for b in of]

        return replace(self, layers=layers(self.layers), beads=beads(self.beads),
                       candidate_plans=tuple((p, layers(ls), beads(bs)) for p, ls, bs in self.candidate_plans))


def flatness_limit(prediction, beads, bead: bead_model.BeadShape, travel_speeds_m_min=(),
                   speed_window_m_min: tuple | None = None) -> str:
    """Why a plan is no flatter, in words: where its predicted surface's high and low points lie
    (from the best-fit plane the flatness is measured from: on a last-layer pass's crown or
    between two, how far inside the footprint's outline, near a pass's start or stop), the last
    layer's spacing against Ding's critical spacing, and, when one travel speed was tried
    (``travel_speeds_m_min``; the process has no window, or ``speed_window_m_min``, (min, max)
    m/min, was not searched), that the bead's height (hence how thin a layer it lays at a stable
    spacing) was fixed."""
    gauge = bead_model.FlatnessGauge(prediction.u, prediction.v, prediction.inside)
    z = prediction.predicted[prediction.inside]
    residual = np.full(prediction.predicted.shape, np.nan)
    residual[prediction.inside] = z - gauge.basis @ (gauge.basis.T @ z) if gauge.basis is not None else z - z.mean()
    edge = ndimage.distance_transform_edt(prediction.inside) * prediction.cell_mm
    last = [b for b in beads if b.layer == max(x.layer for x in beads)] if beads else []

    def place(flat_index):
        r, c = np.unravel_index(flat_index, residual.shape)
        point = np.array([prediction.u[c], prediction.v[r]])
        words = f"{residual[r, c]:+.2f} mm"
        if last:
            lines = [b.points[:, :2] for b in last]
            off = min(_distance_to_polyline(point, line) for line in lines)
            end = min(min(np.linalg.norm(line[0] - point), np.linalg.norm(line[-1] - point)) for line in lines)
            words += (" on a last-layer pass" if off < bead.width_mm / 6 else
                      f" between last-layer passes ({off:.1f} mm from the nearest)")
            if end < bead.width_mm:
                words += f", {end:.1f} mm from a pass's start or stop"
        return words + f", {edge[r, c]:.1f} mm inside the outline"

    text = f"high point {place(np.nanargmax(residual))}; low point {place(np.nanargmin(residual))}"
    if len(last) > 1:
        across = []
        for b in last:
            d = b.points[-1, :2] - b.points[0, :2]
            if np.linalg.norm(d) > 0:
                across.append(d / np.linalg.norm(d))
        if across:
            normal = np.array([-across[0][1], across[0][0]])
            x = np.sort([float(np.dot(b.points[0, :2], normal)) for b in last if len(b.points) == 2])
            gaps = np.diff(x)[np.diff(x) > bead.width_mm / 10]
            if len(gaps):
                text += (f"; last layer's passes {gaps.min():.1f}-{gaps.max():.1f} mm apart "
                         f"({gaps.max() / bead.width_mm:.2f} bead widths at most; critical {CRITICAL_SPACING_SHARE})")
    speeds = sorted(set(float(t) for t in travel_speeds_m_min))
    if len(speeds) <= 1:
        lo, hi = speed_window_m_min or (0.0, 0.0)
        why = (f"one travel speed of the process's {lo:g}-{hi:g} m/min window was tried ({speeds[0]:g} m/min)"
               if speeds and 0 < lo < hi else "the process gives no travel-speed window")
        text += (f"; {why}, so every bead lays {bead.area_mm2:.1f} mm2 "
                 f"({bead.height_mm:.2f} mm high): a thinner layer can only be laid with passes spread wider")
    return text


def _distance_to_polyline(point: np.ndarray, line: np.ndarray) -> float:
    """Distance (mm) from ``point`` (2,) to the polyline ``line`` (k, 2)."""
    if len(line) == 1:
        return float(np.linalg.norm(point - line[0]))
    a, b = line[:-1], line[1:]
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", point - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0, 1)
    return float(np.min(np.linalg.norm(a + t[:, None] * d - point, axis=1)))


def _process_at(process, bead: bead_model.BeadShape, travel_speed_m_min: float, layer_height_mm: float):
    """``process`` welded at ``travel_speed_m_min`` (same wire feed, so the bead area scales as
    1/TS, the width kept) and sliced at ``layer_height_mm``."""
    area = bead.area_mm2 * process.travel_speed_m_min / travel_speed_m_min
    if process.deposition_efficiency > 0:
        area = bead_model.wire_bead_area(process.wire_diameter_mm, process.wire_feed_speed_m_min,
                                         travel_speed_m_min, process.deposition_efficiency)
    spacing = area / layer_height_mm
    return replace(process, travel_speed_m_min=travel_speed_m_min, centre_spacing_mm=spacing,
                   layer_height_mm=layer_height_mm, measured_bead_width_mm=bead.width_mm,
                   measured_bead_height_mm=0.0, deposition_efficiency=0.0,
                   overlap_ratio=min(max(bead_model.overlap_ratio(bead.width_mm, spacing), 0.0), 0.99))


#: With a bead model's measured error per layer (:func:`tune`'s ``layer_error_mm``, a re-plan's),
#: the settings expected this close to the flattest (mm) count as flat as it, and of them the one
#: whose passes leave the shallowest valleys (:func:`beads.envelope_valley_depth` at its spacing:
#: H·(s/w)² for a parabolic bead, which the true process of tests/test_replan.py leaves within 5 %
#: at 0.4-0.6 w) is taken. The expected
#: flatness is known no finer than the model's error, while the valleys follow from the bead's
#: shape alone: at one speed, fewer and thicker layers of denser passes. Re-planning after 2 layers
#: of test_replan.py's true process (benches/bench_replan.py --candidates, on the demo and with
#: --job test), each ball groove's 1 layer was expected 0.010 and 0.007 mm less flat than its 2
#: layers (valleys 0.10 mm against 0.38), and ended 0.372 mm flat against 0.505, and 0.478
#: against 0.536.
EXPECTED_TIE_MM = 0.02


def tune(dmap, defect, process, flatness_target_mm: float = 0.5, spacings_mm=None, travel_speeds_m_min=None,
         extra_layers=(0, 1), heights: str = "even", first_layer: int = 1, layer_error_mm: float = 0.0,
         early_stop: bool = False, **plan_options) -> TuneResult:
    """Choose the layer count (hence the spacing) and the travel speed for ``defect`` that give no
    underfill and a predicted flatness ≤ ``flatness_target_mm`` with the least metal.

    The window: ``spacings_mm`` (default the process's ``min/max_centre_spacing_mm``, else 0.55 to
    0.75 bead widths, the range of stable overlap) and ``travel_speeds_m_min`` (default the
    process's ``min/max_travel_speed_m_min``, else the nominal speed only). Each spacing L gives
    the layer height A/L and the count ceil((D + overbuild)·L/A), plus ``extra_layers`` (at least
    one layer; -1: one fewer, its passes closer than the window's closest); every
    distinct (count, speed) is sliced (layers numbered from ``first_layer``), planned
    (``plan_options`` go to :func:`plan_beads`: ``wide=True`` searches the last layer wider, as
    :func:`job.tune_defects` asks) and laid with the deposition model. The beads of
    the choice carry their ``area_mm2``, so that they are welded at its travel speed and
    predicted with its bead whatever process they are given to.

    ``layer_error_mm``: how far the bead model is known to miss per layer (a re-plan's, from the
    bead it measured: :func:`replan.tune_rest`). When no setting meets the target, the flattest
    is then the one whose predicted flatness plus that error times its layers is least: the
    model's error adds up layer by layer, so more layers must predict flatter by more than they
    add to be chosen (re-planning the demo's pocket after 2 layers of test_replan.py's true
    process, benches/bench_replan.py --candidates: 5 layers predicted at 0.42 mm ended 0.81 mm
    flat, 4 predicted at 0.44 mm ended 0.71 mm; the expected flatness ranked the pocket's settings
    as that process does, but the groove's 1 and 2 layers, expected 0.010 mm apart, the wrong way
    round), and of the settings expected within :data:`EXPECTED_TIE_MM` of it the one whose passes
    leave the shallowest valleys. With it and ``early_stop`` (a re-plan's seeded tuning), the
    layer counts of one speed are tried from the fewest up and stop at the first that is expected no flatter
    than one with fewer layers, while no setting meets the target: each layer more adds the error
    again, and the prediction of the demo's rests fell by 0.02 mm a layer at most (the same
    --candidates: the pocket's 5 layers were expected 0.918 mm against 4 layers' 0.836, and 6 and
    7 worse again; the groove's 3 layers 0.801 against 2 layers' 0.577)."""
    from .layers import layer_count, slice_defect

    bead = bead_model.process_bead(process)
    if spacings_mm is None:
        lo, hi = process.min_centre_spacing_mm, process.max_centre_spacing_mm
        if not (0 < lo <= hi):
            lo, hi = 0.55 * bead.width_mm, 0.75 * bead.width_mm
        spacings_mm = np.linspace(lo, hi, 5)
    if travel_speeds_m_min is None:
        lo, hi = process.min_travel_speed_m_min, process.max_travel_speed_m_min
        travel_speeds_m_min = np.linspace(lo, hi, 3) if 0 < lo < hi else [process.travel_speed_m_min]
    total = defect.max_depth_mm + process.overbuild_mm
    settings = []
    for speed in travel_speeds_m_min:
        area = _process_at(process, bead, float(speed), 1.0).centre_spacing_mm   # A at this speed
        counts = {max(1, layer_count(defect.max_depth_mm, area / spacing, process.overbuild_mm) + extra)
                  for spacing in spacings_mm for extra in extra_layers}
        settings += [(count, float(speed)) for count in sorted(counts)]
    # one layer of level rings at each speed too, where it is tried
    pattern = plan_options.get("pattern", "zigzag")
    settings += [(None, float(speed)) for speed in travel_speeds_m_min
                 if level_rings_fit(dmap, defect, _process_at(process, bead, float(speed), total), pattern)]
    candidates, plans, predictions = [], [], []
    best_at: dict = {}                          # speed -> the least expected flatness so far, sound
    stopped: set = set()
    for count, speed in settings:
        if count is not None and speed in stopped:
            continue
        if count is None:                               # level rings
            variant = _process_at(process, bead, speed, total)
            found = plan_level_rings(dmap, defect, variant, first_layer=first_layer)
            if found is None:
                continue
            (layers, beads), height = found, total
        else:
            height = total / count
            variant = _process_at(process, bead, speed, height)
            layers = slice_defect(dmap, defect, height, process.overbuild_mm, first_index=first_layer,
                                  heights=heights)
            beads = plan_beads(layers, variant, **plan_options)
        prediction = bead_model.predict_deposition(dmap, defect, beads, variant)
        path = sum(b.length_mm for b in beads)
        candidates.append(TuneCandidate(
            layers=len(layers), layer_height_mm=height, centre_spacing_mm=variant.centre_spacing_mm,
            travel_speed_m_min=speed, bead_area_mm2=variant.centre_spacing_mm * height, beads=len(beads),
            flatness_mm=prediction.flatness_mm, underfill_area_mm2=prediction.underfill_area_mm2,
            min_overbuild_mm=prediction.min_overbuild_mm, max_overbuild_mm=prediction.max_overbuild_mm,
            deposited_mm3=prediction.deposited_mm3, arc_time_s=path / variant.travel_speed_mm_s,
            level_rings=count is None))
        plans.append((variant, layers, beads))
        predictions.append(prediction)
        if early_stop and count is not None and layer_error_mm > 0 and prediction.underfill_area_mm2 == 0.0:
            # more layers at this speed once one more did not pay (docstring); not while one may meet
            expected = prediction.flatness_mm + layer_error_mm * len(layers)
            if speed in best_at and expected >= best_at[speed] and not any(
                    c.meets(flatness_target_mm) for c in candidates):
                stopped.add(speed)
            best_at[speed] = min(best_at.get(speed, math.inf), expected)
    meeting = [i for i, c in enumerate(candidates) if c.meets(flatness_target_mm)]
    sound = [i for i, c in enumerate(candidates) if c.underfill_area_mm2 == 0.0]
    if meeting:
        pick = min(meeting, key=lambda i: (candidates[i].deposited_mm3, candidates[i].arc_time_s))
        c = candidates[pick]
        reason = (f"{len(meeting)} of {len(candidates)} settings meet flatness <= {flatness_target_mm} mm with no "
                  f"underfill; least metal: {c.described} of {c.layer_height_mm:.3f} mm at "
                  f"{c.travel_speed_m_min:g} m/min, flatness {c.flatness_mm:.3f} mm, {c.deposited_mm3:.0f} mm3")
    elif sound:
        def expected(i):
            return candidates[i].flatness_mm + layer_error_mm * candidates[i].layers

        pick = min(sound, key=lambda i: (expected(i), candidates[i].deposited_mm3))
        shallower = ""
        if layer_error_mm > 0:
            # within EXPECTED_TIE_MM of the flattest expected, the shallowest valleys (see there)
            def valleys(i):
                return bead_model.envelope_valley_depth(bead_model.process_bead(plans[i][0]),
                                                        candidates[i].centre_spacing_mm)

            near = [i for i in sound if expected(i) <= expected(pick) + EXPECTED_TIE_MM]
            first = min(near, key=lambda i: (round(valleys(i), 3), expected(i), candidates[i].deposited_mm3))
            if first != pick:
                shallower = (f"; of the settings expected within {EXPECTED_TIE_MM:g} mm of the flattest "
                             f"({candidates[pick].described} at {candidates[pick].travel_speed_m_min:g} m/min, "
                             f"{expected(pick):.3f} mm), the one whose passes leave the shallowest valleys "
                             f"({valleys(first):.2f} mm against {valleys(pick):.2f})")
                pick = first
        c = candidates[pick]
        counted = (f", counting the bead model's measured error of {layer_error_mm:.3f} mm per layer "
                   f"({expected(pick):.3f} mm expected{shallower})" if layer_error_mm > 0 else "")
        reason = (f"no setting in the window reaches flatness <= {flatness_target_mm} mm; the flattest without "
                  f"underfill gives {c.flatness_mm:.3f} mm ({c.described} at {c.travel_speed_m_min:g} m/min"
                  f"{counted}); "
                  + flatness_limit(predictions[pick], plans[pick][2], bead_model.process_bead(plans[pick][0]),
                                   travel_speeds_m_min,
                                   (process.min_travel_speed_m_min, process.max_travel_speed_m_min)))
    else:
        return TuneResult(False, flatness_target_mm, None, tuple(candidates),
                          f"every setting in the window leaves underfill (least: "
                          f"{min(c.underfill_area_mm2 for c in candidates):.1f} mm2)", candidate_plans=tuple(plans))
    variant, layers, beads = plans[pick]
    area = bead_model.process_bead(variant).area_mm2
    return TuneResult(bool(meeting), flatness_target_mm, candidates[pick], tuple(candidates), reason,
                      variant, layers, [replace(b, area_mm2=area) for b in beads], tuple(plans))
