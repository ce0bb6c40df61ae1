"""A second, independent inverse kinematics: bounded least squares over the robot's joint chain.

In: a :class:`~.model.RobotModel` (its parsed chain ``model.chain`` and joint limits only) and
flange poses in robot base coordinates (mm), or a simulated :class:`~..program.RobotProgram`.
Out: joint angles (deg) found by ``scipy.optimize.least_squares`` within the joint limits, and
:func:`verify_program`'s list of disagreements with the program's configurations.

Nothing here uses the closed form (kinematics.py): the chain's forward kinematics, the geometric
Jacobian, the wrist centre, the stretched-arm angle and KUKA Status/Turn are computed here from
the chain's joint origins and axes, so a fault in the closed form, its branch bookkeeping or its
S/T cannot confirm itself.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ..program import RobotProgram
from .model import AXES, RobotModel

#: Length (mm) that weighs one radian of orientation error against position error.
ROTATION_WEIGHT_MM = 1000.0
#: Singular values of the Jacobian (mm/rad) below this span directions the pose does not fix.
_NULL_SINGULAR_VALUE = 1e-6


@lru_cache(maxsize=16)
def _chain_constants(model: RobotModel) -> tuple[tuple[np.ndarray, np.ndarray | None], ...]:
    """Per chain joint: its origin (4, 4) in the parent link and its unit axis (None: fixed)."""
    return tuple((joint.origin.matrix, None if joint.kind == "fixed" else np.asarray(joint.axis, float))
                 for joint in model.chain)


def _rodrigues(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """(4, 4) rotation by ``angle_rad`` about the unit ``axis``."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    m = np.eye(4)
    m[:3, :3] += np.sin(angle_rad) * k + (1.0 - np.cos(angle_rad)) * (k @ k)
    return m


def chain_frames(model: RobotModel, axes_deg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The flange pose (4, 4), and the origins (6, 3) and unit axes (6, 3) of the six moving
    joints, in robot base coordinates (mm), at axis angles (6,) deg: a plain product of the
    chain's joint origins and rotations (Rodrigues' formula)."""
    q = np.radians(np.asarray(axes_deg, float))
    pose, origins, axes, k = np.eye(4), [], [], 0
    for origin, axis in _chain_constants(model):
        pose = pose @ origin
        if axis is None:
            continue
        origins.append(pose[:3, 3].copy())
        axes.append(pose[:3, :3] @ axis)
        pose = pose @ _rodrigues(axis, q[k])
        k += 1
    return pose, np.array(origins), np.array(axes)


def _residual(model: RobotModel, target: np.ndarray, q_rad: np.ndarray) -> np.ndarray:
    """Position error (mm) and orientation error (rotation vector, weighted to mm) of a flange."""
    pose = chain_frames(model, np.degrees(q_rad))[0]
    turn = Rotation.from_matrix(target[:3, :3].T @ pose[:3, :3]).as_rotvec()
    return np.concatenate([pose[:3, 3] - target[:3, 3], ROTATION_WEIGHT_MM * (target[:3, :3] @ turn)])


def _jacobian(model: RobotModel, q_rad: np.ndarray) -> np.ndarray:
    """Geometric Jacobian (6, 6): flange velocity (mm/rad; rotation weighted to mm) per joint."""
    pose, origins, axes = chain_frames(model, np.degrees(q_rad))
    linear = np.cross(axes, pose[:3, 3] - origins)
    return np.vstack([linear.T, ROTATION_WEIGHT_MM * axes.T])


@dataclass(frozen=True)
class NumericSolution:
    axes_deg: np.ndarray
    position_error_mm: float
    rotation_error_deg: float
    converged: bool


def solve_flange(model: RobotModel, flange, seed_deg, tol_mm: float = 1e-6, tol_deg: float = 1e-6) -> NumericSolution:
    """Joint angles (deg) putting the flange at ``flange`` (4, 4, robot base, mm), found by bounded
    least squares from ``seed_deg`` (6,) inside the joint limits; ``converged`` when the pose is
    met within ``tol_mm`` and ``tol_deg``."""
    target = np.asarray(getattr(flange, "matrix", flange), float)
    lower, upper = np.radians(model.lower_deg), np.radians(model.upper_deg)
    start = np.clip(np.radians(np.asarray(seed_deg, float)), lower + 1e-9, upper - 1e-9)
    fit = least_squares(lambda q: _residual(model, target, q), start, jac=lambda q: _jacobian(model, q),
                        bounds=(lower, upper), method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                        max_nfev=200)
    error = _residual(model, target, fit.x)
    position, rotation = np.linalg.norm(error[:3]), np.degrees(np.linalg.norm(error[3:]) / ROTATION_WEIGHT_MM)
    return NumericSolution(np.degrees(fit.x), float(position), float(rotation),
                           bool(position <= tol_mm and rotation <= tol_deg))


# KUKA Status and Turn, from the chain --------------------------------------------------------
def _closest_point_of_lines(p1, d1, p2, d2) -> np.ndarray:
    """Midpoint of the shortest segment between two lines (points p, unit directions d)."""
    w = p1 - p2
    b, d, e = d1 @ d2, d1 @ w, d2 @ w
    denominator = 1.0 - b * b
    if denominator < 1e-12:
        return p1
    s, t = (b * e - d) / denominator, (e - b * d) / denominator
    return (p1 + s * d1 + p2 + t * d2) / 2.0


def wrist_centre(model: RobotModel, axes_deg) -> np.ndarray:
    """Where the A4 and A5 axes meet (robot base, mm)."""
    _, origins, axes = chain_frames(model, axes_deg)
    return _closest_point_of_lines(origins[3], axes[3], origins[4], axes[4])


@lru_cache(maxsize=16)
def stretched_arm_deg(model: RobotModel) -> float:
    """A3 (deg) at which the A2 joint, the A3 joint and the wrist centre line up with the A3 joint
    between them (the arm stretched): the turn about A3's axis that takes the wrist centre, seen
    from A3 at all axes 0, to the side opposite the A2 joint."""
    q = np.zeros(6)
    _, origins, axes = chain_frames(model, q)
    to_wrist = wrist_centre(model, q) - origins[2]
    away_from_a2 = origins[2] - origins[1]
    along = axes[2]
    angle = np.arctan2(along @ np.cross(to_wrist, away_from_a2), to_wrist @ away_from_a2
                       - (to_wrist @ along) * (away_from_a2 @ along))
    return float(np.degrees(angle))


def status_turn_from_chain(model: RobotModel, axes_deg) -> tuple[int, int]:
    """KUKA S and T of axis angles (6,) deg, by the rules of REFERENCE.md evaluated on the chain:
    T bit i when A(i+1) < 0; S bit 0 when the wrist centre lies behind the A1 axis (seen along
    the arm: base +X turned by A1), bit 1 when A3 is on the same side of the stretched-arm angle
    as at the model's home (KUKA's {0, -90, 90, 0, 0, 0}, S 'B010'), bit 2 when A5 < 0."""
    q = np.asarray(axes_deg, float)
    _, origins, axes = chain_frames(model, q)
    forward = Rotation.from_rotvec(axes[0] * np.radians(q[0])).apply([1.0, 0.0, 0.0])
    ahead = (wrist_centre(model, q) - origins[0]) @ forward
    stretched = stretched_arm_deg(model)
    elbow = np.sign(q[2] - stretched) == np.sign(model.home_axes_deg[2] - stretched)
    status = int(ahead < 0) | (int(elbow) << 1) | (int(q[4] < 0) << 2)
    turn = int(sum(1 << i for i in range(6) if q[i] < 0))
    return status, turn


# the program check ---------------------------------------------------------------------------
def _null_space_free(model: RobotModel, q_deg: np.ndarray, difference_deg: np.ndarray) -> np.ndarray:
    """``difference_deg`` without its part along joint motions that leave the flange still (at a
    singular wrist A4 and A6 turn about one line; only their sum is fixed by the pose)."""
    _, singular, rows = np.linalg.svd(_jacobian(model, np.radians(q_deg)))
    free = rows[singular < _NULL_SINGULAR_VALUE * singular.max()]
    return difference_deg - free.T @ (free @ difference_deg)


def verify_program(model: RobotModel, program: RobotProgram, seed_offset_deg: float = 2.0,
                   tol_mm: float = 1e-6, tol_deg: float = 1e-6) -> list[str]:
    """Every pose of every pass of a simulated program, checked against this module's solver.

    For each pose: the chain's forward kinematics at the program's configuration must put the TCP
    on the pose (``tol_mm``, ``tol_deg``); the least-squares solver, started ``seed_offset_deg``
    away from it on every axis (alternating signs), must converge inside the joint limits to the
    same angles (up to motions that leave the flange still, at a singular wrist); the
    configuration's S and T must be those of its angles; and S must be one for the whole pass.
    Returns one line per disagreement (empty: all confirmed).
    """
    tool_inverse = program.tool.inverse().matrix
    nudge = seed_offset_deg * np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
    lines = []
    for weld_pass in program.passes:
        where = f"layer {weld_pass.layer} bead {weld_pass.bead}"
        if weld_pass.configurations is None:
            lines.append(f"{where}: no configurations (the pass was not simulated, or is not reachable)")
            continue
        if len(weld_pass.configurations) != len(weld_pass.all_poses):
            lines.append(f"{where}: {len(weld_pass.configurations)} configurations for "
                         f"{len(weld_pass.all_poses)} poses")
            continue
        names = ["approach", *(f"point {i}" for i in range(len(weld_pass.points))), "retract"]
        statuses = {c.status for c in weld_pass.configurations}
        if len(statuses) > 1:
            lines.append(f"{where}: Status changes within the pass ({sorted(statuses)})")
        for name, pose, conf in zip(names, weld_pass.all_poses, weld_pass.configurations):
            target = program.base.matrix @ pose.matrix @ tool_inverse
            q = np.asarray(conf.axes_deg, float)
            here = f"{where} {name}"
            if np.any(q < model.lower_deg) or np.any(q > model.upper_deg):
                lines.append(f"{here}: configuration {np.round(q, 3).tolist()} beyond the joint limits")
            reached = chain_frames(model, q)[0]
            d_pos = np.linalg.norm(reached[:3, 3] - target[:3, 3])
            d_rot = np.degrees(Rotation.from_matrix(target[:3, :3].T @ reached[:3, :3]).magnitude())
            if d_pos > tol_mm or d_rot > tol_deg:
                lines.append(f"{here}: the configuration's axes put the flange {d_pos:.3g} mm, "
                             f"{d_rot:.3g} deg off the pose")
            solution = solve_flange(model, target, q + nudge, tol_mm, tol_deg)
            if not solution.converged:
                lines.append(f"{here}: the numerical solver ends {solution.position_error_mm:.3g} mm, "
                             f"{solution.rotation_error_deg:.3g} deg off the pose")
            else:
                apart = np.abs(_null_space_free(model, q, solution.axes_deg - q))
                if apart.max() > 1e3 * tol_deg:
                    axis = AXES[int(np.argmax(apart))]
                    lines.append(f"{here}: the numerical solution differs from the configuration by "
                                 f"{apart.max():.3g} deg ({axis})")
            expected = status_turn_from_chain(model, q)
            if (conf.status, conf.turn) != expected:
                lines.append(f"{here}: S {conf.status} T {conf.turn} in the program, the axes give "
                             f"S {expected[0]} T {expected[1]}")
    return lines
