"""`remanu plan --flatness-target MM`: each defect planned with the layer count and travel speed
toolpath.tune chooses in the process's window, and what reaches the controller and summary.json
follows the choice. One small generated pocket (the scan of tests/test_patterns.py)."""
import json
import re

import pytest

from RemanuWorkbench.cli import main
from RemanuWorkbench.engine.process import PRESETS
from test_patterns import _pocket_scan


@pytest.fixture(scope="module")
def window(tmp_path_factory):
    """The scan and Table 1's process with a travel-speed window 0.2-0.3 m/min."""
    folder = tmp_path_factory.mktemp("tuning")
    preset = json.loads((PRESETS / "paw-a3.json").read_text())
    preset.update(name="paw-a3-window", min_travel_speed_m_min=0.2, max_travel_speed_m_min=0.3)
    process = folder / "window.json"
    process.write_text(json.dumps(preset))
    return _pocket_scan(folder), process, folder


def _plan(window, *options):
    scan, process, folder = window
    out = folder / ("out" + "".join(o.strip("-") for o in options))
    status = main(["plan", str(scan), "--process", str(process), "--out", str(out), *options])
    return status, out


def test_a_reachable_target_is_met_with_the_tuned_layers_and_speed(window, capsys):
    status, out = _plan(window, "--flatness-target", "0.45")
    assert status == 0
    summary = json.loads((out / "summary.json").read_text())
    (tuning,) = summary["tuning"]
    assert tuning["met"] and tuning["flatness_mm"] <= 0.45 and tuning["settings_tried"] > 3
    assert 0.2 <= tuning["travel_speed_m_min"] <= 0.3
    # the prediction of the beads planned is the one tune chose them by
    (predicted,) = summary["prediction"]["per_defect"]
    assert predicted["flatness_mm"] == pytest.approx(tuning["flatness_mm"], abs=1e-4)
    assert predicted["underfill_area_mm2"] == 0.0
    assert [layer["height_mm"] for layer in summary["layers"]] == pytest.approx([tuning["layer_height_mm"]] * tuning["layers"], abs=1e-4)
    assert len(summary["layers"]) == tuning["layers"]
    # welded at the tuned speed: $VEL.CP in m/s before every bead
    speeds = {float(v) for v in re.findall(r"\$VEL\.CP=([0-9.]+)\s*;\s*weld speed", (out / "REPAIR.src").read_text())}
    assert len(speeds) == 1 and speeds.pop() == pytest.approx(tuning["travel_speed_m_min"] / 60.0, abs=1e-6)
    # totals: metal and arc time of the tuned beads
    length = sum(b["length_mm"] for layer in summary["layers"] for b in layer["beads"])
    assert summary["totals"]["deposit_volume_mm3"] == pytest.approx(length * tuning["bead_area_mm2"], rel=1e-3)
    assert summary["totals"]["arc_time_s"] == pytest.approx(length / (tuning["travel_speed_m_min"] * 1000 / 60), rel=1e-3)
    out = capsys.readouterr().out
    assert "defect 1: tuned:" in out
    # the plan in a line per defect, and the robot check, as the summary has them
    assert (f"defect 1: {tuning['layers']} layers, {summary['totals']['beads']} beads; "
            f"predicted flatness {predicted['flatness_mm']:.3f} mm") in out
    assert "no underfill" in out and "robot KUKA KR5 arc: reachable, no collision, cycle time" in out


def test_an_unreachable_target_says_so_and_plans_the_flattest(window, capsys):
    status, out = _plan(window, "--flatness-target", "0.01")
    assert status == 0                          # no underfill: the plan is safe, only not as flat as asked
    (tuning,) = json.loads((out / "summary.json").read_text())["tuning"]
    assert not tuning["met"] and "no setting in the window reaches flatness <= 0.01 mm" in tuning["reason"]
    assert "defect 1: target not met:" in capsys.readouterr().out


@pytest.mark.parametrize("value", ["0", "-0.3", "flat", "nan"])
def test_a_bad_flatness_target_exits_2_with_one_line(window, capsys, value):
    scan, process, folder = window
    out = folder / "bad"
    assert main(["plan", str(scan), "--flatness-target", value, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--flatness-target" in err[0] and not out.exists()


def test_a_job_file_takes_the_flatness_target_and_names_itself_when_it_is_bad(window, capsys):
    from RemanuWorkbench.engine.job import JobSpec

    scan, process, folder = window
    good = folder / "tuned.toml"
    good.write_text(f'scan = "{scan.name}"\nprocess = "{process.name}"\nflatness_target = 0.4\n')
    assert JobSpec.from_toml(good).flatness_target_mm == 0.4
    bad = folder / "bad.toml"
    bad.write_text(f'scan = "{scan.name}"\nflatness_target = -1\n')
    assert main(["run", str(bad), "--out", str(folder / "never")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.toml" in err[0] and "flatness_target" in err[0]
    assert not (folder / "never").exists()
