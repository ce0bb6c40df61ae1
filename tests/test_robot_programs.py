"""Programs written by the pipeline (job.plan on a small generated plate with two grooves), checked
point by point by the independent numerical solver: at the work position, in a calibrated base
frame, with the plate and table of the cell (clearance, one configuration per bead, cycle time),
and moved out of reach (exit 3 with the reason and the placement advice)."""
import json
from dataclasses import replace

import numpy as np
import pytest

from RemanuWorkbench.engine import cloud, job
from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.robot import load_robot, plate_environment, simulate, verify_program
from RemanuWorkbench.engine.sample import BallGroove, FlatPocket, scan_plate


@pytest.fixture(scope="module")
def plate_plan(tmp_path_factory):
    """A 160 x 120 mm plate, a ball groove and a shallow pocket, scanned in the plate frame."""
    grooves = (BallGroove((-30.0, 10.0), (20.0, 10.0), radius=9.0, depth=2.0),
               FlatPocket((40.0, -30.0), (25.0, 15.0), corner_radius=3.0, depth=1.5))
    points, _ = scan_plate(grooves, (160.0, 120.0), 60_000, 0.03, 0.002, np.random.default_rng(4))
    folder = tmp_path_factory.mktemp("plate")
    cloud.write_ply(folder / "plate.ply", points)
    return job.plan(job.JobSpec(scan=folder / "plate.ply", out=folder / "out", name="PLATE"))


@pytest.fixture(scope="module")
def kr5():
    return load_robot("kr5_arc")


def reprogram(plate_plan, robot, base):
    """The plan's beads as a robot program in another base frame (scanner -> robot base)."""
    return job.robot_program(plate_plan.inspection, plate_plan.defect_plans, plate_plan.process, robot,
                             base=base, name="PLATE")


def cell_of(plate_plan, program):
    """The scanned plate (its deviation map's extent, 20 mm thick) and a table, in robot base:
    the part frame is at the program base (no calibrated base given), as job.robot_program puts it."""
    assert plate_plan.spec.base is None
    dmap = plate_plan.inspection.deviation
    ny, nx = dmap.deviation.shape
    return plate_environment(program.base, (dmap.u0, dmap.v0),
                             (dmap.u0 + nx * dmap.cell_mm, dmap.v0 + ny * dmap.cell_mm))


def test_job_program_is_confirmed_by_the_numerical_solver(plate_plan, kr5):
    assert plate_plan.simulation.reachable and plate_plan.program.passes
    assert verify_program(kr5, plate_plan.program) == []
    for weld_pass in plate_plan.program.passes:                 # one configuration per bead
        assert len({c.status for c in weld_pass.configurations}) == 1


def test_job_program_in_a_calibrated_base_frame(plate_plan, kr5):
    """A calibrated base frame (scan coordinates -> robot base) that puts the plate at the work
    position turned 30 deg about its normal: the program stays in scan coordinates, the base frame
    carries it; reachable and confirmed, its TCP on the plate where the base frame says."""
    turned = kr5.work_position @ Frame.from_kuka(0.0, 0.0, 0.0, 30.0, 0.0, 0.0)
    scanner_to_base = turned @ plate_plan.inspection.nominal.part_frame.inverse()
    program, placement, simulation, problems = reprogram(plate_plan, kr5, scanner_to_base)
    assert placement.startswith("calibrated") and problems == [] and simulation.reachable
    assert program.base.is_close(scanner_to_base)
    assert verify_program(kr5, program) == []
    first = program.passes[0].points[0]
    in_part = turned.inverse() @ program.base @ first
    assert abs(in_part.translation[2]) < 3.0                    # on the plate, at most a groove deep


def test_job_program_among_the_plate_and_table(plate_plan, kr5):
    """The job's program simulated with the cell: collision free, the torch's checked part 15 mm
    and more above the plate (the grooves are under 2 mm deep), the links far, one configuration
    per bead, cycle time above the arc time."""
    program = plate_plan.program.with_passes([replace(p, configurations=None) for p in plate_plan.program.passes])
    sim = simulate(kr5, program, environment=cell_of(plate_plan, program))
    assert sim.safe and sim.problems == ()
    assert 12.0 < sim.clearance["torch"]["mm"] <= 15.0 + 1e-6 and sim.clearance["robot"]["mm"] > 100.0
    assert all(len({c.status for c in p.configurations}) == 1 for p in sim.program.passes)
    assert sim.cycle_time_s > sim.arc_time_s > 0
    assert verify_program(kr5, sim.program) == []


def test_part_out_of_reach_exits_3_with_the_reason(plate_plan, kr5, tmp_path):
    far = Frame.from_kuka(3000.0, 0.0, 0.0, 0.0, 0.0, 0.0) @ kr5.work_position @ \
        plate_plan.inspection.nominal.part_frame.inverse()
    program, placement, simulation, problems = reprogram(plate_plan, kr5, far)
    assert not simulation.reachable
    assert any(p.endswith(": out of reach") for p in problems)
    (advice_line,) = [p for p in problems if p.startswith("placement: move the part ")]
    assert "towards -X (robot base)" in advice_line
    unsafe = replace(plate_plan, spec=replace(plate_plan.spec, out=tmp_path), program=program,
                     simulation=simulation, placement=placement, problems=problems)
    outcome = job.write_outputs(unsafe)             # no document_writer: no FreeCAD document
    assert outcome.exit_status == 3 and not list(tmp_path.glob("*.src"))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert advice_line in summary["problems"] and summary["robot"]["placement_advice"]["direction"] == "-X"
    # the advice applied: the same beads are reachable again, and confirmed
    advice = simulation.placement_advice
    back = Frame.from_rt(np.eye(3), advice.translation_mm) @ far
    program, _, simulation, problems = reprogram(plate_plan, kr5, back)
    assert problems == [] and simulation.reachable
    assert verify_program(kr5, program) == []
