"""Finish milling (engine/machining.py, gui/machining.py, `remanu machine`): a real FreeCAD CAM Job
and its G-code, checked from the G-code itself.

The part is the bundled sample (a ball-end groove and a flat pocket milled into a plate, tooling
balls), planned as `plan` plans it. The truths are independent of the machining code:
- the grooves' footprints come from the sample's own geometry (where the milled plate is more
  than 0.2 mm deep), mapped into the G-code frame through the sample's plate pose;
- the G-code is read here with a few lines of our own (modal G0/G1/G2/G3 and X Y Z words), not
  with engine.machining.read_gcode;
- the stock and nominal volumes are FreeCAD's own B-rep volumes of the saved document's solids,
  reopened in freecadcmd;
- the as-built case's deposit is what the test's "true" process (engine/sample.py, not the
  planner's model) laid on the plate's height field.
"""
from __future__ import annotations

import json
import os
import re
import subprocess

import numpy as np
import pytest
from shapely import LineString, Point, box
from shapely.ops import unary_union

from freecad_versions import REPO, VERSIONS, parametrized
from RemanuWorkbench.engine import beads, cloud, job, machining, sample
from RemanuWorkbench.engine.errors import RemanuError
from sample_jobs import plan_sample_job

WORK = REPO / ".freecad1" / "machining"          # in the checkout: both FreeCADs see it at this path
MODEL = beads.process_bead(job.load_process("paw-a3"))
TRUE = sample.TrueProcess(width_mm=MODEL.width_mm, height_mm=MODEL.height_mm, kind="parabola", drift=0.0)
FIELD_BOX = ((-115.0, -70.0), (100.0, 60.0))
LATER_VIEW = sample.scanner_at([-80.0, 120.0, 420.0], roll_deg=40.0)


# --- the G-code, read by the test ------------------------------------------------------------------
def cutting_moves(text: str):
    """[(x0, y0, z0, x1, y1, z1)] of the G1/G2/G3 moves (arcs as their chord: the test only needs
    their end points' Z and a conservative sweep), and the rapids' lowest Z while travelling."""
    pos, mode, cuts, rapid_z = [None, None, None], None, [], []
    for line in text.splitlines():
        line = re.sub(r"\(.*?\)", "", line.upper())
        for g in re.findall(r"G(\d+)", line):
            if g in ("0", "00", "1", "01", "2", "02", "3", "03"):
                mode = int(g)
        words = dict((k, float(v)) for k, v in re.findall(r"([XYZ])([-+]?\d*\.?\d+)", line))
        if not words:
            continue
        new = [words.get(k, p) for k, p in zip("XYZ", pos)]
        if None not in pos and None not in new:
            if mode in (1, 2, 3):
                cuts.append((*pos, *new))
            elif mode == 0 and (new[0], new[1]) != (pos[0], pos[1]):
                rapid_z.append(min(pos[2], new[2]))
        pos = new
    return np.array(cuts), min(rapid_z)


def truth_footprints(case, frame):
    """Each groove's footprint (shapely, G-code XY): the plate's cells more than 0.2 mm deep."""
    xs, ys = np.arange(-120.0, 120.0, 0.5), np.arange(-80.0, 80.0, 0.5)
    xx, yy = np.meshgrid(xs, ys)
    xy = np.column_stack([xx.ravel(), yy.ravel()])
    to_gcode = frame.inverse() @ case.plate_in_scanner
    out = []
    for g in case.grooves:
        deep = g.depth_at(xy) > 0.2
        pts = to_gcode.apply(np.column_stack([xy[deep], np.zeros(deep.sum())]))
        out.append(unary_union([box(x - 0.3, y - 0.3, x + 0.3, y + 0.3) for x, y in pts[::3, :2]]).buffer(0.3))
    return out


def reopen(freecad, document) -> dict:
    """Open ``document`` in ``freecad``'s freecadcmd, recompute it, and give the Job's operations'
    states and path lengths, and FreeCAD's volumes of the stock and the nominal."""
    script = f"""
import json, FreeCAD
doc = FreeCAD.openDocument({str(document)!r})
doc.recompute()
job = [o for o in doc.Objects if hasattr(o, "Operations") and hasattr(o, "Stock")][0]
print("REMANU_MACHINING=" + json.dumps({{
    "invalid": [o.Label for o in doc.Objects if "Invalid" in o.State],
    "operations": [[op.Label, len(op.Path.Commands)] for op in job.Operations.Group],
    "stock_volume": job.Stock.Shape.Volume, "model_volume": job.Model.Group[0].Shape.Volume,
    "tool_diameter": float(job.Tools.Group[0].Tool.Diameter)}}))
"""
    proc = subprocess.run(freecad.command(["freecadcmd", "-c", script], "/tmp"), capture_output=True, text=True,
                          timeout=600)
    out = proc.stdout + proc.stderr
    assert "REMANU_MACHINING=" in out, out[-3000:]
    return json.loads(out.split("REMANU_MACHINING=")[1].splitlines()[0])


def remanu(freecad, *args) -> subprocess.CompletedProcess:
    venv = ".venv" if freecad.root is None else ".venv-freecad1"
    return subprocess.run(freecad.command([str(REPO / venv / "bin" / "remanu"), *map(str, args)], str(REPO)),
                          capture_output=True, text=True, timeout=900)


# --- fixtures ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def welded(tmp_path_factory):
    """The sample planned into a job folder (with its tooling balls listed), every layer of the
    plan welded by the true process, and an as-built scan of that in another pose."""
    import shutil

    root = WORK / f"case-{os.getpid()}"             # make test runs the two FreeCADs' streams side by side
    shutil.rmtree(root, ignore_errors=True)
    root.mkdir(parents=True)
    jobdir = root / "job"
    case, first = plan_sample_job(jobdir)
    field = sample.PlateField.of(case.grooves, *FIELD_BOX)
    sample.lay_tracks(field, sample.plan_tracks(first), case.plate_in_scanner, TRUE)
    scan = root / "as_built.ply"
    cloud.write_ply(scan, sample.scan_as_built(field, LATER_VIEW, balls=case.cell.ball_centres_plate))
    yield {"case": case, "jobdir": jobdir, "first": first, "field": field, "scan": scan, "root": root}
    shutil.rmtree(root, ignore_errors=True)


# --- the CAM Job from the predicted deposit, in both FreeCADs ---------------------------------------
@pytest.mark.parametrize("freecad", parametrized())
def test_machine_the_predicted_deposit(welded, freecad):
    assert freecad.missing() is None, freecad.missing()
    out = welded["root"] / f"machining-{freecad.name}"
    proc = remanu(freecad, "machine", welded["jobdir"], "--out", out)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    record = json.loads((out / "summary.json").read_text())["machining"]
    assert record["stock"] == "predicted" and record["post"] == "linuxcnc"
    assert {"machining.FCStd", "REPAIR.ngc"} <= set(record["files"])
    frame = machining.Frame(np.array(record["frame"]))

    # The G-code, read here: no cutting move below the nominal; rapids travel above the stock.
    cuts, rapid_z = cutting_moves((out / "REPAIR.ngc").read_text())
    assert len(cuts) > 100
    assert min(cuts[:, 2].min(), cuts[:, 5].min()) >= -1e-3
    assert rapid_z > record["stock_top_mm"]
    # Every cutting move near the part's top sweeps the grooves' true footprints.
    radius = record["tool"]["diameter_mm"] / 2
    low = cuts[np.minimum(cuts[:, 2], cuts[:, 5]) < record["stock_top_mm"]]
    swept = unary_union([(Point(c[:2]) if np.allclose(c[:2], c[3:5]) else LineString([c[:2], c[3:5]]))
                         .buffer(radius) for c in low])
    for foot in truth_footprints(welded["case"], frame):
        assert foot.difference(swept).area < 0.01 * foot.area
    # ... and stays within the regions' margin (the regions' bounds, plus the tool's radius).
    for c in low:
        assert any(r["bounds_mm"][0] - 0.1 <= min(c[0], c[3]) and max(c[0], c[3]) <= r["bounds_mm"][2] + 0.1 and
                   r["bounds_mm"][1] - 0.1 <= min(c[1], c[4]) and max(c[1], c[4]) <= r["bounds_mm"][3] + 0.1
                   for r in record["regions"])

    # The document reopens in freecadcmd, its Job recomputes with the operations' paths.
    doc = reopen(freecad, out / "machining.FCStd")
    assert doc["invalid"] == []
    assert [name.split(" ")[0] for name, _ in doc["operations"]] == ["Roughing", "Finish"] * 2
    assert all(n > 5 for _, n in doc["operations"])
    assert doc["tool_diameter"] == pytest.approx(10.0)
    # Removed volume = stock minus nominal (FreeCAD's B-rep volumes) = the plan's predicted
    # overbuild (the job's own deposited minus missing volume), within 5 %.
    cad_removed = doc["stock_volume"] - doc["model_volume"]
    assert record["removed_volume_mm3"] == pytest.approx(cad_removed, rel=0.05)
    predicted = sum(d["deposited_volume_mm3"] - d["missing_volume_mm3"]
                    for d in json.loads((welded["jobdir"] / "summary.json").read_text())["prediction"]["per_defect"])
    assert record["removed_volume_mm3"] == pytest.approx(predicted, rel=0.05)
    assert record["removed_volume_gcode_mm3"] == pytest.approx(record["removed_volume_mm3"], rel=0.05)
    assert all(v > 0 for v in record["deposit_margin_mm"].values())
    assert len(record["probing"]["z_touch_off_mm"]) == 3


def test_machine_the_measured_as_built_surface_with_an_allowance(welded):
    freecad = VERSIONS[0]
    assert freecad.missing() is None, freecad.missing()
    out = welded["root"] / "machining-as-built"
    proc = remanu(freecad, "machine", welded["jobdir"], "--scan", welded["scan"], "--marker-diameter", 20,
                  "--allowance", 0.2, "--out", out)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    record = json.loads((out / "summary.json").read_text())["machining"]
    assert record["stock"] == "measured" and record["registration_rms_mm"] < 0.1
    cuts, _ = cutting_moves((out / "REPAIR.ngc").read_text())
    assert min(cuts[:, 2].min(), cuts[:, 5].min()) >= 0.2 - 1e-3
    # The measured stock is what the true process laid: its volume over the plate's top face.
    field = welded["field"]
    cell = (field.x[1] - field.x[0]) * (field.y[1] - field.y[0])
    laid_over = float(np.clip(field.z, 0, None).sum() * cell)
    assert record["stock_volume_mm3"] == pytest.approx(laid_over, rel=0.05)
    laid_over_allowance = float(np.clip(field.z - 0.2, 0, None).sum() * cell)
    assert record["removed_volume_mm3"] == pytest.approx(laid_over_allowance, rel=0.05)
    assert record["removed_volume_mm3"] < record["stock_volume_mm3"]


def test_bad_input_is_one_line_and_writes_nothing(welded, tmp_path):
    freecad = VERSIONS[0]
    out = tmp_path / "m"
    proc = remanu(freecad, "machine", tmp_path / "nojob", "--out", out)
    assert proc.returncode == 2 and not out.exists()
    assert proc.stderr.strip().count("\n") == 0 and "summary.json" in proc.stderr
    proc = remanu(freecad, "machine", welded["jobdir"], "--post", "no_such_post", "--out", out)
    assert proc.returncode != 0 and not (out / "machining.FCStd").exists() and "no_such_post" in proc.stderr


# --- the G-code check itself, on hand-made programs ------------------------------------------------
def a_plan(height=1.0):
    """A 20 x 10 mm deposit ``height`` high at the origin, one region around it, a 6 mm end mill."""
    x, y = np.arange(-14.75, 15.0, 0.5), np.arange(-9.75, 10.0, 0.5)
    xx, yy = np.meshgrid(x, y)
    heights = np.where((np.abs(xx) < 10) & (np.abs(yy) < 5), height, 0.0)
    deposit = machining.Deposit(defect=1, x=x, y=y, heights=heights)
    foot = box(-10, -5, 10, 5)
    tool = machining.load_milling_tool().with_diameter(6.0)
    region = machining.Region(defects=(1,), polygon=foot.buffer(3.0, join_style="mitre"), footprints={1: foot})
    return machining.MachiningPlan(job=REPO, frame=machining.Frame(), outline=box(-50, -50, 50, 50), thickness_mm=20,
                                   deposits=[deposit], regions=[region], tool=tool, allowance_mm=0.0, stock="predicted",
                                   program="T")


def raster(z=0.0, x0=-7.0, x1=7.0):
    """Back and forth along X at ``z``, rows 2 mm apart from Y −5 to 5: a 6 mm tool sweeps the
    deposit from edge to edge and stays inside the region."""
    lines = ["G21", "G90", "G0 Z5", f"G0 X{x0} Y-5", f"G1 Z{z}"]
    rows = np.arange(-5.0, 5.01, 2.0)
    for k, yv in enumerate(rows):
        lines.append(f"G1 X{x1 if k % 2 == 0 else x0} Y{yv}")
        if k + 1 < len(rows):
            lines.append(f"G1 Y{rows[k + 1]}")
    return "\n".join(lines + ["G0 Z5"])


def test_the_check_measures_what_a_raster_removes():
    plan = a_plan()
    check = machining.check_gcode(machining.read_gcode(raster(0.0)), plan)
    assert check.problems == [] and check.min_cut_z_mm == pytest.approx(0.0)
    assert check.coverage[1] == pytest.approx(1.0, abs=0.005)      # the corners lie on the tool's rim
    assert check.removed_volume_mm3 == pytest.approx(200.0, rel=0.03)      # 20 x 10 x 1 mm
    half = machining.check_gcode(machining.read_gcode(raster(0.5)), plan)
    assert half.removed_volume_mm3 == pytest.approx(100.0, rel=0.03)


def test_the_check_refuses_a_gouge_a_stray_cut_and_a_rapid_into_the_stock():
    plan = a_plan()
    assert "below the allowance" in machining.check_gcode(machining.read_gcode(raster(-0.2)), plan).problems[0]
    stray = machining.check_gcode(machining.read_gcode(raster(0.0, x1=15.0)), plan)
    assert any("leaves the cut regions" in p for p in stray.problems)
    rapid = machining.check_gcode(machining.read_gcode("G0 X-20 Y0 Z0.5\nG0 X20\nG1 Z0.2"), plan)
    assert any("rapid" in p for p in rapid.problems)


def test_read_gcode_follows_modal_moves_and_arcs():
    moves = machining.read_gcode("G21 G90\nG0 X0 Y0 Z5\nG1 Z0 F100\nX10\nG2 X20 Y0 I5 J0\nG0 Z5")
    assert moves.cutting.tolist()[:2] == [True, True] and not moves.cutting[-1]
    assert moves.end[1].tolist() == [10.0, 0.0, 0.0]
    arc = moves.end[moves.cutting][2:-1]                    # the clockwise half circle about (15, 0)
    assert np.allclose(np.hypot(arc[:, 0] - 15, arc[:, 1]), 5.0) and arc[:, 1].max() > 4.9
    with pytest.raises(RemanuError, match="G91"):
        machining.read_gcode("G91\nG1 X1 Y1 Z1")


def test_machining_presets_are_checked(tmp_path):
    bad = tmp_path / "tool.json"
    bad.write_text(json.dumps({"diameter_mm": -1}))
    with pytest.raises(RemanuError, match="tool.json"):
        machining.load_milling_tool(bad)
    with pytest.raises(RemanuError, match="no such preset"):
        machining.load_milling_tool("no-such-tool")
    assert machining.load_milling_tool().diameter_mm == 10.0
