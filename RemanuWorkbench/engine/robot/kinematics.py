"""Forward and inverse kinematics of a :class:`~.model.RobotModel`, KUKA Status/Turn, tool handling.

In: axis angles A1..A6 in degrees, or flange / TCP poses as :class:`Frame` or (n, 4, 4) arrays in
robot base coordinates (mm). Out: flange poses (forward), all joint solutions (inverse), S and T.

- Forward kinematics chains the URDF joints, so it *is* the robot description.
- Inverse kinematics is the closed form for an ortho-parallel basis with a spherical wrist
  (Brandstötter, Angerer, Hofbaur 2014): four arm solutions (shoulder front/back x elbow up/down),
  each with two wrist solutions (A5 positive/negative). Every solution is checked against the URDF
  forward kinematics; the 2014 wrist formulas are replaced by an equivalent decomposition of
  the wrist rotation that stays exact at the wrist singularity (A5 = 0).
- Poses: flange = KUKA flange frame (X out of the flange); TCP = flange @ tool, with the tool
  frame given in flange coordinates (KUKA $TOOL).
"""
from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np
from scipy.spatial.transform import Rotation

from ..frames import Frame
from ..program import Configuration
from .model import AXES, RobotModel

#: An axis counts as negative for the Turn bits only below this (deg): solutions at exactly 0 come
#: out of the closed form as +-1e-14, and the controller counts 0 as positive.
TURN_ZERO_DEG = 1e-9
#: Below this |sin A5| the wrist is singular: A4 is set to 0 and A6 takes the whole rotation.
_WRIST_SINGULAR_SIN = 1e-12
#: acos arguments this far beyond +-1 are rounding at the reach boundary, not unreachable.
_ACOS_SLACK = 1e-10


# helpers --------------------------------------------------------------------------------------
def wrap_deg(angles_deg) -> np.ndarray:
    """Angles mapped to [-180, 180) degrees (NaN stays NaN)."""
    return (np.asarray(angles_deg, float) + 180.0) % 360.0 - 180.0


def _rotations_about(axis: np.ndarray, angles_rad: np.ndarray) -> np.ndarray:
    """(n, 4, 4) rotations by ``angles_rad`` (n,) about the unit ``axis`` (3,)."""
    m = np.zeros((len(angles_rad), 4, 4))
    m[:, :3, :3] = Rotation.from_rotvec(angles_rad[:, None] * axis).as_matrix()
    m[:, 3, 3] = 1.0
    return m


def _elementary(axis: str, angles_rad: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations about the coordinate axis "x", "y" or "z"."""
    a = np.asarray(angles_rad, float)
    return Rotation.from_euler(axis, a.reshape(-1, 1)).as_matrix().reshape(*a.shape, 3, 3)


def pose_errors(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (mm) and rotation (deg) differences of (..., 4, 4) poses ``a`` and ``b``.

    The angle comes from the Frobenius norm of the rotation difference, which (unlike the trace)
    stays accurate for tiny angles: ||Ra - Rb|| = 2 sqrt(2) sin(angle / 2).
    """
    d_pos = np.linalg.norm(a[..., :3, 3] - b[..., :3, 3], axis=-1)
    chord = np.linalg.norm(a[..., :3, :3] - b[..., :3, :3], axis=(-2, -1)) / (2.0 * np.sqrt(2.0))
    return d_pos, np.degrees(2.0 * np.arcsin(np.clip(chord, 0.0, 1.0)))


def _matrices(poses) -> np.ndarray:
    """(n, 4, 4) array from a Frame, a sequence of Frames or an array of matrices."""
    if isinstance(poses, Frame):
        return poses.matrix[None]
    if len(poses) and isinstance(poses[0], Frame):
        return np.array([f.matrix for f in poses])
    return np.asarray(poses, float).reshape(-1, 4, 4)


# forward kinematics ---------------------------------------------------------------------------
@lru_cache(maxsize=32)
def _chain_tables(model: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The URDF chain folded into six (origin, axis) pairs and a fixed tail: (6,4,4), (6,3), (4,4)."""
    origins, axes, pending = [], [], np.eye(4)
    for joint in model.chain:
        pending = pending @ joint.origin.matrix
        if joint.kind != "fixed":
            origins.append(pending)
            axes.append(joint.axis)
            pending = np.eye(4)
    return np.array(origins), np.array(axes), pending


def forward_many(model: RobotModel, axes_deg) -> np.ndarray:
    """Flange poses (..., 4, 4) in robot base coordinates (mm) of axis angles (..., 6) in degrees."""
    q = np.asarray(axes_deg, float)
    lead = q.shape[:-1]
    q = np.radians(q.reshape(-1, 6))
    origins, axes, tail = _chain_tables(model)
    pose = np.broadcast_to(np.eye(4), (len(q), 4, 4))
    for j in range(6):
        pose = pose @ origins[j] @ _rotations_about(axes[j], q[:, j])
    return (pose @ tail).reshape(*lead, 4, 4)


@lru_cache(maxsize=32)
def _link_tables(model: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per chain joint: origin (J, 4, 4), axis (J, 3) and the axis index it moves with (-1: fixed)."""
    origins = np.array([j.origin.matrix for j in model.chain])
    axes = np.array([j.axis for j in model.chain])
    moving = np.cumsum([j.kind != "fixed" for j in model.chain]) - 1
    moving = np.where([j.kind != "fixed" for j in model.chain], moving, -1)
    return origins, axes, moving


def link_poses_many(model: RobotModel, axes_deg) -> np.ndarray:
    """Poses (..., L, 4, 4) in robot base coordinates (mm) of every link on the chain, in the order
    of ``model.link_names`` (root link first: identity; flange link last: the flange pose), for
    axis angles (..., 6) in degrees."""
    q = np.asarray(axes_deg, float)
    lead = q.shape[:-1]
    q = np.radians(q.reshape(-1, 6))
    origins, axes, moving = _link_tables(model)
    poses = np.empty((len(q), len(origins) + 1, 4, 4))
    poses[:, 0] = np.eye(4)
    for k, (origin, axis, index) in enumerate(zip(origins, axes, moving)):
        pose = poses[:, k] @ origin
        poses[:, k + 1] = pose @ _rotations_about(axis, q[:, index]) if index >= 0 else pose
    return poses.reshape(*lead, len(origins) + 1, 4, 4)


def forward(model: RobotModel, axes_deg) -> Frame:
    """Flange pose in robot base coordinates (mm) of one set of axis angles A1..A6 (deg)."""
    return Frame(forward_many(model, np.asarray(axes_deg, float).reshape(6)))


def wrist_centre_many(model: RobotModel, axes_deg) -> np.ndarray:
    """Wrist centres (..., 3) in robot base coordinates (mm): the A4/A5/A6 axes' common point."""
    end = forward_many(model, axes_deg) @ model.flange_in_opw.inverse().matrix
    return end[..., :3, 3] - model.opw.c4 * end[..., :3, 2]


def tcp_pose(model: RobotModel, axes_deg, tool: Frame) -> Frame:
    """TCP pose in robot base coordinates: flange @ tool (tool frame given in flange coordinates)."""
    return forward(model, axes_deg) @ tool


# inverse kinematics ---------------------------------------------------------------------------
def _acos_or_nan(ratio: np.ndarray) -> np.ndarray:
    """arccos, with rounding just beyond +-1 clipped and real overshoot (out of reach) as NaN."""
    ratio = np.where(np.abs(ratio) <= 1.0 + _ACOS_SLACK, np.clip(ratio, -1.0, 1.0), np.nan)
    return np.arccos(ratio)


def _opw_solutions(model: RobotModel, flange: np.ndarray) -> np.ndarray:
    """The eight closed-form solutions (n, 8, 6) in degrees, wrapped to [-180, 180), NaN where a
    branch has no real solution; not yet checked. ``flange`` is (n, 4, 4) in robot base, mm."""
    p = model.opw
    end = flange @ model.flange_in_opw.inverse().matrix      # OPW end frame: Z out of the flange
    rotation = end[:, :3, :3]
    centre = end[:, :3, 3] - p.c4 * rotation[:, :, 2]
    cx, cy, cz = centre.T

    with np.errstate(invalid="ignore"):
        nx1 = np.sqrt(cx ** 2 + cy ** 2 - p.b ** 2) - p.a1
        tmp1, tmp2 = np.arctan2(cy, cx), np.arctan2(p.b, nx1 + p.a1)
        height = cz - p.c1
        s1_2 = nx1 ** 2 + height ** 2                        # shoulder front: A2-to-wrist distance^2
        s2_2 = (nx1 + 2.0 * p.a1) ** 2 + height ** 2         # shoulder back
        kappa_2 = p.a2 ** 2 + p.c3 ** 2                      # forearm length^2
        phi = np.arctan2(p.a2, p.c3)
        shoulder_front = _acos_or_nan((s1_2 + p.c2 ** 2 - kappa_2) / (2.0 * np.sqrt(s1_2) * p.c2))
        shoulder_back = _acos_or_nan((s2_2 + p.c2 ** 2 - kappa_2) / (2.0 * np.sqrt(s2_2) * p.c2))
        elbow_front = _acos_or_nan((s1_2 - p.c2 ** 2 - kappa_2) / (2.0 * p.c2 * np.sqrt(kappa_2)))
        elbow_back = _acos_or_nan((s2_2 - p.c2 ** 2 - kappa_2) / (2.0 * p.c2 * np.sqrt(kappa_2)))
        to_front, to_back = np.arctan2(nx1, height), np.arctan2(nx1 + 2.0 * p.a1, height)

    theta1 = np.stack([tmp1 - tmp2, tmp1 - tmp2, tmp1 + tmp2 - np.pi, tmp1 + tmp2 - np.pi], -1)
    theta2 = np.stack([to_front - shoulder_front, to_front + shoulder_front,
                       -to_back - shoulder_back, -to_back + shoulder_back], -1)
    theta3 = np.stack([elbow_front - phi, -elbow_front - phi, elbow_back - phi, -elbow_back - phi], -1)

    # wrist: R36 = (Rz(theta1) Ry(theta2 + theta3))^T R06 = Rz(theta4) Ry(theta5) Rz(theta6)
    r03 = _elementary("z", theta1) @ _elementary("y", theta2 + theta3)             # (n, 4, 3, 3)
    r36 = np.swapaxes(r03, -1, -2) @ rotation[:, None]
    sin5 = np.hypot(r36[..., 0, 2], r36[..., 1, 2])
    theta4 = np.where(sin5 > _WRIST_SINGULAR_SIN, np.arctan2(r36[..., 1, 2], r36[..., 0, 2]), 0.0)
    theta5 = np.arctan2(sin5, r36[..., 2, 2])
    theta4 = np.concatenate([theta4, theta4 + np.pi], -1)       # (n, 8): wrist as is, then flipped
    theta5 = np.concatenate([theta5, -theta5], -1)
    r36 = np.concatenate([r36, r36], 1)
    rest = np.swapaxes(_elementary("z", theta4) @ _elementary("y", theta5), -1, -2) @ r36  # Rz(theta6)
    theta6 = np.arctan2(rest[..., 1, 0], rest[..., 0, 0])

    theta = np.stack([np.concatenate([theta1, theta1], -1), np.concatenate([theta2, theta2], -1),
                      np.concatenate([theta3, theta3], -1), theta4, theta5, theta6], -1)
    axes_deg = (np.degrees(theta) + p.joint_offsets_deg) * p.joint_sign_corrections
    return wrap_deg(axes_deg)


def inverse_many(model: RobotModel, flange_poses, tol_mm: float = 1e-6,
                 tol_deg: float = 1e-6) -> np.ndarray:
    """All closed-form solutions (n, 8, 6) in degrees for n flange poses in robot base coordinates.

    Solution k is OPW branch k: k % 4 = arm (0, 1: wrist centre in front of the A1 axis, A3
    beyond / short of the stretched arm; 2, 3: overhead), k // 4 = wrist flipped (A5 sign); for
    the KR5 arc branch k has Status S = (2, 0, 3, 1, 6, 4, 7, 5)[k]. Angles are in [-180, 180), limits
    not applied; a branch without a real solution, or whose URDF forward kinematics misses the pose
    by more than ``tol_mm`` / ``tol_deg``, is NaN.
    """
    flange = _matrices(flange_poses)
    solutions = _opw_solutions(model, flange)
    d_pos, d_rot = pose_errors(forward_many(model, solutions), flange[:, None])
    good = (d_pos <= tol_mm) & (d_rot <= tol_deg)
    return np.where(good[..., None], solutions, np.nan)


def turn_variants(model: RobotModel, axes_deg) -> list[np.ndarray]:
    """The solution itself, then every copy with axes shifted by multiples of 360 deg that lies
    within all joint limits (for the KR5 arc: A4 and A6, whose ranges exceed one turn)."""
    q = np.asarray(axes_deg, float)
    shifts = np.arange(-2, 3) * 360.0
    choices = []
    for j in range(6):
        others = q[j] + shifts[shifts != 0]
        inside = others[(others >= model.lower_deg[j]) & (others <= model.upper_deg[j])]
        choices.append([q[j], *inside])
    copies = np.array(list(itertools.product(*choices)))[1:]     # the first is q itself
    return [q, *copies[joint_margin_deg(model, copies) >= 0]] if len(copies) else [q]


def inverse(model: RobotModel, flange: Frame, turns: bool = True) -> list[np.ndarray]:
    """All joint solutions (deg) reaching a flange pose in robot base coordinates.

    The up to eight closed-form solutions, each verified by the URDF forward kinematics, in
    [-180, 180) whether or not within the joint limits; with ``turns``, followed by their copies
    with A4, A6 (any axis whose range allows) shifted by 360 deg within the limits. Coinciding
    solutions (stretched arm, singular wrist) are listed once. Filter with :func:`within_limits`.
    """
    found = inverse_many(model, flange)[0]
    found = found[~np.isnan(found).any(axis=1)]
    apart = np.abs(found[:, None] - found[None]).max(axis=-1) > 1e-9
    unique = [q for i, q in enumerate(found) if apart[i, :i].all()]
    if not turns:
        return unique
    # copies shifted by 360 deg cannot equal another solution: those all lie in [-180, 180)
    return unique + [v for q in unique for v in turn_variants(model, q)[1:]]


def inverse_tcp(model: RobotModel, tcp: Frame, tool: Frame, turns: bool = True) -> list[np.ndarray]:
    """All joint solutions (deg) putting the TCP of ``tool`` (in flange coordinates) at ``tcp``
    (robot base coordinates): the solutions for the flange pose tcp @ tool^-1."""
    return inverse(model, tcp @ tool.inverse(), turns=turns)


# limits ---------------------------------------------------------------------------------------
def joint_margins_deg(model: RobotModel, axes_deg) -> np.ndarray:
    """Distance (..., 6) in degrees of each axis to its nearer limit; negative beyond a limit."""
    q = np.asarray(axes_deg, float)
    return np.minimum(q - model.lower_deg, model.upper_deg - q)


def joint_margin_deg(model: RobotModel, axes_deg) -> np.ndarray | float:
    """The smallest margin (deg) over the six axes of (..., 6) axis angles; negative beyond a limit."""
    margin = joint_margins_deg(model, axes_deg).min(axis=-1)
    return float(margin) if np.ndim(margin) == 0 else margin


def within_limits(model: RobotModel, solutions, margin_deg: float = 0.0) -> list[np.ndarray]:
    """The solutions (deg) that keep at least ``margin_deg`` from every joint limit."""
    return [np.asarray(q, float) for q in solutions if joint_margin_deg(model, q) >= margin_deg]


# KUKA Status and Turn -------------------------------------------------------------------------
def stretched_a3_deg(model: RobotModel) -> float:
    """A3 (deg) with A2, A3 and the wrist centre in one line: where Status bit 1 switches
    (KR5 arc: atan(120 / 620) = 10.95 deg)."""
    p = model.opw
    theta3 = -np.degrees(np.arctan2(p.a2, p.c3))
    return float((theta3 + p.joint_offsets_deg[2]) * p.joint_sign_corrections[2])


def status_turn(model: RobotModel, axes_deg):
    """KUKA Status S and Turn T of axis angles (6,) -> (int, int), or (n, 6) -> two (n,) arrays.

    T bit i = 1 when A(i+1) < 0. S bit 0 = 1 when the wrist centre is overhead (behind the A1 axis
    in the arm's direction), bit 1 = 1 when A3 is at or beyond the stretched-arm angle
    (:func:`stretched_a3_deg`), bit 2 = 1 when A5 < 0. The bit 1 and 2 thresholds follow the
    reference derivation in REFERENCE.md: confirm them on a controller.
    """
    q = np.asarray(axes_deg, float)
    p = model.opw
    theta1 = np.radians(q[..., 0] * p.joint_sign_corrections[0] - p.joint_offsets_deg[0])
    centre = wrist_centre_many(model, q)
    ahead = centre[..., 0] * np.cos(theta1) + centre[..., 1] * np.sin(theta1)
    a3_side = (q[..., 2] - stretched_a3_deg(model)) * p.joint_sign_corrections[2]
    status = ((ahead < 0).astype(int) | ((a3_side >= 0).astype(int) << 1)
              | ((q[..., 4] < -TURN_ZERO_DEG).astype(int) << 2))
    turn = ((q < -TURN_ZERO_DEG).astype(int) << np.arange(6)).sum(axis=-1)
    if q.ndim == 1:
        return int(status), int(turn)
    return status, turn


def configuration(model: RobotModel, axes_deg) -> Configuration:
    """The program's :class:`Configuration` (S, T and the axes in degrees) of one solution."""
    status, turn = status_turn(model, axes_deg)
    return Configuration(status=status, turn=turn,
                         axes_deg=tuple(float(v) for v in np.asarray(axes_deg, float)))


# model check ----------------------------------------------------------------------------------
def opw_mismatch(model: RobotModel, tol_deg: float = 1e-6) -> str:
    """Empty when the OPW parameters reproduce the joint chain, else what went wrong.

    Six fixed configurations spread over the joint ranges (away from singularities) go through the
    chain's forward kinematics and back through the closed form; each must be among the solutions.
    """
    fractions = np.array([[0.50, 0.40, 0.45, 0.50, 0.70, 0.50],
                          [0.60, 0.55, 0.30, 0.35, 0.30, 0.65],
                          [0.35, 0.70, 0.60, 0.62, 0.80, 0.20],
                          [0.75, 0.25, 0.70, 0.45, 0.20, 0.80],
                          [0.20, 0.60, 0.20, 0.55, 0.62, 0.40],
                          [0.45, 0.45, 0.80, 0.70, 0.35, 0.55]])
    configurations = model.lower_deg + fractions * (model.upper_deg - model.lower_deg)
    solutions = _opw_solutions(model, forward_many(model, configurations))
    miss = np.abs(wrap_deg(solutions - configurations[:, None])).max(axis=-1)
    best = np.nanmin(np.where(np.isnan(miss), np.inf, miss), axis=-1)
    worst = int(np.argmax(best))
    if best[worst] <= tol_deg:
        return ""
    axes = ", ".join(f"{a} {v:.1f}" for a, v in zip(AXES, configurations[worst]))
    if not np.isfinite(best[worst]):
        return f"no closed-form solution for the chain's pose at {axes}"
    return f"the closest closed-form solution for the chain's pose at {axes} is {best[worst]:.3g} deg off"
