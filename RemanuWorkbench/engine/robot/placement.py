"""Placement advice: how far, and which way, to move a part whose program the robot cannot reach.

In: a :class:`~.model.RobotModel` and a :class:`~..program.RobotProgram` (TCP poses in the program
base frame; ``program.base`` in robot base coordinates, from the calibrated base frame). Out: a
:class:`PlacementAdvice`: the translation of the part (robot base coordinates, mm; orientation
kept) that brings every pose within reach, or None when no move is needed.

Search: along the straight line from the centre of the program's TCP positions towards the
model's ``work_position`` (where a part is comfortably reachable), in ``coarse_step_mm`` steps and
then by bisection to ``fine_step_mm``, the nearest placement at which every pass has one
closed-form branch solving all its poses at least ``margin_deg`` inside every joint limit (turns
of axes whose range allows them included). An optional ``accept`` callback (e.g. a full
simulation) must confirm a candidate; farther candidates are tried when it does not.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from ..frames import Frame
from ..program import RobotProgram
from .kinematics import inverse_many
from .model import RobotModel

_TURNS_DEG = np.array([-360.0, 0.0, 360.0])
#: A direction within this angle (deg) of a base axis is named by that axis ("-X").
_AXIS_NAMING_DEG = 10.0


@dataclass(frozen=True, eq=False)
class PlacementAdvice:
    """``translation_mm`` (3,): move the part by this (robot base coordinates); ``reachable``:
    whether every pose is then within reach (False: no placement on the searched line is);
    ``base_after``: the program base frame after the move."""

    translation_mm: np.ndarray
    reachable: bool
    margin_deg: float
    base_after: Frame

    @property
    def distance_mm(self) -> float:
        return float(np.linalg.norm(self.translation_mm))

    @property
    def direction(self) -> str:
        """"-X", "+Z", ... when the move is within 10 deg of a robot base axis, else the unit vector."""
        unit = self.translation_mm / max(self.distance_mm, 1e-12)
        axis = int(np.argmax(np.abs(unit)))
        if abs(unit[axis]) >= np.cos(np.radians(_AXIS_NAMING_DEG)):
            return f"{'+' if unit[axis] > 0 else '-'}{'XYZ'[axis]}"
        return "(" + ", ".join(f"{round(v, 2) + 0.0:+.2f}" for v in unit) + ")"     # no "-0.00"

    def text(self) -> str:
        x, y, z = self.translation_mm
        if not self.reachable:
            return (f"placement: no translation of the part towards the robot's work position brings "
                    f"every point within reach (searched up to {self.distance_mm:.0f} mm towards "
                    f"{self.direction}, robot base): re-orient the part or the torch")
        bx, by, bz, ba, bb, bc = self.base_after.to_kuka()
        return (f"placement: move the part {self.distance_mm:.0f} mm towards {self.direction} (robot base), "
                f"translation ({x:+.1f}, {y:+.1f}, {z:+.1f}) mm; base frame then "
                f"{{X {bx:.1f}, Y {by:.1f}, Z {bz:.1f}, A {ba:.3f}, B {bb:.3f}, C {bc:.3f}}}")

    def apply(self, program: RobotProgram) -> RobotProgram:
        """The program with its base frame moved by the advised translation."""
        return replace(program, base=self.base_after)

    def to_json(self) -> dict:
        return {"translation_mm": [round(float(v), 1) for v in self.translation_mm],
                "distance_mm": round(self.distance_mm, 1), "direction": self.direction,
                "reachable": self.reachable, "margin_deg": self.margin_deg,
                "base_after": {k: round(v, 4) for k, v in self.base_after.to_dict().items()},
                "text": self.text()}


def _flange_poses(program: RobotProgram) -> tuple[np.ndarray, np.ndarray]:
    """Flange poses (P, 4, 4) in robot base coordinates of every pose, and each pose's pass (P,)."""
    poses = [f.matrix for p in program.passes for f in p.all_poses]
    owner = np.repeat(np.arange(len(program.passes)), [len(p.all_poses) for p in program.passes])
    return program.base.matrix @ np.array(poses) @ program.tool.inverse().matrix, owner


def reachable_with_margin(model: RobotModel, flange: np.ndarray, owner: np.ndarray,
                          translations_mm: np.ndarray, margin_deg: float) -> np.ndarray:
    """(S,) True where, with the part moved by translation s (S, 3), every pass (poses grouped
    by ``owner``, in order) has a branch solving all its flange poses (P, 4, 4) with at least
    ``margin_deg`` to every limit."""
    moved = np.repeat(flange[None], len(translations_mm), axis=0)
    moved[..., :3, 3] += translations_mm[:, None, :]
    solutions = inverse_many(model, moved.reshape(-1, 4, 4)).reshape(*moved.shape[:2], 8, 6)
    shifted = solutions[..., None] + _TURNS_DEG                                # (S, P, 8, 6, K)
    lower, upper = model.lower_deg[:, None], model.upper_deg[:, None]
    margin = np.minimum(shifted - lower, upper - shifted).max(axis=-1).min(axis=-1)  # (S, P, 8)
    good = np.nan_to_num(margin, nan=-np.inf) >= margin_deg
    starts = np.flatnonzero(np.diff(np.concatenate([[-1], owner])))
    per_pass = np.logical_and.reduceat(good, starts, axis=1)                   # (S, passes, 8)
    return per_pass.any(axis=-1).all(axis=-1)


def placement_advice(model: RobotModel, program: RobotProgram, margin_deg: float = 15.0,
                     coarse_step_mm: float = 50.0, fine_step_mm: float = 5.0,
                     accept: Callable[[RobotProgram], bool] | None = None,
                     max_tries: int = 5) -> PlacementAdvice | None:
    """The nearest translation of the part along the line towards the work position that brings
    every pose within reach with ``margin_deg`` (see the module docstring); None when the program
    already is, or has no passes. The distance is rounded up to whole ``fine_step_mm``."""
    if not program.passes:
        return None
    flange, owner = _flange_poses(program)
    tcp = program.base.matrix @ np.array([f.matrix for p in program.passes for f in p.all_poses])
    line = model.work_position.translation - tcp[:, :3, 3].mean(axis=0)
    length = float(np.linalg.norm(line))

    def check(distances):
        translations = np.outer(np.asarray(distances, float), line / max(length, 1e-12))
        return reachable_with_margin(model, flange, owner, translations, margin_deg)

    if check([0.0])[0] or length < fine_step_mm:
        return None
    coarse = np.append(np.arange(coarse_step_mm, length, coarse_step_mm), length)
    feasible = check(coarse)
    tries = 0
    for k in np.flatnonzero(feasible):
        low, high = (coarse[k - 1] if k else 0.0), coarse[k]
        if k and feasible[k - 1]:                       # a retry: this stretch is feasible throughout
            low = high
        while high - low > fine_step_mm:                # nearest feasible distance on this stretch
            middle = (low + high) / 2.0
            low, high = (low, middle) if check([middle])[0] else (middle, high)
        distance = min(np.ceil(high / fine_step_mm) * fine_step_mm, length)
        if not check([distance])[0]:
            distance = high
        advice = _advice(program, line / length * distance, True, margin_deg)
        tries += 1
        if accept is None or accept(advice.apply(program)):
            return advice
        if tries >= max_tries:
            break
    return _advice(program, line, False, margin_deg)


def _advice(program: RobotProgram, translation: np.ndarray, reachable: bool, margin_deg: float) -> PlacementAdvice:
    moved = Frame.from_rt(np.eye(3), translation) @ program.base
    return PlacementAdvice(translation_mm=np.asarray(translation, float), reachable=reachable,
                           margin_deg=float(margin_deg), base_after=moved)
