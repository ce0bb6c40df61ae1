"""Placement advice: a part out of reach is told how far and which way to move (robot base
coordinates); applying the advice makes the program reachable, which the simulation and the
independent numerical solver confirm."""
import numpy as np
import pytest

from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.robot import load_robot, placement_advice, simulate, verify_program
from test_robot_simulate import plate_program


@pytest.fixture(scope="module")
def kr5():
    return load_robot("kr5_arc")


def moved(model, x=0.0, y=0.0, z=0.0):
    """The plate program with its part translated in robot base coordinates (mm)."""
    program = plate_program(model)
    return plate_program(model, base=Frame.from_rt(np.eye(3), [x, y, z]) @ program.base)


def test_part_three_metres_away_is_moved_back_within_reach(kr5):
    far = moved(kr5, x=3000.0)
    sim = simulate(kr5, far)
    advice = sim.placement_advice
    assert not sim.reachable and advice is not None and advice.reachable
    assert advice.direction == "-X" and 1500.0 < advice.distance_mm < 3000.0
    assert advice.distance_mm % 5.0 == pytest.approx(0.0, abs=1e-6)           # whole 5 mm
    assert sim.problems[-1] == advice.text()
    assert advice.text().startswith(f"placement: move the part {advice.distance_mm:.0f} mm towards -X (robot base)")
    summary = sim.to_json()["placement_advice"]
    assert summary["direction"] == "-X" and summary["reachable"] is True
    assert summary["translation_mm"] == [round(float(v), 1) for v in advice.translation_mm]

    again = simulate(kr5, advice.apply(far))
    assert again.reachable and again.placement_advice is None and again.problems == ()
    assert again.min_joint_margin_deg >= 5.0
    assert verify_program(kr5, again.program) == []
    # the nearest placement: 50 mm less is no longer comfortably reachable
    nearer = placement_advice(kr5, moved(kr5, x=3000.0 - advice.distance_mm + 50.0))
    assert nearer is not None and nearer.distance_mm > 0


@pytest.mark.parametrize("shift, direction", [((0.0, 0.0, 2500.0), "-Z"), ((0.0, -2500.0, 0.0), "+Y"),
                                             ((2000.0, 2000.0, 0.0), "(-0.71, -0.71, +0.00)")])
def test_advice_direction_in_robot_base_words(kr5, shift, direction):
    advice = simulate(kr5, moved(kr5, *shift)).placement_advice
    assert advice.reachable and advice.direction == direction
    assert simulate(kr5, advice.apply(moved(kr5, *shift))).reachable


def test_reachable_program_needs_no_advice(kr5):
    assert placement_advice(kr5, plate_program(kr5)) is None
    assert simulate(kr5, plate_program(kr5)).placement_advice is None


def test_no_placement_on_the_line_is_said_so(kr5):
    """When no candidate is confirmed (here: the confirmation refuses all), the advice says the
    part needs re-orienting instead of naming a distance."""
    advice = placement_advice(kr5, moved(kr5, x=3000.0), accept=lambda program: False)
    assert not advice.reachable
    assert advice.text().startswith("placement: no translation of the part towards the robot's work position")


def test_advice_on_a_large_robot():
    kr150 = load_robot("kr150_r3100_2")
    far = moved(kr150, x=5000.0, y=1000.0)
    advice = simulate(kr150, far).placement_advice
    assert advice.reachable and 2000.0 < advice.distance_mm < np.hypot(5000.0, 1000.0)
    assert simulate(kr150, advice.apply(far)).reachable
