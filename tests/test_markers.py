"""Tooling-ball centres from a scan, and scanner marker lists."""
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from RemanuWorkbench.cli import main
from RemanuWorkbench.engine import calibration
from RemanuWorkbench.engine.errors import DegenerateInputError
from RemanuWorkbench.engine.markers import fit_sphere

DIAMETER = 12.7  # a 1/2 inch tooling ball
BALLS = np.array([[10.0, 5.0, 25.0], [-20.0, -5.0, 18.0], [20.0, 25.0, 30.0]])


def sphere_cap(rng, centre, radius, view, fraction, count):
    """``count`` points uniform by area on the cap of a sphere facing ``view`` that covers
    ``fraction`` of its surface (0.3: a cap of half-angle 66 deg)."""
    height = rng.uniform(1.0 - 2.0 * fraction, 1.0, count)
    azimuth = rng.uniform(0.0, 2 * np.pi, count)
    ring = np.sqrt(1.0 - height ** 2)
    local = np.column_stack([ring * np.cos(azimuth), ring * np.sin(azimuth), height])
    turn, _ = Rotation.align_vectors([view], [[0.0, 0.0, 1.0]])
    return centre + radius * turn.apply(local)


def cluttered_plate(rng, balls=BALLS, fraction=0.3, view=(0.6, 0.2, 0.77), noise_mm=0.02,
                    ball_points=2000, spacing=0.5):
    """A scanned plate (z = 0, 80 x 80 mm) with tooling balls on stems, each seen as a cap from
    one side, and clutter: a pin of the balls' radius lying on the plate, a 20 mm dome, a block,
    stray points. Noise (mm, per axis) on everything."""
    radius = DIAMETER / 2
    grid = np.arange(-40.0, 40.0, spacing)
    x, y = np.meshgrid(grid, grid)
    parts = [np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])]
    for centre in balls:
        parts.append(sphere_cap(rng, centre, radius, view, fraction, ball_points))
        height, angle = rng.uniform(0, centre[2] - radius, 600), rng.uniform(-np.pi / 2, np.pi / 2, 600)
        parts.append(np.column_stack([centre[0] + 2 * np.cos(angle), centre[1] + 2 * np.sin(angle), height]))
    along, angle = rng.uniform(-15, 15, 3000), rng.uniform(0, np.pi, 3000)
    parts.append(np.column_stack([along, -25 + radius * np.cos(angle), radius + radius * np.sin(angle)]))
    parts.append(sphere_cap(rng, np.array([-25.0, 20.0, 0.0]), 10.0, (0, 0, 1), 0.4, 2500))
    corner = rng.uniform(0, 1, (2000, 2))
    parts.append(np.column_stack([25 + 10 * corner[:, 0], -35 + 10 * corner[:, 1], np.full(2000, 8.0)]))
    parts.append(rng.uniform([-40, -40, 0], [40, 40, 30], (300, 3)))
    points = np.concatenate(parts)
    return points + rng.normal(0.0, noise_mm, points.shape)


def nearest_ball_error(marker, balls=BALLS):
    return float(np.min(np.linalg.norm(balls - marker.centre, axis=1)))


def test_sphere_fit_fixed_and_free_radius():
    rng = np.random.default_rng(0)
    points = sphere_cap(rng, np.array([1.0, 2.0, 3.0]), 5.0, (0, 1, 1), 0.3, 500)
    centre, radius, residuals = fit_sphere(points, [1.5, 2.5, 2.5], 5.0)
    np.testing.assert_allclose(centre, [1, 2, 3], atol=1e-9)
    assert radius == 5.0 and np.abs(residuals).max() < 1e-9
    centre, radius, _ = fit_sphere(points, [1.5, 2.5, 2.5], 4.0, fixed_radius=False)
    np.testing.assert_allclose(centre, [1, 2, 3], atol=1e-8)
    assert radius == pytest.approx(5.0, abs=1e-8)


def test_tooling_ball_caps_found_within_0_02_mm_on_a_cluttered_plate():
    """Each ball shows a 30 % cap from one side; 0.02 mm noise; the pin has the balls' radius."""
    markers = calibration.find_markers(cluttered_plate(np.random.default_rng(1)), DIAMETER)
    assert len(markers) == 3
    for marker in markers:
        assert nearest_ball_error(marker) < 0.02
        assert marker.radius_fit_mm == pytest.approx(DIAMETER / 2, abs=0.05)
        assert marker.rms_mm == pytest.approx(0.02, rel=0.2)        # the noise, nothing else
        assert marker.coverage == pytest.approx(0.3, abs=0.05)
        assert marker.points >= 1900 and np.all(marker.centre_std_mm < 0.005)
    assert [m.id for m in markers] == ["M1", "M2", "M3"]
    assert markers[0].centre[0] < markers[1].centre[0] < markers[2].centre[0]


def test_sparse_small_caps_are_still_found():
    rng = np.random.default_rng(2)
    markers = calibration.find_markers(cluttered_plate(rng, fraction=0.15, view=(0, -0.3, 1), ball_points=300),
                                       DIAMETER)
    assert len(markers) == 3 and max(nearest_ball_error(m) for m in markers) < 0.02


def test_another_diameter_finds_only_the_dome():
    markers = calibration.find_markers(cluttered_plate(np.random.default_rng(3)), 20.0)
    assert len(markers) == 1
    np.testing.assert_allclose(markers[0].centre, [-25.0, 20.0, 0.0], atol=0.02)


def test_nothing_spherical_gives_no_markers():
    rng = np.random.default_rng(4)
    plane = np.column_stack([rng.uniform(-50, 50, (5000, 2)), rng.normal(0, 0.02, 5000)])
    assert calibration.find_markers(plane, DIAMETER) == []


def test_marker_list_file_is_returned_as_it_is(tmp_path):
    path = tmp_path / "scanner_markers.csv"
    path.write_text("id,x,y,z\nR1,1.0,2.0,3.0\nR2,0.1,0.2,0.3\n")
    markers = calibration.find_markers_in_file(path, diameter_mm=DIAMETER)
    assert [m.id for m in markers] == ["R1", "R2"] and all(m.listed for m in markers)
    np.testing.assert_allclose(markers[1].centre, [0.1, 0.2, 0.3])
    in_metres = calibration.find_markers_in_file(path, diameter_mm=DIAMETER, units="m")
    np.testing.assert_allclose(in_metres[0].centre, [1000.0, 2000.0, 3000.0])
    assert calibration.markers_to_json(markers)["markers"][0]["rms_mm"] is None


def _write_xyz(path: Path, points):
    np.savetxt(path, points, fmt="%.5f")
    return path


def test_cli_markers_json_and_csv_usable_for_frame_calibration(tmp_path, capsys):
    scan = _write_xyz(tmp_path / "scan.xyz", cluttered_plate(np.random.default_rng(5), ball_points=1000, spacing=0.8))
    assert main(["markers", str(scan), "--diameter", str(DIAMETER), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["count"] == 3
    for entry in data["markers"]:
        assert np.min(np.linalg.norm(BALLS - entry["centre"], axis=1)) < 0.02
        assert {"id", "centre", "radius_fit_mm", "rms_mm", "points", "coverage"} <= set(entry)
    assert main(["markers", str(scan), "--diameter", str(DIAMETER)]) == 0
    listing = tmp_path / "s.csv"
    listing.write_text(capsys.readouterr().out)
    markers = calibration.read_markers_csv(listing)
    assert sorted(markers) == ["M1", "M2", "M3"]


def test_cli_markers_with_no_ball_exits_2_with_one_line(tmp_path, capsys):
    rng = np.random.default_rng(6)
    scan = _write_xyz(tmp_path / "plane.xyz", np.column_stack([rng.uniform(-50, 50, (3000, 2)), np.zeros(3000)]))
    assert main(["markers", str(scan), "--diameter", "12.7"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1
    assert "no tooling ball of diameter 12.7 mm" in captured.err and "--diameter" in captured.err
    with pytest.raises(DegenerateInputError):
        calibration.find_markers_in_file(scan, diameter_mm=12.7)


def test_cli_markers_inside_a_crop_box(tmp_path, capsys):
    """--crop keeps the balls inside the box (here the two at x > 0) and names the box when it
    holds none."""
    scan = _write_xyz(tmp_path / "scan.xyz", cluttered_plate(np.random.default_rng(5), ball_points=1000, spacing=0.8))
    assert main(["markers", str(scan), "--diameter", str(DIAMETER), "--crop", "0,-60,-20,60,60,60", "--json"]) == 0
    centres = np.array([m["centre"] for m in json.loads(capsys.readouterr().out)["markers"]])
    assert len(centres) == 2 and np.all(centres[:, 0] > 0)
    assert main(["markers", str(scan), "--diameter", str(DIAMETER), "--crop=-60,-60,40,60,60,60"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--crop" in err[0]
