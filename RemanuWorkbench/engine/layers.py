"""Layers: a defect (depth over the nominal surface) -> deposition layers parallel to the nominal.

In: a :class:`DeviationMap`, one :class:`Defect`, the layer height and the overbuild allowance.
Out: :class:`Layer` objects, bottom first. Layer k of a defect of max depth D spans the slab
w in [-D + k*h, -D + (k+1)*h] (part frame, w = 0 on the nominal); its region is where the scanned
surface lies below the slab's top, i.e. where the missing material reaches into the slab.
The count is ceil((D + overbuild) / h), so the last layer ends at or above the overbuild.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from shapely.geometry import box
from shapely.ops import unary_union

from .errors import RemanuError


@dataclass(frozen=True, eq=False)
class Layer:
    """One deposition layer. ``base_mm``: the slab's bottom (part frame w, mm; negative below the
    nominal); ``region``: a shapely (Multi)Polygon in part-frame u, v (mm)."""

    index: int          # 1-based over the whole job
    defect: int
    level: int          # 0-based within its defect, bottom first
    base_mm: float
    height_mm: float
    region: object

    @property
    def top_mm(self) -> float:
        return self.base_mm + self.height_mm


def slice_defect(dmap, defect, layer_height_mm: float, overbuild_mm: float = 0.0,
                 first_index: int = 1) -> list[Layer]:
    if layer_height_mm <= 0:
        raise RemanuError(f"layer height must be positive, got {layer_height_mm}")
    depth = defect.max_depth_mm
    count = max(1, math.ceil((depth + overbuild_mm) / layer_height_mm - 1e-9))
    layers = []
    for level in range(count):
        base = -depth + level * layer_height_mm
        inside = defect.core & (defect.depth > depth - (level + 1) * layer_height_mm)
        region = cells_to_region(dmap, defect.rows[inside], defect.cols[inside])
        if region.is_empty:
            continue
        layers.append(Layer(index=first_index + len(layers), defect=defect.id, level=level,
                            base_mm=base, height_mm=layer_height_mm, region=region))
    return layers


def cells_to_region(dmap, rows: np.ndarray, cols: np.ndarray):
    """Union of the given grid cells as a polygon in part-frame u, v (mm). Runs of cells along a
    row become one box first, so the union is of a few hundred boxes, not thousands of cells."""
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
