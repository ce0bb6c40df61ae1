"""Benchmark (not a test): `remanu batch` of 8 jobs on a local Dask cluster of 1 and of 2 workers,
beside the named baseline measured in the same run: the same 8 job files by ``job.run_job`` one
after the other in this process ("sequential run_job").

The jobs: the bundled sample (the paper's plate with two grooves) at ``--points`` points, one scan
per job (seeds differ), each job file ``remanu run`` keys. Prints each wall time, the speed-ups
(2 workers vs 1 worker, and vs the baseline), the per-job overhead of the batch (its wall time
with 1 worker minus the sum of its jobs' own seconds, over the number of jobs: cluster start,
imports in the fresh worker, sending and collecting) and whether every job's summary.json equals
the baseline's (timings apart). Exit status 1 if any does not (the outputs are then kept, else
removed).

    .venv/bin/python benches/bench_batch.py [--points N] [--jobs 8]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path


def summary(folder: Path) -> dict:
    s = json.loads((Path(folder) / "summary.json").read_text())
    s.pop("timings_s")
    return s


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--jobs", type=int, default=8)
    args = ap.parse_args()

    from RemanuWorkbench.engine import batch, cloud, job, sample
    from RemanuWorkbench.engine.errors import library_notices
    from RemanuWorkbench.gui.document import write_repair_document

    root = Path(tempfile.mkdtemp(prefix="remanu-bench-batch-"))
    job_files = []
    for k in range(args.jobs):
        case = sample.make_sample(n_points=args.points, seed=20141 + k)
        cloud.write_ply(root / f"plate{k + 1}.ply", case.points)
        job_file = root / f"plate{k + 1}.toml"
        job_file.write_text(f'scan = "plate{k + 1}.ply"\nname = "PLATE{k + 1}"\n')
        job_files.append(job_file)
    print(f"{args.jobs} jobs: the sample plate, {args.points} points each; {os.cpu_count()} cores; "
          f"load average {os.getloadavg()[0]:.2f} before")

    with library_notices(shown=False):
        t0 = time.perf_counter()
        baseline = [job.run_job(job.JobSpec.from_toml(f).with_out(root / "sequential" / f.stem),
                                document_writer=write_repair_document) for f in job_files]
        t_sequential = time.perf_counter() - t0
        walls, outcomes = {}, {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            outcomes[workers] = batch.run_batch(job_files, out=root / f"batch{workers}", workers=workers,
                                                document_writer=write_repair_document)
            walls[workers] = time.perf_counter() - t0

    same = True
    for workers, outcome in outcomes.items():
        for f, result, alone in zip(job_files, outcome.results, baseline):
            if result.exit_status != alone.exit_status or summary(result.out) != summary(alone.plan.spec.out):
                print(f"DIFFERENT: {f.name} on {workers} worker(s) (exit {result.exit_status} vs {alone.exit_status})")
                same = False
    job_seconds = sum(r.seconds for r in outcomes[1].results)
    overhead = (walls[1] - job_seconds) / args.jobs
    print(f"{'run':<30}{'wall s':>9}")
    print(f"{'baseline: sequential run_job':<30}{t_sequential:>9.1f}")
    print(f"{'batch, 1 worker':<30}{walls[1]:>9.1f}")
    print(f"{'batch, 2 workers':<30}{walls[2]:>9.1f}")
    print(f"speed-up 2 workers vs 1 worker: {walls[1] / walls[2]:.2f}")
    print(f"speed-up 2 workers vs sequential run_job: {t_sequential / walls[2]:.2f}")
    print(f"per-job overhead (1 worker: wall {walls[1]:.1f} s - jobs {job_seconds:.1f} s) / {args.jobs}: "
          f"{overhead:.2f} s")
    print(f"exit statuses: {[r.exit_status for r in outcomes[2].results]}; "
          f"all {args.jobs} summaries equal the sequential runs' on 1 and 2 workers: {'yes' if same else 'NO'}")
    print(f"load average {os.getloadavg()[0]:.2f} after (other processes share the cores)")
    if not same:
        print(f"outputs kept in {root}")
        return 1
    shutil.rmtree(root)
    return 0


if __name__ == "__main__":
    sys.exit(main())
