"""Pass patterns through the faces: `remanu plan --pattern/--alternate/--raster-angle` (and the job
file's keys) reach the planner; polyline beads (contour rings) keep their path in summary.json and
are drawn along it in the report. One small generated pocket, planned once (about 5 s)."""
import json
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from shapely.geometry import box

from RemanuWorkbench.cli import build_parser, main
from RemanuWorkbench.engine import beads, cloud, job, report, toolpath
from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.sample import FlatPocket, scan_plate

plt = report._pyplot()   # Agg, as the report draws


def _pocket_scan(folder, seed=3):
    """A 80 x 60 mm plate with one 30 x 16 x 1.2 mm pocket, scanned in a random pose."""
    pocket = FlatPocket((0.0, 0.0), (30.0, 16.0), corner_radius=3.0, depth=1.2)
    pts, _ = scan_plate((pocket,), (80.0, 60.0), 60_000, 0.02, 0.0, np.random.default_rng(seed))
    pose = Frame.from_rt(Rotation.random(random_state=seed).as_matrix(), [200.0, -50.0, 400.0])
    path = folder / "pocket.ply"
    cloud.write_ply(path, pose.apply(pts))
    return path


@pytest.fixture(scope="module")
def contour_run(tmp_path_factory):
    """`remanu plan --pattern contour_raster --alternate offset --raster-angle 30` on the pocket;
    what the planner was asked for, and the report's figures before they were closed."""
    folder = tmp_path_factory.mktemp("contour")
    scan = _pocket_scan(folder)
    out = folder / "out"
    asked, figures = [], []
    real_plan_beads = toolpath.plan_beads

    def plan_beads(layers, process, **options):
        asked.append({k: options.get(k) for k in ("pattern", "alternate", "angle_deg")})
        return real_plan_beads(layers, process, **options)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(toolpath, "plan_beads", plan_beads)
        mp.setattr(plt, "close", figures.append)
        status = main(["plan", str(scan), "--pattern", "contour_raster", "--alternate", "offset",
                       "--raster-angle", "30", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    yield SimpleNamespace(status=status, out=out, summary=summary, asked=asked, figures=figures)
    for fig in figures:
        plt.close(fig)


def _summary_beads(summary):
    return [b for layer in summary["layers"] for b in layer["beads"]]


def test_plan_options_reach_the_planner(contour_run):
    assert contour_run.status == 0, contour_run.summary["robot"]["problems"]   # rings the wrist can follow
    assert contour_run.asked == [{"pattern": "contour_raster", "alternate": "offset", "angle_deg": 30.0}]


def test_summary_gives_polyline_beads_their_path_in_the_scan_frame(contour_run):
    s = contour_run.summary
    all_beads = _summary_beads(s)
    rings = [b for b in all_beads if "path" in b]
    straight = [b for b in all_beads if "path" not in b]
    assert rings and straight                    # contour_raster: a ring, then raster passes, per layer
    (defect,) = s["defects"]
    low, high = np.array(defect["bbox_min"]) - 3.0, np.array(defect["bbox_max"]) + 3.0
    for b in rings:
        path = np.array(b["path"])
        assert path.shape[1] == 3 and len(path) > 3
        assert path[0] == pytest.approx(b["start"]) and path[-1] == pytest.approx(b["end"])
        assert b["start"] == pytest.approx(b["end"])                         # a closed ring
        assert b["length_mm"] == pytest.approx(beads.path_length(path), abs=1e-3)
        # scan frame, like start and end: around the defect as inspect reports it
        assert np.all((path >= low) & (path <= high))
        assert b["length_mm"] > 1.5 * np.linalg.norm(np.ptp(path, axis=0))  # not its chord
    for b in straight:
        assert b["length_mm"] == pytest.approx(np.linalg.norm(np.subtract(b["end"], b["start"])), abs=1e-3)
    assert s["totals"]["path_length_mm"] == pytest.approx(sum(b["length_mm"] for b in all_beads), abs=0.01)


def test_report_draws_each_ring_along_its_path(contour_run):
    """The bead figure (the first axes of the defect figure) holds one closed line per ring, as
    long as the ring; drawn start -> end, a ring would be a point."""
    assert "defect_1.png" in contour_run.summary["files"] and (contour_run.out / "defect_1.png").is_file()
    (defect_fig,) = [f for f in contour_run.figures if len(f.axes) > 2]
    ax = defect_fig.axes[0]
    closed = [np.asarray(line.get_xydata()) for line in ax.lines if len(line.get_xydata()) > 3
              and np.allclose(line.get_xydata()[0], line.get_xydata()[-1])
              and line.get_color() != "0.7"]               # not a layer outline
    rings = [b for b in _summary_beads(contour_run.summary) if "path" in b]
    assert len(closed) == len(rings)
    assert sorted(beads.path_length(uv) for uv in closed) == pytest.approx(
        sorted(b["length_mm"] for b in rings), abs=0.01)   # flat part: each ring lies at one height


def test_layer_plan_has_a_panel_a_layer_with_its_beads_numbered_in_order(contour_run):
    """defect_1_layers.png: one panel per layer, titled with its heights, holding that layer's
    beads (their centre lines) and their welding order at their starts."""
    assert "defect_1_layers.png" in contour_run.summary["files"]
    assert (contour_run.out / "defect_1_layers.png").is_file()
    (fig,) = [f for f in contour_run.figures if f._suptitle is not None and "layer plan" in f._suptitle.get_text()]
    panels = [ax for ax in fig.axes if ax.get_visible()]
    layers = contour_run.summary["layers"]
    assert len(panels) == len(layers)
    for ax, layer in zip(panels, layers):
        assert ax.get_title().startswith(f"layer {layer['index']}: ") and f"{len(layer['beads'])} beads" in ax.get_title()
        numbers = [t for t in ax.texts if getattr(t, "arrow_patch", None) is None]
        assert [t.get_text() for t in numbers] == [str(i + 1) for i in range(len(layer["beads"]))]
        bead_lines = [line for line in ax.lines if line.get_linewidth() == 1.2]
        assert len(bead_lines) == len(layer["beads"])
        for line, bead in zip(bead_lines, layer["beads"]):
            assert beads.path_length(np.asarray(line.get_xydata())) == pytest.approx(bead["length_mm"], abs=0.01)


def test_bead_drawing_follows_the_path_and_points_the_travel_direction():
    ring = np.array([[-10, -5, 0], [10, -5, 0], [10, 5, 0], [-10, 5, 0], [-10, -5, 0]], float)
    drawn = [toolpath.Bead(layer=1, defect=1, index=1, start=ring[0], end=ring[-1], path=ring),
             toolpath.Bead(layer=2, defect=1, index=1, start=np.array([8.0, 0, 1]), end=np.array([-8.0, 0, 1]))]
    layers = [SimpleNamespace(index=1, level=0, region=box(-12, -7, 12, 7)),
              SimpleNamespace(index=2, level=1, region=box(-12, -7, 12, 7))]
    fig, ax = plt.subplots()
    try:
        lines = report.draw_bead_paths(ax, layers, drawn, plt.get_cmap("viridis"))
        assert np.asarray(lines[0].get_xydata()) == pytest.approx(ring[:, :2])
        assert np.asarray(lines[1].get_xydata()) == pytest.approx(np.array([[8, 0], [-8, 0]]))
        heads = [a for a in ax.texts if getattr(a, "arrow_patch", None) is not None]
        assert len(heads) == 2
        # each head at the bead's end, along its last segment
        assert heads[0].xy == pytest.approx((-10, -5)) and heads[0].xyann == pytest.approx((-10, 5))
        assert heads[1].xy == pytest.approx((-8, 0)) and heads[1].xyann == pytest.approx((8, 0))
    finally:
        plt.close(fig)


@pytest.mark.parametrize("option, value", [("--pattern", "spiral"), ("--alternate", "twist"),
                                           ("--raster-angle", "steep"), ("--raster-angle", "nan")])
def test_bad_bead_option_exits_2_with_one_line(tmp_path, capsys, option, value):
    out = tmp_path / "out"
    assert main(["plan", str(tmp_path / "none.ply"), option, value, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and option in err and value in err
    assert not out.exists()


def test_job_file_takes_the_bead_options(tmp_path, capsys):
    job_file = tmp_path / "job.toml"
    job_file.write_text('scan = "part.ply"\npattern = "contour"\nalternate = "cross"\nraster_angle = 45\n')
    spec = job.JobSpec.from_toml(job_file)
    assert (spec.pattern, spec.alternate, spec.raster_angle_deg) == ("contour", "cross", 45.0)
    assert job.JobSpec.from_toml(_job(tmp_path, "")).raster_angle_deg is None      # the long axis
    assert main(["run", str(_job(tmp_path, 'pattern = "spiral"\n'))]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "job.toml" in err and "pattern" in err and "spiral" in err


def _job(folder, extra):
    path = folder / "job.toml"
    path.write_text('scan = "part.ply"\n' + extra)
    return path


def test_plan_help_names_every_pattern_and_alternation():
    sub = next(a for a in build_parser()._subparsers._group_actions if a.dest == "command")
    help_text = " ".join(sub.choices["plan"].format_help().split())
    for name in toolpath.PATTERNS + toolpath.ALTERNATIONS:
        assert name in help_text
