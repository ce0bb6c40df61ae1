"""The `remanu` command line end to end: the demo against the analytic truth, inspect/plan on
generated scans in any pose, and bad input (exit 2, one line, nothing written)."""
import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from RemanuWorkbench.cli import main
from RemanuWorkbench.engine import cloud
from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.post import krl_check
from RemanuWorkbench.engine.sample import BallGroove, FlatPocket, scan_plate

INSPECT_DEFECT_KEYS = {"id", "volume_mm3", "max_depth_mm", "area_mm2", "centroid", "bbox_min", "bbox_max"}


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    proc = subprocess.run([sys.executable, "-m", "RemanuWorkbench.cli", "demo", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    return proc, out


def test_demo_finds_exactly_the_two_grooves(demo):
    proc, out = demo
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    truth = summary["sample"]["truth"]
    assert len(summary["defects"]) == 2 and len(truth) == 2
    assert sorted(t["defect"] for t in truth) == [1, 2]
    for t in truth:
        assert abs(t["volume_error_percent"]) < 2.0
        assert abs(t["max_depth_error_mm"]) < 0.05


def test_demo_summary_has_every_interface_field(demo):
    _, out = demo
    s = json.loads((out / "summary.json").read_text())
    assert {"points", "nominal", "defects", "layers", "totals", "prediction", "robot", "files"} <= set(s)
    assert {"type", "rms_mm", "params"} <= set(s["nominal"])
    assert all(INSPECT_DEFECT_KEYS <= set(d) for d in s["defects"])
    assert all({"index", "defect", "height_mm", "beads"} <= set(L) for L in s["layers"])
    assert all({"length_mm", "start", "end"} <= set(b) for L in s["layers"] for b in L["beads"])
    assert {"layers", "beads", "path_length_mm", "arc_time_s", "cycle_time_s", "deposit_volume_mm3",
            "defect_volume_mm3"} <= set(s["totals"])
    assert {"flatness_mm", "min_overbuild_mm", "underfill_area_mm2"} <= set(s["prediction"])
    assert {"model", "reachable", "min_joint_margin_deg", "collisions", "problems", "tool", "base"} <= set(s["robot"])
    assert set(s["robot"]["tool"]) == set("xyzabc") and set(s["robot"]["base"]) == set("xyzabc")
    # The simulation checked collisions with the plate and the table, and reports clearance and cycle time.
    assert "collisions" in s["robot"]["checks"] and s["robot"]["collisions"] == []
    assert s["robot"]["min_clearance_mm"] > 0 and s["robot"]["cycle_time_s"] > s["totals"]["arc_time_s"]
    for name in s["files"]:
        assert (out / name).is_file(), name
    assert {"report.html", "repair.FCStd", "REPAIR.src", "REPAIR.dat"} <= set(s["files"])


def test_demo_program_passes_krl_check_and_holds_the_planned_points(demo):
    _, out = demo
    report = krl_check.check_file(out / "REPAIR.src")
    assert report.ok, report.errors
    proc = subprocess.run([sys.executable, "-m", "RemanuWorkbench.cli", "krl", "check", str(out / "REPAIR.src")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["totals"]["beads"] == sum(len(L["beads"]) for L in s["layers"])


def test_demo_document_holds_scan_defects_and_toolpaths(demo):
    _, out = demo
    data = (out / "repair.FCStd").read_bytes()
    assert data[:2] == b"PK"  # an FCStd is a zip holding Document.xml
    import zipfile

    with zipfile.ZipFile(out / "repair.FCStd") as z:
        doc = z.read("Document.xml").decode()
    assert 'name="Scan"' in doc and 'name="Defect1"' in doc and 'name="Defect2"' in doc
    assert 'name="Layers"' in doc and 'name="Beads"' in doc
    # The defect solids as STEP, read back by FreeCAD's own kernel in a separate process.
    step = out / "defects.step"
    assert step.read_text(errors="replace").startswith("ISO-10303-21")
    assert step.stat().st_size < 8e6        # compact solids (36 MB when each cell was four triangles)
    script = ("import sys; sys.path.append('/usr/lib/freecad-python3/lib'); import FreeCAD, Part; "
              f"s = Part.read({str(step)!r}); print('SOLIDS', len(s.Solids), sum(x.Volume for x in s.Solids))")
    run = subprocess.run(["/usr/bin/python3", "-c", script], capture_output=True, text=True, timeout=300)
    count, volume = run.stdout.split("SOLIDS")[1].split()
    summary = json.loads((out / "summary.json").read_text())
    assert int(count) >= 2
    assert float(volume) == pytest.approx(sum(d["volume_mm3"] for d in summary["defects"]), rel=0.05)


def _scan_file(tmp_path, suffix=".ply", seed=4):
    grooves = (BallGroove((-30.0, 10.0), (20.0, 10.0), radius=9.0, depth=2.0),
               FlatPocket((40.0, -30.0), (25.0, 15.0), corner_radius=3.0, depth=1.5))
    pts, _ = scan_plate(grooves, (160.0, 120.0), 250_000, 0.03, 0.002, np.random.default_rng(seed))
    pose = Frame.from_rt(Rotation.random(random_state=seed).as_matrix(), [300.0, -120.0, 700.0])
    path = tmp_path / f"plate{suffix}"
    if suffix == ".ply":
        cloud.write_ply(path, pose.apply(pts))
    else:
        np.savetxt(path, pose.apply(pts), fmt="%.5f")
    return path, grooves


def test_inspect_json_in_any_pose(tmp_path, capsys):
    path, grooves = _scan_file(tmp_path, ".xyz")
    assert main(["inspect", str(path), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["points"] > 200_000 and result["nominal"]["type"] == "plane"
    assert len(result["defects"]) == 2
    assert all(INSPECT_DEFECT_KEYS <= set(d) for d in result["defects"])
    volumes = sorted(d["volume_mm3"] for d in result["defects"])
    truth = sorted(g.truth()["volume_mm3"] for g in grooves)
    assert np.allclose(volumes, truth, rtol=0.02)


def test_plan_writes_a_checked_program(tmp_path, capsys):
    path, _ = _scan_file(tmp_path, ".ply", seed=8)
    out = tmp_path / "out"
    status = main(["plan", str(path), "--out", str(out), "--name", "PLATE_A"])
    s = json.loads((out / "summary.json").read_text())
    assert s["robot"]["placement"].startswith("assumed")
    if status == 0:
        assert krl_check.check_file(out / "PLATE_A.src").ok
    else:
        assert status == 3 and s["problems"] and not (out / "PLATE_A.src").exists()


def test_plan_out_of_reach_exits_3_and_writes_no_program(tmp_path):
    path, _ = _scan_file(tmp_path, ".ply", seed=8)
    out = tmp_path / "far"
    status = main(["plan", str(path), "--out", str(out), "--base", "5000,0,0,0,0,0"])
    assert status == 3
    s = json.loads((out / "summary.json").read_text())
    assert s["robot"]["reachable"] is False and s["problems"]
    assert not list(out.glob("*.src")) and not list(out.glob("*.dat"))


def _bad(tmp_path, kind):
    p = tmp_path / {"empty": "e.ply", "truncated": "t.ply", "nan": "n.xyz", "text": "x.ply", "few": "f.xyz"}[kind]
    if kind == "empty":
        p.write_bytes(b"")
    elif kind == "truncated":
        cloud.write_ply(p, np.random.default_rng(0).uniform(0, 100, (1000, 3)))
        p.write_bytes(p.read_bytes()[:-500])
    elif kind == "nan":
        p.write_text("0 0 0\n1 0 0\nnan 1 0\n0 1 0\n")
    elif kind == "text":
        p.write_text("this is a text file, not a point cloud\n")
    elif kind == "few":
        np.savetxt(p, np.random.default_rng(0).uniform(0, 100, (12, 3)))
    return p


@pytest.mark.parametrize("kind", ["empty", "truncated", "nan", "text", "few"])
@pytest.mark.parametrize("command", ["inspect", "plan"])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, kind, command):
    path = _bad(tmp_path, kind)
    out = tmp_path / "out"
    args = [command, str(path)] + (["--out", str(out)] if command == "plan" else [])
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err
    assert not out.exists()


def test_bad_options_exit_2(tmp_path, capsys):
    path = _bad(tmp_path, "few")
    assert main(["plan", str(path), "--tool", "1,2,3"]) == 2
    assert "--tool" in capsys.readouterr().err
    assert main(["plan", str(path), "--process", "no-such-preset"]) == 2
    assert "no-such-preset" in capsys.readouterr().err


def test_run_job_file_with_relative_paths(tmp_path):
    path, _ = _scan_file(tmp_path, ".xyz", seed=12)
    job = tmp_path / "job.toml"
    job.write_text(f'scan = "{path.name}"\nnominal = "plane"\nthreshold = 0.2\nname = "PLATE_B"\nout = "result"\n')
    status = main(["run", str(job)])
    assert status in (0, 3)
    s = json.loads((tmp_path / "result" / "summary.json").read_text())
    assert len(s["defects"]) == 2
    assert ("PLATE_B.src" in s["files"]) == (status == 0)


def test_run_job_file_errors_name_the_file(tmp_path, capsys):
    job = tmp_path / "job.toml"
    job.write_text('scna = "x.ply"\n')
    assert main(["run", str(job)]) == 2
    err = capsys.readouterr().err
    assert str(job) in err and "scna" in err


def test_demo_calibrates_the_cell_before_planning(demo):
    _, out = demo
    s = json.loads((out / "summary.json").read_text())
    cal = s["calibration"]
    # Residuals reported beside the true errors; both at the level of the robot's repeatability.
    assert cal["tcp"]["poses"] == 6 and cal["tcp"]["rms_mm"] < 0.2
    assert cal["tcp"]["true_position_error_mm"] < 0.15
    assert cal["tcp"]["true_orientation_error_deg"] < 0.05
    assert len(cal["frame"]["residuals_mm"]) == 5 and cal["frame"]["outliers"] == []
    assert cal["frame"]["true_error_at_markers_mm"] < 0.2
    for at in cal["frame"]["at_defects"]:
        assert at["true_error_mm"] < 0.3 and at["expected_tre_mm"] > 0
    # The program is planned in robot base coordinates with the calibrated torch and frame.
    assert np.allclose([s["robot"]["tool"][k] for k in "xyz"], [cal["tcp"]["tcp"][k] for k in "xyz"], atol=1e-3)
    assert np.allclose([s["robot"]["base"][k] for k in "xyz"], [cal["frame"]["base"][k] for k in "xyz"], atol=1e-3)
    assert s["robot"]["placement"].startswith("calibrated")


def test_every_point_of_the_demo_program_is_reachable_by_an_independent_solver(demo):
    """The .dat's points, read back by the KRL parser, solved again by least squares over the
    URDF chain (not the closed form the planner used): reachable within the joint limits, with
    the Status the program gives."""
    from RemanuWorkbench.engine.robot.model import load_robot
    from RemanuWorkbench.engine.robot.numeric_ik import solve_flange, status_turn_from_chain

    _, out = demo
    s = json.loads((out / "summary.json").read_text())
    model = load_robot("kr5_arc")
    tool, base = Frame.from_dict(s["robot"]["tool"]), Frame.from_dict(s["robot"]["base"])
    motions = [m for m in krl_check.check_file(out / "REPAIR.src").motions() if m.frame is not None]
    assert len(motions) > 100
    previous = None
    for m in motions:
        flange = base @ m.frame @ tool.inverse()
        # Seeds: the previous point's solution, then wrist-up and wrist-down guesses facing the point.
        a1 = -np.degrees(np.arctan2(flange.translation[1], flange.translation[0]))
        seeds = ([previous] if previous is not None else []) + [
            np.array([a1, -60.0, 90.0, a4, a5, 0.0]) for a4 in (0.0, 90.0, -90.0) for a5 in (60.0, -60.0)]
        found = [sol for sol in (solve_flange(model, flange, start) for start in seeds) if sol.converged]
        assert found, f"{m.file}:{m.line}: {m.target} has no solution within the joint limits"
        same_status = [f for f in found if status_turn_from_chain(model, f.axes_deg)[0] == m.status]
        assert same_status, f"{m.file}:{m.line}: {m.target} has no solution with S {m.status}"
        previous = same_status[0].axes_deg


def test_defect_deeper_than_the_plate_is_refused(tmp_path, capsys):
    path, grooves = _scan_file(tmp_path, ".ply", seed=5)   # a 2 mm deep groove
    out = tmp_path / "out"
    assert main(["plan", str(path), "--part-thickness", "1.5", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "deep but the part is 1.5 mm thick" in err
    assert not out.exists()
