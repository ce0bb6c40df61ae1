"""The robot program as plain data: what the toolpath stage hands to the robot simulation and
what the post-processors turn into controller code.

Frames: every pose is the TCP (tool frame) pose expressed in the program's *base* frame
(``RobotProgram.base`` maps base coordinates to robot-root coordinates, KUKA $BASE). The tool
frame has Z along the torch, pointing from the torch to the work (the paper's convention);
``RobotProgram.tool`` is that frame in flange coordinates (KUKA $TOOL). Positions in mm, angles
in degrees, speeds in mm/s, times in s.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .frames import Frame


@dataclass(frozen=True)
class Configuration:
    """KUKA Status and Turn of one joint solution, with the solution itself (degrees)."""

    status: int
    turn: int
    axes_deg: tuple[float, ...]


@dataclass(frozen=True, eq=False)
class WeldPass:
    """One bead: approach (air) -> weld start -> weld points -> weld end -> retract (air).

    ``points`` are the TCP poses along the bead (the first is the arc-on point, the last the
    arc-off point). ``configurations`` is filled by the robot simulation: one entry for
    ``approach``, each of ``points`` and ``retract``, in that order.
    """

    layer: int
    bead: int
    defect: int
    approach: Frame
    points: tuple[Frame, ...]
    retract: Frame
    weld_speed_mm_s: float
    label: str = ""
    configurations: tuple[Configuration, ...] | None = None

    @property
    def all_poses(self) -> tuple[Frame, ...]:
        return (self.approach, *self.points, self.retract)

    @property
    def length_mm(self) -> float:
        p = np.array([f.translation for f in self.points])
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


@dataclass(frozen=True)
class WeldIO:
    """How the arc is switched: plain digital outputs with waits (default) or KUKA.ArcTech."""

    mode: str = "digital"          # "digital" | "arctech"
    arc_on_output: int = 1         # $OUT[n] that starts the arc
    arc_ok_input: int | None = 1   # $IN[n] waited for after arc on (None: no wait)
    arc_on_delay_s: float = 0.5    # dwell after arc on before moving (pre-heat / puddle)
    arc_off_delay_s: float = 0.5   # dwell at the end of a bead before arc off (crater fill)
    # No arc-ok within this time (s): arc off and HALT at the bead's start; on resume the arc is
    # tried again there (0: wait for it without a limit). $TIMER[arc_ok_timer] times the wait.
    arc_ok_timeout_s: float = 5.0
    arc_ok_timer: int = 1


@dataclass(frozen=True, eq=False)
class RobotProgram:
    """A whole repair program in one base frame with one tool."""

    name: str
    tool: Frame
    base: Frame
    passes: tuple[WeldPass, ...]
    tool_number: int = 1
    base_number: int = 1
    home_axes_deg: tuple[float, ...] = (0.0, -90.0, 90.0, 0.0, 0.0, 0.0)
    air_speed_mm_s: float = 100.0
    interpass_dwell_s: float = 0.0
    weld_io: WeldIO = field(default_factory=WeldIO)
    comment: str = ""

    def with_passes(self, passes) -> "RobotProgram":
        return replace(self, passes=tuple(passes))
