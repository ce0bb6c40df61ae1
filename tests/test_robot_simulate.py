"""Simulation of synthetic repair programs on the KR5 arc: straight passes on a plate at the model's
work position, the same program out of reach (with placement advice), a pass across a joint limit,
a too fast twist, a wrist flip between the points, an offset torch that needs a rotation about
tool Z. Every reachable program is confirmed by the product's independent numerical solver
(verify_program), and one by a least-squares solve over a forward kinematics written in the test."""
import json

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.program import RobotProgram, WeldPass
from RemanuWorkbench.engine.robot import forward, load_robot, simulate, verify_program
from test_robot_kinematics import urdf_text_forward

TORCH_DOWN = Rotation.from_euler("x", 180, degrees=True).as_matrix()   # tool Z = -Z of the part


@pytest.fixture(scope="module")
def kr5():
    return load_robot("kr5_arc")


def straight_pass(layer, bead, start, end, n_points=20, lift_mm=50.0, speed_mm_s=5.0,
                  rotation=TORCH_DOWN, twist_deg_per_point=0.0):
    """A straight bead on the part's XY plane (part coordinates, mm), torch along ``rotation``;
    optionally each point turned further about the torch axis."""
    def pose(p, twist=0.0):
        spin = Rotation.from_euler("z", twist, degrees=True).as_matrix()
        return Frame.from_rt(rotation @ spin, p)

    start, end = np.asarray(start, float), np.asarray(end, float)
    points = tuple(pose(p, i * twist_deg_per_point)
                   for i, p in enumerate(np.linspace(start, end, n_points)))
    lift = np.array([0.0, 0.0, lift_mm])
    return WeldPass(layer=layer, bead=bead, defect=1, approach=pose(start + lift), points=points,
                    retract=pose(end + lift, (n_points - 1) * twist_deg_per_point),
                    weld_speed_mm_s=speed_mm_s, label=f"L{layer}B{bead}")


def plate_program(kr5, base=None, tool=None, passes=None):
    """Three 240 mm beads along X, 60 mm apart, on a plate at the work position."""
    if passes is None:
        passes = [straight_pass(1, b, (-120, y, 0), (120, y, 0)) for b, y in enumerate((-60, 0, 60), 1)]
    return RobotProgram(name="plate", tool=tool or kr5.default_tool, base=base or kr5.work_position,
                        passes=tuple(passes))


def tcp_in_robot_base(program, pose):
    return program.base @ pose


# the reachable plate ------------------------------------------------------------------------
def test_plate_at_work_position_is_reachable_with_one_configuration_per_pass(kr5):
    program = plate_program(kr5)
    sim = simulate(kr5, program)
    assert sim.reachable and sim.problems == ()
    assert sim.min_joint_margin_deg >= 30.0
    assert len(sim.trajectories) == 3
    for motion, weld_pass in zip(sim.passes, sim.program.passes):
        assert motion.reachable and motion.tool_z_rotation_deg == 0.0
        assert len(weld_pass.configurations) == len(weld_pass.all_poses) == len(motion.axes_deg)
        assert {(c.status, c.turn) for c in weld_pass.configurations} == {(motion.status, motion.turn)}
        for conf, pose in zip(weld_pass.configurations, weld_pass.all_poses):
            reached = forward(kr5, conf.axes_deg) @ sim.program.tool
            assert reached.is_close(tcp_in_robot_base(sim.program, pose), 1e-6, 1e-6)
        # nearest to home (A4 = 0, A5 > 0: S 'B010'), not the flipped wrist
        assert motion.status == 2 and np.abs(motion.axes_deg[:, 3]).max() < 1e-6
    for new, old in zip(sim.program.passes, program.passes):       # no rotation: poses unchanged
        assert all(a.is_close(b) for a, b in zip(new.all_poses, old.all_poses))
    assert verify_program(kr5, sim.program) == []


def test_pass_across_a1_zero_keeps_its_status(kr5):
    """A bead along Y through the A1 = 0 plane: one branch (S constant, no flip); only Turn bit 0
    (A1 < 0) changes, as a LIN move does without stopping."""
    across = straight_pass(1, 1, (0, -100, 0), (0, 100, 0), n_points=21)
    sim = simulate(kr5, plate_program(kr5, passes=[across]))
    assert sim.reachable
    confs = sim.program.passes[0].configurations
    assert {c.status for c in confs} == {2}
    assert {c.turn & 1 for c in confs} == {0, 1} and len({c.turn & ~1 for c in confs}) == 1
    a1 = np.array([c.axes_deg[0] for c in confs[1:-1]])  # the weld points
    assert np.all(np.diff(a1) < 0)                       # positive A1 turns clockwise: monotonic
    assert np.abs(np.diff(sim.trajectories[0], axis=0)).max() < 5.0   # continuous
    assert verify_program(kr5, sim.program) == []


def test_cycle_time_and_summary(kr5):
    sim = simulate(kr5, plate_program(kr5))
    assert sim.arc_time_s == pytest.approx(3 * 240.0 / 5.0)
    io = sim.program.weld_io
    assert sim.dwell_time_s == pytest.approx(3 * (io.arc_on_delay_s + io.arc_off_delay_s))
    # air: at least the straight lines at air speed (approach/retract 50 mm, two 60 mm crossings)
    straight = (6 * 50.0 + 2 * np.hypot(240.0, 60.0)) / sim.program.air_speed_mm_s
    assert sim.air_time_s >= straight
    assert sim.cycle_time_s == pytest.approx(sim.arc_time_s + sim.air_time_s + sim.dwell_time_s)
    summary = json.loads(json.dumps(sim.to_json()))
    assert {"model", "reachable", "min_joint_margin_deg", "collisions", "problems",
            "cycle_time_s"} <= set(summary)
    assert summary["model"] == "KUKA KR5 arc" and summary["reachable"] is True
    assert summary["collisions"] == [] and summary["problems"] == []
    assert [p["status"] for p in summary["passes"]] == [2, 2, 2]


def test_reachable_points_confirmed_by_least_squares_on_the_urdf(kr5):
    """Independent of the closed form and of the product: a bounded least-squares solve over the
    forward kinematics the test evaluates from the URDF text reaches every third pose, inside the
    joint limits, at the simulation's own angles."""
    program = plate_program(kr5)
    sim = simulate(kr5, program)
    lower, upper = np.radians(kr5.lower_deg), np.radians(kr5.upper_deg)
    rng = np.random.default_rng(5)
    for weld_pass, motion in zip(sim.program.passes, sim.passes):
        for pose, q in zip(weld_pass.all_poses[::3], motion.axes_deg[::3]):
            target = (tcp_in_robot_base(sim.program, pose) @ sim.program.tool.inverse()).matrix

            def residual(x):
                reached = urdf_text_forward(kr5.urdf_path, np.degrees(x))[0]
                rotation = Rotation.from_matrix(target[:3, :3].T @ reached[:3, :3]).as_rotvec()
                return np.concatenate([reached[:3, 3] - target[:3, 3], 1000.0 * rotation])

            start = np.clip(np.radians(q) + rng.uniform(-0.05, 0.05, 6), lower, upper)
            fit = least_squares(residual, start, bounds=(lower, upper), xtol=1e-14, ftol=1e-14, gtol=1e-14)
            error = residual(fit.x)
            assert np.linalg.norm(error[:3]) < 1e-6 and np.degrees(np.linalg.norm(error[3:]) / 1000) < 1e-6
            assert np.abs(np.degrees(fit.x) - q).max() < 1e-6      # the same solution
    assert verify_program(kr5, sim.program) == []


# unreachable programs -----------------------------------------------------------------------
def test_program_moved_three_metres_away_is_unreachable(kr5):
    far = kr5.work_position @ Frame.from_kuka(3000, 0, 0, 0, 0, 0)
    sim = simulate(kr5, plate_program(kr5, base=far))
    assert not sim.reachable and not any(p.reachable for p in sim.passes)
    assert sim.problems[:3] == tuple(f"layer 1 bead {b} approach, points 0-19, retract: out of reach"
                                     for b in (1, 2, 3))
    (advice,) = sim.problems[3:]                       # and how to bring it back: see test_robot_placement
    assert advice.startswith("placement: move the part ") and "towards -X (robot base)" in advice
    assert all(p.configurations is None for p in sim.program.passes)
    assert sim.to_json()["reachable"] is False
    assert verify_program(kr5, sim.program) == [f"layer 1 bead {b}: no configurations (the pass was not "
                                                f"simulated, or is not reachable)" for b in (1, 2, 3)]


def test_pass_partly_out_of_reach_names_its_points(kr5):
    # beyond the wrist-centre reach of 1411.5 mm from A1 (plus flange and torch) after ~point 12
    long_pass = straight_pass(2, 4, (100, 0, 0), (900, 0, 0), n_points=17)
    sim = simulate(kr5, plate_program(kr5, passes=[long_pass]))
    assert not sim.reachable
    (problem,) = [p for p in sim.problems if "out of reach" in p]
    assert problem.startswith("layer 2 bead 4 points ") and problem.endswith("16, retract: out of reach")


def test_pass_crossing_a_joint_limit_is_reported(kr5):
    # torch tilted 45 deg away from the robot, running towards it: A3 folds past +158 deg
    tilted = Rotation.from_euler("y", -45, degrees=True).as_matrix() @ TORCH_DOWN
    crossing = straight_pass(1, 2, (200, 0, 0), (-300, 0, 0), rotation=tilted)
    fine = straight_pass(1, 1, (-120, -60, 0), (120, -60, 0))
    sim = simulate(kr5, plate_program(kr5, passes=[fine, crossing]))
    assert not sim.reachable and sim.passes[0].reachable and not sim.passes[1].reachable
    beyond = [p for p in sim.problems if "A3 beyond +158 deg" in p]
    assert beyond and all(p.startswith("layer 1 bead 2 point") for p in beyond)
    assert "retract" in beyond[-1] and "approach" not in beyond[0]
    assert sim.program.passes[0].configurations is not None
    assert sim.program.passes[1].configurations is None


def test_limit_margin_is_honoured(kr5):
    sim = simulate(kr5, plate_program(kr5), limits_margin_deg=40.0)
    assert not sim.reachable
    assert any("A3 within 40 deg of its limit +158 deg" in p for p in sim.problems)


def test_joint_speed_beyond_the_maximum_is_reported(kr5):
    # 45 deg of twist about the torch per 1 mm at 20 mm/s: A6 needs about 900 deg/s (max 721)
    twist = straight_pass(3, 1, (0, 0, 0), (9, 0, 0), n_points=10, speed_mm_s=20.0, twist_deg_per_point=45.0)
    sim = simulate(kr5, plate_program(kr5, passes=[twist]))
    assert not sim.reachable and sim.max_joint_speed_ratio > 1.0
    assert any(p.startswith("layer 3 bead 1 points 0-9: A6 needs 9")
               and p.endswith("over its 721 deg/s, at 20 mm/s")
               for p in sim.problems), sim.problems
    slow = straight_pass(3, 1, (0, 0, 0), (9, 0, 0), n_points=10, speed_mm_s=2.0, twist_deg_per_point=45.0)
    sim = simulate(kr5, plate_program(kr5, passes=[slow]))
    assert sim.reachable and verify_program(kr5, sim.program) == []


# rotation about the torch axis ----------------------------------------------------------------
def test_offset_torch_is_rescued_by_a_rotation_about_tool_z(kr5):
    offset_torch = Frame.from_kuka(300, 0, 200, 0, 90, 0)     # TCP 200 mm off the flange axis
    near = straight_pass(1, 1, (350, 0, 0), (550, 0, 0), n_points=10)
    program = plate_program(kr5, tool=offset_torch, passes=[near])
    assert not simulate(kr5, program, tool_z_step_deg=360.0).reachable     # as programmed
    sim = simulate(kr5, program)
    assert sim.reachable and sim.passes[0].tool_z_rotation_deg != 0.0
    rotated = sim.program.passes[0]
    spin = Rotation.from_euler("z", sim.passes[0].tool_z_rotation_deg, degrees=True).as_matrix()
    for new, old, conf in zip(rotated.all_poses, near.all_poses, rotated.configurations):
        np.testing.assert_allclose(new.translation, old.translation, atol=1e-9)   # same TCP path
        np.testing.assert_allclose(new.rotation, old.rotation @ spin, atol=1e-12)  # turned about Z
        reached = forward(kr5, conf.axes_deg) @ offset_torch
        assert reached.is_close(tcp_in_robot_base(program, new), 1e-6, 1e-6)
    assert verify_program(kr5, sim.program) == []


def test_wrist_singularity_between_the_points_is_reported(kr5):
    """Two weld points in one branch whose straight LIN between them turns the straight torch
    through the A4 axis (A5 at 0): A4 and A6 swing half a turn between the points. The poses are
    comfortable, the motion between them is not: reported, and no rotation about the torch can
    avoid it (the torch lies on the A6 axis). Fast, it also overruns A4's speed."""
    a, b = (forward(kr5, [0, -80, 100, 0, a5, 0]) @ kr5.default_tool for a5 in (30.0, -30.0))
    lift = Frame.from_rt(np.eye(3), [0, 0, 50.0])
    for speed in (2.0, 20.0):
        flip = WeldPass(layer=1, bead=1, defect=1, approach=lift @ a, points=(a, b), retract=lift @ b,
                        weld_speed_mm_s=speed, label="flip")
        sim = simulate(kr5, plate_program(kr5, base=Frame.identity(), passes=[flip]))
        assert not sim.reachable and sim.program.passes[0].configurations is None
        assert sim.problems[0].startswith("layer 1 bead 1 points 0-1: passes the wrist singularity (|A5| down to ")
        assert sim.problems[0].endswith(" deg) between the programmed points")
        assert any("A4 needs" in p for p in sim.problems) == (speed > 10)
