"""Bead cross-sections and overlap in closed form, against ../shared/data/reference/
bead_overlap_reference.json (w = 10 mm, h = 3 mm; computed independently, by sampling) and
against the paper's Table 1."""
import json
import math

import numpy as np
import pytest

from RemanuWorkbench.engine import beads
from RemanuWorkbench.engine.process import load_process

KEYS = {"parabola": "parabola", "cosine": "cosine", "circular_arc": "circular_arc", "gaussian": "gaussian_w4sigma"}


@pytest.fixture(scope="module")
def reference(shared_data):
    return json.loads((shared_data / "reference" / "bead_overlap_reference.json").read_text())


def reference_bead(reference, kind):
    notes = reference["notes"]
    return beads.BeadShape(kind, notes["w_mm"], notes["h_mm"])


@pytest.mark.parametrize("kind", beads.PROFILES)
def test_area_and_flat_top_spacing_match_reference(reference, kind):
    bead = reference_bead(reference, kind)
    ref = reference[KEYS[kind]]
    assert bead.area_mm2 == pytest.approx(ref["area_mm2"], rel=1e-9)
    assert bead.flat_top_spacing_mm == pytest.approx(ref["FOM_d_mm"], rel=1e-9)
    assert bead.flat_top_spacing_mm / bead.width_mm == pytest.approx(ref["FOM_d_over_w"], rel=1e-9)


@pytest.mark.parametrize("kind", beads.PROFILES)
def test_closed_form_area_is_the_profile_integral(kind):
    bead = beads.BeadShape(kind, 7.3, 0.92)
    x = np.linspace(-bead.half_support_mm, bead.half_support_mm, 200_001)
    # the Gaussian's support (4 sigma either side) leaves out erfc(2 sqrt 2) = 6e-5 of its area
    assert np.trapezoid(bead.y(x), x) == pytest.approx(bead.area_mm2, rel=1e-4)


def test_arc_radius_matches_reference(reference):
    notes = reference["notes"]
    assert beads.arc_radius(notes["w_mm"], notes["h_mm"]) == pytest.approx(notes["arc_radius_mm"])


@pytest.mark.parametrize("kind", beads.PROFILES)
@pytest.mark.parametrize("case", ["FOM", "0.738w", "0.6w"])
def test_additive_ripple_of_many_beads_matches_reference(reference, kind, case):
    bead = reference_bead(reference, kind)
    ref = reference[KEYS[kind]][case]
    pv, mean = beads.ripple(bead, ref["d_mm"])
    assert pv == pytest.approx(ref["additive_PV"], rel=1e-3)
    assert mean == pytest.approx(ref["additive_mean"], rel=1e-3)
    assert mean == pytest.approx(ref["mass_layer_height"], rel=1e-4)    # the mean is A/L exactly


@pytest.mark.parametrize("kind", ["parabola", "cosine"])
@pytest.mark.parametrize("case", ["FOM", "0.738w", "0.6w"])
def test_envelope_valley_depth_matches_reference(reference, kind, case):
    bead = reference_bead(reference, kind)
    ref = reference[KEYS[kind]][case]
    assert beads.envelope_valley_depth(bead, ref["d_mm"]) == pytest.approx(ref["envelope_valley_depth"], rel=1e-6)


def test_superposition_of_n_beads_keeps_their_area():
    bead = beads.BeadShape("parabola", 7.3, 0.92)
    x = np.linspace(-10, 50, 60_001)
    z = beads.superpose(bead, 5.0, 7, x)
    assert np.trapezoid(z, x) == pytest.approx(7 * bead.area_mm2, rel=1e-6)
    assert z.max() > bead.height_mm            # at 5 mm < w the neighbours overlap


@pytest.mark.parametrize("kind", beads.PROFILES)
def test_height_for_area_inverts_area(kind):
    for width, height in [(7.3, 0.92), (10.0, 3.0), (4.0, 2.5)]:
        area = beads.bead_area(kind, width, height)
        assert beads.bead_height_for_area(kind, width, area) == pytest.approx(height, rel=1e-9)
        assert beads.BeadShape.from_area(kind, width, area).height_mm == pytest.approx(height, rel=1e-9)


def test_circular_arc_taller_than_a_half_circle():
    # h > w/2: the segment is more than a half disc, its area more than pi w^2 / 8
    assert beads.bead_area("circular_arc", 4.0, 3.0) > math.pi * 4.0 ** 2 / 8
    r = beads.arc_radius(4.0, 3.0)
    assert beads.bead_area("circular_arc", 4.0, 3.0) == pytest.approx(math.pi * r * r - beads.bead_area("circular_arc", 4.0, 2 * r - 3.0))


def test_overlap_relations():
    assert beads.bead_width_from_overlap(5.0, 0.315) == pytest.approx(7.299, abs=1e-3)
    assert beads.spacing_from_overlap(7.3, 0.315) == pytest.approx(5.0, abs=1e-3)
    assert beads.overlap_ratio(7.3, 5.0) == pytest.approx(0.315, abs=1e-3)
    assert beads.layer_height(4.5, 5.0) == pytest.approx(0.9)
    # the flat-top model of a parabola: L = 2w/3, i.e. an overlap ratio of 1/3
    bead = beads.BeadShape("parabola", 7.3, 0.9)
    assert beads.overlap_ratio(bead.width_mm, bead.flat_top_spacing_mm) == pytest.approx(1 / 3)


def test_table1_bead():
    process = load_process("paw-a3")
    bead = beads.process_bead(process)
    assert bead.kind == "parabola"
    assert bead.width_mm == pytest.approx(7.299, abs=1e-3)         # w = L / (1 - eta)
    assert bead.area_mm2 == pytest.approx(4.5)                     # A = L h
    assert bead.height_mm == pytest.approx(0.925, abs=1e-3)        # A = 2 w h_b / 3 (PAPER.md)
    assert beads.layer_height(bead.area_mm2, process.centre_spacing_mm) == pytest.approx(process.layer_height_mm)


def test_bead_from_the_wire_and_from_a_measured_bead():
    from dataclasses import replace

    process = load_process("paw-a3")
    wire = beads.wire_bead_area(1.2, 1.1, 0.2, 0.8)
    assert wire == pytest.approx(0.8 * math.pi * 0.36 * 5.5)
    from_wire = beads.process_bead(replace(process, deposition_efficiency=0.8))
    assert from_wire.area_mm2 == pytest.approx(wire)
    assert from_wire.width_mm == pytest.approx(process.bead_width_mm)
    measured = beads.process_bead(replace(process, bead_profile="cosine", measured_bead_width_mm=8.0,
                                          measured_bead_height_mm=1.1))
    assert (measured.width_mm, measured.height_mm) == (8.0, 1.1)
    assert measured.area_mm2 == pytest.approx(2 * 8.0 * 1.1 / math.pi)


def test_unknown_profile_is_refused():
    with pytest.raises(ValueError, match="unknown bead profile"):
        beads.bead_area("square", 1.0, 1.0)
