"""Planning flatness on every kind of defect the generators of engine/sample.py make (issue 15):
flat pockets, ball-end grooves, spherical pits, slots, long shallow wear and shaft wear bands.

Each kind is scanned small (few points, small parts) and planned as `remanu plan` plans it
(:func:`job.inspect`, then :func:`job.plan_defects` or, for ``--flatness-target``,
:func:`job.tune_defects`). The flatness asserted is the one the product reports (the
prediction's ``flatness_mm``: peak-to-valley from the best-fit plane over the footprint). The
default plan must stay within the paper's 0.5 mm; with a 0.3 mm target the plan meets it or its
summary record (``tuning_json``) says why not, naming where the predicted surface peaks and dips.
"""
from pathlib import Path

import numpy as np
import pytest

from RemanuWorkbench.engine import cloud, job, sample
from RemanuWorkbench.engine.process import load_process

POINTS = 40_000
#: Kinds whose default plan is not yet within 0.5 mm with the paper's fixed travel speed: kept
#: as strict expected failures, so a fix shows up (none now: the 1.2 mm shallow cap, 0.685 mm in
#: two sliced layers, is planned as one layer of level rings, 0.448 mm).
NOT_YET: dict = {}


def _kinds():
    """(name, scan points in a scanner frame) of each kind, small."""
    rng = np.random.default_rng(11)
    flat = lambda xy: np.zeros(len(xy))                                  # noqa: E731
    view = sample.scanner_at([30.0, -40.0, 300.0])
    pit = sample.scan_sheet(flat, (90.0, 70.0), defects=[sample.BallPit((0.0, 0.0, 12.0 - 2.5), 12.0)],
                            n_points=POINTS, rng=rng)
    slot = sample.scan_plate([sample.FlatPocket((0.0, 0.0), (40.0, 10.0), 5.0, 3.0)], (90.0, 60.0),
                             POINTS, 0.03, 0.0, rng)[0]
    pocket = sample.scan_plate([sample.FlatPocket((0.0, 0.0), (30.0, 20.0), 4.0, 2.0)], (90.0, 60.0),
                               POINTS, 0.03, 0.0, rng)[0]
    groove = sample.scan_plate([sample.BallGroove((-20.0, 0.0), (20.0, 0.0), 8.0, 3.0)], (90.0, 60.0),
                               POINTS, 0.03, 0.0, rng)[0]
    wear = sample.scan_sheet(flat, (140.0, 100.0), defects=[sample.BallPit((0.0, 0.0, 250.0 - 1.2), 250.0)],
                             n_points=POINTS, rng=rng)
    shaft = sample.scan_shaft(20.0, 90.0, defects=[sample.WearBand(0.0, 0.0, 360.0, 24.0, 1.5)],
                              views_deg=(0.0, 120.0, 240.0), n_points=POINTS, rng=rng)
    return [("pocket", view.apply(pocket)), ("ball_groove", view.apply(groove)), ("pit", view.apply(pit)),
            ("slot", view.apply(slot)), ("shallow_wear", view.apply(wear)),
            ("shaft_band", sample.scanner_at([0.0, -300.0, 30.0]).apply(shaft))]


KINDS = [name for name, _ in _kinds()]


@pytest.fixture(scope="module")
def inspections(tmp_path_factory):
    folder = tmp_path_factory.mktemp("kinds")
    process = load_process("paw-a3")
    found = {}
    for name, points in _kinds():
        scan = Path(folder) / f"{name}.ply"
        cloud.write_ply(scan, points)
        found[name] = job.inspect(job.JobSpec(scan=scan, out=Path(folder) / "out"), process)
    return process, found


def _param(name):
    if name in NOT_YET:
        return pytest.param(name, marks=pytest.mark.xfail(strict=True, reason=NOT_YET[name]))
    return name


@pytest.mark.parametrize("kind", [_param(k) for k in KINDS])
def test_default_plan_is_within_the_papers_bound(inspections, kind):
    process, found = inspections
    plans = job.plan_defects(found[kind], process)
    assert plans, f"{kind}: no defect found"
    for dp in plans:
        assert dp.prediction.underfill_area_mm2 == 0.0
        assert dp.prediction.flatness_mm <= 0.5, f"{kind}: {dp.summary_line()}"


@pytest.mark.parametrize("kind", ["pit", "slot", "shallow_wear"])
def test_a_flatness_target_is_met_or_the_summary_says_why(inspections, kind):
    process, found = inspections
    for dp in job.tune_defects(found[kind], process, 0.3):
        record = dp.tuning_json()
        if record["met"]:
            assert dp.prediction.flatness_mm <= 0.3
            continue
        # not met: the flattest plan without underfill, and the reason names where it peaks and dips
        assert dp.prediction.underfill_area_mm2 == 0.0
        assert record["flatness_mm"] == pytest.approx(dp.prediction.flatness_mm, abs=1e-4)
        assert record["flatness_mm"] > 0.3
        reason = record["reason"]
        assert "no setting in the window reaches flatness <= 0.3 mm" in reason
        assert "high point" in reason and "low point" in reason and "inside the outline" in reason
        assert "no travel-speed window" in reason                  # paw-a3 welds at 0.2 m/min only
