"""Robot models and kinematics: the KR5 arc's FK against the reference vectors and against an
independent evaluation of the URDF text, the closed-form IK round trip (10,000 poses), Status/Turn,
the robot.json files against their sources, the extra KUKA arms (typed chains, OPW-only chains),
load errors, and the README claims about reach and work positions."""
import functools
import json
import math
import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from RemanuWorkbench import RESOURCES
from RemanuWorkbench.engine.errors import RemanuError
from RemanuWorkbench.engine.frames import Frame, kuka_abc_to_matrix
from RemanuWorkbench.engine.robot import (configuration, forward, forward_many, inverse, inverse_many,
                                          inverse_tcp, joint_margin_deg, load_robot, status_turn,
                                          tcp_pose, within_limits, wrist_centre_many)
from RemanuWorkbench.engine.robot import bundled_robots, link_poses_many
from RemanuWorkbench.engine.robot.kinematics import opw_mismatch, pose_errors, stretched_a3_deg, wrap_deg
from RemanuWorkbench.engine.robot.model import parse_urdf_chain

EXTRA_ROBOTS = ("kr6_r900_2", "kr16_2", "kr150_r3100_2")

TORCH_DOWN = Rotation.from_euler("x", 180, degrees=True).as_matrix()   # tool Z along -Z of the part


@pytest.fixture(scope="module")
def kr5():
    return load_robot("kr5_arc")


@pytest.fixture(scope="module")
def fk_cases(shared_data):
    return json.loads((shared_data / "reference" / "kr5_arc_reference_vectors.json").read_text())["fk_cases"]


# forward kinematics -------------------------------------------------------------------------
def test_forward_matches_reference_vectors(kr5, fk_cases):
    """The reference gives positions and ABC to 4 decimals and quaternions to 6: compared at that
    precision (half a unit of the last decimal, plus rounding of the matrix entries)."""
    tool0_in_flange = Frame.from_kuka(0, 0, 0, 0, 90, 0)
    for case in fk_cases:
        flange = forward(kr5, case["A_deg"])
        assert np.abs(flange.translation - case["flange_xyz_mm"]).max() <= 0.5e-4 + 1e-9, case["A_deg"]
        # ABC to 1e-4 deg: compare matrices, not angle triples (B = 90 is a gimbal case)
        rounding = np.radians(0.5e-4) * 3
        assert np.abs(flange.rotation - kuka_abc_to_matrix(*case["flange_ABC_deg"])).max() <= rounding
        tool0 = Rotation.from_quat(case["tool0_quat_xyzw"]).as_matrix()
        assert np.abs((flange @ tool0_in_flange).rotation - tool0).max() <= 4 * 0.5e-6 * 2
        assert np.abs(wrist_centre_many(kr5, case["A_deg"]) - case["wrist_centre_mm"]).max() <= 0.5e-4 + 1e-9
        assert status_turn(kr5, case["A_deg"]) == (case["S_derived"], case["T_derived"]), case["A_deg"]


@functools.lru_cache(maxsize=4)
def _urdf_text_chain(urdf_path):
    """(joint origin (4, 4) in mm, axis or None) from base_link to flange, read from the text."""
    joints = {j.find("child").get("link"): j for j in ET.parse(urdf_path).getroot().iter("joint")}
    chain, link = [], "flange"
    while link != "base_link":
        chain.append(joints[link])
        link = joints[link].find("parent").get("link")
    steps = []
    for joint in reversed(chain):
        origin = joint.find("origin")
        roll, pitch, yaw = (float(v) for v in origin.get("rpy").split())
        rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        ry = np.array([[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0], [-np.sin(pitch), 0, np.cos(pitch)]])
        rx = np.array([[1, 0, 0], [0, np.cos(roll), -np.sin(roll)], [0, np.sin(roll), np.cos(roll)]])
        step = np.eye(4)
        step[:3, :3] = rz @ ry @ rx
        step[:3, 3] = [1000.0 * float(v) for v in origin.get("xyz").split()]
        axis = (np.array([float(v) for v in joint.find("axis").get("xyz").split()])
                if joint.get("type") == "revolute" else None)
        steps.append((step, axis))
    return tuple(steps)


def urdf_text_forward(urdf_path, q_deg):
    """Flange poses (n, 4, 4) in mm from the URDF text itself: every joint from base_link to
    flange, origin then rotation about the axis (Rodrigues), written here without the product's
    parser or kinematics."""
    q = np.radians(np.atleast_2d(q_deg))
    poses = np.tile(np.eye(4), (len(q), 1, 1))
    k = 0
    for step, axis in _urdf_text_chain(str(urdf_path)):
        poses = poses @ step
        if axis is not None:
            skew = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            turn = np.tile(np.eye(4), (len(q), 1, 1))
            turn[:, :3, :3] += (np.sin(q[:, k])[:, None, None] * skew
                                + (1 - np.cos(q[:, k]))[:, None, None] * (skew @ skew))
            poses = poses @ turn
            k += 1
    assert k == 6
    return poses


def test_forward_equals_an_independent_evaluation_of_the_urdf(kr5, fk_cases):
    q = np.vstack([np.random.default_rng(9).uniform(kr5.lower_deg, kr5.upper_deg, (2000, 6)),
                   [c["A_deg"] for c in fk_cases]])
    independent = urdf_text_forward(kr5.urdf_path, q)
    np.testing.assert_allclose(forward_many(kr5, q)[:, :3, 3], independent[:, :3, 3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(forward_many(kr5, q)[:, :3, :3], independent[:, :3, :3], rtol=0, atol=1e-12)
    links = link_poses_many(kr5, q)
    assert links.shape == (len(q), len(kr5.link_names), 4, 4) and kr5.link_names[-1] == "flange"
    np.testing.assert_allclose(links[:, -1], forward_many(kr5, q), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(links[:, 0], np.broadcast_to(np.eye(4), (len(q), 4, 4)))


def test_forward_many_equals_forward_and_stated_facts(kr5):
    q = np.random.default_rng(1).uniform(kr5.lower_deg, kr5.upper_deg, (50, 6))
    many = forward_many(kr5, q)
    assert many.shape == (50, 4, 4)
    for qi, m in zip(q[:5], many[:5]):
        np.testing.assert_allclose(forward(kr5, qi).matrix, m, atol=1e-12)
    np.testing.assert_allclose(forward(kr5, [0, 0, 0, 0, 0, 0]).translation, [1515, 0, 520], atol=1e-9)
    np.testing.assert_allclose(forward(kr5, [0, -90, 90, 0, 0, 0]).translation, [915, 0, 1120], atol=1e-9)
    # positive A1 turns about -Z (clockwise seen from above)
    assert forward(kr5, [10, -90, 90, 0, 0, 0]).translation[1] < 0


# inverse kinematics -------------------------------------------------------------------------
def test_inverse_round_trip_on_random_configurations(kr5):
    q = np.random.default_rng(2014).uniform(kr5.lower_deg, kr5.upper_deg, (2000, 6))
    flange = forward_many(kr5, q)
    returned, targets = [], []
    for qi, target in zip(q, flange):
        solutions = inverse(kr5, Frame(target))
        assert any(np.abs(s - qi).max() < 1e-6 for s in solutions), qi
        returned.extend(solutions)
        targets.extend([target] * len(solutions))
    d_pos, d_rot = pose_errors(forward_many(kr5, np.array(returned)), np.array(targets))
    assert d_pos.max() < 1e-6 and d_rot.max() < 1e-6
    # the vectorised solver gives the same eight branches, the original among them modulo 360 deg
    branches = inverse_many(kr5, flange)
    assert branches.shape == (2000, 8, 6)
    assert np.nanmin(np.abs(wrap_deg(branches - q[:, None])).max(-1), axis=1).max() < 1e-6
    for k, status in enumerate((2, 0, 3, 1, 6, 4, 7, 5)):        # branch k <-> Status S
        solved = branches[~np.isnan(branches[:, k]).any(-1), k]
        assert len(solved) > 500 and set(status_turn(kr5, solved)[0].tolist()) == {status}


@pytest.mark.parametrize("robot", ["kr5_arc", "kr6_r900_2", "kr16_2", "kr150_r3100_2"])
def test_inverse_round_trip_on_ten_thousand_reachable_poses(robot):
    """10,000 random flange poses the robot reaches (FK of random axes within the limits): the
    closed form, unfiltered (no FK check of its own), returns the axes the pose came from (modulo
    360 deg) and every real solution reaches its pose within 1e-6 mm and 1e-6 deg."""
    model = load_robot(robot)
    q = np.random.default_rng(10_000).uniform(model.lower_deg, model.upper_deg, (10_000, 6))
    poses = forward_many(model, q)
    raw = inverse_many(model, poses, tol_mm=np.inf, tol_deg=np.inf)         # every real branch
    real = ~np.isnan(raw).any(-1)
    d_pos, d_rot = pose_errors(forward_many(model, raw[real]), np.repeat(poses, real.sum(1), axis=0))
    assert d_pos.max() < 1e-6 and d_rot.max() < 1e-6
    assert np.nanmin(np.abs(wrap_deg(raw - q[:, None])).max(-1), axis=1).max() < 1e-6
    np.testing.assert_array_equal(inverse_many(model, poses), raw)          # the FK check drops none


def test_inverse_lists_branches_then_turn_variants_within_limits(kr5):
    q = np.array([20.0, -70.0, 100.0, 100.0, 40.0, -200.0])
    solutions = inverse(kr5, forward(kr5, q))
    base = inverse(kr5, forward(kr5, q), turns=False)
    assert 4 <= len(base) <= 8 and all(np.all((s >= -180) & (s < 180)) for s in base)
    assert any(np.allclose(s, q, atol=1e-6) for s in solutions)            # A4 100 and A6 -200
    assert any(np.allclose(s, q - [0, 0, 0, 360, 0, 0], atol=1e-6) for s in solutions)
    assert any(np.allclose(s, q + [0, 0, 0, 0, 0, 360], atol=1e-6) for s in solutions)
    variants = solutions[len(base):]
    assert variants and all(joint_margin_deg(kr5, v) >= 0 for v in variants)
    inside = within_limits(kr5, solutions)
    assert all(np.all((s >= kr5.lower_deg) & (s <= kr5.upper_deg)) for s in inside)
    assert len(within_limits(kr5, solutions, margin_deg=5.0)) <= len(inside)


def test_inverse_at_singular_wrist_and_out_of_reach(kr5):
    for q in ([0, -90, 90, 0, 0, 0], [0, 0, 0, 0, 0, 0], [30, -60, 100, 25, 0, -40]):
        solutions = inverse(kr5, forward(kr5, q))
        assert solutions, q
        for s in solutions:                     # A4 + A6 is all that is defined: FK decides
            assert forward(kr5, s).is_close(forward(kr5, q), 1e-6, 1e-6)
    assert inverse(kr5, Frame.from_kuka(3000, 0, 500, 0, 90, 0)) == []


def test_tcp_pose_and_inverse_tcp_with_the_default_tool(kr5):
    tool = kr5.default_tool
    q = np.array([-15.0, -80.0, 110.0, 5.0, 60.0, 30.0])
    tcp = tcp_pose(kr5, q, tool)
    assert tcp.is_close(forward(kr5, q) @ tool)
    assert any(np.allclose(s, q, atol=1e-6) for s in inverse_tcp(kr5, tcp, tool))
    # the torch: 350 mm along flange X, tool Z = flange X
    np.testing.assert_allclose(tool.translation, [350, 0, 0], atol=1e-12)
    np.testing.assert_allclose(tool.rotation[:, 2], [1, 0, 0], atol=1e-12)


# Status and Turn ----------------------------------------------------------------------------
def test_status_bits_and_configuration(kr5):
    phi = stretched_a3_deg(kr5)
    assert phi == pytest.approx(math.degrees(math.atan(120 / 620)))
    assert status_turn(kr5, [0, -90, phi - 0.1, 0, 30, 0])[0] & 2 == 0
    assert status_turn(kr5, [0, -90, phi + 0.1, 0, 30, 0])[0] & 2 == 2
    assert status_turn(kr5, [0, -90, 90, 0, -30, 0])[0] & 4 == 4
    overhead = [0, -160, 60, 0, 30, 0]                     # wrist centre behind the A1 axis
    assert wrist_centre_many(kr5, overhead)[0] < 0 and status_turn(kr5, overhead)[0] & 1 == 1
    assert status_turn(kr5, [-1, -2, -3, -4, -5, -6])[1] == 63
    assert status_turn(kr5, [0.0, -1e-13, 0.0, -1e-12, 0.0, 0.0])[1] == 0   # rounding stays positive
    many = status_turn(kr5, np.array([[0, -90, 90, 0, 0, 0], [-45, -100, 120, -30, -60, 90]]))
    assert many[0].tolist() == [2, 6] and many[1].tolist() == [2, 27]
    conf = configuration(kr5, [30, -60, 100, 10, 45, -20])
    assert (conf.status, conf.turn, conf.axes_deg) == (2, 34, (30.0, -60.0, 100.0, 10.0, 45.0, -20.0))


# the model files ----------------------------------------------------------------------------
def test_bundled_model_is_self_contained_and_matches_its_sources(kr5):
    folder = RESOURCES / "robots" / "kr5_arc"
    assert kr5.source == folder / "robot.json" and kr5.urdf_path.parent == folder
    for name in ("kr5_arc.urdf", "opw_kinematics_kr5.yaml", "LICENSE", "robot.json"):
        assert (folder / name).is_file()
    meshes = [line.split('"')[1] for line in kr5.urdf_path.read_text().splitlines() if "filename=" in line]
    assert meshes and all((folder / m).is_file() for m in meshes)

    opw = yaml.safe_load((folder / "opw_kinematics_kr5.yaml").read_text())
    for key, metres in opw["opw_kinematics_geometric_parameters"].items():
        assert getattr(kr5.opw, key) == pytest.approx(metres * 1000.0)
    np.testing.assert_allclose(kr5.opw.joint_offsets_deg, np.degrees(opw["opw_kinematics_joint_offsets"]),
                               atol=1e-8)
    np.testing.assert_array_equal(kr5.opw.joint_sign_corrections,
                                  opw["opw_kinematics_joint_sign_corrections"])

    moving = [j for j in kr5.chain if j.kind == "revolute"]
    assert [j.name for j in moving] == [f"joint_a{i}" for i in range(1, 7)]
    np.testing.assert_allclose(kr5.joint_limits_deg, [[j.lower_deg, j.upper_deg] for j in moving], atol=0.01)
    np.testing.assert_allclose(kr5.max_joint_speed_deg_s, [j.velocity_deg_s for j in moving], atol=0.01)
    np.testing.assert_array_equal(kr5.home_axes_deg, [0, -90, 90, 0, 0, 0])


def test_load_by_path_and_directory(kr5):
    folder = RESOURCES / "robots" / "kr5_arc"
    for where in (folder / "robot.json", folder, str(folder / "robot.json")):
        assert load_robot(where).name == kr5.name


def _write_robot(tmp_path, change):
    folder = tmp_path / "myrobot"
    shutil.copytree(RESOURCES / "robots" / "kr5_arc", folder)
    spec = json.loads((folder / "robot.json").read_text())
    change(spec)
    (folder / "robot.json").write_text(json.dumps(spec))
    return folder / "robot.json"


@pytest.mark.parametrize("change, words", [
    (lambda s: s.pop("joint_limits_deg"), "missing key 'joint_limits_deg'"),
    (lambda s: s["joint_limits_deg"].update(A5=[130, -130]), "lower must be below upper for A5"),
    (lambda s: s["max_joint_speed_deg_s"].pop("A6"), "max_joint_speed_deg_s"),
    (lambda s: s["opw"].update(c3_mm=600.0), "OPW parameters do not match the URDF"),
    (lambda s: s["opw"].update(joint_sign_corrections=[1, 1, 1, 1, 1, 2]), "+1 or -1"),
    (lambda s: s.update(default_tool={"x": 1}), "default_tool"),
    (lambda s: s.update(urdf="nowhere.urdf"), "not a readable URDF"),
    (lambda s: s.update(urdf_flange_link="tool_tip"), "no joint chain"),
])
def test_bad_robot_json_raises_one_line_naming_the_file(tmp_path, change, words):
    path = _write_robot(tmp_path, change)
    with pytest.raises(RemanuError) as caught:
        load_robot(path)
    message = str(caught.value)
    assert words in message and "\n" not in message
    assert str(path.parent) in message


def test_unreadable_or_unknown_robot(tmp_path):
    bad = tmp_path / "robot.json"
    bad.write_text("{ not json")
    with pytest.raises(RemanuError, match="not a readable JSON file"):
        load_robot(bad)
    with pytest.raises(RemanuError, match="bundled robots: kr150_r3100_2, kr16_2, kr5_arc, kr6_r900_2"):
        load_robot("kr6_agilus")


@pytest.mark.parametrize("change, words", [
    (lambda s: s.update(payload_kg=6), "unknown key(s) payload_kg"),
    (lambda s: s.update(chain=[]), "give either urdf or chain"),
    (lambda s: s.update(home_axes_deg={**s["home_axes_deg"], "A3": 170.0}), "home_axes_deg"),
    (lambda s: s.update(torch={"body_radius_mm": -1}), "torch.body_radius_mm: must be positive"),
    (lambda s: s.update(torch={"mesh": "torch.stl"}), "torch.mesh: no such file"),
    (lambda s: s.update(collision={"segment_radius_mm": {"link_9": 50}}), "no link 'link_9'"),
    (lambda s: s.update(collision={"shapes": [{"link": "link_2", "box": [1, 2]}]}), "collision.shapes[0].box"),
    (lambda s: s.update(collision={"shapes": [{"link": "link_2", "box": [1, 2, 3], "sphere": 4}]}),
     "exactly one of"),
    (lambda s: s.update(collision={"shapes": [{"link": "link_2", "capsule": {"radius_mm": 5}}]}),
     "missing key 'collision.shapes[0].capsule.length_mm'"),
    (lambda s: s.update(torch={"radius_mm": 20}), "torch: unknown key(s) radius_mm"),
    (lambda s: s["opw"].update(a3_mm=1.0), "opw: unknown key(s) a3_mm"),
])
def test_bad_extended_robot_json(tmp_path, change, words):
    path = _write_robot(tmp_path, change)
    with pytest.raises(RemanuError) as caught:
        load_robot(path)
    assert words in str(caught.value) and str(path.parent) in str(caught.value)


def _extra_robot_spec(name):
    return json.loads((RESOURCES / "robots" / name / "robot.json").read_text())


@pytest.mark.parametrize("change, words", [
    (lambda s: s["chain"][2].update(parent="link_1"), "chain[2]: parent 'link_1' is not the child"),
    (lambda s: s["chain"].pop(3), "chain[3]: parent 'link_4'"),
    (lambda s: s["chain"][3].update(type="fixed"), "expected six revolute joints, found 5"),
    (lambda s: s["chain"][4].update(xyz_mm=[1, 2]), "chain[4].xyz_mm: expected 3 numbers"),
    (lambda s: s["chain"][4].update(xyz=[1, 2, 3]), "chain[4]: unknown key(s) xyz"),
    (lambda s: s["opw"].update(a2_mm=-35.0), "OPW parameters do not match the robot.json joint chain"),
])
def test_bad_typed_chain(tmp_path, change, words):
    spec = _extra_robot_spec("kr16_2")
    change(spec)
    path = tmp_path / "robot.json"
    path.write_text(json.dumps(spec))
    with pytest.raises(RemanuError) as caught:
        load_robot(path)
    assert words in str(caught.value), str(caught.value)


@pytest.mark.parametrize("robot", EXTRA_ROBOTS)
def test_extra_robot_loads_and_its_opw_parameters_alone_give_the_same_chain(robot, tmp_path):
    """Each typed chain passes the OPW check on loading; the chain generated from the OPW
    parameters alone (robot.json without ``chain``) has the same flange poses to 1e-9 mm, and
    the same closed form round-trips both."""
    model = load_robot(robot)
    assert robot in bundled_robots() and model.chain_source == "robot.json"
    assert model.name.startswith("KUKA KR") and model.urdf_path is None
    assert [j.name for j in model.chain if j.kind == "revolute"] == [f"joint_a{i}" for i in range(1, 7)]
    assert {s.link for s in model.link_shapes} == set(model.link_names[:-1])
    assert all(s.kind in ("capsule", "sphere") for s in model.link_shapes)
    spec = _extra_robot_spec(robot)
    spec.pop("chain")
    (tmp_path / "robot.json").write_text(json.dumps(spec))
    generated = load_robot(tmp_path / "robot.json")
    assert generated.chain_source == "OPW-generated" and opw_mismatch(generated) == ""
    q = np.random.default_rng(16).uniform(model.lower_deg, model.upper_deg, (500, 6))
    np.testing.assert_allclose(forward_many(generated, q), forward_many(model, q), rtol=0, atol=1e-9)
    solutions = inverse_many(generated, forward_many(model, q))
    assert np.nanmin(np.abs(wrap_deg(solutions - q[:, None])).max(-1), axis=1).max() < 1e-6


@pytest.mark.parametrize("robot, reach_mm", [("kr5_arc", 1412), ("kr6_r900_2", 901), ("kr16_2", 1611),
                                             ("kr150_r3100_2", 3105)])
def test_reach_in_the_readme(robot, reach_mm):
    """README: the wrist centre's reach from the A1 axis, a1 + c2 + sqrt(a2^2 + c3^2), is the
    farthest the stretched arm puts it."""
    model = load_robot(robot)
    p = model.opw
    formula = p.a1 + p.c2 + math.hypot(p.a2, p.c3)
    assert round(formula) == reach_mm
    a2 = np.linspace(-90.0, 0.0, 901)
    q = np.zeros((len(a2), 6))
    q[:, 1], q[:, 2] = a2, stretched_a3_deg(model)
    centre = wrist_centre_many(model, q)
    assert np.hypot(centre[:, 0], centre[:, 1]).max() == pytest.approx(formula, abs=1e-6)


def test_urdf_chain_is_parsed_in_mm(kr5):
    chain = parse_urdf_chain(kr5.urdf_path)
    assert [j.name for j in chain][-1] == "joint_a6-flange"
    np.testing.assert_allclose(chain[0].origin_xyz_mm, [0, 0, 400])
    assert chain[0].axis.tolist() == [0, 0, 1] and chain[0].upper_deg == pytest.approx(155.0)


# the work position --------------------------------------------------------------------------
def _best_margins(kr5, rotation, points_in_part):
    """Largest joint margin (deg) and its |A5| over the branches, for TCP poses on the part."""
    tcp = np.tile(np.eye(4), (len(points_in_part), 1, 1))
    tcp[:, :3, :3], tcp[:, :3, 3] = rotation, points_in_part
    solutions = inverse_many(kr5, kr5.work_position.matrix @ tcp @ kr5.default_tool.inverse().matrix)
    margin = np.nan_to_num(joint_margin_deg(kr5, solutions), nan=-np.inf)
    best = np.argmax(margin, axis=1)
    rows = np.arange(len(best))
    return margin[rows, best], np.abs(solutions[rows, best, 4])


@pytest.mark.parametrize("robot, margin_deg, a5_deg, tilted_deg", [
    ("kr5_arc", 30.0, 50.0, 18.0), ("kr6_r900_2", 25.0, 60.0, 14.0), ("kr16_2", 45.0, 60.0, 29.0),
    ("kr150_r3100_2", 45.0, 65.0, 35.0)])
def test_work_position_area_is_reachable_with_margin(robot, margin_deg, a5_deg, tilted_deg):
    """README: 300 x 200 mm around the work position, at the surface and 100 mm above, torch
    straight down: the joint margin and |A5| of the table; torch tilted 15 deg: its margin."""
    model = load_robot(robot)
    x, y, z = np.meshgrid(np.linspace(-150, 150, 13), np.linspace(-100, 100, 9), [0.0, 100.0], indexing="ij")
    points = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    margin, a5 = _best_margins(model, TORCH_DOWN, points)
    assert margin.min() >= margin_deg and a5.min() >= a5_deg
    for axis in "xy":
        for tilt in (-15.0, 15.0):
            tilted = TORCH_DOWN @ Rotation.from_euler(axis, tilt, degrees=True).as_matrix()
            assert _best_margins(model, tilted, points)[0].min() >= tilted_deg
    np.testing.assert_allclose(model.work_position.rotation, np.eye(3), atol=1e-12)   # part Z up
