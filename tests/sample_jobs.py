"""A job folder of the bundled sample as `remanu plan` writes it, for the tests that weld it with a
simulated process afterwards (test_replan.py, test_machining.py)."""
from __future__ import annotations

from RemanuWorkbench.engine import cloud, job, sample


def plan_sample_job(jobdir, n_points: int = 300_000):
    """The sample plate (two grooves, the cell's tooling balls) scanned into ``jobdir``/scan.ply,
    planned in the calibrated cell as `plan` plans it (its summary lists the balls) and written
    there. Returns (the sample case, the plan)."""
    case = sample.make_sample(n_points=n_points, with_cell=True)
    jobdir.mkdir(parents=True, exist_ok=True)
    cloud.write_ply(jobdir / "scan.ply", case.points)
    calibration = job.calibrate_sample_cell(case)
    first = job.plan(job.JobSpec(scan=jobdir / "scan.ply", tool=calibration["tool_frame"],
                                 base=calibration["base_frame"], out=jobdir, marker_diameter_mm=20.0))
    job.write_outputs(first)
    return case, first
