"""Level rings (toolpath.plan_level_rings): one layer of contour rings for a shallow, smooth
defect, spaced by what is missing under them, chosen by the default planner when flatter.

The defects are exact synthetic maps (tests/test_layers.py's depth_map, no scan): a spherical cap
of radius R cut 1.2 mm deep has the depth d(r) = 1.2 - (R - sqrt(R² - r²)) at radius r, so what
each ring must lay and where the torch must be are known in closed form."""
import math

import numpy as np
import pytest

from RemanuWorkbench.engine import beads, job, layers, toolpath
from RemanuWorkbench.engine.process import load_process
from test_layers import depth_map, slot

RADIUS, DEPTH = 250.0, 1.2


def cap_depth(u, v):
    r2 = u * u + v * v
    return np.clip(DEPTH - (RADIUS - np.sqrt(np.maximum(RADIUS ** 2 - r2, 0.0))), 0.0, None)


@pytest.fixture(scope="module")
def process():
    return load_process("paw-a3")


@pytest.fixture(scope="module")
def cap(process):
    dmap, (defect,) = depth_map(cap_depth, size_mm=(80.0, 80.0))
    found = toolpath.plan_level_rings(dmap, defect, process)
    assert found is not None
    (layer,), rings = found
    return dmap, defect, layer, rings


def test_only_a_defect_one_ring_layer_can_fill_is_ringed(process):
    bead = beads.process_bead(process)
    thickest = bead.area_mm2 / (toolpath.LEVEL_RING_MIN_SHARE * bead.width_mm)      # 2.05 mm for paw-a3
    dmap, (defect,) = depth_map(cap_depth, size_mm=(80.0, 80.0))
    assert DEPTH + process.overbuild_mm <= thickest
    assert toolpath.level_rings_fit(dmap, defect, process)
    deep, (slot_defect,) = depth_map(slot(40, 20, thickest))             # deeper than one ring layer lays
    assert not toolpath.level_rings_fit(deep, slot_defect, process)
    # long wear: offsets of its outline do not follow its depth (100 x 50 mm: rings 1.15 mm flat
    # against two sliced layers' 0.79), so it is not ringed; 80 x 60 mm still is
    for (a, b), fits in (((50.0, 25.0), False), ((40.0, 30.0), True)):
        def wear(u, v):
            return np.clip(DEPTH * (1 - (u / a) ** 2 - (v / b) ** 2), 0.0, None)
        dmap, (defect,) = depth_map(wear, size_mm=(2 * a + 30, 2 * b + 30))
        assert toolpath.level_rings_fit(dmap, defect, process) is fits, (a, b)


def test_rings_follow_the_depth_inward_closer_where_deeper(cap, process):
    dmap, defect, layer, rings = cap
    bead = beads.process_bead(process)
    assert layer.base_mm == pytest.approx(-defect.max_depth_mm)
    assert layer.top_mm == pytest.approx(process.overbuild_mm, abs=1e-5)
    assert len(rings) >= 4 and all(b.layer == layer.index for b in rings)
    closed = [b for b in rings if b.closed]
    assert len(closed) >= len(rings) - 1                  # at most the centre is a straight bead
    # nested circles about the cap's centre, outside in
    radii = [float(np.mean(np.hypot(b.points[:, 0], b.points[:, 1]))) for b in closed]
    assert radii == sorted(radii, reverse=True)
    for b, r in zip(closed, radii):
        assert np.ptp(np.hypot(b.points[:, 0], b.points[:, 1])) < 2.5, "a ring is not round"
    gaps = -np.diff(radii)
    assert gaps.min() >= toolpath.LEVEL_RING_MIN_SHARE * bead.width_mm - 0.45
    assert gaps.max() <= toolpath.CRITICAL_SPACING_SHARE * bead.width_mm + 0.45
    # the thickness a ring lays is A / spacing: deeper in, the rings are closer than at the rim
    # (the gap to the centre's ring left out: it is what the centre's little disc needs)
    assert gaps[0] > gaps[1:-1].mean()
    # the outermost ring runs near the outline (where d(r) is the 0.2 mm threshold)
    rim = math.sqrt(RADIUS ** 2 - (RADIUS - (DEPTH - 0.2)) ** 2)
    assert rim - bead.width_mm <= radii[0] < rim


def test_each_ring_rides_on_the_surface_under_it(cap, process):
    """The torch keeps its stand-off: a ring's points lie on the surface before it is laid, the
    cap's floor (-d(r)) raised by at most the beads already laid beside it."""
    dmap, defect, layer, rings = cap
    bead = beads.process_bead(process)
    heights = []
    for b in rings:
        p = b.points
        floor = -cap_depth(p[:, 0], p[:, 1])
        assert np.all(p[:, 2] >= floor - 0.05)
        assert np.all(p[:, 2] <= floor + bead.height_mm + 0.4)
        heights.append(float(np.mean(p[:, 2] - floor)))
    assert heights[0] < 0.1              # the first ring on the bare floor
    first = rings[0].points
    assert np.mean(first[:, 2]) > np.mean(rings[-1].points[:, 2])      # the rim is higher than the centre


def test_the_ring_layer_is_flatter_than_sliced_layers_and_is_chosen(cap, process):
    dmap, defect, layer, rings = cap
    ringed = beads.predict_deposition(dmap, defect, rings, process)
    sliced = layers.slice_defect(dmap, defect, process.layer_height_mm, process.overbuild_mm)
    assert len(sliced) == 2
    stepped = beads.predict_deposition(dmap, defect, toolpath.plan_beads(sliced, process), process)
    assert ringed.underfill_area_mm2 == 0.0
    assert ringed.flatness_mm <= 0.5 < stepped.flatness_mm
    # metal: what was missing plus the overbuild's worth, not a pile (within 60 % of the footprint's)
    footprint = float(np.count_nonzero(ringed.inside)) * ringed.cell_mm ** 2
    assert ringed.missing_mm3 < ringed.deposited_mm3 < ringed.missing_mm3 + 1.6 * footprint * \
        (process.overbuild_mm + beads.process_bead(process).height_mm)

    # the default planner takes the ring layer; a second defect's layers are numbered on from it
    twice = lambda u, v: np.maximum(cap_depth(u - 60.0, v), slot(30, 20, 3.0, centre=(-60.0, 0.0))(u, v))  # noqa: E731
    dmap2, found = depth_map(twice, size_mm=(200.0, 80.0))
    inspection = _OneMap(dmap2, found)
    plans = job.plan_defect_beads(inspection, job.slice_defects(inspection, process), process)
    by_depth = sorted(plans, key=lambda dp: dp.defect.max_depth_mm)
    shallow, deep = by_depth
    assert len(shallow.layers) == 1 and all(b.closed or b.path is None or len(b.path) == 2 for b in shallow.beads)
    assert shallow.prediction.flatness_mm <= 0.5
    indices = [layer.index for dp in plans for layer in dp.layers]
    assert indices == list(range(1, len(indices) + 1))
    assert {b.layer for dp in plans for b in dp.beads} == set(indices)
    # the slot (3 mm, deeper than one ring layer) keeps its sliced layers
    assert len(deep.layers) == layers.layer_count(3.0, process.layer_height_mm, process.overbuild_mm)


class _OneMap:
    """What job.slice_defects and job.plan_defect_beads read of an inspection: its defects and
    the map of each (one here)."""

    def __init__(self, dmap, defects):
        self.dmap = dmap
        self.defects = defects

    def map_of(self, defect):
        return self.dmap


def test_a_flatness_target_tries_the_ring_layer(cap, process):
    dmap, defect, layer, rings = cap
    tuned = toolpath.tune(dmap, defect, process, 0.3, wide=True)
    ringed = [c for c in tuned.candidates if c.level_rings]
    assert len(ringed) == 1 and ringed[0].layers == 1
    assert tuned.choice is ringed[0]                      # the flattest here, though not 0.3 mm
    assert "1 layer of level rings" in tuned.reason
