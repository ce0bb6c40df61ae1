"""Robot models: a ``robot.json`` (what a user fills in for a robot) plus the URDF it names.

In: a bundled robot name (``"kr5_arc"`` -> ``resources/robots/kr5_arc/robot.json``) or the path of a
``robot.json``. Out: a frozen :class:`RobotModel` holding the ortho-parallel-wrist (OPW) parameters
for closed-form inverse kinematics, the URDF joint chain for forward kinematics, joint limits and
speeds, a default torch and a comfortable work position.

Units: mm and degrees in the model (the URDF's metres and radians are converted on reading).
Frames: *robot base* is the URDF root link (KUKA $ROBROOT); the *flange* is the KUKA flange frame
(X out of the flange); the OPW solver's end frame has Z out of the flange, and
``RobotModel.flange_in_opw`` maps flange coordinates to it.

``robot.json`` keys (mm, degrees, deg/s; axes named A1..A6)::

    name                  display name
    urdf                  URDF file, relative to robot.json (joint i of the chain = axis Ai in rad)
    urdf_root_link        optional, default "base_link"
    urdf_flange_link      optional, default "flange"
    opw                   {a1_mm, a2_mm, b_mm, c1_mm, c2_mm, c3_mm, c4_mm,
                           joint_offsets_deg: [6], joint_sign_corrections: [6] of +-1}
    flange_in_opw         {x,y,z,a,b,c}: the flange frame in the OPW end frame
    joint_limits_deg      {A1: [lower, upper], ...}
    max_joint_speed_deg_s {A1: v, ...}
    home_axes_deg         {A1: q, ...}
    default_tool          {x,y,z,a,b,c}: TCP frame in flange coordinates, Z along the torch
    work_position         {x,y,z,a,b,c}: a part frame in robot base coordinates (Z = surface normal)
                          where a flat part is comfortably reachable with the torch straight down
"""
from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ... import RESOURCES
from ..errors import InputFileError
from ..frames import Frame

AXES = ("A1", "A2", "A3", "A4", "A5", "A6")
ROBOTS = RESOURCES / "robots"
_OPW_LENGTHS = ("a1_mm", "a2_mm", "b_mm", "c1_mm", "c2_mm", "c3_mm", "c4_mm")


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
    """One joint of the URDF chain: ``parent_T_child = origin @ rotation(axis, q)`` (mm, deg)."""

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
class RobotModel:
    """A six-axis robot: kinematic data, limits and defaults. Arrays are (6,) or (6, 2), axes A1..A6.

    ``chain`` is the URDF path from ``urdf_root_link`` to ``urdf_flange_link`` (fixed joints
    included), in order; its six moving joints are the axes A1..A6 (URDF radians = KUKA degrees,
    no offset or sign change, as in the ROS-Industrial KUKA descriptions).
    """

    name: str
    source: Path
    urdf_path: Path
    chain: tuple[UrdfJoint, ...]
    opw: OpwParameters
    flange_in_opw: Frame
    joint_limits_deg: np.ndarray
    max_joint_speed_deg_s: np.ndarray
    home_axes_deg: np.ndarray
    default_tool: Frame
    work_position: Frame

    @property
    def lower_deg(self) -> np.ndarray:
        return self.joint_limits_deg[:, 0]

    @property
    def upper_deg(self) -> np.ndarray:
        return self.joint_limits_deg[:, 1]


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
    when the OPW parameters do not reproduce the URDF chain.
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
        raise InputFileError(path, f"the OPW parameters do not match the URDF chain: {mismatch}")
    return model


# robot.json reading ---------------------------------------------------------------------------
def _model_from_spec(spec: dict, path: Path) -> RobotModel:
    def need(key):
        if key not in spec:
            raise InputFileError(path, f"missing key {key!r}")
        return spec[key]

    def numbers(value, count, what):
        try:
            a = np.array(value, dtype=float)
        except (TypeError, ValueError):
            a = np.array([])
        if a.shape != (count,) or not np.all(np.isfinite(a)):
            raise InputFileError(path, f"{what}: expected {count} numbers, got {value!r}")
        return a

    def per_axis(key, width):
        table = need(key)
        if not isinstance(table, dict) or set(table) != set(AXES):
            raise InputFileError(path, f"{key}: expected an object with keys {', '.join(AXES)}")
        rows = [numbers(table[a] if width > 1 else [table[a]], width, f"{key}.{a}") for a in AXES]
        return np.array(rows) if width > 1 else np.array(rows)[:, 0]

    def frame(key):
        value = need(key)
        if not isinstance(value, dict) or not set("xyzabc") <= set(value):
            raise InputFileError(path, f"{key}: expected {{x, y, z, a, b, c}} (mm, degrees)")
        return Frame.from_kuka(*numbers([value[k] for k in "xyzabc"], 6, key))

    opw_spec = need("opw")
    if not isinstance(opw_spec, dict):
        raise InputFileError(path, "opw: expected an object")
    missing = [k for k in (*_OPW_LENGTHS, "joint_offsets_deg", "joint_sign_corrections")
               if k not in opw_spec]
    if missing:
        raise InputFileError(path, f"opw: missing {', '.join(missing)}")
    lengths = numbers([opw_spec[k] for k in _OPW_LENGTHS], 7, "opw lengths")
    signs = numbers(opw_spec["joint_sign_corrections"], 6, "opw.joint_sign_corrections")
    if not np.all(np.abs(signs) == 1):
        raise InputFileError(path, f"opw.joint_sign_corrections: each must be +1 or -1, got {signs.tolist()}")
    opw = OpwParameters(*lengths,
                        joint_offsets_deg=_readonly(numbers(opw_spec["joint_offsets_deg"], 6,
                                                            "opw.joint_offsets_deg")),
                        joint_sign_corrections=_readonly(signs))
    if opw.c2 <= 0 or math.hypot(opw.a2, opw.c3) <= 0:
        raise InputFileError(path, "opw: c2 and the forearm (a2, c3) must have positive length")

    limits = per_axis("joint_limits_deg", 2)
    if np.any(limits[:, 0] >= limits[:, 1]):
        bad = [a for a, (lo, hi) in zip(AXES, limits) if lo >= hi]
        raise InputFileError(path, f"joint_limits_deg: lower must be below upper for {', '.join(bad)}")
    speeds = per_axis("max_joint_speed_deg_s", 1)
    if np.any(speeds <= 0):
        raise InputFileError(path, "max_joint_speed_deg_s: speeds must be positive")
    home = per_axis("home_axes_deg", 1)

    urdf_path = path.parent / str(need("urdf"))
    chain = parse_urdf_chain(urdf_path, spec.get("urdf_root_link", "base_link"),
                             spec.get("urdf_flange_link", "flange"))
    return RobotModel(
        name=str(need("name")),
        source=path,
        urdf_path=urdf_path,
        chain=chain,
        opw=opw,
        flange_in_opw=frame("flange_in_opw"),
        joint_limits_deg=_readonly(limits),
        max_joint_speed_deg_s=_readonly(speeds),
        home_axes_deg=_readonly(home),
        default_tool=frame("default_tool"),
        work_position=frame("work_position"),
    )


# URDF reading ---------------------------------------------------------------------------------
def parse_urdf_chain(urdf_path, root_link="base_link", flange_link="flange") -> tuple[UrdfJoint, ...]:
    """The joints from ``root_link`` to ``flange_link`` of a URDF, root first (mm, degrees).

    Exactly six moving joints (revolute or continuous) must lie on the chain.
    """
    urdf_path = Path(urdf_path)
    try:
        root = ET.parse(urdf_path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise InputFileError(urdf_path, f"not a readable URDF ({exc})") from None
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


def _urdf_joint(element, urdf_path: Path) -> UrdfJoint:
    name = element.get("name", "?")

    def vector(tag, attribute, default):
        node = element.find(tag)
        text = node.get(attribute) if node is not None else None
        if text is None:
            return np.array(default, float)
        try:
            v = np.array([float(t) for t in text.split()])
        except ValueError:
            v = np.array([])
        if v.shape != (3,):
            raise InputFileError(urdf_path, f"joint {name!r}: <{tag} {attribute}> needs three numbers, "
                                            f"got {text!r}")
        return v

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
