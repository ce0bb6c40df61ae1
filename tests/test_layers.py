"""Slicing defects into layers: counts, heights, islands, narrow defects. Also the synthetic
deviation maps the bead and toolpath tests build their defects from (exact geometry, no scan)."""
import math

import numpy as np
import pytest

from RemanuWorkbench.engine import layers
from RemanuWorkbench.engine.defect import DeviationMap, find_defects
from RemanuWorkbench.engine.frames import Frame


def depth_map(depth, size_mm=(100.0, 60.0), cell_mm=1.0, threshold_mm=0.2):
    """A part-frame deviation map of ``size_mm`` (u, v) centred on the origin, with the depth
    (mm, positive: missing; NaN: no part) given by ``depth(u, v)`` at the cell centres, and the
    defects found in it (largest first)."""
    nu, nv = int(round(size_mm[0] / cell_mm)), int(round(size_mm[1] / cell_mm))
    u0, v0 = -size_mm[0] / 2, -size_mm[1] / 2
    uu, vv = np.meshgrid(u0 + (np.arange(nu) + 0.5) * cell_mm, v0 + (np.arange(nv) + 0.5) * cell_mm)
    deviation = -np.asarray(depth(uu, vv), float) * np.ones_like(uu)
    dmap = DeviationMap(part_frame=Frame.identity(), u0=u0, v0=v0, cell_mm=cell_mm, deviation=deviation,
                        counts=np.where(np.isfinite(deviation), 20, 0), raw=deviation)
    return dmap, find_defects(dmap, threshold_mm=threshold_mm)


def slot(length_mm, width_mm, depth_mm, centre=(0.0, 0.0)):
    """A rectangular slot with vertical walls along u."""
    return lambda u, v: np.where((np.abs(u - centre[0]) < length_mm / 2) & (np.abs(v - centre[1]) < width_mm / 2),
                                 depth_mm, 0.0)


@pytest.mark.parametrize("depth, height, overbuild", [(5.0, 0.9, 0.3), (3.0, 0.9, 0.3), (2.7, 0.9, 0.0),
                                                      (1.0, 0.8, 0.5), (0.5, 0.9, 0.3)])
def test_slot_gets_ceil_depth_plus_overbuild_over_height_layers(depth, height, overbuild):
    dmap, (defect,) = depth_map(slot(40, 20, depth))
    assert defect.max_depth_mm == pytest.approx(depth)
    for rule in ("at_most", "remainder", "full"):
        sliced = layers.slice_defect(dmap, defect, height, overbuild, heights=rule)
        assert len(sliced) == math.ceil((depth + overbuild) / height - 1e-9)
        assert sliced[0].base_mm == pytest.approx(-depth)
        assert [layer.level for layer in sliced] == list(range(len(sliced)))
        assert all(layer.height_mm <= height + 1e-9 for layer in sliced)
        if rule != "full":      # the last layer is adapted: the top is exactly the overbuild
            assert sliced[-1].top_mm == pytest.approx(overbuild)
        else:
            assert overbuild - 1e-9 <= sliced[-1].top_mm < overbuild + height


def test_even_heights_share_the_depth_and_indices_run_on():
    dmap, (defect,) = depth_map(slot(40, 20, 5.0))
    sliced = layers.slice_defect(dmap, defect, 0.9, 0.3, first_index=7)
    assert [layer.index for layer in sliced] == list(range(7, 13))
    assert np.allclose([layer.height_mm for layer in sliced], 5.3 / 6)
    assert all(layer.dmap is dmap and layer.source is defect for layer in sliced)
    # a vertical-walled slot: every layer covers the whole floor
    assert all(layer.region.area == pytest.approx(40 * 20) for layer in sliced)


def test_deep_layers_split_into_islands_joined_higher_up():
    # two 4 mm deep pits joined by a 1 mm deep channel: the deep layers have two islands
    pits = lambda u, v: np.maximum(np.maximum(slot(12, 10, 4.0, (-15, 0))(u, v), slot(12, 10, 4.0, (15, 0))(u, v)),
                                   slot(40, 4, 1.0)(u, v))
    dmap, (defect,) = depth_map(pits)
    sliced = layers.slice_defect(dmap, defect, 0.9, 0.3)
    deep = [layer for layer in sliced if layer.top_mm <= -1.0]
    shallow = [layer for layer in sliced if layer.top_mm > -1.0]
    assert deep and shallow
    assert all(len(layer.islands) == 2 for layer in deep)
    assert all(len(layer.islands) == 1 for layer in shallow)
    assert deep[0].islands[0].area == pytest.approx(120.0)


def test_narrow_shallow_defect_still_gets_a_layer():
    dmap, (defect,) = depth_map(slot(30, 2, 0.4))
    sliced = layers.slice_defect(dmap, defect, 0.9, 0.3)
    assert len(sliced) == 1 and sliced[0].region.area == pytest.approx(60.0)


def test_layer_heights_rules():
    assert np.allclose(layers.layer_heights(2.0, 0.9, 0.3, "remainder"), [0.9, 0.9, 0.5])
    assert np.allclose(layers.layer_heights(2.0, 0.9, 0.3, "full"), [0.9, 0.9, 0.9])
    assert np.allclose(layers.layer_heights(2.0, 0.9, 0.3, "at_most"), [2.3 / 3] * 3)
    # even: the count whose layers are nearest h by ratio (2.3 / 3 = 0.77 is nearer 0.9 than 1.15)
    assert np.allclose(layers.layer_heights(2.0, 0.9, 0.3, "even"), [2.3 / 3] * 3)
    assert np.allclose(layers.layer_heights(1.53, 0.9, 0.3, "even"), [1.83 / 2] * 2)    # not 3 of 0.61
    assert np.allclose(layers.layer_heights(1.2, 0.9, 0.3, "even"), [1.5 / 2] * 2)      # not 1 of 1.5
    assert np.allclose(layers.layer_heights(0.1, 0.9, 0.3, "even"), [0.4])
    with pytest.raises(Exception):
        layers.layer_heights(2.0, 0.9, 0.3, "thin")
