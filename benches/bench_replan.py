"""Benchmark (not a test): `remanu replan` on the demo after 2 layers welded by a "true" process.

The demo is planned (`remanu demo`), its first 2 layers are welded by the true process of
tests/test_replan.py (a bead 20 % taller and 10 % narrower than the model, growing 3 % a layer),
the part is re-scanned in another pose, and `remanu replan` runs on it as a user runs it (the
command line, with the FreeCAD document when FreeCAD is there), then the engine alone with and
without tuning. Printed: the times per stage and as ratios to the demo's own planning time, the
KRL check of the program written, and the flatness the true process ends with, closed loop
against open loop.

    .venv/bin/python benches/bench_replan.py [--points N]
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=400_000, help="points of the as-built scan")
    args = ap.parse_args()

    from RemanuWorkbench.cli import main as remanu
    from RemanuWorkbench.engine import beads, cloud, job, replan, sample
    from RemanuWorkbench.engine.post import krl_check

    root = Path(tempfile.mkdtemp(prefix="remanu-bench-replan-"))
    demo_dir = root / "demo"
    t0 = time.perf_counter()
    demo = job.run_demo(demo_dir)
    t_demo = time.perf_counter() - t0
    first = demo.plan
    case = sample.make_sample(n_points=1000, with_cell=True)      # the demo's plate, cell and poses
    model = beads.process_bead(first.process)
    true = sample.TrueProcess(width_mm=0.9 * model.width_mm, height_mm=1.2 * model.height_mm, kind="parabola",
                              drift=0.03)
    box = ((-115.0, -70.0), (100.0, 60.0))
    tracks = sample.plan_tracks(first)
    field = sample.PlateField.of(case.grooves, *box)
    sample.lay_tracks(field, [t for t in tracks if t[1] < 2], case.plate_in_scanner, true)
    scan = root / "as_built.ply"
    cloud.write_ply(scan, sample.scan_as_built(field, sample.scanner_at([-80.0, 120.0, 420.0], roll_deg=40.0),
                                               n_points=args.points, balls=case.cell.ball_centres_plate))

    t0 = time.perf_counter()
    status = remanu(["replan", str(demo_dir), "--scan", str(scan), "--marker-diameter", "20", "--quiet"])
    t_cli = time.perf_counter() - t0
    out = demo_dir / "replan-1"
    summary = json.loads((out / "summary.json").read_text())
    src = out / "REPAIR.src"
    accepted = src.is_file() and krl_check.check_file(src).ok

    runs = {}
    for name, target in (("tuned (default)", replan.FLATNESS_TARGET_MM), ("untuned", None)):
        t0 = time.perf_counter()
        the_plan, extra = replan.replan(demo_dir, scan, out=root / name, marker_diameter_mm=20.0,
                                        flatness_target_mm=target)
        runs[name] = (time.perf_counter() - t0, the_plan, extra["as_built"])

    open_loop = sample.PlateField.of(case.grooves, *box)
    sample.lay_tracks(open_loop, tracks, case.plate_in_scanner, true)
    xx, yy = np.meshgrid(field.x, field.y)
    xy = np.column_stack([xx.ravel(), yy.ravel()])

    a = summary["as_built"]
    print(f"demo (plan + outputs): {t_demo:.1f} s; as-built scan {args.points} points")
    print(f"remanu replan (CLI, outputs, document): {t_cli:.1f} s, exit {status}, "
          f"ratio to the demo {t_cli / t_demo:.2f}; KRL pair accepted by krl check: {accepted}")
    print(f"registration {a['registration']['method']}: RMS {a['registration_rms_mm']:.4f} mm; layers done "
          f"{[p['layers_done'] for p in a['per_defect']]}")
    true_height = np.mean([true.area_at(0), true.area_at(1)]) / first.process.centre_spacing_mm
    print(f"measured layer height {a['measured_layer_height_mm']:.4f} mm, true {true_height:.4f} mm "
          f"(ratio {a['measured_layer_height_mm'] / true_height:.3f}); bead width {a['measured_bead_width_mm']:.3f} "
          f"mm, true {true.width_mm:.3f} mm")
    print(f"{'stage (CLI run)':<26}{'seconds':>9}")
    for stage, seconds in summary["timings_s"].items():
        print(f"{stage:<26}{seconds:>9.3f}")
    for name, (seconds, the_plan, _) in runs.items():
        final = sample.PlateField.of(case.grooves, *box)
        final.z[:] = field.z
        sample.lay_tracks(final, sample.plan_tracks(the_plan, level_offset=2), case.plate_in_scanner, true)
        print(f"engine replan {name}: {seconds:.1f} s (ratio to the demo {seconds / t_demo:.2f})")
        for groove in case.grooves:
            inside = (groove.depth_at(xy) > 0.2).reshape(xx.shape)
            closed, opened = final.z[inside], open_loop.z[inside]
            print(f"  {type(groove).__name__:<11} true process: closed loop flatness "
                  f"{beads.flatness(final.x, final.y, final.z, inside):.3f} mm ({closed.min():+.3f} to "
                  f"{closed.max():+.3f}), open loop {beads.flatness(final.x, final.y, open_loop.z, inside):.3f} mm "
                  f"({opened.min():+.3f} to {opened.max():+.3f})")


if __name__ == "__main__":
    main()
