"""Torch TCP calibration: KUKA angles, pivot position, bad pose, orientation, degenerate sets, CLI."""
import json

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from RemanuWorkbench.cli import main
from RemanuWorkbench.engine import calibration
from RemanuWorkbench.engine.errors import DegenerateInputError, InputFileError
from RemanuWorkbench.engine.frames import Frame, kuka_abc_to_matrix

TRUE_TCP = np.array([12.0, -3.5, 310.0])     # flange frame, mm
TRUE_APEX = np.array([900.0, 50.0, 200.0])   # base frame, mm


def pivot_poses(rng, n, tcp=TRUE_TCP, apex=TRUE_APEX, tilt_deg=30.0, noise_mm=0.0, noise_deg=0.0):
    """n flange poses (base frame) with the tip ``tcp`` on ``apex``: the flange Z (the torch's
    direction here) pointing down, tilted by ``tilt_deg`` towards n directions round the apex,
    spun at random about the vertical; then noise on positions (mm, per axis) and angles (deg)."""
    down = Rotation.from_matrix(np.diag([1.0, -1.0, -1.0]))
    poses = []
    for k in range(n):
        heading = 2 * np.pi * k / n
        tilt = Rotation.from_rotvec(np.radians(tilt_deg) * np.array([np.cos(heading), np.sin(heading), 0]))
        spin = Rotation.from_euler("z", rng.uniform(-90, 90), degrees=True)
        rotation = (tilt * spin * down).as_matrix()
        position = apex - rotation @ tcp
        noisy = Rotation.from_rotvec(np.radians(noise_deg) * rng.normal(size=3)).as_matrix() @ rotation
        poses.append(Frame.from_rt(noisy, position + rng.normal(0.0, noise_mm, 3)))
    return poses


def write_poses(path, poses):
    rows = ["x,y,z,a,b,c"] + [",".join(f"{v:.9f}" for v in f.to_kuka()) for f in poses]
    path.write_text("\n".join(rows) + "\n")
    return path


def least_squares_pivot(poses):
    """An independent solver of the same problem: min over (t, q) of sum |R_i t + p_i - q|^2."""
    rotations = np.stack([f.rotation for f in poses])
    positions = np.stack([f.translation for f in poses])
    fun = lambda x: (rotations @ x[:3] + positions - x[3:]).ravel()  # noqa: E731
    start = np.concatenate([np.zeros(3), positions.mean(axis=0)])
    return least_squares(fun, start, xtol=1e-15, ftol=1e-15, gtol=1e-15).x


# --- KUKA angles ---------------------------------------------------------------------------------
def test_kuka_abc_matrix_matches_the_reference_example():
    expected = [[0.6124, 0.2803, 0.7392], [0.3536, 0.7392, -0.5732], [-0.7071, 0.6124, 0.3536]]
    np.testing.assert_allclose(kuka_abc_to_matrix(30, 45, 60), expected, atol=1e-4)
    frame = Frame.from_kuka(1, 2, 3, 30, 45, 60)
    np.testing.assert_allclose(frame.to_kuka(), (1, 2, 3, 30, 45, 60), atol=1e-9)


def test_kuka_gimbal_case_b_90_compares_matrices():
    np.testing.assert_allclose(kuka_abc_to_matrix(20, 90, 0), kuka_abc_to_matrix(0, 90, -20), atol=1e-12)
    np.testing.assert_allclose(kuka_abc_to_matrix(0, 90, 0)[:, 0], [0, 0, -1], atol=1e-12)
    for abc in [(20, 90, 0), (35, -90, 10), (-170, 90, 45)]:
        frame = Frame.from_kuka(0, 0, 0, *abc)
        assert Frame.from_kuka(*frame.to_kuka()).is_close(frame, tol_deg=1e-9)


# --- position ------------------------------------------------------------------------------------
def test_reference_pivot_set_recovers_its_tcp(shared_data):
    example = json.loads((shared_data / "reference" / "kr5_arc_reference_vectors.json").read_text())["tcp_pivot_example"]
    poses = [Frame.from_kuka(*p["flange_xyz_mm"], *p["flange_ABC_deg"]) for p in example["poses"]]
    result = calibration.calibrate_tcp(poses)
    # the set is printed to 1e-6 mm and 1e-6 deg: at 310 mm the angle rounding alone moves the
    # tip by up to 2.7e-6 mm, so its own residuals are ~3e-6 mm; the LS optimum is within that
    np.testing.assert_allclose(result.tool.translation, example["true_tcp_in_flange_mm"], atol=5e-6)
    np.testing.assert_allclose(result.tip_in_base, example["true_pivot_mm"], atol=5e-6)
    assert result.max_residual_mm < 1e-5 and result.bad_pose is None
    np.testing.assert_allclose(np.concatenate([result.tool.translation, result.tip_in_base]),
                               least_squares_pivot(poses), atol=1e-9)


def test_noise_free_synthetic_pivot_is_exact():
    result = calibration.calibrate_tcp(pivot_poses(np.random.default_rng(1), 4))
    np.testing.assert_allclose(result.tool.translation, TRUE_TCP, atol=1e-9)
    np.testing.assert_allclose(result.tip_in_base, TRUE_APEX, atol=1e-9)
    assert result.rms_mm < 1e-9


def test_noisy_pivot_is_the_least_squares_optimum_and_close_to_truth():
    rng = np.random.default_rng(7)
    poses = pivot_poses(rng, 8, noise_mm=0.03, noise_deg=0.01)
    result = calibration.calibrate_tcp(poses)
    optimum = least_squares_pivot(poses)
    np.testing.assert_allclose(result.tool.translation, optimum[:3], atol=1e-8)
    np.testing.assert_allclose(result.tip_in_base, optimum[3:], atol=1e-8)
    error = np.abs(result.tool.translation - TRUE_TCP)
    assert np.all(error < 4 * result.tcp_std_mm + 0.01) and np.linalg.norm(error) < 0.15
    assert 0.02 < result.rms_mm < 0.15 and result.bad_pose is None
    assert result.max_residual_mm == pytest.approx(result.residuals_mm.max())
    assert result.condition_number < 10 and "well conditioned" in result.conditioning_words()


def test_one_bad_pose_is_found_named_and_left_out():
    rng = np.random.default_rng(3)
    poses = pivot_poses(rng, 6, noise_mm=0.03, noise_deg=0.01)
    clean = calibration.calibrate_tcp(poses)
    bad = poses[3]
    poses[3] = Frame.from_rt(bad.rotation, bad.translation + [1.5, -1.0, 0.8])  # tip not on the apex
    result = calibration.calibrate_tcp(poses)
    assert result.suspect_pose == 4 and not result.used[3] and result.used.sum() == 5
    assert result.bad_pose.residual_mm > 1.5 and result.bad_pose.rms_with_mm > 3 * result.rms_mm
    assert np.linalg.norm(result.tool.translation - TRUE_TCP) < 0.2
    assert np.linalg.norm(result.tool.translation - clean.tool.translation) < 0.15
    assert any(line.startswith("  pose 4 looks bad") for line in result.summary_lines())
    data = result.to_json()
    assert data["suspect_pose"] == 4 and data["poses"] == 6 and data["poses_used"] == 5
    assert len(data["residuals_mm"]) == 6 and data["residuals_mm"][3] == pytest.approx(result.bad_pose.residual_mm)


def test_a_clean_noisy_set_has_no_bad_pose():
    rng = np.random.default_rng(11)
    flagged = [calibration.calibrate_tcp(pivot_poses(rng, n, noise_mm=0.03, noise_deg=0.01)).suspect_pose
               for n in (5, 6, 8, 10) for _ in range(10)]
    assert flagged.count(None) >= 39


# --- degenerate sets ------------------------------------------------------------------------------
def _one_line(excinfo):
    message = str(excinfo.value)
    assert "\n" not in message and len(message) < 300
    return message


def test_fewer_than_three_poses_are_refused():
    with pytest.raises(DegenerateInputError) as excinfo:
        calibration.calibrate_tcp(pivot_poses(np.random.default_rng(0), 2))
    assert "at least 3" in _one_line(excinfo)


def test_poses_with_one_orientation_are_refused():
    rotation = kuka_abc_to_matrix(10, 80, 20)
    poses = [Frame.from_rt(rotation, TRUE_APEX - rotation @ TRUE_TCP + [0.01 * k, 0, 0]) for k in range(5)]
    with pytest.raises(DegenerateInputError) as excinfo:
        calibration.calibrate_tcp(poses)
    assert "same orientation" in _one_line(excinfo)


@pytest.mark.parametrize("axis, name", [("x", "flange X axis"), ("z", "flange Z axis")])
def test_poses_rotating_about_one_flange_axis_are_refused(axis, name):
    start = Rotation.from_euler("ZYX", [15, 70, -30], degrees=True)
    poses = []
    for angle in (0, 40, 80, 120, 170):
        rotation = (start * Rotation.from_euler(axis, angle, degrees=True)).as_matrix()
        poses.append(Frame.from_rt(rotation, TRUE_APEX - rotation @ TRUE_TCP))
    with pytest.raises(DegenerateInputError) as excinfo:
        calibration.calibrate_tcp(poses)
    message = _one_line(excinfo)
    assert name in message and "undetermined" in message


def test_weak_tilt_is_named_in_words():
    rng = np.random.default_rng(5)
    poses = pivot_poses(rng, 6, tilt_deg=4.0, noise_mm=0.03, noise_deg=0.01)
    result = calibration.calibrate_tcp(poses)
    assert result.conditioning.tilt_deg[0] < 10.0 and result.condition_number > 10
    assert any("tilt the torch more" in note for note in result.notes)
    # the weak direction is the tip-offset part of the stacked system's last singular vector
    stacked = np.concatenate([np.stack([f.rotation for f in poses]),
                              np.broadcast_to(-np.eye(3), (6, 3, 3))], axis=2).reshape(-1, 6)
    _, singular, vt = np.linalg.svd(stacked)
    assert abs(vt[-1, :3] @ result.conditioning.weak_axis) / np.linalg.norm(vt[-1, :3]) > 0.999
    assert result.condition_number == pytest.approx(singular[0] / singular[-1])
    # torch along flange Z, tilted 4 deg: the offset along Z is the weak one, and it is said so
    assert result.conditioning.weak_axis_name == "flange Z axis"
    assert "weakest direction is the flange Z axis" in result.conditioning_words()


# --- orientation ---------------------------------------------------------------------------------
TRUE_TOOL_ROTATION = Rotation.from_euler("ZYX", [4.0, -12.0, 2.5], degrees=True).as_matrix()  # R_6T


def test_orientation_from_a_plane_parallel_to_base_xy_is_exact():
    rng = np.random.default_rng(2)
    flange_rotation = np.diag([1.0, -1.0, -1.0]) @ TRUE_TOOL_ROTATION.T   # R_06 with tool Z down
    plane_pose = Frame.from_rt(flange_rotation, [700.0, 0.0, 500.0])
    result = calibration.calibrate_tcp(pivot_poses(rng, 5), plane_pose=plane_pose)
    np.testing.assert_allclose(result.tool.rotation, TRUE_TOOL_ROTATION, atol=1e-12)
    np.testing.assert_allclose(result.tool.translation, TRUE_TCP, atol=1e-9)
    data = result.to_json()
    expected = Frame.from_rt(TRUE_TOOL_ROTATION, TRUE_TCP).to_dict()
    assert all(data["tcp"][k] == pytest.approx(expected[k], abs=1e-9) for k in "xyzabc")
    np.testing.assert_allclose(data["tool_matrix"], result.tool.matrix)


def test_orientation_from_a_tilted_plane_keeps_the_turn_closest_to_the_parallel_case():
    normal = Rotation.from_euler("xy", [15, -20], degrees=True).apply([0.0, 0.0, 1.0])
    plane_pose = Frame.from_kuka(650, 20, 400, 35, 60, -150)
    rotation, description = calibration.tool_orientation(plane_pose, normal)
    tool_in_base = plane_pose.rotation @ rotation                        # R_0T
    np.testing.assert_allclose(tool_in_base[:, 2], -normal, atol=1e-12)  # torch along -normal
    np.testing.assert_allclose(tool_in_base @ tool_in_base.T, np.eye(3), atol=1e-12)
    # of all turns about the torch axis, the chosen one is nearest to R_0T = diag(1, -1, -1)
    def distance_deg(turn_deg):
        turned = tool_in_base @ Rotation.from_euler("z", turn_deg, degrees=True).as_matrix()
        return Rotation.from_matrix(np.diag([1.0, -1.0, -1.0]) @ turned).magnitude()
    turns = np.linspace(-180, 180, 721)
    assert abs(turns[np.argmin([distance_deg(t) for t in turns])]) < 0.5
    assert "not measured" in description
    # the normal +Z is the parallel case exactly
    parallel, _ = calibration.tool_orientation(plane_pose, [0, 0, 2.0])
    np.testing.assert_allclose(parallel, plane_pose.rotation.T @ np.diag([1.0, -1.0, -1.0]), atol=1e-12)


def test_tool_data_for_a_controller_with_tool_direction_x():
    flange_rotation = np.diag([1.0, -1.0, -1.0]) @ TRUE_TOOL_ROTATION.T
    result = calibration.calibrate_tcp(pivot_poses(np.random.default_rng(4), 5),
                                       plane_pose=Frame.from_rt(flange_rotation, np.zeros(3)))
    along_x = result.tool_data("x")
    np.testing.assert_allclose(along_x.rotation[:, 0], result.tool.rotation[:, 2], atol=1e-12)
    np.testing.assert_allclose(along_x.translation, result.tool.translation)
    assert result.tool_data("z").is_close(result.tool)
    line = result.summary_lines(tool_number=3, tool_direction="x")[-1]
    x, y, z, a, b, c = along_x.to_kuka()
    assert line.startswith(f"TOOL_DATA[3]={{X {x:.4f},Y {y:.4f},Z {z:.4f},A {a:.4f},B {b:.4f},C {c:.4f}}}")


# --- files and command line ----------------------------------------------------------------------
def test_read_poses_csv_round_trip_and_errors(tmp_path):
    poses = pivot_poses(np.random.default_rng(0), 4)
    read = calibration.read_poses_csv(write_poses(tmp_path / "poses.csv", poses))
    assert all(a.is_close(b, tol_mm=1e-8, tol_deg=1e-8) for a, b in zip(read, poses))
    cases = {"x,y,z,a,b\n1,2,3,4,5\n": "c missing",
             "x,y,z,a,b,c\n1,2,3,4,5,6\n1,2,oops,4,5,6\n": "line 3, column z: 'oops' is not a number",
             "x,y,z,a,b,c\n1,2,3,nan,5,6\n": "line 2, column a: nan is not a finite number",
             "x,y,z,a,b,c\n1,2,3\n": "line 2: 3 fields",
             "x,y,z,a,b,c\n": "no data rows", "": "empty"}
    for k, (text, problem) in enumerate(cases.items()):
        path = tmp_path / f"bad{k}.csv"
        path.write_text(text)
        with pytest.raises(InputFileError) as excinfo:
            calibration.read_poses_csv(path)
        assert str(path) in str(excinfo.value) and problem in str(excinfo.value)


def test_cli_calibrate_tcp_json(tmp_path, capsys):
    path = write_poses(tmp_path / "poses.csv", pivot_poses(np.random.default_rng(8), 5))
    assert main(["calibrate", "tcp", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {"tcp", "tip_in_base", "rms_mm", "max_residual_mm", "residuals_mm", "poses"} <= set(data)
    assert set(data["tcp"]) == set("xyzabc") and data["tcp"]["a"] is None
    np.testing.assert_allclose([data["tcp"][k] for k in "xyz"], TRUE_TCP, atol=1e-6)
    assert data["poses"] == 5 and len(data["residuals_mm"]) == 5


def test_cli_calibrate_tcp_with_plane_pose_and_text(tmp_path, capsys):
    path = write_poses(tmp_path / "poses.csv", pivot_poses(np.random.default_rng(8), 5))
    assert main(["calibrate", "tcp", str(path), "--plane-pose", "700,0,500,0,0,180", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert all(data["tcp"][k] == pytest.approx(0.0, abs=1e-9) for k in "abc")  # flange Z already down
    assert main(["calibrate", "tcp", str(path), "--tool-number", "2"]) == 0
    out = capsys.readouterr().out
    assert "TOOL_DATA[2]={X 12.0000,Y -3.5000,Z 310.0000," in out


def test_cli_calibrate_tcp_with_a_tilted_plane(tmp_path, capsys):
    path = write_poses(tmp_path / "poses.csv", pivot_poses(np.random.default_rng(8), 5))
    assert main(["calibrate", "tcp", str(path), "--plane-pose", "700,0,500,0,10,180",
                 "--plane-normal", "0,-0.17364818,0.98480775", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert "not measured" in data["orientation"]
    tool = np.array(data["tool_matrix"])[:3, :3]
    np.testing.assert_allclose(kuka_abc_to_matrix(0, 10, 180) @ tool[:, 2], [0, 0.17364818, -0.98480775],
                               atol=1e-8)
    assert main(["calibrate", "tcp", str(path), "--plane-normal", "0,0,1"]) == 2
    assert "plane pose" in capsys.readouterr().err


def test_cli_degenerate_poses_exit_2_with_one_line(tmp_path, capsys):
    rotation = kuka_abc_to_matrix(0, 90, 0)
    same = [Frame.from_rt(rotation, TRUE_APEX - rotation @ TRUE_TCP) for _ in range(4)]
    path = write_poses(tmp_path / "same.csv", same)
    assert main(["calibrate", "tcp", str(path), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1 and "same orientation" in captured.err
    (tmp_path / "bad.csv").write_text("x,y,z\n1,2,3\n")
    assert main(["calibrate", "tcp", str(tmp_path / "bad.csv")]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and "bad.csv" in captured.err
