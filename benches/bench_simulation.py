"""Benchmark (not a test): the robot simulation of the demo's program beside its planning time.

Plans the demo the way ``remanu demo`` does (the generated sample with its cell, the calibrated
tool and base frame, job.plan), then simulates the plan's program again with the cell -- the
scanned plate (the deviation map's extent, 20 mm thick) and a table under it -- so that every
check runs: one configuration per bead, reach, limits and speeds at and between the points, the
PTP air moves, collisions and clearance of torch and links, cycle time. Prints the simulation
time beside the planning time (layers + beads + prediction, from plan.timings) as ratios, and
the independent numerical check of the program's points for scale.

    .venv/bin/python benches/bench_simulation.py [--points N] [--repeat K]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=1_000_000, help="scan points of the sample")
    ap.add_argument("--repeat", type=int, default=3, help="simulations timed (the best is printed)")
    args = ap.parse_args()

    from RemanuWorkbench.engine import cloud, job, sample
    from RemanuWorkbench.engine.robot import load_robot, plate_environment, simulate, verify_program

    out = Path(tempfile.mkdtemp(prefix="remanu-bench-sim-"))
    case = sample.make_sample(n_points=args.points, with_cell=True)
    scan = out / "sample_scan.ply"
    cloud.write_ply(scan, case.points)
    calibration = job.calibrate_sample_cell(case)
    spec = job.JobSpec(scan=scan, tool=calibration["tool_frame"], base=calibration["base_frame"], out=out,
                       name="REPAIR", marker_diameter_mm=case.cell.ball_diameter_mm)
    t0 = time.perf_counter()
    the_plan = job.plan(spec)
    t_plan_total = time.perf_counter() - t0
    timings = the_plan.timings
    planning = timings.get("layers_beads_prediction",
                           timings.get("layers_beads", 0.0) + timings.get("prediction", 0.0))

    robot = load_robot(spec.robot)
    program = the_plan.program.with_passes([replace(p, configurations=None) for p in the_plan.program.passes])
    dmap = the_plan.inspection.deviation
    ny, nx = dmap.deviation.shape
    cell = plate_environment(program.base @ dmap.part_frame, (dmap.u0, dmap.v0),
                             (dmap.u0 + nx * dmap.cell_mm, dmap.v0 + ny * dmap.cell_mm),
                             thickness_mm=sample.PLATE_SIZE_MM[2])
    runs = []
    for _ in range(max(1, args.repeat)):
        t0 = time.perf_counter()
        sim = simulate(robot, program, environment=cell)
        runs.append(time.perf_counter() - t0)
    t_sim = min(runs)
    t0 = time.perf_counter()
    simulate(robot, program, check_collisions=False)
    t_sim_reach = time.perf_counter() - t0
    t0 = time.perf_counter()
    disagreements = verify_program(robot, sim.program)
    t_verify = time.perf_counter() - t0

    poses = sum(len(p.all_poses) for p in program.passes)
    statuses = {len({c.status for c in p.configurations}) for p in sim.program.passes if p.configurations}
    print(f"demo: {len(case.points)} scan points, {len(program.passes)} passes, {poses} programmed poses, "
          f"{sim.samples} motion samples")
    print(f"simulation: reachable {sim.reachable}, collision free {sim.collision_free}, "
          f"configurations per bead {sorted(statuses)}, problems {len(sim.problems)}")
    for group, c in sim.clearance.items():
        print(f"  clearance {group:<6} {c['mm']:8.2f} mm  {' to '.join(c['bodies'])} at {c['where']}")
    print(f"  cycle time {sim.cycle_time_s:.1f} s (arc {sim.arc_time_s:.1f} s, air {sim.air_time_s:.1f} s, "
          f"dwell {sim.dwell_time_s:.1f} s)")
    print(f"  independent numerical check: {len(disagreements)} disagreements")
    print(f"{'stage':<42}{'seconds':>9}")
    print(f"{'planning (layers+beads+prediction)':<42}{planning:>9.3f}")
    print(f"{'robot stage in job.plan (no cell)':<42}{timings.get('robot', timings.get('simulation', 0.0)):>9.3f}")
    print(f"{'simulation, reach only':<42}{t_sim_reach:>9.3f}")
    print(f"{'simulation with the cell (best of %d)' % len(runs):<42}{t_sim:>9.3f}")
    print(f"{'numerical check of every pose':<42}{t_verify:>9.3f}")
    print(f"{'job.plan total':<42}{t_plan_total:>9.3f}")
    print(f"ratio simulation with the cell / planning: {t_sim / max(planning, 1e-9):.3f}")
    print(f"ratio simulation reach only / planning: {t_sim_reach / max(planning, 1e-9):.3f}")
    print(f"ratio collisions and clearance / reach only: {(t_sim - t_sim_reach) / max(t_sim_reach, 1e-9):.2f}")
    print(f"simulation with the cell under 2 s: {t_sim < 2.0}")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
