"""Every real scan in tests/data through `inspect` with the defaults a user gets (auto nominal,
auto segmentation), one line of results and the time for each; the real blade mesh as the
nominal of a dented scan of part of it (generated on the real mesh, so the dent is known).

    .venv/bin/python benches/bench_real_parts.py

Prints, per file: points read and kept, the nominal, defects (volume, depth), overbuild (volume,
height), what segmentation left out, seconds. Not a test: the truths are checked in
tests/test_real_parts.py and tests/test_freeform_nominal.py.
"""
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

from RemanuWorkbench.engine import job  # noqa: E402
from RemanuWorkbench.engine.cloud import read_mesh, write_ply  # noqa: E402

DATA = HERE.parent / "tests" / "data"


def _largest(items, shown=3):
    """The first ``shown`` of ``items`` (largest first) and how many more, or "none"."""
    more = f" and {len(items) - shown} more" if len(items) > shown else ""
    return (", ".join(items[:shown]) + more) or "none"


def line(name, ins, seconds):
    seg = ins.segmentation
    dropped = "" if seg is None or not seg.parts else "; left out " + _largest([f"{p.points} {p.why}" for p in seg.parts])
    defects = _largest([f"{d.volume_mm3:.1f} mm3 {d.max_depth_mm:.3f} mm deep" for d in ins.defects])
    over = _largest([f"{o.volume_mm3:.1f} mm3 {o.max_depth_mm:.2f} mm high" for o in ins.overbuild])
    warning = f" WARNING: {ins.fit.warning}" if ins.fit.warning else ""
    print(f"{name}: {ins.points_read} points, {len(ins.cloud)} kept; nominal {ins.nominal.kind} "
          f"(explains {100 * ins.fit.explained_share:.0f} %); defects: {defects}; overbuild: {over}{dropped}; "
          f"{seconds:.1f} s{warning}")


def main():
    for path in sorted((DATA / "scans").iterdir()):
        start = time.perf_counter()
        ins = job.inspect(job.JobSpec.from_options(scan=path))
        line(path.name, ins, time.perf_counter() - start)
    from freeform_parts import dented_scan
    from test_freeform_nominal import FLANK, FLANK_NORMAL, REAL_BLADE

    mesh = read_mesh(REAL_BLADE)
    eyes = [FLANK + 150 * FLANK_NORMAL, FLANK - 150 * FLANK_NORMAL + [0, 0, 30], mesh.bounds.mean(axis=0) + [150, -60, 10]]
    scan, _, volume, _ = dented_scan(mesh, FLANK + 2 * FLANK_NORMAL, radius=3.0, depth=0.5, eyes=eyes,
                                     spacing=0.1, noise=0.01)
    path = Path("/tmp/remanu_bench_real_blade_scan.ply")
    write_ply(path, scan)
    start = time.perf_counter()
    ins = job.inspect(job.JobSpec.from_options(scan=path, nominal=str(REAL_BLADE)))
    line(f"{REAL_BLADE.name} (dent 0.5 mm, {volume:.2f} mm3)", ins, time.perf_counter() - start)
    print("stage times of the last:", {k: round(v, 2) for k, v in ins.timings.items()})


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
