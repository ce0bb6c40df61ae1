"""The program's motion sampled densely: what the controller runs between the programmed poses.

In: the model, a simulated program (poses in the program base frame, as rotated about tool Z by the
simulation) and, per pass, its closed-form branch and joint angles (deg) at the programmed poses.
Out: :class:`MotionSamples`, joint angles at every sample with the move and place it belongs to.

Moves, in the order the controller runs them (see post/krl.py): PTP home -> first approach; per
pass LIN approach -> weld points -> retract; PTP retract -> next approach; PTP last retract ->
home. LIN: the TCP runs on straight lines while its orientation turns uniformly (slerp); sampled
with TCP positions at most ``step_mm`` and orientations at most ``step_deg`` apart, each solved by
the closed form in the pass's own branch, on the turn nearest the programmed angles around it.
PTP: synchronous, a straight line in joint space (blending and accelerations ignored); sampled so
that neither a link origin nor the TCP moves more than ``step_mm`` between samples.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..program import RobotProgram, WeldPass
from .kinematics import inverse_many, link_poses_many
from .model import RobotModel

#: Joint step (deg) of the first, coarse sampling of a PTP move, which measures how far it goes.
_PTP_COARSE_DEG = 1.0
#: Points 100 mm off the flange centre (flange coordinates, homogeneous): they move when the wrist spins.
_WRIST_SPIN_POINTS = np.array([[0, 100, 0, 1], [0, -100, 0, 1], [0, 0, 100, 1], [0, 0, -100, 1]], float)


def pass_name(weld_pass: WeldPass) -> str:
    return f"layer {weld_pass.layer} bead {weld_pass.bead}"


def span_words(first: int, last: int, n_points: int) -> str:
    """Pose indices of a pass (0 = approach, 1..n = weld points 0..n-1, n+1 = retract) as words."""
    names = ["approach"] if first == 0 else []
    p0, p1 = max(first, 1) - 1, min(last, n_points) - 1
    if p0 <= p1:
        names.append(f"point {p0}" if p0 == p1 else f"points {p0}-{p1}")
    if last == n_points + 1:
        names.append("retract")
    return ", ".join(names)


def segment_speeds(weld_pass: WeldPass, air_speed_mm_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Length (mm) and TCP speed (mm/s) of the P-1 segments between the poses of a pass: air
    speed into and out of the bead, weld speed along it."""
    positions = np.array([f.translation for f in weld_pass.all_poses])
    lengths = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    speeds = np.full(len(lengths), float(weld_pass.weld_speed_mm_s))
    speeds[[0, -1]] = air_speed_mm_s
    return lengths, speeds


@dataclass(frozen=True)
class Move:
    """One motion command: ``kind`` "LIN" (a whole pass, ``pass_index`` into program.passes) or
    "PTP" (an air move from ``start`` to ``end``, e.g. "home", "layer 1 bead 2 retract")."""

    kind: str
    pass_index: int | None
    start: str
    end: str

    @property
    def label(self) -> str:
        return f"PTP from {self.start} to {self.end}"


@dataclass(frozen=True, eq=False)
class MotionSamples:
    """``axes_deg`` (N, 6) at N samples in the order they are run; ``move`` (N,) index into
    ``moves``; ``place`` (N,): on a LIN move the position along its pass in pose indices
    (k + fraction between pose k and k + 1; 0 = approach), on a PTP move the fraction of the move;
    ``step_time_s`` (N,): time from the previous sample of the same LIN move at the programmed
    TCP speed (0 at a move's first sample, NaN on PTP moves)."""

    axes_deg: np.ndarray
    move: np.ndarray
    place: np.ndarray
    step_time_s: np.ndarray
    moves: tuple[Move, ...]

    def __len__(self) -> int:
        return len(self.axes_deg)

    def where(self, first: int, last: int, passes) -> str:
        """Samples ``first``..``last`` (of one move) in words: "layer 1 bead 2 points 3-4" or
        "PTP from home to layer 1 bead 1 approach"."""
        move = self.moves[self.move[first]]
        if move.kind == "PTP":
            return move.label
        return place_words(passes[move.pass_index], self.place[first], self.place[last])


def place_words(weld_pass: WeldPass, first: float, last: float) -> str:
    """The stretch of a pass between places ``first`` and ``last`` (pose indices, fractions
    between poses) as words: the poses it touches, "layer 1 bead 2 points 3-4"."""
    lo, hi = int(math.floor(first + 1e-9)), int(math.ceil(last - 1e-9))
    return f"{pass_name(weld_pass)} {span_words(lo, hi, len(weld_pass.points))}"


def lin_samples(model: RobotModel, program: RobotProgram, weld_pass: WeldPass, branch: int,
                 axes_deg: np.ndarray, step_mm: float, step_deg: float):
    """Samples of one pass's LIN moves (approach -> points -> retract) in closed-form branch
    ``branch``, around its programmed angles ``axes_deg`` (P, 6): (axes (n, 6) deg, place (n,)
    in pose indices, step time (n,) s; see :class:`MotionSamples`)."""
    tcp = program.base.matrix @ np.array([f.matrix for f in weld_pass.all_poses])
    positions, rotations = tcp[:, :3, 3], Rotation.from_matrix(tcp[:, :3, :3])
    turns = (rotations[:-1].inv() * rotations[1:]).as_rotvec()                     # (P-1, 3)
    lengths = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    angles = np.degrees(np.linalg.norm(turns, axis=1))
    counts = np.maximum(1, np.ceil(np.maximum(lengths / step_mm, angles / step_deg))).astype(int)
    segment = np.append(np.repeat(np.arange(len(counts)), counts), len(counts) - 1)
    fraction = np.append(np.concatenate([np.arange(c) / c for c in counts]), 1.0)

    frames = np.tile(np.eye(4), (len(segment), 1, 1))
    frames[:, :3, 3] = positions[segment] + fraction[:, None] * (positions[segment + 1] - positions[segment])
    frames[:, :3, :3] = (rotations[segment] * Rotation.from_rotvec(fraction[:, None] * turns[segment])).as_matrix()
    solved = inverse_many(model, frames @ program.tool.inverse().matrix)[:, branch]
    reference = axes_deg[segment] + fraction[:, None] * (axes_deg[segment + 1] - axes_deg[segment])
    solved = solved + 360.0 * np.round((reference - solved) / 360.0)

    _, speeds = segment_speeds(weld_pass, program.air_speed_mm_s)
    travelled = np.linalg.norm(np.diff(frames[:, :3, 3], axis=0), axis=1)
    step_time = np.concatenate([[0.0], travelled / speeds[segment[:-1]]])
    return solved, segment + fraction, step_time


def _ptp_samples(model: RobotModel, tool_matrix: np.ndarray, start_deg, end_deg, step_mm: float,
                 with_start: bool, with_end: bool):
    """Joint angles (n, 6) along a synchronous PTP move and their fractions (n,): as many samples
    as keep every tracked point (link origins, TCP, and points 100 mm off the flange centre, which
    see a wrist spin) within ``step_mm`` of its place at the sample before."""
    start_deg, end_deg = np.asarray(start_deg, float), np.asarray(end_deg, float)
    coarse_n = max(1, int(np.ceil(np.abs(end_deg - start_deg).max() / _PTP_COARSE_DEG)))
    t = np.linspace(0.0, 1.0, coarse_n + 1)
    poses = link_poses_many(model, start_deg + t[:, None] * (end_deg - start_deg))
    tracked = np.vstack([tool_matrix[:, 3], _WRIST_SPIN_POINTS]).T                  # (4, k) flange
    points = np.concatenate([poses[:, :, :3, 3], np.swapaxes(poses[:, -1] @ tracked, 1, 2)[..., :3]], axis=1)
    moved = np.linalg.norm(np.diff(points, axis=0), axis=-1).max()
    n = max(1, int(np.ceil(coarse_n * moved / step_mm)))
    t = np.arange(0 if with_start else 1, n + 1 if with_end else n) / n
    return start_deg + t[:, None] * (end_deg - start_deg), t


def sample_motion(model: RobotModel, program: RobotProgram, branches, trajectories,
                  step_mm: float = 5.0, step_deg: float = 5.0) -> MotionSamples:
    """Sample the whole program: passes whose ``branches[k]`` is None (not solved) are left out,
    the PTP moves join the others. ``trajectories[k]``: (P, 6) joint angles (deg) at the poses."""
    home = np.asarray(program.home_axes_deg, float)
    runs = [(k, p, b, np.asarray(q, float)) for k, (p, b, q) in
            enumerate(zip(program.passes, branches, trajectories)) if b is not None]
    axes, move, place, step_time, moves = [], [], [], [], []

    def add(kind, pass_index, start, end, q, where, dt):
        moves.append(Move(kind, pass_index, start, end))
        axes.append(q)
        move.append(np.full(len(q), len(moves) - 1))
        place.append(where)
        step_time.append(dt)

    def add_ptp(start, end, q_start, q_end, with_start, with_end):
        q, t = _ptp_samples(model, program.tool.matrix, q_start, q_end, step_mm, with_start, with_end)
        add("PTP", None, start, end, q, t, np.full(len(t), np.nan))

    previous_name, previous_deg = "home", home
    for k, weld_pass, branch, q in runs:
        add_ptp(previous_name, f"{pass_name(weld_pass)} approach", previous_deg, q[0],
                previous_name == "home", False)
        solved, where, dt = lin_samples(model, program, weld_pass, branch, q, step_mm, step_deg)
        add("LIN", k, f"{pass_name(weld_pass)} approach", f"{pass_name(weld_pass)} retract", solved, where, dt)
        previous_name, previous_deg = f"{pass_name(weld_pass)} retract", q[-1]
    if runs:
        add_ptp(previous_name, "home", previous_deg, home, False, True)
    if not axes:
        empty = np.zeros(0)
        return MotionSamples(np.zeros((0, 6)), empty.astype(int), empty, empty, ())
    return MotionSamples(axes_deg=np.concatenate(axes), move=np.concatenate(move),
                         place=np.concatenate(place), step_time_s=np.concatenate(step_time),
                         moves=tuple(moves))
