"""Benchmark (not a test): planning (layers + beads + prediction) of the demo's two grooves, beside
the inspect stage (read + clean + nominal + defects) of the same scan, as the issue asks.

Generates the bundled sample (the paper's plate, 1 M points), inspects it once as job.inspect does,
then plans it as job.plan does (job.plan_defects: slicing, closed-loop bead planning, deposition
prediction) ``--repeat`` times, and prints each stage's time, the planning time (best and median
of the repeats: the machine is shared), the ratio planning / inspect, and per groove the beads and
the predicted flatness and underfill. Exit status 1 if planning takes 2 s or more (the median
of the repeats) or a groove is predicted with underfill or flatness >= 0.5 mm.

    .venv/bin/python benches/bench_planning.py [--points N] [--repeat R] [--pattern P]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

PLANNING_BUDGET_S = 2.0
FLATNESS_TARGET_MM = 0.5


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--pattern", default="zigzag", help="pass pattern (toolpath.PATTERNS)")
    args = ap.parse_args()

    from RemanuWorkbench.engine import cloud, job, sample
    from RemanuWorkbench.engine.process import load_process

    out = Path(tempfile.mkdtemp(prefix="remanu-bench-planning-"))
    case = sample.make_sample(n_points=args.points)
    scan = out / "scan.ply"
    cloud.write_ply(scan, case.points)
    spec = job.JobSpec(scan=scan, base=case.scanner_to_base, out=out / "demo")
    process = load_process(spec.process)

    timings: dict = {}
    inspection = job.inspect(spec, process, timings)
    inspect_s = sum(timings[stage] for stage in ("read", "clean", "nominal", "defects"))

    planning, cpu = [], []
    for _ in range(args.repeat):
        wall, started = time.perf_counter(), time.process_time()
        sliced = job.slice_defects(inspection, process)
        plans = job.plan_defect_beads(inspection, sliced, process, pattern=args.pattern)
        planning.append(time.perf_counter() - wall)
        cpu.append(time.process_time() - started)

    print(f"scan: {len(case.points)} points, {len(inspection.defects)} defects, pattern {args.pattern}")
    print(f"{'stage':<34}{'seconds':>9}")
    for stage in ("read", "clean", "nominal", "defects"):
        print(f"{stage:<34}{timings[stage]:>9.3f}")
    print(f"{'inspect (read+clean+nominal+defects)':<34}{inspect_s:>9.3f}")
    median = statistics.median(planning)
    print(f"{'planning (layers+beads+prediction)':<34}{median:>9.3f}   median of {args.repeat}; "
          f"best {min(planning):.3f} s, CPU {min(cpu):.3f} s")
    print(f"ratio planning / inspect: {median / inspect_s:.3f}")
    ok = median < PLANNING_BUDGET_S
    for dp in plans:
        p = dp.prediction
        ok &= p.underfill_area_mm2 == 0.0 and p.flatness_mm < FLATNESS_TARGET_MM
        print(f"defect {dp.defect.id}: {len(dp.layers)} layers, {len(dp.beads)} beads, "
              f"flatness {p.flatness_mm:.3f} mm, underfill {p.underfill_area_mm2:.1f} mm2, "
              f"lowest {p.min_overbuild_mm:.3f} mm above the nominal")
    print(f"planning under {PLANNING_BUDGET_S:g} s with no underfill and flatness < {FLATNESS_TARGET_MM} mm: "
          f"{'yes' if ok else 'NO'}")
    return 0 if ok else 1


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
