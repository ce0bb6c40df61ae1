"""Passes inside each layer: layers -> beads (straight raster passes) -> robot weld passes.

In: :class:`Layer` regions (part-frame u, v), the process (centre spacing, bead width, minimum
bead length). Out: :class:`Bead` centre lines in the part frame, and :class:`WeldPass` objects
(engine/program.py) with TCP poses in the program's base frame.

Raster: passes run along the defect's long axis (the principal axis of its deepest layer, kept for
all its layers), ``round(width / spacing)`` of them, centred across the region so that the deposit
per layer equals the missing cross-section; each pass is clipped by the region widened by half a
bead width, so the bead ends cover the region's rounded ends. Zigzag order.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from shapely import affinity
from shapely.geometry import box

from .frames import Frame
from .program import WeldPass


@dataclass(frozen=True, eq=False)
class Bead:
    """A straight bead centre line in the part frame: ``start``/``end`` (u, v, w) mm."""

    layer: int
    defect: int
    index: int          # 1-based within its layer
    start: np.ndarray
    end: np.ndarray

    @property
    def length_mm(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    @property
    def direction(self) -> np.ndarray:
        d = self.end - self.start
        return d / np.linalg.norm(d)


def long_axis_angle(region) -> float:
    """Angle (deg, from part u) of the region's long axis: the principal axis of its outline."""
    rect = region.minimum_rotated_rectangle
    xy = np.asarray(rect.exterior.coords)[:4]
    edges = np.diff(np.vstack([xy, xy[:1]]), axis=0)
    longest = edges[np.argmax(np.linalg.norm(edges, axis=1))]
    return math.degrees(math.atan2(longest[1], longest[0])) % 180.0


def raster_beads(layer, spacing_mm: float, bead_width_mm: float, angle_deg: float,
                 min_length_mm: float = 5.0, reverse_start: bool = False) -> list[Bead]:
    """Straight passes at ``angle_deg`` across ``layer.region``; see the module docstring."""
    centre = layer.region.centroid
    # Work in a frame rotated so that the passes run along +x.
    local = affinity.rotate(layer.region, -angle_deg, origin=centre)
    minx, miny, maxx, maxy = local.bounds
    count = max(1, int(round((maxy - miny) / spacing_mm)))
    mid = (miny + maxy) / 2.0
    offsets = mid + (np.arange(count) - (count - 1) / 2.0) * spacing_mm
    if reverse_start:
        offsets = offsets[::-1]
    theta = math.radians(angle_deg)
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    c = np.array([centre.x, centre.y])
    beads = []
    forward = True
    for y in offsets:
        # The bead fills the strip of one spacing around its centre line: it runs over the
        # extent of each part of the region inside that strip.
        strip = local.intersection(box(minx - 1.0, y - spacing_mm / 2, maxx + 1.0, y + spacing_mm / 2))
        pieces = [g for g in getattr(strip, "geoms", [strip]) if g.area > 0]
        spans = sorted((g.bounds[0], g.bounds[2]) for g in pieces)
        spans = [(x0, x1) for x0, x1 in _merge(spans) if x1 - x0 >= min_length_mm]
        for x0, x1 in (spans if forward else spans[::-1]):
            a, b = (x0, x1) if forward else (x1, x0)
            p0 = rot @ (np.array([a, y]) - c) + c
            p1 = rot @ (np.array([b, y]) - c) + c
            beads.append(Bead(layer=layer.index, defect=layer.defect, index=len(beads) + 1,
                              start=np.array([p0[0], p0[1], layer.base_mm]),
                              end=np.array([p1[0], p1[1], layer.base_mm])))
        forward = not forward
    return beads


def _merge(spans):
    """Merge overlapping (x0, x1) intervals, sorted by x0."""
    merged = []
    for x0, x1 in spans:
        if merged and x0 <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], x1))
        else:
            merged.append((x0, x1))
    return merged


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


def weld_passes(beads: list[Bead], part_to_program: Frame, process, max_step_mm: float = 10.0) -> list[WeldPass]:
    """Robot weld passes for the beads: TCP poses in the program's base frame
    (``part_to_program`` maps part coordinates to it). Points at most ``max_step_mm`` apart."""
    normal = part_to_program.apply_vector([0.0, 0.0, 1.0])
    up = normal * process.approach_height_mm
    passes = []
    for bead in beads:
        a = part_to_program.apply(bead.start)
        b = part_to_program.apply(bead.end)
        travel = (b - a) / np.linalg.norm(b - a)
        a = a - travel * process.run_on_mm
        b = b + travel * process.run_off_mm
        n = max(1, math.ceil(np.linalg.norm(b - a) / max_step_mm))
        pose = lambda p: torch_pose(p, travel, normal, process.travel_angle_deg, process.work_angle_deg)
        points = tuple(pose(a + (b - a) * t) for t in np.linspace(0.0, 1.0, n + 1))
        passes.append(WeldPass(layer=bead.layer, bead=bead.index, defect=bead.defect,
                               approach=pose(a + up), points=points, retract=pose(b + up),
                               weld_speed_mm_s=process.travel_speed_mm_s,
                               label=f"defect {bead.defect} layer {bead.layer} bead {bead.index}"))
    return passes


def plan_beads(layers, process) -> list[Bead]:
    """Beads for a defect's layers, bottom layer first: raster along the defect's long axis
    (taken from its deepest layer), the cross order alternating between layers so that the
    slight rise of each pass onto its neighbour's flank does not stack."""
    if not layers:
        return []
    angle = long_axis_angle(layers[0].region)
    beads = []
    for layer in layers:
        beads += raster_beads(layer, process.centre_spacing_mm, process.bead_width_mm, angle,
                              process.min_bead_length_mm, reverse_start=layer.level % 2 == 1)
    return beads
