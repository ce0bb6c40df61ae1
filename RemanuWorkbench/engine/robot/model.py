"""Robot models: a ``robot.json`` (what a user fills in for a robot), optionally with the URDF it names.

In: a bundled robot name (``"kr5_arc"`` -> ``resources/robots/kr5_arc/robot.json``) or the path of a
``robot.json``. Out: a frozen :class:`RobotModel` holding the ortho-parallel-wrist (OPW) parameters
for closed-form inverse kinematics, the joint chain for forward kinematics, joint limits and
speeds, the links' collision solids, the torch's shape, a default tool and a comfortable work
position. The format is documented for users in ``resources/robots/README.md``.

Units: mm and degrees in the model (the URDF's metres and radians are converted on reading).
Frames: *robot base* is the chain's root link (KUKA $ROBROOT); the *flange* is the KUKA flange frame
(X out of the flange); the OPW solver's end frame has Z out of the flange, and
``RobotModel.flange_in_opw`` maps flange coordinates to it. Every link has its own frame, posed by
the chain (:func:`~.kinematics.link_poses_many`); collision solids are given in their link's frame.

The joint chain comes from one of three places, in this order: a URDF file (``urdf``), a list of
joints typed into robot.json (``chain``), or the OPW parameters alone (the chain is generated, see
:func:`opw_chain`). Whatever its source, loading checks that the closed form reproduces it.

``robot.json`` keys (mm, degrees, deg/s; axes named A1..A6)::

    name                  display name
    urdf                  optional URDF file, relative to robot.json (joint i of the chain = Ai in rad)
    urdf_root_link        optional, default "base_link"
    urdf_flange_link      optional, default "flange"
    chain                 optional (no urdf): [{name, parent, child, type, xyz_mm, rpy_deg, axis}, ...]
                          root first, six "revolute" joints (A1..A6) and any "fixed" ones
    opw                   {a1_mm, a2_mm, b_mm, c1_mm, c2_mm, c3_mm, c4_mm,
                           joint_offsets_deg: [6], joint_sign_corrections: [6] of +-1}
    flange_in_opw         {x,y,z,a,b,c}: the flange frame in the OPW end frame
    joint_limits_deg      {A1: [lower, upper], ...}
    max_joint_speed_deg_s {A1: v, ...}
    home_axes_deg         {A1: q, ...}
    default_tool          {x,y,z,a,b,c}: TCP frame in flange coordinates, Z along the torch
    work_position         {x,y,z,a,b,c}: a part frame in robot base coordinates (Z = surface normal)
                          where a flat part is comfortably reachable with the torch straight down
    torch                 optional {body_radius_mm, nozzle_radius_mm, nozzle_length_mm,
                          tip_exclusion_mm, mesh (optional STL in flange coordinates, mm)}
    collision             optional {segment_radius_mm: {link: r}, shapes: [{link, box | cylinder |
                          sphere | capsule | mesh, ...}]}; without it the URDF's <collision> elements
    source, notes         optional free text (where the numbers come from)
"""
from __future__ import annotations

import json
import math
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ... import RESOURCES
from ..errors import InputFileError
from ..frames import Frame

AXES = ("A1", "A2", "A3", "A4", "A5", "A6")
ROBOTS = RESOURCES / "robots"
_OPW_LENGTHS = ("a1_mm", "a2_mm", "b_mm", "c1_mm", "c2_mm", "c3_mm", "c4_mm")
_OPW_KEYS = (*_OPW_LENGTHS, "joint_offsets_deg", "joint_sign_corrections")
_KEYS = {"name", "urdf", "urdf_root_link", "urdf_flange_link", "chain", "opw", "flange_in_opw",
         "joint_limits_deg", "max_joint_speed_deg_s", "home_axes_deg", "default_tool",
         "work_position", "torch", "collision", "source", "notes"}
_SHAPE_KINDS = ("box", "cylinder", "sphere", "capsule", "mesh")


@dataclass(frozen=True, eq=False)
class OpwParameters:
    """Brandstötter et al. (2014) ortho-parallel basis + spherical wrist parameters (mm, deg).

    The solver's joint angles theta relate to the robot's axes A by
    ``A = (theta + joint_offsets_deg) * joint_sign_corrections`` (the convention of the
    ROS-Industrial ``opw_kinematics`` yaml files).
    """

    a1: float
    a2: float
    b: float
    c1: float
    c2: float
    c3: float
    c4: float
    joint_offsets_deg: np.ndarray
    joint_sign_corrections: np.ndarray


@dataclass(frozen=True, eq=False)
class UrdfJoint:
    """One joint of the chain: ``parent_T_child = origin @ rotation(axis, q)`` (mm, deg)."""

    name: str
    kind: str                 # "revolute" | "continuous" | "prismatic" | "fixed"
    parent: str
    child: str
    origin_xyz_mm: np.ndarray
    origin_rpy_rad: np.ndarray
    axis: np.ndarray          # unit vector in the child frame
    lower_deg: float | None
    upper_deg: float | None
    velocity_deg_s: float | None

    @property
    def origin(self) -> Frame:
        """Joint frame in parent-link coordinates at q = 0 (URDF rpy = fixed X, Y, Z rotations)."""
        return Frame.from_rt(Rotation.from_euler("xyz", self.origin_rpy_rad).as_matrix(),
                             self.origin_xyz_mm)


@dataclass(frozen=True, eq=False)
class LinkShape:
    """One collision solid of a link, in that link's frame (mm).

    ``kind`` "box": ``size_mm`` = (x, y, z) edge lengths, centred on ``origin``; "cylinder" and
    "capsule": (radius, length) along the Z axis of ``origin``, centred on it (a capsule's length is
    between its two sphere centres); "sphere": (radius,); "mesh": ``mesh_path`` read in the file's
    units times ``mesh_scale_to_mm`` (URDF meshes are in metres: 1000), placed by ``origin``.
    """

    link: str
    kind: str
    origin: Frame
    size_mm: tuple[float, ...] = ()
    mesh_path: Path | None = None
    mesh_scale_to_mm: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class TorchShape:
    """The torch as a solid of revolution about tool Z, from the flange to the TCP (mm).

    A cylinder of ``body_radius_mm`` down to ``nozzle_length_mm`` before the TCP, then a cone
    narrowing to ``nozzle_radius_mm`` at the TCP. The last ``tip_exclusion_mm`` before the TCP are
    left out of every check: the nozzle works at the weld, inside the groove, by design. With
    ``mesh_path`` (an STL in flange coordinates, mm) the mesh replaces cylinder and cone and is cut
    at the same plane.
    """

    body_radius_mm: float = 20.0
    nozzle_radius_mm: float = 8.0
    nozzle_length_mm: float = 60.0
    tip_exclusion_mm: float = 15.0
    mesh_path: Path | None = None


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A six-axis robot: kinematic data, limits and defaults. Arrays are (6,) or (6, 2), axes A1..A6.

    ``chain`` is the path from the root link to the flange link (fixed joints included), in
    order; its six moving joints are the axes A1..A6 (chain radians = KUKA degrees, no offset or
    sign change, as in the ROS-Industrial KUKA descriptions). ``chain_source`` says where it came
    from: "URDF", "robot.json" (its ``chain`` list) or "OPW-generated".
    """

    name: str
    source: Path
    urdf_path: Path | None
    chain: tuple[UrdfJoint, ...]
    opw: OpwParameters
    flange_in_opw: Frame
    joint_limits_deg: np.ndarray
    max_joint_speed_deg_s: np.ndarray
    home_axes_deg: np.ndarray
    default_tool: Frame
    work_position: Frame
    chain_source: str = "URDF"
    link_shapes: tuple[LinkShape, ...] = ()
    torch: TorchShape = TorchShape()

    @property
    def lower_deg(self) -> np.ndarray:
        return self.joint_limits_deg[:, 0]

    @property
    def upper_deg(self) -> np.ndarray:
        return self.joint_limits_deg[:, 1]

    @property
    def link_names(self) -> tuple[str, ...]:
        """The links along the chain, root first, flange link last (the order of
        :func:`~.kinematics.link_poses_many`)."""
        return (self.chain[0].parent, *(j.child for j in self.chain))


def _readonly(values, dtype=float) -> np.ndarray:
    a = np.array(values, dtype=dtype)
    a.setflags(write=False)
    return a


def robot_json_path(name_or_path) -> Path:
    """The robot.json of a bundled robot name, a robot directory or a robot.json path."""
    text = str(name_or_path)
    bundled = ROBOTS / text / "robot.json"
    if isinstance(name_or_path, str) and "/" not in text and "\\" not in text and bundled.is_file():
        return bundled
    candidate = Path(text).expanduser()
    return candidate / "robot.json" if candidate.is_dir() else candidate


def bundled_robots() -> list[str]:
    """Names of the robot models shipped in resources/robots."""
    return sorted(p.parent.name for p in ROBOTS.glob("*/robot.json"))


def load_robot(name_or_path="kr5_arc") -> RobotModel:
    """Load a robot model by bundled name (``"kr5_arc"``) or from a robot.json path.

    Raises :class:`InputFileError` (a ``RemanuError``) naming the file and the problem, including
    when the OPW parameters do not reproduce the joint chain.
    """
    path = robot_json_path(name_or_path)
    if not path.is_file():
        known = ", ".join(bundled_robots()) or "none"
        raise InputFileError(path, f"no such robot model (bundled robots: {known})")
    try:
        spec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputFileError(path, f"not a readable JSON file ({exc})") from None
    if not isinstance(spec, dict):
        raise InputFileError(path, "expected a JSON object at the top level")
    model = _model_from_spec(spec, path)

    from .kinematics import opw_mismatch  # kinematics imports this module

    mismatch = opw_mismatch(model)
    if mismatch:
        raise InputFileError(path, f"the OPW parameters do not match the {model.chain_source} joint "
                                   f"chain: {mismatch}")
    return model


# robot.json reading ---------------------------------------------------------------------------
class _Reader:
    """Typed access to a robot.json object; every complaint names the file and the key."""

    def __init__(self, spec: dict, path: Path):
        self.spec, self.path = spec, path

    def fail(self, problem: str):
        raise InputFileError(self.path, problem)

    def need(self, key, table=None, where=""):
        table = self.spec if table is None else table
        if key not in table:
            self.fail(f"missing key {where + key!r}")
        return table[key]

    def numbers(self, value, count, what) -> np.ndarray:
        try:
            a = np.array(value, dtype=float)
        except (TypeError, ValueError):
            a = np.array([])
        if a.shape != (count,) or not np.all(np.isfinite(a)):
            self.fail(f"{what}: expected {count} numbers, got {value!r}")
        return a

    def positive(self, value, what) -> float:
        v = float(self.numbers([value], 1, what)[0])
        if v <= 0:
            self.fail(f"{what}: must be positive, got {v:g}")
        return v

    def per_axis(self, key, width) -> np.ndarray:
        table = self.need(key)
        if not isinstance(table, dict) or set(table) != set(AXES):
            self.fail(f"{key}: expected an object with keys {', '.join(AXES)}")
        rows = [self.numbers(table[a] if width > 1 else [table[a]], width, f"{key}.{a}") for a in AXES]
        return np.array(rows) if width > 1 else np.array(rows)[:, 0]

    def frame(self, value, what) -> Frame:
        if not isinstance(value, dict) or not set("xyzabc") <= set(value):
            self.fail(f"{what}: expected {{x, y, z, a, b, c}} (mm, degrees)")
        return Frame.from_kuka(*self.numbers([value[k] for k in "xyzabc"], 6, what))

    def table(self, value, what, known=None) -> dict:
        if not isinstance(value, dict):
            self.fail(f"{what}: expected an object")
        unknown = sorted(set(value) - set(known)) if known is not None else []
        if unknown:
            self.fail(f"{what}: unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})")
        return value

    def file(self, value, what) -> Path:
        target = self.path.parent / str(value)
        if not target.is_file():
            self.fail(f"{what}: no such file {str(value)!r} (relative to the robot.json)")
        return target


def _model_from_spec(spec: dict, path: Path) -> RobotModel:
    read = _Reader(spec, path)
    unknown = sorted(set(spec) - _KEYS)
    if unknown:
        read.fail(f"unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(_KEYS))})")
    opw = _opw_from_spec(read)
    limits = read.per_axis("joint_limits_deg", 2)
    if np.any(limits[:, 0] >= limits[:, 1]):
        bad = [a for a, (lo, hi) in zip(AXES, limits) if lo >= hi]
        read.fail(f"joint_limits_deg: lower must be below upper for {', '.join(bad)}")
    speeds = read.per_axis("max_joint_speed_deg_s", 1)
    if np.any(speeds <= 0):
        read.fail("max_joint_speed_deg_s: speeds must be positive")
    home = read.per_axis("home_axes_deg", 1)
    if np.any(home < limits[:, 0]) or np.any(home > limits[:, 1]):
        read.fail(f"home_axes_deg: {home.tolist()} lies outside the joint limits")
    flange_in_opw = read.frame(read.need("flange_in_opw"), "flange_in_opw")

    urdf_path = None
    if "urdf" in spec:
        if "chain" in spec:
            read.fail("give either urdf or chain, not both")
        urdf_path = path.parent / str(spec["urdf"])
        chain = parse_urdf_chain(urdf_path, spec.get("urdf_root_link", "base_link"),
                                 spec.get("urdf_flange_link", "flange"))
        chain_source = "URDF"
    elif "chain" in spec:
        chain, chain_source = _chain_from_spec(read, limits, speeds), "robot.json"
    else:
        chain, chain_source = opw_chain(opw, flange_in_opw, limits, speeds), "OPW-generated"

    model = RobotModel(
        name=str(read.need("name")), source=path, urdf_path=urdf_path, chain=chain, opw=opw,
        flange_in_opw=flange_in_opw, joint_limits_deg=_readonly(limits),
        max_joint_speed_deg_s=_readonly(speeds), home_axes_deg=_readonly(home),
        default_tool=read.frame(read.need("default_tool"), "default_tool"),
        work_position=read.frame(read.need("work_position"), "work_position"),
        chain_source=chain_source, torch=_torch_from_spec(read))
    shapes = _link_shapes(read, model, urdf_path)
    return replace(model, link_shapes=shapes)


def _opw_from_spec(read: _Reader) -> OpwParameters:
    opw_spec = read.table(read.need("opw"), "opw", _OPW_KEYS)
    missing = [k for k in _OPW_KEYS if k not in opw_spec]
    if missing:
        read.fail(f"opw: missing {', '.join(missing)}")
    lengths = read.numbers([opw_spec[k] for k in _OPW_LENGTHS], 7, "opw lengths")
    signs = read.numbers(opw_spec["joint_sign_corrections"], 6, "opw.joint_sign_corrections")
    if not np.all(np.abs(signs) == 1):
        read.fail(f"opw.joint_sign_corrections: each must be +1 or -1, got {signs.tolist()}")
    opw = OpwParameters(*lengths,
                        joint_offsets_deg=_readonly(read.numbers(opw_spec["joint_offsets_deg"], 6,
                                                                 "opw.joint_offsets_deg")),
                        joint_sign_corrections=_readonly(signs))
    if opw.c2 <= 0 or math.hypot(opw.a2, opw.c3) <= 0:
        read.fail("opw: c2 and the forearm (a2, c3) must have positive length")
    return opw


def _chain_from_spec(read: _Reader, limits: np.ndarray, speeds: np.ndarray) -> tuple[UrdfJoint, ...]:
    """The ``chain`` list of robot.json: joints root first, linked parent to child."""
    entries = read.need("chain")
    if not isinstance(entries, list) or not entries:
        read.fail("chain: expected a list of joints, root first")
    joints, axis_index = [], 0
    for k, entry in enumerate(entries):
        where = f"chain[{k}]"
        entry = read.table(entry, where, ("name", "parent", "child", "type", "xyz_mm", "rpy_deg", "axis"))
        kind = str(entry.get("type", "revolute"))
        if kind not in ("revolute", "fixed"):
            read.fail(f"{where}.type: expected 'revolute' or 'fixed', got {kind!r}")
        axis = read.numbers(entry.get("axis", [0, 0, 1]), 3, f"{where}.axis")
        if np.linalg.norm(axis) == 0:
            read.fail(f"{where}.axis: zero vector")
        moving = kind == "revolute"
        if moving and axis_index == 6:
            read.fail("chain: more than six revolute joints")
        lower, upper = limits[axis_index] if moving else (None, None)
        joints.append(UrdfJoint(
            name=str(entry.get("name", f"joint_{k + 1}")), kind=kind,
            parent=str(read.need("parent", entry, where + ".")),
            child=str(read.need("child", entry, where + ".")),
            origin_xyz_mm=_readonly(read.numbers(entry.get("xyz_mm", [0, 0, 0]), 3, f"{where}.xyz_mm")),
            origin_rpy_rad=_readonly(np.radians(read.numbers(entry.get("rpy_deg", [0, 0, 0]), 3,
                                                             f"{where}.rpy_deg"))),
            axis=_readonly(axis / np.linalg.norm(axis)),
            lower_deg=None if lower is None else float(lower),
            upper_deg=None if upper is None else float(upper),
            velocity_deg_s=float(speeds[axis_index]) if moving else None))
        axis_index += moving
        if k and joints[-1].parent != joints[-2].child:
            read.fail(f"{where}: parent {joints[-1].parent!r} is not the child of the joint before "
                      f"({joints[-2].child!r})")
    if axis_index != 6:
        read.fail(f"chain: expected six revolute joints, found {axis_index}")
    return tuple(joints)


def opw_chain(opw: OpwParameters, flange_in_opw: Frame, limits_deg: np.ndarray,
              speeds_deg_s: np.ndarray) -> tuple[UrdfJoint, ...]:
    """A joint chain generated from OPW parameters alone (links base_link, link_1..link_6, flange).

    The geometry of Brandstötter et al.: A1 about Z at the base; A2, about Y, at (a1, b, c1) in
    link_1; A3, about Y, c2 above A2; A4, about Z, at (a2, 0, c3) from A3; A5 (about Y) and A6
    (about Z) at the wrist centre; the OPW end frame c4 beyond it along Z, and the flange
    ``flange_in_opw`` in that end frame. Each joint's axis carries the sign correction and its
    origin the offset, so that joint value Ai (deg) means theta_i = sign_i * Ai - offset_i.
    """
    z, y = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    places = [(0, 0, 0), (opw.a1, opw.b, opw.c1), (0, 0, opw.c2), (opw.a2, 0, opw.c3), (0, 0, 0), (0, 0, 0)]
    about_y = (False, True, True, False, True, False)
    links = ["base_link", *(f"link_{i}" for i in range(1, 7))]
    joints = []
    for i in range(6):
        offset = math.radians(-opw.joint_offsets_deg[i])
        rpy = np.array([0.0, offset, 0.0]) if about_y[i] else np.array([0.0, 0.0, offset])
        joints.append(UrdfJoint(
            name=f"joint_a{i + 1}", kind="revolute", parent=links[i], child=links[i + 1],
            origin_xyz_mm=_readonly(places[i]), origin_rpy_rad=_readonly(rpy),
            axis=_readonly((y if about_y[i] else z) * opw.joint_sign_corrections[i]),
            lower_deg=float(limits_deg[i, 0]), upper_deg=float(limits_deg[i, 1]),
            velocity_deg_s=float(speeds_deg_s[i])))
    tail = Frame.from_rt(np.eye(3), [0.0, 0.0, opw.c4]) @ flange_in_opw
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)    # gimbal lock (pitch +-90): still exact
        tail_rpy = Rotation.from_matrix(tail.rotation).as_euler("xyz")
    joints.append(UrdfJoint(
        name="joint_a6-flange", kind="fixed", parent="link_6", child="flange",
        origin_xyz_mm=_readonly(tail.translation), origin_rpy_rad=_readonly(tail_rpy),
        axis=_readonly(z), lower_deg=None, upper_deg=None, velocity_deg_s=None))
    return tuple(joints)


def _torch_from_spec(read: _Reader) -> TorchShape:
    if "torch" not in read.spec:
        return TorchShape()
    table = read.table(read.spec["torch"], "torch", ("body_radius_mm", "nozzle_radius_mm", "nozzle_length_mm",
                                                     "tip_exclusion_mm", "mesh"))
    default = TorchShape()
    values = {k: read.positive(table.get(k, getattr(default, k)), f"torch.{k}")
              for k in ("body_radius_mm", "nozzle_radius_mm", "nozzle_length_mm", "tip_exclusion_mm")}
    mesh = table.get("mesh")
    return TorchShape(**values, mesh_path=None if mesh is None else read.file(mesh, "torch.mesh"))


def _link_shapes(read: _Reader, model: RobotModel, urdf_path: Path | None) -> tuple[LinkShape, ...]:
    """Collision solids: robot.json ``collision`` if given, else the URDF's <collision> elements."""
    if "collision" not in read.spec:
        return parse_urdf_collision(urdf_path, model.link_names) if urdf_path is not None else ()
    table = read.table(read.spec["collision"], "collision", ("segment_radius_mm", "shapes"))
    links = set(model.link_names)
    shapes = []
    radii = read.table(table.get("segment_radius_mm", {}), "collision.segment_radius_mm")
    for link, radius in radii.items():
        if link not in links:
            read.fail(f"collision.segment_radius_mm: no link {link!r} on the chain ({', '.join(model.link_names)})")
        shapes.append(segmentcapsule_shape(model, link, read.positive(radius, f"collision.segment_radius_mm.{link}")))
    for k, entry in enumerate(table.get("shapes", [])):
        where = f"collision.shapes[{k}]"
        shapes.append(_shape_from_spec(read, read.table(entry, where, ("link", "origin", "scale_to_mm", *_SHAPE_KINDS)),
                                       where, links))
    return tuple(shapes)


def segmentcapsule_shape(model: RobotModel, link: str, radius_mm: float) -> LinkShape:
    """A capsule of ``radius_mm`` around a link's segment: from the link's frame origin to the
    origin of the next joint on the chain (a sphere when they coincide). The flange link, last on
    the chain, gets a sphere at its origin."""
    after = [j for j in model.chain if j.parent == link]
    end = after[0].origin_xyz_mm if after else np.zeros(3)
    return capsule_shape(link, np.zeros(3), end, radius_mm)


def capsule_shape(link: str, start, end, radius_mm: float) -> LinkShape:
    """A capsule of ``radius_mm`` around the segment ``start`` -> ``end`` (link frame, mm); a
    sphere when they coincide."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    length = float(np.linalg.norm(end - start))
    if length < 1e-9:
        return LinkShape(link, "sphere", Frame.from_rt(np.eye(3), start), (radius_mm,))
    z = (end - start) / length
    rotation = Rotation.align_vectors([z], [[0.0, 0.0, 1.0]])[0].as_matrix()
    return LinkShape(link, "capsule", Frame.from_rt(rotation, (start + end) / 2), (radius_mm, length))


def _shape_from_spec(read: _Reader, entry: dict, where: str, links: set) -> LinkShape:
    link = str(read.need("link", entry, where + "."))
    if link not in links:
        read.fail(f"{where}.link: no link {link!r} on the chain")
    kinds = [k for k in _SHAPE_KINDS if k in entry]
    if len(kinds) != 1:
        read.fail(f"{where}: give exactly one of {', '.join(_SHAPE_KINDS)}")
    kind = kinds[0]
    origin = read.frame(entry["origin"], f"{where}.origin") if "origin" in entry else Frame.identity()
    value = entry[kind]
    if kind == "box":
        size = read.numbers(value, 3, f"{where}.box")
        if np.any(size <= 0):
            read.fail(f"{where}.box: edge lengths must be positive")
        return LinkShape(link, kind, origin, tuple(size))
    if kind == "sphere":
        return LinkShape(link, kind, origin, (read.positive(value, f"{where}.sphere"),))
    if kind == "mesh":
        scale = read.positive(entry.get("scale_to_mm", 1.0), f"{where}.scale_to_mm")
        return LinkShape(link, kind, origin, (), read.file(value, f"{where}.mesh"), (scale,) * 3)
    value = read.table(value, f"{where}.{kind}", ("radius_mm", "length_mm", "from_mm", "to_mm"))
    radius = read.positive(read.need("radius_mm", value, f"{where}.{kind}."), f"{where}.{kind}.radius_mm")
    if kind == "capsule" and "from_mm" in value:
        start = origin.apply(read.numbers(value["from_mm"], 3, f"{where}.capsule.from_mm"))
        end = origin.apply(read.numbers(read.need("to_mm", value, f"{where}.capsule."), 3,
                                        f"{where}.capsule.to_mm"))
        return capsule_shape(link, start, end, radius)
    length = read.positive(read.need("length_mm", value, f"{where}.{kind}."), f"{where}.{kind}.length_mm")
    return LinkShape(link, kind, origin, (radius, length))


# URDF reading ---------------------------------------------------------------------------------
def parse_urdf_chain(urdf_path, root_link="base_link", flange_link="flange") -> tuple[UrdfJoint, ...]:
    """The joints from ``root_link`` to ``flange_link`` of a URDF, root first (mm, degrees).

    Exactly six moving joints (revolute or continuous) must lie on the chain.
    """
    urdf_path = Path(urdf_path)
    root = _urdf_root(urdf_path)
    by_child: dict[str, UrdfJoint] = {}
    for element in root.iter("joint"):
        joint = _urdf_joint(element, urdf_path)
        by_child[joint.child] = joint

    chain, link = [], flange_link
    while link != root_link:
        if link not in by_child:
            raise InputFileError(urdf_path, f"no joint chain from link {root_link!r} to {flange_link!r} "
                                            f"(link {link!r} has no parent joint)")
        joint = by_child[link]
        chain.append(joint)
        link = joint.parent
        if len(chain) > len(by_child):
            raise InputFileError(urdf_path, "the joint tree has a cycle")
    chain.reverse()
    moving = [j for j in chain if j.kind in ("revolute", "continuous")]
    if len(moving) != 6 or any(j.kind == "prismatic" for j in chain):
        names = ", ".join(j.name for j in moving)
        raise InputFileError(urdf_path, f"expected six revolute joints from {root_link!r} to "
                                        f"{flange_link!r}, found {len(moving)} ({names})")
    return tuple(chain)


def parse_urdf_collision(urdf_path, links) -> tuple[LinkShape, ...]:
    """The <collision> solids (mesh, box, cylinder, sphere) of the named links of a URDF, in mm.

    Mesh file names are taken relative to the URDF (``package://`` paths are not resolved)."""
    urdf_path = Path(urdf_path)
    shapes = []
    for element in _urdf_root(urdf_path).iter("link"):
        link = element.get("name")
        if link not in links:
            continue
        for collision in element.iter("collision"):
            origin = _urdf_origin(collision.find("origin"), urdf_path, f"link {link!r}")
            geometry = collision.find("geometry")
            for solid in (list(geometry) if geometry is not None else []):
                shapes.append(_urdf_solid(solid, link, origin, urdf_path))
    return tuple(shapes)


def _urdf_solid(solid, link: str, origin: Frame, urdf_path: Path) -> LinkShape:
    what = f"link {link!r} <{solid.tag}>"

    def number(attribute):
        try:
            return 1000.0 * float(solid.get(attribute))
        except (TypeError, ValueError):
            raise InputFileError(urdf_path, f"{what}: needs a number {attribute}=") from None

    if solid.tag == "mesh":
        target = urdf_path.parent / str(solid.get("filename", ""))
        if not target.is_file():
            raise InputFileError(urdf_path, f"{what}: no such mesh file {solid.get('filename')!r}")
        scale = _three_numbers(solid.get("scale") or "1 1 1", urdf_path, f"{what} scale")
        return LinkShape(link, "mesh", origin, (), target, tuple(float(v) for v in 1000.0 * scale))
    if solid.tag == "box":
        return LinkShape(link, "box", origin,
                         tuple(1000.0 * _three_numbers(solid.get("size"), urdf_path, f"{what} size")))
    if solid.tag == "cylinder":
        return LinkShape(link, "cylinder", origin, (number("radius"), number("length")))
    if solid.tag == "sphere":
        return LinkShape(link, "sphere", origin, (number("radius"),))
    raise InputFileError(urdf_path, f"{what}: unknown collision geometry")


def _urdf_root(urdf_path: Path):
    try:
        return ET.parse(urdf_path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise InputFileError(urdf_path, f"not a readable URDF ({exc})") from None


def _three_numbers(text, urdf_path: Path, what: str) -> np.ndarray:
    try:
        v = np.array([float(t) for t in str(text).split()])
    except ValueError:
        v = np.array([])
    if v.shape != (3,):
        raise InputFileError(urdf_path, f"{what}: needs three numbers, got {text!r}")
    return v


def _urdf_origin(node, urdf_path: Path, what: str) -> Frame:
    """<origin xyz rpy> (metres, radians) as a Frame in mm."""
    if node is None:
        return Frame.identity()
    xyz = _three_numbers(node.get("xyz", "0 0 0"), urdf_path, f"{what} <origin xyz>")
    rpy = _three_numbers(node.get("rpy", "0 0 0"), urdf_path, f"{what} <origin rpy>")
    return Frame.from_rt(Rotation.from_euler("xyz", rpy).as_matrix(), 1000.0 * xyz)


def _urdf_joint(element, urdf_path: Path) -> UrdfJoint:
    name = element.get("name", "?")

    def vector(tag, attribute, default):
        node = element.find(tag)
        text = node.get(attribute) if node is not None else None
        if text is None:
            return np.array(default, float)
        return _three_numbers(text, urdf_path, f"joint {name!r}: <{tag} {attribute}>")

    def link(tag):
        node = element.find(tag)
        if node is None or not node.get("link"):
            raise InputFileError(urdf_path, f"joint {name!r} has no <{tag} link=...>")
        return node.get("link")

    axis = vector("axis", "xyz", (1.0, 0.0, 0.0))
    if np.linalg.norm(axis) == 0:
        raise InputFileError(urdf_path, f"joint {name!r}: zero axis")
    limit = element.find("limit")

    def limit_deg(attribute):
        if limit is None or limit.get(attribute) is None:
            return None
        return math.degrees(float(limit.get(attribute)))

    return UrdfJoint(
        name=name,
        kind=element.get("type", "fixed"),
        parent=link("parent"),
        child=link("child"),
        origin_xyz_mm=_readonly(vector("origin", "xyz", (0, 0, 0)) * 1000.0),
        origin_rpy_rad=_readonly(vector("origin", "rpy", (0, 0, 0))),
        axis=_readonly(axis / np.linalg.norm(axis)),
        lower_deg=limit_deg("lower"),
        upper_deg=limit_deg("upper"),
        velocity_deg_s=limit_deg("velocity"),
    )
