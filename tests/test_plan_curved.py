"""Planning on a curved nominal: a worn shaft's wear band gets coaxial layers, the torch follows
the surface normal, and the prediction shows no underfill."""
import numpy as np
import pytest

from RemanuWorkbench.engine import cloud
from RemanuWorkbench.engine.job import JobSpec, plan
from RemanuWorkbench.engine.sample import WearBand, scan_shaft

RADIUS = 40.0


@pytest.fixture(scope="module")
def shaft_plan(tmp_path_factory):
    band = WearBand(centre_deg=0.0, centre_z=0.0, arc_deg=120.0, length=30.0, depth=0.8)
    points = scan_shaft(RADIUS, 200.0, defects=(band,), views_deg=(0.0,), n_points=300_000,
                        rng=np.random.default_rng(3))
    path = tmp_path_factory.mktemp("shaft") / "shaft.ply"
    cloud.write_ply(path, points)
    return plan(JobSpec(scan=path, nominal="cylinder", out=path.parent / "out"))


def test_wear_band_is_found_on_the_cylinder(shaft_plan):
    nominal = shaft_plan.inspection.nominal
    assert nominal.kind == "cylinder"
    assert nominal.to_json()["params"]["radius_mm"] == pytest.approx(RADIUS, abs=0.02)
    assert len(shaft_plan.defect_plans) == 1
    assert shaft_plan.defect_plans[0].defect.max_depth_mm == pytest.approx(0.8, abs=0.05)


def test_layers_are_coaxial_and_the_torch_follows_the_normal(shaft_plan):
    nominal = shaft_plan.inspection.nominal
    axis_point, axis = nominal.origin, nominal.axis
    dp = shaft_plan.defect_plans[0]
    fitted = nominal.radius_mm
    layer_radius = {L.index: fitted + L.base_mm for L in dp.layers}
    assert len(layer_radius) >= 1
    # Without a calibrated base the program is in the part's work frame: map back to the scan.
    from RemanuWorkbench.engine.job import work_frame

    to_scan = work_frame(shaft_plan.inspection)
    for wp in shaft_plan.program.passes:
        for pose in wp.points:
            p = to_scan.apply(pose.translation)
            radial = (p - axis_point) - np.dot(p - axis_point, axis) * axis
            # Every weld point lies on its layer's coaxial shell ...
            assert np.linalg.norm(radial) == pytest.approx(layer_radius[wp.layer], abs=1e-6)
            # ... and the torch (tool Z) points at the axis, against the outward normal.
            torch = to_scan.apply_vector(pose.rotation[:, 2])
            assert torch @ (radial / np.linalg.norm(radial)) < -0.999


def test_prediction_shows_no_underfill(shaft_plan):
    prediction = shaft_plan.prediction_json()
    assert prediction["underfill_area_mm2"] == 0.0
    assert prediction["min_overbuild_mm"] >= 0.0
