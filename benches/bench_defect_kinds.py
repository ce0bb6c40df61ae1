"""Benchmark (not a test): the default plan's predicted flatness on every generated defect kind.

Flat pockets, ball-end grooves (the demo's two), spherical-cap pits (2.5 and 4 mm deep), a 3 mm
slot, long shallow wear on a plate, and a wear band on a shaft; each scanned as the generators of
engine/sample.py scan, planned by `job.plan` with the default process, the predicted flatness
and the paper's bound (0.5 mm) printed per defect, with `--flatness-target 0.3` beside it.

    .venv/bin/python benches/bench_defect_kinds.py [--points N]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def cases(points: int):
    """(name, (n, 3) scan points in some scanner frame) of each kind."""
    from RemanuWorkbench.engine import sample

    rng = np.random.default_rng(5)
    flat = lambda xy: np.zeros(len(xy))                                  # noqa: E731
    plate_view = sample.scanner_at([40.0, -60.0, 400.0])
    pits = sample.scan_sheet(flat, (200.0, 140.0), defects=[
        sample.BallPit((-45.0, 0.0, 12.0 - 2.5), 12.0), sample.BallPit((45.0, 0.0, 15.0 - 4.0), 15.0)],
        n_points=points, rng=rng)
    slot_plate = sample.scan_plate([sample.FlatPocket((0.0, 0.0), (60.0, 10.0), 5.0, 3.0)], (200.0, 140.0),
                                   points, 0.03, 0.0, rng)[0]
    wear = sample.scan_sheet(flat, (260.0, 140.0), defects=[sample.BallPit((0.0, 0.0, 400.0 - 1.2), 400.0)],
                             n_points=points, rng=rng)
    shaft = sample.scan_shaft(40.0, 200.0, defects=[sample.WearBand(0.0, 0.0, 360.0, 40.0, 1.5)],
                              views_deg=(0.0, 120.0, 240.0), n_points=points, rng=rng)
    demo = sample.make_sample(n_points=points)
    return [("demo: ball groove + flat pocket", demo.points),
            ("spherical pits 2.5 and 4 mm", plate_view.apply(pits)),
            ("slot 60 x 10 x 3 mm", plate_view.apply(slot_plate)),
            ("long shallow wear 1.2 mm", plate_view.apply(wear)),
            ("shaft wear band 1.5 mm", sample.scanner_at([0.0, -400.0, 50.0]).apply(shaft))]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=300_000)
    args = ap.parse_args()

    from RemanuWorkbench.engine import cloud, job

    root = Path(tempfile.mkdtemp(prefix="remanu-bench-kinds-"))
    print(f"{'case':<34}{'defect':>7}{'depth mm':>10}{'default mm':>12}{'target 0.3 mm':>15}{'seconds':>9}")
    for name, points in cases(args.points):
        scan = root / f"{name.split(':')[0].replace(' ', '_')}.ply"
        cloud.write_ply(scan, points)
        rows = {}
        for target in (None, 0.3):
            t0 = time.perf_counter()
            try:
                the_plan = job.plan(job.JobSpec(scan=scan, out=root / "out", flatness_target_mm=target))
            except Exception as exc:                   # a kind the pipeline refuses is reported, not hidden
                print(f"{name:<34} {type(exc).__name__}: {exc}")
                break
            seconds = time.perf_counter() - t0
            for dp in the_plan.defect_plans:
                rows.setdefault(dp.defect.id, [dp.defect.max_depth_mm]).append(dp.prediction.flatness_mm)
            rows.setdefault("seconds", []).append(seconds)
        for ident, values in rows.items():
            if ident != "seconds" and len(values) == 3:
                print(f"{name:<34}{ident:>7}{values[0]:>10.2f}{values[1]:>12.3f}{values[2]:>15.3f}"
                      f"{sum(rows['seconds']):>9.1f}")


if __name__ == "__main__":
    main()
