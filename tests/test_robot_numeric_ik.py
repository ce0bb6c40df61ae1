"""The independent numerical solver: it reaches random poses within the joint limits, agrees with
the closed form's Status/Turn on every robot, and verify_program catches a program whose
configurations were tampered with (axes, Status, a missing or changing configuration)."""
from dataclasses import replace

import numpy as np
import pytest

from RemanuWorkbench.engine.program import Configuration
from RemanuWorkbench.engine.robot import forward_many, load_robot, simulate, solve_flange, status_turn, verify_program
from RemanuWorkbench.engine.robot.kinematics import stretched_a3_deg, wrist_centre_many
from RemanuWorkbench.engine.robot.numeric_ik import (chain_frames, status_turn_from_chain, stretched_arm_deg,
                                                     wrist_centre)
from test_robot_simulate import plate_program

ROBOTS = ("kr5_arc", "kr6_r900_2", "kr16_2", "kr150_r3100_2")


@pytest.mark.parametrize("robot", ROBOTS)
def test_numerical_solver_reaches_random_poses_within_the_limits(robot):
    model = load_robot(robot)
    rng = np.random.default_rng(7)
    inside = model.lower_deg + 10.0, model.upper_deg - 10.0
    q = rng.uniform(*inside, (40, 6))
    for target, truth in zip(forward_many(model, q), q):
        found = solve_flange(model, target, truth + rng.uniform(-3.0, 3.0, 6))
        assert found.converged and found.position_error_mm < 1e-6 and found.rotation_error_deg < 1e-6
        assert np.all(found.axes_deg >= model.lower_deg) and np.all(found.axes_deg <= model.upper_deg)
        np.testing.assert_allclose(chain_frames(model, truth)[0], target, atol=1e-9)


@pytest.mark.parametrize("robot", ROBOTS)
def test_status_turn_and_wrist_from_the_chain_agree_with_the_closed_form(robot):
    model = load_robot(robot)
    q = np.random.default_rng(8).uniform(model.lower_deg, model.upper_deg, (300, 6))
    assert stretched_arm_deg(model) == pytest.approx(stretched_a3_deg(model), abs=1e-9)
    np.testing.assert_allclose([wrist_centre(model, qi) for qi in q], wrist_centre_many(model, q), atol=1e-6)
    statuses, turns = status_turn(model, q)
    assert [status_turn_from_chain(model, qi) for qi in q] == list(zip(statuses.tolist(), turns.tolist()))
    assert status_turn_from_chain(model, model.home_axes_deg) == (2, 2)   # S "B010", T: A2 < 0


@pytest.fixture(scope="module")
def simulated():
    kr5 = load_robot("kr5_arc")
    return kr5, simulate(kr5, plate_program(kr5), check_collisions=False).program


def _tamper(program, bead, point, change):
    passes = list(program.passes)
    confs = list(passes[bead].configurations)
    confs[point] = change(confs[point])
    passes[bead] = replace(passes[bead], configurations=tuple(confs))
    return program.with_passes(passes)


def test_verify_program_accepts_the_simulation(simulated):
    kr5, program = simulated
    assert verify_program(kr5, program) == []


def test_verify_program_catches_tampered_axes(simulated):
    kr5, program = simulated
    nudged = _tamper(program, 1, 5, lambda c: replace(c, axes_deg=tuple(np.add(c.axes_deg, [0, 0, 0.01, 0, 0, 0]))))
    lines = verify_program(kr5, nudged)
    assert any(line.startswith("layer 1 bead 2 point 4: the configuration's axes put the flange ") for line in lines)
    assert any(line.startswith("layer 1 bead 2 point 4: the numerical solution differs from the configuration")
               and line.endswith("(A3)") for line in lines)


def test_verify_program_catches_a_wrong_status_and_turn(simulated):
    kr5, program = simulated
    lines = verify_program(kr5, _tamper(program, 0, 0, lambda c: replace(c, status=6, turn=0)))
    assert "layer 1 bead 1: Status changes within the pass ([2, 6])" in lines
    assert any(line.startswith("layer 1 bead 1 approach: S 6 T 0 in the program, the axes give S 2 T ") for line in lines)


def test_verify_program_catches_missing_and_out_of_limit_configurations(simulated):
    kr5, program = simulated
    short = program.with_passes([replace(program.passes[0], configurations=program.passes[0].configurations[:-1]),
                                 *program.passes[1:]])
    assert verify_program(kr5, short)[0].startswith("layer 1 bead 1: 21 configurations for 22 poses")
    beyond = _tamper(program, 2, 3, lambda c: Configuration(c.status, c.turn, (*c.axes_deg[:5], 400.0)))
    assert any("beyond the joint limits" in line for line in verify_program(kr5, beyond))
