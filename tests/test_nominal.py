"""Nominal surfaces: the common interface (round trips, normals, exact area and volume elements),
robust fits of planes, cylinders, spheres, cones and free-form surfaces to generated scans in
arbitrary poses, what `auto` picks, and the errors on inputs that define no surface."""
import json
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.spatial.transform import Rotation

from RemanuWorkbench.engine import nominal, sample
from RemanuWorkbench.engine.errors import DegenerateInputError, RemanuError
from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.nominal import (ConeNominal, CylinderNominal, FreeformNominal, PlaneNominal,
                                            SphereNominal)

NOISE_MM = 0.03


def _random_pose(seed) -> Frame:
    rng = np.random.default_rng(seed)
    return Frame.from_rt(Rotation.random(random_state=seed).as_matrix(), rng.uniform(-500, 500, 3))


def _seen_from(eye, seed) -> Frame:
    """Part -> scanner for a scanner near ``eye`` (part frame), rolled at random: the scanner
    sits at the origin of the points, as a real scan's frame has it."""
    rng = np.random.default_rng(seed)
    return sample.scanner_at(np.asarray(eye, float) + rng.normal(0.0, 20.0, 3), roll_deg=rng.uniform(-180, 180))


def _wavy(xy):
    return 4.0 * np.sin(xy[:, 0] / 45.0) * np.cos(xy[:, 1] / 60.0) + 0.0008 * xy[:, 0] ** 2


# --------------------------------------------------------------------------- the interface

def _freeform(frame):
    knots = np.r_[[-60.0] * 3, np.linspace(-60, 60, 7), [60.0] * 3]
    coefficients = np.random.default_rng(4).normal(0.0, 3.0, (9, 9))
    return FreeformNominal(frame, knots, knots, coefficients, 0.0, 1.0)


NOMINALS = {
    "plane": lambda f: PlaneNominal(f, 0.0, 1.0),
    "shaft": lambda f: CylinderNominal(f, 40.0, 0.0, 1, 0.0, 1.0),
    "bore": lambda f: CylinderNominal(f, 25.0, 0.0, -1, 0.0, 1.0),
    "taper": lambda f: ConeNominal(f, 40.0, 12.0, 1, 0.0, 1.0),
    "conical seat": lambda f: ConeNominal(f, 30.0, 30.0, -1, 0.0, 1.0),
    "ball": lambda f: SphereNominal(f, 30.0, 1, 0.0, 1.0),
    "ball seat": lambda f: SphereNominal(f, 30.0, -1, 0.0, 1.0),
    "free-form": _freeform,
}


@pytest.fixture(params=sorted(NOMINALS))
def surface(request):
    return NOMINALS[request.param](_random_pose(17))


def _surface_points(n=200, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-30, 30, n), rng.uniform(-30, 30, n), rng.uniform(-2, 2, n)])


def test_surface_coordinates_round_trip(surface):
    uvw = _surface_points()
    points = surface.from_surface(uvw)
    assert np.allclose(surface.to_surface(points), uvw, atol=1e-9)
    assert np.allclose(surface.from_surface(surface.to_surface(points)), points, atol=1e-9)


def test_normals_are_outward_unit_vectors_along_which_the_deviation_grows(surface):
    uv = _surface_points()[:, :2]
    on_surface = surface.from_surface(np.column_stack([uv, np.zeros(len(uv))]))
    normals = surface.normal_at(uv)
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
    assert np.allclose(surface.signed_deviation(on_surface), 0.0, atol=1e-9)
    for step in (1e-3, -1e-3):
        assert np.allclose(surface.signed_deviation(on_surface + step * normals), step, atol=1e-8)


def _jacobian(surface, uvw, h=1e-5):
    """(n, 3, 3) d(point)/d(u, v, w) by central differences."""
    columns = []
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        columns.append((surface.from_surface(uvw + e) - surface.from_surface(uvw - e)) / (2 * h))
    return np.stack(columns, axis=2)


def test_area_and_volume_elements_are_those_of_the_surface_map(surface):
    uvw = _surface_points(60)
    jac = _jacobian(surface, uvw)
    assert np.allclose(surface.volume_element(uvw[:, :2], uvw[:, 2]), np.abs(np.linalg.det(jac)), rtol=1e-6)
    on_surface = np.column_stack([uvw[:, :2], np.zeros(len(uvw))])
    jac0 = _jacobian(surface, on_surface)
    area = np.linalg.norm(np.cross(jac0[:, :, 0], jac0[:, :, 1]), axis=1)
    assert np.allclose(surface.area_element(uvw[:, :2]), area, rtol=1e-6)


def test_column_volume_integrates_the_volume_element_exactly(surface):
    uvw = _surface_points(12)
    exact = [quad(lambda t: surface.volume_element(p[None, :2], np.array([t]))[0], p[2], 0.0)[0] for p in uvw]
    assert np.allclose(surface.column_volume(uvw[:, :2], uvw[:, 2]), exact, rtol=1e-10, atol=1e-12)


def test_shaft_column_is_the_unrolled_one_shrunk_to_the_worn_radius():
    shaft = NOMINALS["shaft"](Frame.identity())
    d = 0.8
    # An annular sector of angle 1/R: (R² − (R − d)²) / (2R), i.e. d·(R − d/2)/R.
    assert shaft.column_volume(np.array([[3.0, 5.0]]), np.array([-d]))[0] == pytest.approx(
        (40.0 ** 2 - (40.0 - d) ** 2) / (2 * 40.0), rel=1e-12)


def test_json_has_type_rms_and_params(surface):
    doc = json.loads(json.dumps(surface.to_json()))
    assert set(doc) == {"type", "rms_mm", "params"}
    assert doc["type"] == surface.kind and "inlier_fraction" in doc["params"]
    assert "\n" not in surface.describe()


# --------------------------------------------------------------------------- fits to scans

R_SHAFT, R_SEAT, R_TAPER, TAPER_DEG = 40.0, 30.0, 40.0, 10.0


@pytest.fixture(scope="module")
def shaft():
    """A worn shaft seen from one side: wear band 0.8 mm deep over 30 mm and 120 deg, a pit."""
    band = sample.WearBand(centre_deg=0.0, centre_z=-40.0, arc_deg=120.0, length=30.0, depth=0.8)
    pit = sample.BallPit((R_SHAFT + 6.0, 0.0, 50.0), 8.0)
    points = sample.scan_shaft(R_SHAFT, 200.0, (band, pit), views_deg=(0.0,), n_points=200_000,
                               noise_mm=NOISE_MM, rng=np.random.default_rng(1))
    pose = _seen_from([400.0, 0.0, 0.0], 1)
    return pose.apply(points), pose


@pytest.fixture(scope="module")
def seat():
    """A ball seat R 30 with a dent 1.5 mm deep."""
    dent = sample.BallPit((0.0, 25.5 * math.sin(0.5), -25.5 * math.cos(0.5)), 6.0)
    points = sample.scan_ball_seat(R_SEAT, 60.0, (dent,), n_points=200_000, noise_mm=NOISE_MM,
                                   rng=np.random.default_rng(2))
    pose = _seen_from([0.0, 0.0, 250.0], 2)
    return pose.apply(points), pose


@pytest.fixture(scope="module")
def taper():
    points = sample.scan_shaft(R_TAPER, 150.0, (), views_deg=(0.0,), half_angle_deg=TAPER_DEG,
                               n_points=200_000, noise_mm=NOISE_MM, rng=np.random.default_rng(3))
    pose = _seen_from([400.0, 0.0, 0.0], 3)
    return pose.apply(points), pose


@pytest.fixture(scope="module")
def plate():
    grooves = (sample.BallGroove((-40.0, 20.0), (-40.0, 20.0), radius=8.0, depth=2.0),
               sample.FlatPocket((30.0, -15.0), (40.0, 12.0), corner_radius=3.0, depth=2.5))
    points, _ = sample.scan_plate(grooves, (200.0, 150.0), 200_000, NOISE_MM, 0.0, np.random.default_rng(4))
    pose = _random_pose(4)
    return pose.apply(points), pose


@pytest.fixture(scope="module")
def sheet():
    pit = sample.BallPit((20.0, -15.0, _wavy(np.array([[20.0, -15.0]]))[0] + 8.0), 10.0)
    points = sample.scan_sheet(_wavy, (200.0, 150.0), (pit,), n_points=200_000, noise_mm=NOISE_MM,
                               rng=np.random.default_rng(5))
    pose = _seen_from([30.0, -60.0, 380.0], 5)
    return pose.apply(points), pose


@pytest.mark.parametrize("part,kind", [("plate", "plane"), ("shaft", "cylinder"), ("seat", "sphere"),
                                       ("taper", "cone"), ("sheet", "freeform")])
def test_auto_recognises_the_surface(request, part, kind):
    points, _ = request.getfixturevalue(part)
    assert nominal.fit_nominal(points, "auto", source=part).kind == kind


def test_worn_shaft_gives_radius_and_axis(shaft):
    points, pose = shaft
    fit = nominal.fit_nominal(points, "cylinder")
    assert isinstance(fit, CylinderNominal) and fit.sense == 1
    assert abs(fit.radius_mm - R_SHAFT) < 0.02
    true_axis = pose.rotation[:, 2]
    assert math.degrees(math.acos(min(1.0, abs(fit.axis @ true_axis)))) < 0.01
    offset = pose.translation - fit.origin          # the true axis passes through the part origin
    assert np.linalg.norm(offset - (offset @ fit.axis) * fit.axis) < 0.02
    assert fit.rms_mm == pytest.approx(NOISE_MM, rel=0.1)
    assert fit.period_u == pytest.approx(2 * math.pi * fit.radius_mm)


def test_ball_seat_gives_radius_centre_and_material_outside(seat):
    points, pose = seat
    fit = nominal.fit_nominal(points, "sphere")
    assert isinstance(fit, SphereNominal) and fit.sense == -1
    assert abs(fit.radius_mm - R_SEAT) < 0.02
    assert np.linalg.norm(fit.centre - pose.translation) < 0.02
    assert fit.to_json()["params"]["material"] == "outside"


def test_taper_gives_half_angle_and_radius(taper):
    points, pose = taper
    fit = nominal.fit_nominal(points, "cone")
    assert isinstance(fit, ConeNominal) and fit.sense == 1
    assert abs(fit.half_angle_deg - TAPER_DEG) < 0.02
    # Radius where the part's z = 0 plane cuts the fitted axis (the generator's reference).
    z = (pose.translation - fit.origin) @ fit.axis
    assert abs(fit.radius_mm + z * math.tan(math.radians(fit.half_angle_deg)) - R_TAPER) < 0.02
    assert fit.axis @ pose.rotation[:, 2] > 0.9999      # Z towards the wide end


def test_free_form_sheet_fits_to_the_noise(sheet):
    points, _ = sheet
    fit = nominal.fit_nominal(points, "freeform")
    assert fit.rms_mm == pytest.approx(NOISE_MM, rel=0.1)
    assert fit.inlier_fraction > 0.97


def test_scan_normals_decide_the_material_side():
    points = sample.scan_ball_seat(R_SEAT, 60.0, (), n_points=40_000, noise_mm=NOISE_MM,
                                   rng=np.random.default_rng(6))
    pose = _random_pose(6)
    towards_centre = pose.apply_vector(-points / np.linalg.norm(points, axis=1)[:, None])
    scan = pose.apply(points)
    assert nominal.fit_sphere(scan, normals=towards_centre).sense == -1
    assert nominal.fit_sphere(scan, normals=-towards_centre).sense == 1


def test_a_flat_scan_is_no_cylinder_or_sphere(plate):
    points, _ = plate
    for kind in ("cylinder", "sphere"):
        with pytest.raises(DegenerateInputError) as err:
            nominal.fit_nominal(points, kind, source="plate.ply")
        assert str(err.value).startswith("plate.ply: ") and "\n" not in str(err.value)


@pytest.mark.parametrize("kind", ["plane", "cylinder", "sphere", "cone", "freeform", "auto"])
def test_too_few_points(kind):
    with pytest.raises(DegenerateInputError, match="too few") as err:
        nominal.fit_nominal(np.random.default_rng(0).uniform(0, 10, (20, 3)), kind, source="tiny.xyz")
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("kind", ["plane", "cylinder", "sphere", "cone", "freeform", "auto"])
def test_points_on_a_line(kind):
    t = np.linspace(0, 100, 500)
    with pytest.raises(DegenerateInputError, match="line") as err:
        nominal.fit_nominal(np.column_stack([t, 2 * t, -t]), kind, source="line.xyz")
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("kind,message", [("torus", "unknown kind"), ("part.step#Face6", "part.step: no such file"),
                                          ("good.stl", "good.stl: no such file")])
def test_kinds_that_are_not_fitted(kind, message):
    with pytest.raises(RemanuError, match=message) as err:
        nominal.fit_nominal(np.zeros((200, 3)), kind)
    assert "\n" not in str(err.value) and not isinstance(err.value, DegenerateInputError)
