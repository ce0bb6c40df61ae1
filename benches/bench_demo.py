"""Benchmark (not a test): the demo's time per stage, beside a named baseline measured in the
same run on the same scan file.

Baseline "open3d primitives": read the PLY with Open3D, its statistical outlier removal and its
RANSAC plane segmentation, i.e. the bare library calls that read/clean/nominal wrap.

    .venv/bin/python benches/bench_demo.py [--points N]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=1_000_000)
    args = ap.parse_args()

    import open3d as o3d

    from RemanuWorkbench.engine import cloud, job, sample
    from RemanuWorkbench.gui.document import write_repair_document

    out = Path(tempfile.mkdtemp(prefix="remanu-bench-"))
    t0 = time.perf_counter()
    case = sample.make_sample(n_points=args.points)
    t_sample = time.perf_counter() - t0
    scan = out / "scan.ply"
    cloud.write_ply(scan, case.points)

    # Baseline: Open3D's own primitives on the same file.
    t0 = time.perf_counter()
    pcd = o3d.io.read_point_cloud(str(scan))
    t_read = time.perf_counter() - t0
    t0 = time.perf_counter()
    pcd, _ = pcd.remove_statistical_outlier(16, 3.0)
    t_sor = time.perf_counter() - t0
    t0 = time.perf_counter()
    pcd.segment_plane(distance_threshold=0.2, ransac_n=3, num_iterations=2000)
    t_plane = time.perf_counter() - t0
    baseline = t_read + t_sor + t_plane

    spec = job.JobSpec(scan=scan, base=case.scanner_to_base, out=out / "demo")
    t0 = time.perf_counter()
    the_plan = job.plan(spec)
    t_plan = time.perf_counter() - t0
    t0 = time.perf_counter()
    job.write_outputs(the_plan, document_writer=write_repair_document)
    t_write = time.perf_counter() - t0
    t = the_plan.timings
    print(f"scan: {len(case.points)} points (generated in {t_sample:.2f} s)")
    print(f"{'stage':<14}{'seconds':>9}")
    for stage, seconds in t.items():
        print(f"{stage:<14}{seconds:>9.3f}")
    print(f"{'plan total':<14}{t_plan:>9.3f}")
    print(f"{'write total':<14}{t_write:>9.3f}")
    ours = t["read"] + t["clean"] + t["nominal"]
    print(f"baseline open3d primitives (read {t_read:.3f} + SOR {t_sor:.3f} + RANSAC plane {t_plane:.3f}) = {baseline:.3f} s")
    print(f"ratio read+clean+nominal / baseline: {ours / baseline:.2f}")
    print(f"ratio inspect (read..defects) / baseline: {(ours + t['defects']) / baseline:.2f}")
    planning = t["layers_beads_prediction"]
    print(f"ratio planning (layers+beads+prediction) / inspect: {planning / (ours + t['defects']):.2f}")
    print(f"ratio robot (program+simulation) / planning: {t['robot'] / max(1e-9, planning):.2f}")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
