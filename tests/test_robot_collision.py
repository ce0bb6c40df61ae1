"""Collisions and clearance: the plate and table of the cell, the torch driven into the plate, an
obstacle in an air move, the torch folded into the arm, a torch given as a mesh, a bent torch, and
the plate program on every bundled robot. Every reachable program here is also confirmed by the
independent numerical solver."""
import json
from dataclasses import replace

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.robot import (Obstacle, TorchShape, check_motion, collision_scene, link_poses_many,
                                          load_robot, plate_environment, simulate, verify_program)
from RemanuWorkbench.engine.robot.collision import torch_mesh
from test_robot_simulate import TORCH_DOWN, plate_program, straight_pass


@pytest.fixture(scope="module")
def kr5():
    return load_robot("kr5_arc")


def cell(model):
    """A 300 x 200 x 20 mm plate with its top at the work position, a table under it."""
    return plate_environment(model.work_position, (-150.0, -100.0), (150.0, 100.0))


def test_plate_environment_boxes():
    part, table = plate_environment(Frame.from_kuka(900, 0, 250, 0, 0, 0), (-150, -100), (150, 100),
                                    thickness_mm=20.0, table_margin_mm=100.0, table_thickness_mm=40.0)
    assert (part.name, table.name) == ("part", "table")
    np.testing.assert_allclose(part.mesh.bounds, [[750, -100, 230], [1050, 100, 250]], atol=1e-9)
    np.testing.assert_allclose(table.mesh.bounds, [[650, -200, 190], [1150, 200, 230]], atol=1e-9)


@pytest.mark.parametrize("robot", ["kr5_arc", "kr6_r900_2", "kr16_2", "kr150_r3100_2"])
def test_clear_plate_program_reports_positive_clearance(robot):
    """README: the three beads on the plate at the work position collide with nothing; the
    torch's checked part ends its tip exclusion (15 mm) above the plate, the links are farther."""
    model = load_robot(robot)
    sim = simulate(model, plate_program(model), environment=cell(model))
    assert sim.reachable and sim.collision_free and sim.safe and sim.problems == ()
    assert sim.clearance["torch"]["mm"] == pytest.approx(model.torch.tip_exclusion_mm, abs=1e-6)
    assert sim.clearance["torch"]["bodies"] == ["torch", "part"]
    assert sim.clearance["robot"]["mm"] > 100.0
    assert sim.min_clearance_mm == pytest.approx(15.0, abs=1e-6)
    summary = json.loads(json.dumps(sim.to_json()))
    assert {"collisions", "clearance"} <= set(summary["checks"]) and summary["collisions"] == []
    assert summary["min_clearance_mm"] == pytest.approx(15.0, abs=1e-4)
    assert summary["clearance"]["torch"]["where"].startswith("layer 1 bead ")
    assert sim.samples > sum(len(p.all_poses) for p in sim.program.passes)   # sampled between poses
    assert verify_program(model, sim.program) == []


def test_torch_driven_into_the_plate_is_reported_with_pass_and_points(kr5):
    """Points 8-11 of the second bead sink 30 mm into the plate: the torch's body (15 mm of tip
    excluded) goes 15 mm into it there; the report names the bead, the points and the bodies."""
    dip = straight_pass(1, 2, (-120, 0, 0), (120, 0, 0))
    points = list(dip.points)
    for i in range(8, 12):
        points[i] = Frame.from_rt(points[i].rotation, points[i].translation - [0, 0, 30.0])
    dip = replace(dip, points=tuple(points))
    fine = straight_pass(1, 1, (-120, -60, 0), (120, -60, 0))
    sim = simulate(kr5, plate_program(kr5, passes=[fine, dip]), environment=cell(kr5))
    assert sim.reachable and not sim.collision_free and not sim.safe
    (hit,) = [c for c in sim.collisions if c["bodies"] == ["torch", "part"]]
    assert (hit["layer"], hit["bead"]) == (1, 2)
    assert hit["where"] == "layer 1 bead 2 points 7-12"        # the LIN moves into and out of the dip
    assert f"{hit['where']}: torch collides with part" in sim.problems
    assert not any("bead 1" in p for p in sim.problems)
    assert sim.clearance["torch"]["mm"] == 0.0


def test_a_colliding_weld_move_is_replanned_turned_about_the_torch(kr5):
    """A torch 200 mm off the flange axis and a 60 mm fixture where the wrist is as programmed:
    the weld move collides at rotation 0 (checked with no other rotation allowed); the
    simulation then takes another rotation about tool Z whose whole motion is clear, the same
    TCP path, and the independent solver confirms the program."""
    offset_torch = Frame.from_kuka(300, 0, 200, 0, 90, 0)
    bead = straight_pass(1, 1, (-60, 0, 0), (60, 0, 0), n_points=10)
    program = plate_program(kr5, tool=offset_torch, passes=[bead])
    fixture = Obstacle.box("fixture", [60, 60, 60], Frame.from_rt(np.eye(3), [1106.7, -60.0, 665.0]))
    fixed = simulate(kr5, program, environment=[fixture], tool_z_step_deg=360.0)
    assert fixed.reachable and not fixed.collision_free
    assert any(c["bead"] == 1 and "fixture" in c["bodies"] for c in fixed.collisions)
    sim = simulate(kr5, program, environment=[fixture])
    assert sim.reachable and sim.collision_free and sim.safe, sim.problems
    assert sim.passes[0].tool_z_rotation_deg != 0.0
    for new, old in zip(sim.program.passes[0].all_poses, bead.all_poses):
        np.testing.assert_allclose(new.translation, old.translation, atol=1e-9)
        np.testing.assert_allclose(new.rotation[:, 2], old.rotation[:, 2], atol=1e-12)   # same torch axis
    assert sim.clearance["robot"]["mm"] > 0.0
    assert verify_program(kr5, sim.program) == []


def test_an_air_move_over_a_clamp_is_raised_until_clear(kr5):
    """Two beads 160 mm apart with a clamp between them, 100 mm high, in the way of the PTP air
    move from the first bead's retract to the second's approach (25 mm up): the simulation raises
    those ends (50, 100, 200 mm more) until the move is clear, the weld points unchanged; a clamp
    below the air move (20 mm) raises nothing."""
    beads = [straight_pass(1, 1, (-100, -80, 0), (100, -80, 0), lift_mm=25.0),
             straight_pass(1, 2, (-100, 80, 0), (100, 80, 0), lift_mm=25.0)]
    program = plate_program(kr5, passes=beads)

    def lifts(sim):
        return [round(float(np.linalg.norm(end.translation - weld.translation)), 6) for p in sim.program.passes
                for end, weld in ((p.approach, p.points[0]), (p.retract, p.points[-1]))]

    low = Obstacle.box("clamp", [20, 40, 40], kr5.work_position)
    sim = simulate(kr5, program, environment=[low])
    assert sim.collision_free and lifts(sim) == [25.0] * 4
    high = Obstacle.box("clamp", [20, 40, 200], kr5.work_position)
    sim = simulate(kr5, program, environment=[high])
    assert sim.reachable and sim.collision_free and sim.safe, sim.problems
    first_approach, first_retract, second_approach, second_retract = lifts(sim)
    assert second_approach > 100.0 and second_approach - 25.0 in (50.0, 100.0, 200.0)
    assert first_retract - 25.0 in (0.0, 50.0, 100.0, 200.0)
    assert (first_approach, second_retract) == (25.0, 25.0)                 # the other ends stay
    for new, old in zip(sim.program.passes, beads):
        np.testing.assert_allclose([p.translation for p in new.points], [p.translation for p in old.points], atol=1e-9)
    assert verify_program(kr5, sim.program) == []


def test_obstacle_in_an_air_move_names_the_move(kr5):
    """A lamp in front of the torch at home: the PTP from home to the first approach hits it."""
    home_tcp = (link_poses_many(kr5, kr5.home_axes_deg)[-1] @ kr5.default_tool.matrix)[:3, 3]
    lamp = Obstacle.box("lamp", [60, 60, 60], Frame.from_rt(np.eye(3), home_tcp - [150.0, 0, 0]))
    sim = simulate(kr5, plate_program(kr5), environment=(*cell(kr5), lamp))
    assert not sim.collision_free
    assert "PTP from home to layer 1 bead 1 approach: torch collides with lamp" in sim.problems
    run = [c for c in sim.collisions if c["bodies"] == ["torch", "lamp"]][0]
    assert run["layer"] is None and run["samples"] >= 1


def test_torch_folded_into_the_arm_and_the_allowed_pairs(kr5):
    scene = collision_scene(kr5, kr5.default_tool)
    adjacent = {("base_link", "link_1"), ("link_1", "link_2"), ("link_2", "link_3"), ("link_3", "link_4"),
                ("link_4", "link_5"), ("link_5", "link_6"), ("link_5", "torch"), ("link_6", "torch")}
    assert set(scene.allowed_pairs) == adjacent            # nothing else touches at home
    folded = np.array([[0.0, -90.0, 90.0, 0.0, 0.0, 0.0], [0.0, -90.0, 150.0, 0.0, 120.0, 0.0]])
    check = check_motion(scene, link_poses_many(kr5, folded))
    assert set(check.contact_bodies) == {("link_1", "torch"), ("link_2", "torch")}
    assert set(check.contact_samples.tolist()) == {1}
    assert check.clearance["torch"].distance_mm == np.inf      # no obstacles: nothing to be near


def test_torch_as_a_mesh_and_as_a_bent_torch(kr5, tmp_path):
    tool = kr5.default_tool
    built = torch_mesh(tool, kr5.torch)
    # the checked part: from the flange to 15 mm before the TCP along flange X, body radius 20 mm
    assert built.is_convex and built.bounds[0][0] == pytest.approx(0.0, abs=1e-9)
    assert built.bounds[1][0] == pytest.approx(350.0 - kr5.torch.tip_exclusion_mm, abs=1e-9)
    assert built.bounds[1][1] >= 20.0
    # a mesh torch (flange coordinates, mm): a 30 mm thick rod to the TCP, cut at the tip exclusion
    rod = trimesh.creation.cylinder(radius=15.0, segment=[[0, 0, 0], [350.0, 0, 0]])
    sim = simulate(kr5, plate_program(kr5), environment=cell(kr5), torch=rod)
    assert sim.collision_free and sim.clearance["torch"]["mm"] == pytest.approx(15.0, abs=1e-6)
    rod.export(tmp_path / "rod.stl")                          # the same, named in robot.json's torch.mesh
    from_file = torch_mesh(tool, TorchShape(mesh_path=tmp_path / "rod.stl"))
    np.testing.assert_allclose(from_file.bounds[:, 0], [0.0, 350.0 - 15.0], atol=1e-6)
    assert from_file.is_watertight                            # capped at the cut
    # a bent torch: TCP 200 mm off the flange axis gets a neck from the flange to the torch axis
    bent = Frame.from_kuka(300, 0, 200, 0, 90, 0)
    names = [b.name for b in collision_scene(kr5, bent).robot]
    assert names[-2:] == ["torch", "torch neck"]
    short = TorchShape(tip_exclusion_mm=400.0)                # longer than the torch: nothing checked
    assert torch_mesh(tool, short) is None
    assert "torch" not in [b.name for b in collision_scene(kr5, tool, short).robot]


def test_collisions_can_be_left_out(kr5):
    sim = simulate(kr5, plate_program(kr5), check_collisions=False)
    assert sim.reachable and not sim.collisions_checked and sim.clearance == {}
    assert "collisions" not in sim.to_json()["checks"] and sim.to_json()["min_clearance_mm"] is None


def test_tilted_torch_program_keeps_clear_of_the_plate(kr5):
    """Torch tilted 20 deg about the travel direction: its cone side comes nearer the plate than
    the cut end, and the clearance says so (below 15 mm, still positive)."""
    tilted = TORCH_DOWN @ Rotation.from_euler("x", 20, degrees=True).as_matrix()
    program = plate_program(kr5, passes=[straight_pass(1, 1, (-100, 0, 0), (100, 0, 0), rotation=tilted)])
    sim = simulate(kr5, program, environment=cell(kr5))
    assert sim.collision_free and 0.0 < sim.clearance["torch"]["mm"] < 15.0
    assert verify_program(kr5, sim.program) == []


def test_robot_json_collision_shapes_a_user_fills_in(tmp_path):
    """A user's robot.json with every kind of collision shape (box, cylinder, capsule between two
    points, sphere, an STL in mm) on the KR 16-2's chain: loaded, posed and checked."""
    from RemanuWorkbench import RESOURCES

    spec = json.loads((RESOURCES / "robots" / "kr16_2" / "robot.json").read_text())
    trimesh.creation.box(extents=[60, 60, 40]).export(tmp_path / "flange_block.stl")
    spec["collision"] = {"segment_radius_mm": {"base_link": 170.0}, "shapes": [
        {"link": "link_2", "box": [680, 120, 150], "origin": {"x": 340, "y": 0, "z": 0, "a": 0, "b": 0, "c": 0}},
        {"link": "link_3", "capsule": {"radius_mm": 90, "from_mm": [80, 0, -35], "to_mm": [600, 0, -35]}},
        {"link": "link_4", "cylinder": {"radius_mm": 70, "length_mm": 100},     # along A4, behind the wrist
         "origin": {"x": -70, "y": 0, "z": 0, "a": 0, "b": 90, "c": 0}},
        {"link": "link_5", "sphere": 75},
        {"link": "link_6", "mesh": "flange_block.stl", "origin": {"x": 100, "y": 0, "z": 0, "a": 0, "b": 0, "c": 0}},
    ]}
    (tmp_path / "robot.json").write_text(json.dumps(spec))
    model = load_robot(tmp_path / "robot.json")
    kinds = [(s.link, s.kind) for s in model.link_shapes]
    assert kinds == [("base_link", "capsule"), ("link_2", "box"), ("link_3", "capsule"), ("link_4", "cylinder"),
                     ("link_5", "sphere"), ("link_6", "mesh")]
    capsule = model.link_shapes[2]
    assert capsule.size_mm == pytest.approx((90.0, 520.0))
    np.testing.assert_allclose(capsule.origin.translation, [340.0, 0.0, -35.0], atol=1e-9)
    np.testing.assert_allclose(capsule.origin.rotation[:, 2], [1.0, 0.0, 0.0], atol=1e-12)
    scene = collision_scene(model, model.default_tool, environment=cell(model))
    assert [b.name for b in scene.robot][:6] == [link for link, _ in kinds]
    sim = simulate(model, plate_program(model), environment=cell(model))
    assert sim.reachable and sim.collision_free and sim.clearance["robot"]["mm"] > 50.0
