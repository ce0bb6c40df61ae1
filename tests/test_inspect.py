"""Nominal plane and defects against exact ground truth: generated plates in arbitrary poses."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from RemanuWorkbench.engine import cloud, defect, nominal
from RemanuWorkbench.engine.errors import DegenerateInputError
from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.sample import BallGroove, FlatPocket, scan_plate


def _inspect(points, threshold=0.2):
    c = cloud.remove_statistical_outliers(cloud.Cloud(points=points))
    nom = nominal.fit_plane(c.points)
    dmap = defect.deviation_map(c.points, nom, cell_mm=1.0)
    return nom, defect.find_defects(dmap, threshold_mm=threshold, min_area_mm2=5.0), dmap


def _pose(seed):
    rng = np.random.default_rng(seed)
    return Frame.from_rt(Rotation.random(random_state=seed).as_matrix(), rng.uniform(-500, 500, 3))


CASES = {
    "pit and slot": (BallGroove((-40.0, 20.0), (-40.0, 20.0), radius=8.0, depth=2.0),   # spherical pit
                     FlatPocket((30.0, -15.0), (40.0, 12.0), corner_radius=3.0, depth=2.5)),
    "diagonal groove": (BallGroove((-50.0, -40.0), (40.0, 35.0), radius=12.0, depth=1.5),),
    "three pits": (BallGroove((-60.0, 0.0), (-60.0, 0.0), radius=6.0, depth=1.2),
                   BallGroove((0.0, 30.0), (0.0, 30.0), radius=10.0, depth=2.5),
                   FlatPocket((50.0, -30.0), (20.0, 20.0), corner_radius=4.0, depth=1.0)),
}


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("seed,noise", [(1, 0.02), (7, 0.05)])
def test_defects_match_the_analytic_truth_in_any_pose(name, seed, noise):
    grooves = CASES[name]
    rng = np.random.default_rng(seed)
    points, _ = scan_plate(grooves, (200.0, 150.0), 400_000, noise, 0.002, rng)
    pose = _pose(seed)
    nom, found, _ = _inspect(pose.apply(points))
    assert len(found) == len(grooves)
    # The fitted plane is the plate's top face, normal out of the material.
    assert pose.rotation[:, 2] @ nom.normal > 1 - 1e-7
    for g in grooves:
        t = g.truth()
        centre = pose.apply([*t["centre_xy"], -t["max_depth_mm"] / 2])
        d = min(found, key=lambda d: np.linalg.norm(d.centroid - centre))
        assert d.volume_mm3 == pytest.approx(t["volume_mm3"], rel=0.02), t["kind"]
        assert abs(d.max_depth_mm - t["max_depth_mm"]) < 0.05
        assert d.area_mm2 == pytest.approx(t["area_mm2"], rel=0.12)
        assert np.all(d.bbox_min <= centre + 1e-6) and np.all(d.bbox_max >= centre - 1e-6)


def test_sound_plate_has_no_defects():
    points, _ = scan_plate((), (200.0, 150.0), 300_000, 0.05, 0.003, np.random.default_rng(3))
    nom, found, dmap = _inspect(_pose(3).apply(points))
    assert found == []
    assert nom.rms_mm == pytest.approx(0.05, rel=0.15)


def test_defects_are_separated_and_sorted_by_volume():
    grooves = CASES["three pits"]
    points, _ = scan_plate(grooves, (200.0, 150.0), 300_000, 0.03, 0.0, np.random.default_rng(5))
    _, found, _ = _inspect(points)
    volumes = [d.volume_mm3 for d in found]
    assert volumes == sorted(volumes, reverse=True)
    assert [d.id for d in found] == [1, 2, 3]


def test_defect_solid_is_watertight_and_holds_the_volume():
    grooves = CASES["pit and slot"]
    points, _ = scan_plate(grooves, (200.0, 150.0), 300_000, 0.03, 0.0, np.random.default_rng(9))
    _, found, dmap = _inspect(points)
    for d in found:
        solid = defect.defect_solid(dmap, d)
        assert solid.is_watertight
        assert solid.volume == pytest.approx(d.volume_mm3, rel=0.05)


def test_too_few_points_for_a_plane():
    with pytest.raises(DegenerateInputError, match="too few"):
        nominal.fit_plane(np.random.default_rng(0).uniform(0, 10, (20, 3)), source="tiny.xyz")


def test_collinear_points_have_no_plane():
    t = np.linspace(0, 100, 500)
    with pytest.raises(DegenerateInputError, match="line"):
        nominal.fit_plane(np.column_stack([t, 2 * t, -t]), source="line.xyz")
