"""Benchmark (not a test): what ``remanu plan`` writes after planning, at scanner resolution (issue
14): the report's figures and the FreeCAD document (repair.FCStd with defects.step), timed on the
bundled sample scanned with 1 M and 5 M points, with the sizes of the two files and, per defect,
the faces of its document solid and its volume beside the engine's triangle mesh.

Each size is planned once (``job.plan``); then the report and the document are written as
``job.write_outputs`` writes them, ``--repeat`` times, and the best wall and CPU seconds of the
repeats are printed (the machine may be shared: CPU seconds are the steadier figure).

    .venv/bin/python benches/bench_outputs.py [--points 1000000 5000000] [--repeat 2]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def timed(call, repeat: int) -> tuple[float, float]:
    """Best wall and CPU seconds of ``repeat`` calls."""
    walls, cpus = [], []
    for _ in range(repeat):
        wall, cpu = time.perf_counter(), time.process_time()
        call()
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return min(walls), min(cpus)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, nargs="+", default=[1_000_000, 5_000_000])
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()

    from RemanuWorkbench.engine import cloud, job, report, sample
    from RemanuWorkbench.gui import document

    App = document.import_freecad()
    if App is None:
        raise SystemExit("FreeCAD is not installed: no document to time")
    from RemanuWorkbench.cad import shapes
    from RemanuWorkbench.engine.defect import solid_grid

    root = Path(tempfile.mkdtemp(prefix="remanu-bench-outputs-"))
    for n in args.points:
        out = root / f"{n}"
        out.mkdir()
        scan = out / "scan.ply"
        cloud.write_ply(scan, sample.make_sample(n_points=n).points)
        the_plan = job.plan(job.JobSpec(scan=scan, out=out))
        report_s = timed(lambda: report.write_report(the_plan, out), args.repeat)
        document_s = timed(lambda: document.write_repair_document(the_plan, out / "repair.FCStd",
                                                                   defects_step=out / "defects.step"), args.repeat)
        print(f"{n} points: report {report_s[0]:.2f} s (CPU {report_s[1]:.2f} s), "
              f"document {document_s[0]:.2f} s (CPU {document_s[1]:.2f} s); "
              f"repair.FCStd {(out / 'repair.FCStd').stat().st_size / 1e6:.2f} MB, "
              f"defects.step {(out / 'defects.step').stat().st_size / 1e6:.2f} MB")
        ins = the_plan.inspection
        for d in ins.defects:
            grid = solid_grid(ins.map_of(d), d)
            solid = shapes.defect_shape(grid)
            mesh = grid.mesh()
            print(f"  defect {d.id}: {int(grid.cell.sum())} cells, solid {len(solid.Faces)} faces "
                  f"(the engine's mesh {len(mesh.faces)} triangles), volume {solid.Volume:.2f} mm³, "
                  f"engine mesh {mesh.volume:.2f} mm³ ({solid.Volume / mesh.volume - 1:+.2e}), "
                  f"engine {d.volume_mm3:.2f} mm³")


if __name__ == "__main__":
    main()
