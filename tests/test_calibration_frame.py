"""Scanner-to-robot frame: SVD fit, wrong marker, degenerate sets, expected TRE, record, CLI."""
import json

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from RemanuWorkbench.cli import main
from RemanuWorkbench.engine import calibration
from RemanuWorkbench.engine.errors import DegenerateInputError, InputFileError
from RemanuWorkbench.engine.frames import Frame

SCANNER_TO_BASE = Frame.from_kuka(812.0, -140.0, 95.0, 33.0, -4.0, 178.0)


def marker_sets(rng, n, noise_mm=0.0):
    """{id: scanner (3,)}, {id: robot base (3,)} for n markers spread over a 300 x 200 x 40 mm
    table, with independent noise (mm, per axis) in both."""
    scanner = rng.uniform([-150, -100, 0], [150, 100, 40], (n, 3))
    robot = SCANNER_TO_BASE.apply(scanner)
    ids = [f"M{k + 1}" for k in range(n)]
    return (dict(zip(ids, scanner + rng.normal(0, noise_mm, (n, 3)))),
            dict(zip(ids, robot + rng.normal(0, noise_mm, (n, 3)))))


def write_markers(path, markers):
    path.write_text("id,x,y,z\n" + "".join(f"{i},{p[0]:.6f},{p[1]:.6f},{p[2]:.6f}\n" for i, p in markers.items()))
    return path


def least_squares_frame(scanner, robot):
    """An independent solver: min over (rotation vector, t) of sum |R p_i + t - q_i|^2."""
    p = np.stack([scanner[i] for i in scanner])
    q = np.stack([robot[i] for i in scanner])
    fun = lambda x: (Rotation.from_rotvec(x[:3]).apply(p) + x[3:] - q).ravel()  # noqa: E731
    x = least_squares(fun, np.concatenate([np.zeros(3), q.mean(0) - p.mean(0)]),
                      xtol=1e-15, ftol=1e-15, gtol=1e-15).x
    return Frame.from_rt(Rotation.from_rotvec(x[:3]).as_matrix(), x[3:])


def test_noise_free_frame_is_exact():
    result = calibration.calibrate_frame(*marker_sets(np.random.default_rng(0), 4))
    assert result.frame.is_close(SCANNER_TO_BASE, tol_mm=1e-9, tol_deg=1e-9)
    assert result.rms_mm < 1e-9 and result.outliers == []


def test_noisy_frame_is_the_least_squares_optimum_and_close_to_truth():
    scanner, robot = marker_sets(np.random.default_rng(1), 6, noise_mm=0.03)
    result = calibration.calibrate_frame(scanner, robot)
    assert result.frame.is_close(least_squares_frame(scanner, robot), tol_mm=1e-8, tol_deg=1e-8)
    assert result.frame.is_close(SCANNER_TO_BASE, tol_mm=0.1, tol_deg=0.05)
    assert np.linalg.det(result.frame.rotation) == pytest.approx(1.0)
    # at the marker centroid the frame is as good as its expected TRE says
    centroid = result.scanner_points.mean(axis=0)
    error = np.linalg.norm(result.frame.apply(centroid) - SCANNER_TO_BASE.apply(centroid))
    assert error < 4 * result.tre_mm and result.outliers == []


def test_reflection_guard_keeps_a_rotation():
    rng = np.random.default_rng(2)
    scanner = rng.uniform(-100, 100, (5, 3))
    mirrored = scanner * [1, 1, -1]  # a left-handed copy: no rotation maps one onto the other
    frame = calibration.fit_rigid_transform(scanner, mirrored)
    assert np.linalg.det(frame.rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(frame.rotation @ frame.rotation.T, np.eye(3), atol=1e-12)


def test_one_wrong_marker_is_found_named_and_left_out():
    scanner, robot = marker_sets(np.random.default_rng(3), 6, noise_mm=0.03)
    robot["M4"] = robot["M4"] + [2.0, -1.0, 0.5]  # touched the wrong marker, or mistyped
    result = calibration.calibrate_frame(scanner, robot)
    assert result.outliers == ["M4"] and result.outlier.residual_mm > 2.0
    assert result.frame.is_close(SCANNER_TO_BASE, tol_mm=0.1, tol_deg=0.05)
    data = result.to_json()
    assert data["outliers"] == ["M4"] and data["residuals_mm"]["M4"] > 2.0 and data["markers_used"] == 5
    assert any("marker M4 looks wrong" in line for line in result.summary_lines())


def test_wrong_marker_needs_leave_one_out_not_a_residual_threshold():
    # with all six markers in the fit, the wrong one pulls the frame towards itself and its
    # residual is no larger than a few others'; leaving it out reveals it
    scanner, robot = marker_sets(np.random.default_rng(4), 5, noise_mm=0.02)
    robot["M2"] = robot["M2"] + [0.0, 0.0, 1.5]
    p = np.stack(list(scanner.values()))
    q = np.stack(list(robot.values()))
    pulled = np.linalg.norm(calibration.fit_rigid_transform(p, q).apply(p) - q, axis=1)
    assert pulled[1] < 1.5 / 2
    assert calibration.calibrate_frame(scanner, robot).outliers == ["M2"]


def test_clean_noisy_sets_have_no_outlier():
    rng = np.random.default_rng(5)
    flagged = sum(bool(calibration.calibrate_frame(*marker_sets(rng, n, noise_mm=0.03)).outliers)
                  for n in (5, 6, 8) for _ in range(20))
    assert flagged <= 1


def test_unmatched_ids_are_reported():
    scanner, robot = marker_sets(np.random.default_rng(6), 4)
    scanner["S9"] = np.array([1.0, 2.0, 3.0])
    robot["R7"] = np.array([4.0, 5.0, 6.0])
    result = calibration.calibrate_frame(scanner, robot)
    assert result.scanner_only == ("S9",) and result.robot_only == ("R7",)
    assert result.to_json()["unmatched"] == {"scanner_only": ["S9"], "robot_only": ["R7"]}
    assert sorted(result.to_json()["residuals_mm"]) == ["M1", "M2", "M3", "M4"]


def _one_line(excinfo):
    message = str(excinfo.value)
    assert "\n" not in message and len(message) < 300
    return message


def test_degenerate_marker_sets_are_refused():
    scanner, robot = marker_sets(np.random.default_rng(7), 4)
    two = {k: scanner[k] for k in ("M1", "M2")}
    with pytest.raises(DegenerateInputError) as excinfo:
        calibration.calibrate_frame({**two, "X": np.zeros(3)}, robot)
    assert ">= 3 markers" in _one_line(excinfo) and "only in the scanner file: X" in str(excinfo.value)

    line = {f"M{k}": np.array([10.0 * k, 5.0 * k, 1.0 * k]) for k in range(1, 6)}
    with pytest.raises(DegenerateInputError) as excinfo:
        calibration.calibrate_frame(line, {k: SCANNER_TO_BASE.apply(v) for k, v in line.items()})
    assert "collinear in the scanner file" in _one_line(excinfo)

    coincident = dict(scanner, M3=scanner["M1"] + 1e-4)
    with pytest.raises(DegenerateInputError) as excinfo:
        calibration.calibrate_frame(coincident, robot)
    assert "M1 and M3 coincide" in _one_line(excinfo)


def test_markers_in_different_units_are_refused():
    scanner, robot = marker_sets(np.random.default_rng(8), 4)
    with pytest.raises(DegenerateInputError) as excinfo:
        calibration.calibrate_frame({k: v / 1000.0 for k, v in scanner.items()}, robot)
    assert "different units" in _one_line(excinfo)


# --- expected errors (Fitzpatrick, West & Maurer 1998) ----------------------------------------------
def test_fitzpatrick_example_prediction(shared_data):
    example = json.loads((shared_data / "reference" / "kr5_arc_reference_vectors.json").read_text())["fitzpatrick_example"]
    fiducials = np.array(example["fiducials_mm"])
    fle = example["FLE_rms_mm"]
    assert calibration.expected_tre(fiducials, example["target_mm"], fle) == pytest.approx(example["TRE_rms_pred_mm"], rel=1e-9)
    assert calibration.expected_fre(fle, len(fiducials)) == pytest.approx(example["FRE_rms_pred_mm"], rel=1e-9)
    tre_many = calibration.expected_tre(fiducials, np.array([example["target_mm"]] * 2), fle)
    np.testing.assert_allclose(tre_many, example["TRE_rms_pred_mm"], rtol=1e-9)


def test_fitzpatrick_prediction_matches_monte_carlo(shared_data):
    example = json.loads((shared_data / "reference" / "kr5_arc_reference_vectors.json").read_text())["fitzpatrick_example"]
    fiducials = np.array(example["fiducials_mm"])
    target = np.array(example["target_mm"])
    fle = example["FLE_rms_mm"]
    rng = np.random.default_rng(9)
    trials = 3000
    tre2, fre2, fle_estimates = np.empty(trials), np.empty(trials), np.empty(trials)
    for k in range(trials):
        measured = fiducials + rng.normal(0, fle / np.sqrt(3), fiducials.shape)  # 3D RMS = FLE
        frame = calibration.fit_rigid_transform(measured, fiducials)
        tre2[k] = np.sum((frame.apply(target) - target) ** 2)
        fre2[k] = np.mean(np.sum((frame.apply(measured) - fiducials) ** 2, axis=1))
    tre_mc, fre_mc = np.sqrt(tre2.mean()), np.sqrt(fre2.mean())
    assert tre_mc == pytest.approx(example["TRE_rms_pred_mm"], rel=0.05)
    assert tre_mc == pytest.approx(example["TRE_rms_montecarlo_mm"], rel=0.05)
    assert fre_mc == pytest.approx(example["FRE_rms_pred_mm"], rel=0.05)
    # FLE from FRE: <FRE^2> = (1 - 2/N) FLE^2
    assert calibration.fle_from_fre(fre_mc, len(fiducials)) == pytest.approx(fle, rel=0.05)


def test_frame_reports_tre_at_a_target_and_accepts_a_given_fle():
    scanner, robot = marker_sets(np.random.default_rng(10), 5, noise_mm=0.02)
    result = calibration.calibrate_frame(scanner, robot, target=[400.0, 0.0, 0.0], fle_mm=0.05)
    fiducials = np.stack(list(scanner.values()))
    assert result.fle_given and result.tre_mm == pytest.approx(calibration.expected_tre(fiducials, [400, 0, 0], 0.05))
    assert result.tre_mm > result.tre_at(fiducials.mean(axis=0))  # far from the markers: worse
    estimated = calibration.calibrate_frame(scanner, robot)
    assert not estimated.fle_given and estimated.tre_at_what == "the marker centroid"
    assert estimated.fle_mm == pytest.approx(calibration.fle_from_fre(estimated.rms_mm, 5))


# --- files, record and command line ------------------------------------------------------------------
def test_read_markers_csv_matches_by_id_and_reports_errors(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("# exported\nID;X;Y;Z;quality\nB;4;5;6;ok\nA;1;2;3;ok\n")
    markers = calibration.read_markers_csv(path)
    assert list(markers) == ["B", "A"]
    np.testing.assert_allclose(markers["A"], [1, 2, 3])
    cases = {"id,x,y,z\nA,1,2,3\nA,4,5,6\n": "line 3: marker id 'A' appears twice (first on line 2)",
             "name,x,y,z\nA,1,2,3\n": "id missing", "id,x,y,z\n,1,2,3\n": "line 2: empty id",
             "id,x,y,z\nA,1,inf,3\n": "line 2, column y: inf is not a finite number"}
    for k, (text, problem) in enumerate(cases.items()):
        bad = tmp_path / f"bad{k}.csv"
        bad.write_text(text)
        with pytest.raises(InputFileError) as excinfo:
            calibration.read_markers_csv(bad)
        assert problem in str(excinfo.value) and str(bad) in str(excinfo.value)


def test_calibration_record_round_trip_and_update(tmp_path):
    path = tmp_path / "cell.json"
    tip_offset, apex = np.array([5.0, 1.0, 250.0]), np.array([800.0, 0.0, 100.0])
    rotations = Rotation.from_euler("ZYX", [[0, 90, 0], [30, 70, 10], [-40, 65, -20], [100, 80, 0]],
                                    degrees=True).as_matrix()
    tcp = calibration.calibrate_tcp([Frame.from_rt(r, apex - r @ tip_offset) for r in rotations])
    calibration.write_calibration_record(path, tcp=tcp)
    tool, base = calibration.read_calibration_record(path)
    assert base is None and tool.is_close(Frame.from_rt(np.eye(3), tcp.tool.translation))
    assert json.loads(path.read_text())["tool"]["a"] is None  # orientation not calibrated
    frame = calibration.calibrate_frame(*marker_sets(np.random.default_rng(1), 4))
    calibration.write_calibration_record(path, frame=frame)  # keeps the tool
    tool, base = calibration.read_calibration_record(path)
    assert tool is not None and base.is_close(frame.frame)
    record = json.loads(path.read_text())
    assert record["frame_calibration"]["rms_mm"] == pytest.approx(frame.rms_mm)
    assert record["tcp_calibration"]["residuals_mm"] == pytest.approx(tcp.residuals_mm.tolist())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cell.json"]  # no temporary left
    given_tool, given_base = Frame.from_kuka(1, 2, 300, 0, 90, 0), Frame.from_kuka(800, 0, 50, 90, 0, 180)
    calibration.write_calibration_record(path, tcp=given_tool, frame=given_base, update=False)
    tool, base = calibration.read_calibration_record(path)
    assert tool.is_close(given_tool, tol_mm=1e-9, tol_deg=1e-9) and base.is_close(given_base)
    assert "tcp_calibration" not in json.loads(path.read_text())
    (tmp_path / "broken.json").write_text("{\"tool\": {\"x\": 1}}")
    with pytest.raises(InputFileError):
        calibration.read_calibration_record(tmp_path / "broken.json")


def test_cli_calibrate_frame_json_and_text(tmp_path, capsys):
    scanner, robot = marker_sets(np.random.default_rng(12), 6, noise_mm=0.02)
    robot["M5"] = robot["M5"] + [0.0, 3.0, 0.0]
    s, r = write_markers(tmp_path / "s.csv", scanner), write_markers(tmp_path / "r.csv", robot)
    assert main(["calibrate", "frame", "--scanner", str(s), "--robot", str(r), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {"base", "matrix", "rms_mm", "residuals_mm", "outliers", "tre_mm"} <= set(data)
    assert set(data["base"]) == set("xyzabc") and data["outliers"] == ["M5"]
    assert Frame(np.array(data["matrix"])).is_close(SCANNER_TO_BASE, tol_mm=0.1, tol_deg=0.05)
    assert Frame.from_dict(data["base"]).is_close(Frame(np.array(data["matrix"])), tol_mm=1e-9, tol_deg=1e-9)
    assert main(["calibrate", "frame", "--scanner", str(s), "--robot", str(r), "--target", "0,0,0",
                 "--base-number", "4"]) == 0
    out = capsys.readouterr().out
    assert "BASE_DATA[4]={X " in out and "marker M5 looks wrong" in out


def test_cli_calibrate_frame_collinear_exit_2(tmp_path, capsys):
    line = {f"M{k}": np.array([10.0 * k, 0.0, 0.0]) for k in range(1, 5)}
    s = write_markers(tmp_path / "s.csv", line)
    r = write_markers(tmp_path / "r.csv", {k: SCANNER_TO_BASE.apply(v) for k, v in line.items()})
    assert main(["calibrate", "frame", "--scanner", str(s), "--robot", str(r), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1 and "collinear" in captured.err
