"""Layers: a defect (depth over the nominal surface) -> deposition layers parallel to the nominal.

In: a :class:`DeviationMap`, one :class:`Defect`, the layer height h and the overbuild allowance.
Out: :class:`Layer` objects, bottom first (part frame: w = 0 on the nominal, negative below it).

A defect of max depth D gets about (D + overbuild) / h layers, so that the last one ends at the
overbuild. Their heights (``heights``): ``"even"`` (default) shares D + overbuild equally
over the count whose layers are nearest h (by ratio: floor or ceil of (D + overbuild) / h), so
that no layer is left thin and each stays close to the height the process's bead spacing builds:
a layer thinner than h is filled by the same beads spaced wider (L = A / height), and past Ding's
critical spacing (0.738 bead widths) the valleys between them stay (paw-a3 on the 1.5 mm shaft
wear band: 3 layers of 0.61 mm, beads 7.4 mm = 1.0 widths apart, 0.83 mm flat; 2 of 0.92 mm,
0.47 mm); ``"at_most"``: ceil((D + overbuild) / h) layers, each (D + overbuild)/count ≤ h;
``"remainder"`` keeps h, ceil((D + overbuild) / h) of them, and gives the last layer what
remains; ``"full"`` keeps h for all (the top may then stand up to h above the overbuild).
Layer k spans the slab [base_k, base_k + height_k] from base_0 = −D; its region is where the scanned surface lies below
the slab's top, i.e. where the missing material reaches into the slab. A region may be several
disjoint islands (a MultiPolygon).

Each layer keeps a reference to its map and defect, so the bead planner can plan against the
scanned surface itself rather than the 1 mm outline.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from shapely.geometry import box
from shapely.ops import unary_union

from .errors import RemanuError

HEIGHT_RULES = ("even", "at_most", "remainder", "full")


@dataclass(frozen=True, eq=False)
class Layer:
    """One deposition layer. ``base_mm``: the slab's bottom (part frame w, mm; negative below the
    nominal); ``region``: a shapely (Multi)Polygon in part-frame u, v (mm); ``dmap``/``source``:
    the deviation map and defect it was sliced from (None for a layer built by hand)."""

    index: int          # 1-based over the whole job
    defect: int
    level: int          # 0-based within its defect, bottom first
    base_mm: float
    height_mm: float
    region: object
    dmap: object = None
    source: object = None

    @property
    def top_mm(self) -> float:
        return self.base_mm + self.height_mm

    @property
    def islands(self) -> list:
        """The region's disjoint polygons, largest first."""
        parts = list(getattr(self.region, "geoms", [self.region]))
        return sorted((p for p in parts if not p.is_empty), key=lambda p: -p.area)


def layer_count(depth_mm: float, layer_height_mm: float, overbuild_mm: float = 0.0) -> int:
    """ceil((D + overbuild) / h), at least 1."""
    return max(1, math.ceil((depth_mm + overbuild_mm) / layer_height_mm - 1e-9))


def nearest_layer_count(depth_mm: float, layer_height_mm: float, overbuild_mm: float = 0.0) -> int:
    """The count n (floor or ceil of (D + overbuild) / h, at least 1) whose even layers
    (D + overbuild) / n are nearest h by ratio."""
    total = depth_mm + overbuild_mm
    high = layer_count(depth_mm, layer_height_mm, overbuild_mm)
    low = max(1, math.floor(total / layer_height_mm + 1e-9))
    return min((high, low), key=lambda n: abs(math.log(total / n / layer_height_mm)))


def layer_heights(depth_mm: float, layer_height_mm: float, overbuild_mm: float = 0.0,
                  rule: str = "even") -> np.ndarray:
    """The heights (mm) of the layers of a defect ``depth_mm`` deep, bottom first (see module
    docstring for the rules)."""
    if rule not in HEIGHT_RULES:
        raise RemanuError(f"layer heights: unknown rule {rule!r} (known: {', '.join(HEIGHT_RULES)})")
    total = depth_mm + overbuild_mm
    if rule == "even":
        count = nearest_layer_count(depth_mm, layer_height_mm, overbuild_mm)
        return np.full(count, total / count)
    count = layer_count(depth_mm, layer_height_mm, overbuild_mm)
    if rule == "at_most":
        return np.full(count, total / count)
    heights = np.full(count, layer_height_mm)
    if rule == "remainder":
        heights[-1] = total - (count - 1) * layer_height_mm
    return heights


def slice_defect(dmap, defect, layer_height_mm: float, overbuild_mm: float = 0.0,
                 first_index: int = 1, heights: str = "even") -> list[Layer]:
    """The layers of ``defect`` (bottom first, indexed from ``first_index``); ``heights`` is one
    of :data:`HEIGHT_RULES`. Layers whose slab the scan does not reach are left out."""
    if layer_height_mm <= 0:
        raise RemanuError(f"layer height must be positive, got {layer_height_mm}")
    depth = defect.max_depth_mm
    slab = layer_heights(depth, layer_height_mm, overbuild_mm, heights)
    bases = -depth + np.r_[0.0, np.cumsum(slab)[:-1]]
    layers = []
    for level, (base, height) in enumerate(zip(bases, slab)):
        inside = defect.core & (-defect.depth < base + height)
        region = cells_to_region(dmap, defect.rows[inside], defect.cols[inside])
        if region.is_empty:
            continue
        layers.append(Layer(index=first_index + len(layers), defect=defect.id, level=level,
                            base_mm=float(base), height_mm=float(height), region=region,
                            dmap=dmap, source=defect))
    return layers


def cells_to_region(dmap, rows: np.ndarray, cols: np.ndarray):
    """Union of the given cells (``rows``, ``cols``) of a grid as a polygon in part-frame u, v
    (mm); ``dmap``: the grid, anything with ``u0``, ``v0`` (its first cell's corner) and
    ``cell_mm`` (a DeviationMap, a beads.SurfaceGrid). Runs of cells along a row become one box
    first, so the union is of a few hundred boxes, not thousands of cells."""
    if len(rows) == 0:
        return box(0, 0, 0, 0).buffer(0)
    order = np.lexsort((cols, rows))
    r, c = rows[order], cols[order]
    breaks = np.flatnonzero((np.diff(r) != 0) | (np.diff(c) != 1)) + 1
    starts = np.r_[0, breaks]
    ends = np.r_[breaks, len(r)] - 1
    s = dmap.cell_mm
    boxes = [box(dmap.u0 + c[a] * s, dmap.v0 + r[a] * s, dmap.u0 + (c[b] + 1) * s, dmap.v0 + (r[a] + 1) * s)
             for a, b in zip(starts, ends)]
    return unary_union(boxes).buffer(0)
