"""KUKA KRL post-processor: a :class:`~..program.RobotProgram` in, ``NAME.src`` + ``NAME.dat`` out.

Shaped like a FreeCAD CAM post (``TOOLTIP``, an argparse ``parser``, ``export(objectslist,
filename, argstring)``) with the engine call :func:`write_program` beside it.

What is written, per REFERENCE.md: ``&ACCESS RVP`` / ``&REL 1`` headers; ``DEF NAME( )`` with an
INI fold (``BAS(#INITMOV,0)``); tool and base by ``BAS(#TOOL,n)`` / ``BAS(#BASE,n)`` or as explicit
``$TOOL`` / ``$BASE`` frames; a home PTP to an E6AXIS; per weld pass: a PTP approach (S and T from
the robot simulation), a LIN to the weld start, arc on, the bead as LIN moves at the weld speed
(``$VEL.CP`` in m/s, approximated with C_DIS inside the bead, exact at its end), arc off, a LIN
retract at air speed and the interpass dwell; home again. The points are E6POS values in the .dat:
the TCP in the program's base frame, mm and degrees, R = Rz(A)·Ry(B)·Rx(C).

Arc switching, from ``RobotProgram.weld_io`` (or the ``arc_mode`` option): "digital" writes
``WAIT SEC 0.0`` (an advance-run stop, so the output switches at the weld start and not while the
robot is still approaching), ``$OUT[n]=TRUE``, ``WAIT FOR $IN[m]``, ``WAIT SEC t``, and at the bead's
end ``WAIT SEC t`` (crater fill) then ``$OUT[n]=FALSE``. "arctech" writes KUKA.ArcTech-style
``ArcMainNG`` calls around the first and last weld moves, with ``stArcDat_T`` weld data declared in
the .dat to be taught on the controller: check that form on your controller before welding.

Programs with more points than ``max_points_per_module`` are split at pass boundaries into
``NAME_1`` … ``NAME_N`` (each its own .src/.dat) called from a main ``NAME``; every file of the set
is rendered in memory first and the set is written atomically (temporary files in the target
directory, then ``os.replace``; on any failure the directory is left as it was).
"""
from __future__ import annotations

import argparse
import math
import os
import re
import shlex
import tempfile
import unicodedata
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import RemanuError
from ..frames import TOOL_DIRECTIONS, Frame, tool_direction_turn
from ..program import Configuration, RobotProgram, WeldPass
from ..krl.language import (BUILTIN_TYPES, CONTEXT_WORDS, KEYWORDS, KNOWN_GLOBAL_POSITIONS,
                             MAX_IO_INDEX, MAX_NAME_LENGTH, MAX_TIMER_INDEX, MAX_VEL_CP_M_S,
                             REAL_MAX, SYSTEM_SUBPROGRAMS)

TOOLTIP = """KUKA KRL post-processor (KR C4 / KSS 8): writes NAME.src and NAME.dat for a Remanu weld
repair program: BAS tool/base (or explicit $TOOL/$BASE), home PTP, per bead a PTP approach with S/T,
arc on by digital output (or KUKA.ArcTech calls), LIN weld moves with C_DIS, arc off, LIN retract.
Long programs are split into modules NAME_1..NAME_N called from NAME. Lengths mm, angles degrees,
$VEL.CP m/s."""

PROGRAM_HOME = "XREMANU_HOME"      # the program's own home (E6AXIS in its .dat)
CONTROLLER_HOME = "XHOME"          # the controller's home from $config.dat
_POINT_PREFIX = "XP"               # E6POS points XP1, XP2, ... (KUKA's convention: X + point name P1)
_WELD_DATA_PREFIX = "WDAT"         # ArcTech weld data sets
_POINT_WELD_DATA_PREFIX = "WP"     # ArcTech per-point data (W + point name P1)
_COMMENT_LENGTH = 100              # characters of a user label kept in a comment
_CODE_WIDTH = 34                   # column of trailing comments
_NEWLINE = "\r\n"                  # the controller is a Windows machine
_MAX_TOOL_NUMBER, _MAX_BASE_NUMBER = 16, 32
_MAX_TIMER_S = 3600.0              # an arc-ok wait longer than an hour is a setting gone wrong



# --- options ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class KrlOptions:
    """Post-processor settings (the argparse ``parser`` has one flag per field).

    frames: "bas" loads TOOL_DATA[n] / BASE_DATA[n] with BAS(#TOOL,n) / BAS(#BASE,n); "explicit"
        assigns $TOOL / $BASE from the program's frames.
    arc_mode: None takes RobotProgram.weld_io.mode; "digital" or "arctech" override it.
    max_points_per_module: E6POS points at most in one module before the program is split.
    tool_direction: "Z" (the program's tool frame: Z along the torch) or "X" (KUKA's default
        tool direction: the written tool frame is turned so its X is the torch axis; every pose
        is turned with it, so the physical TCP poses are unchanged).
    approximation_mm: $APO.CDIS for the C_DIS moves inside a bead (0: exact stops throughout).
    ptp_velocity_percent: BAS(#VEL_PTP, %) for PTP moves.
    home: "program" declares PROGRAM_HOME from RobotProgram.home_axes_deg in the .dat;
        "controller" uses the controller's XHOME from $config.dat.
    decimals: digits after the decimal point for mm and degrees (4: 0.0001 mm).
    """

    frames: str = "bas"
    arc_mode: str | None = None
    max_points_per_module: int = 2000
    tool_direction: str = "Z"
    approximation_mm: float = 0.5
    ptp_velocity_percent: float = 20.0
    home: str = "program"
    decimals: int = 4

    def __post_init__(self):
        choices = {"frames": ("bas", "explicit"), "arc_mode": (None, "digital", "arctech"),
                   "tool_direction": tuple(TOOL_DIRECTIONS), "home": ("program", "controller")}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise RemanuError(f"KRL option {name}: {getattr(self, name)!r} is not one of "
                                  f"{', '.join(str(a) for a in allowed if a is not None)}")
        if not isinstance(self.max_points_per_module, int) or self.max_points_per_module < 3:
            raise RemanuError("KRL option max_points_per_module: at least 3 (one pass needs "
                              "an approach, a weld point and a retract)")
        if not (math.isfinite(self.approximation_mm) and 0.0 <= self.approximation_mm <= 1000.0):
            raise RemanuError("KRL option approximation_mm: a distance in [0, 1000] mm")
        if not (math.isfinite(self.ptp_velocity_percent) and 0.0 < self.ptp_velocity_percent <= 100.0):
            raise RemanuError("KRL option ptp_velocity_percent: a percentage in (0, 100]")
        if not isinstance(self.decimals, int) or not 3 <= self.decimals <= 6:
            raise RemanuError("KRL option decimals: 3 to 6 (KRL REAL is a 32-bit float)")


class _OptionParser(argparse.ArgumentParser):
    """argparse that raises RemanuError instead of exiting (a post runs inside FreeCAD)."""

    def error(self, message):
        raise RemanuError(f"KRL post options: {message}")


def build_parser() -> argparse.ArgumentParser:
    """The post's options, as FreeCAD's CAM dialog passes them (``argstring``)."""
    defaults = KrlOptions()
    p = _OptionParser(prog="krl", add_help=False, description=TOOLTIP)
    p.add_argument("--frames", choices=["bas", "explicit"], default=defaults.frames,
                   help="BAS(#TOOL,n)/BAS(#BASE,n) (default) or explicit $TOOL/$BASE frames")
    p.add_argument("--arc", dest="arc_mode", choices=["digital", "arctech"], default=None,
                   help="arc switching (default: the program's WeldIO mode); arctech: check on your controller")
    p.add_argument("--max-points-per-module", type=int, default=defaults.max_points_per_module,
                   metavar="N", help=f"split into modules above N points (default {defaults.max_points_per_module})")
    p.add_argument("--tool-direction", choices=list(TOOL_DIRECTIONS), default=defaults.tool_direction,
                   help="torch axis of the written tool frame: Z (default) or X (KUKA's default)")
    p.add_argument("--approximation-mm", type=float, default=defaults.approximation_mm, metavar="MM",
                   help=f"$APO.CDIS inside a bead (default {defaults.approximation_mm} mm; 0: exact stops)")
    p.add_argument("--ptp-velocity", dest="ptp_velocity_percent", type=float,
                   default=defaults.ptp_velocity_percent, metavar="PERCENT",
                   help=f"BAS(#VEL_PTP) (default {defaults.ptp_velocity_percent} %%)")
    p.add_argument("--home", choices=["program", "controller"], default=defaults.home,
                   help=f"home: the program's own {PROGRAM_HOME} (default) or the controller's XHOME")
    p.add_argument("--decimals", type=int, default=defaults.decimals,
                   help=f"decimals for mm and degrees (default {defaults.decimals})")
    return p


parser = build_parser()
TOOLTIP_ARGS = parser.format_help()


def parse_arguments(argstring: str | None) -> KrlOptions:
    """KrlOptions from a FreeCAD-style argument string ("--frames explicit --tool-direction X")."""
    args = parser.parse_args(shlex.split(argstring or ""))
    return KrlOptions(**vars(args))


# --- KRL text pieces -------------------------------------------------------------------------------
def krl_real(value: float, decimals: int = 4) -> str:
    """A KRL REAL literal: always a decimal point, never an exponent, -0.0 as 0.0, rounded to
    ``decimals`` and without trailing zeros (800.0, -12.3456, 0.005)."""
    v = float(value)
    if not math.isfinite(v) or abs(v) > REAL_MAX:
        raise RemanuError(f"cannot write {value!r} as a KRL REAL (not finite or out of range)")
    text = f"{v:.{decimals}f}".rstrip("0")
    text = text + "0" if text.endswith(".") else text
    text = text if "." in text else text + ".0"
    return "0.0" if float(text) == 0.0 else text


def krl_bits(value: int, width: int) -> str:
    """A KRL bit literal 'B0101' with at least ``width`` digits (Status, Turn)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise RemanuError(f"Status/Turn {value!r}: expected a non-negative integer")
    return f"'B{int(value):0{width}b}'"


def _ascii(text: str) -> str:
    return unicodedata.normalize("NFKD", str(text)).encode("ascii", "ignore").decode("ascii")


def krl_comment(text: str, max_length: int = _COMMENT_LENGTH) -> str:
    """User text made safe for the inside of one KRL comment: ASCII only, control characters
    (newline, CR, tab, ...) turned into spaces and collapsed, ';' (which starts the attribute part
    of a KUKA fold line) turned into ',', at most ``max_length`` characters. It is always written
    after fixed text on a line that starts with ';', so it can neither end the comment nor begin
    a statement or a fold marker."""
    cleaned = "".join(ch if " " <= ch <= "~" else " " for ch in _ascii(text)).replace(";", ",")
    cleaned = " ".join(cleaned.split())
    return cleaned if len(cleaned) <= max_length else cleaned[:max_length - 3].rstrip() + "..."


_RESERVED_NAMES = (KEYWORDS | CONTEXT_WORDS | BUILTIN_TYPES | SYSTEM_SUBPROGRAMS
                   | set(KNOWN_GLOBAL_POSITIONS) | {PROGRAM_HOME})


def krl_name(text: str, what: str = "program name", max_length: int = MAX_NAME_LENGTH) -> str:
    """A KRL name from user text: characters other than ASCII letters, digits and '_' become '_'
    (accents are dropped first). RemanuError when nothing usable remains, the result starts with
    a digit, is longer than ``max_length`` (24 for KRL) or is a keyword or a controller name."""
    name = re.sub(r"[^A-Za-z0-9_]+", "_", _ascii(str(text).strip()))
    if not re.search(r"[A-Za-z0-9]", name):
        raise RemanuError(f"{what} {text!r}: no letters or digits to make a KRL name from")
    if name[0].isdigit():
        raise RemanuError(f"{what} {text!r}: a KRL name cannot start with a digit")
    if len(name) > max_length:
        raise RemanuError(f"{what} {text!r}: {len(name)} characters as KRL name {name}; "
                          f"at most {max_length} are allowed here")
    if name.upper() in _RESERVED_NAMES:
        raise RemanuError(f"{what} {text!r}: {name} is a KRL keyword or a name the controller uses")
    if re.fullmatch(rf"({_POINT_PREFIX}|{_WELD_DATA_PREFIX}|{_POINT_WELD_DATA_PREFIX})\d+", name, re.I):
        raise RemanuError(f"{what} {text!r}: {name} would collide with the program's point names")
    return name


_EXTERNAL_AXES_AT_ZERO = ",".join(f"E{i} 0.0" for i in range(1, 7))   # no external axes


def _cartesian_fields(frame: Frame, decimals: int) -> str:
    """"X …,Y …,Z …,A …,B …,C …" of a frame (mm, degrees)."""
    return ",".join(f"{k} {krl_real(v, decimals)}" for k, v in zip("XYZABC", frame.to_kuka()))


def _frame_literal(frame: Frame, decimals: int) -> str:
    return "{" + _cartesian_fields(frame, decimals) + "}"


def _e6pos_literal(pose: Frame, configuration: Configuration | None, decimals: int) -> str:
    status_turn = "" if configuration is None else \
        f",S {krl_bits(configuration.status, 3)},T {krl_bits(configuration.turn, 6)}"
    return "{" + _cartesian_fields(pose, decimals) + status_turn + "," + _EXTERNAL_AXES_AT_ZERO + "}"


def _e6axis_literal(axes_deg, decimals: int) -> str:
    axes = ",".join(f"A{i} {krl_real(v, decimals)}" for i, v in enumerate(axes_deg, start=1))
    return "{" + axes + "," + _EXTERNAL_AXES_AT_ZERO + "}"


def _m_per_s(speed_mm_s: float) -> str:
    # $VEL.CP is in m/s; six decimals keep 1 µm/s (0.2 m/min = 0.003333 m/s)
    return krl_real(speed_mm_s / 1000.0, 6)


class _Lines:
    """KRL text being built: code lines with an optional trailing comment, and folds."""

    def __init__(self):
        self.lines: list[str] = []

    def code(self, statement: str, comment: str = "") -> None:
        self.lines.append(f"{statement:<{_CODE_WIDTH}}; {comment}" if comment else statement)

    def comment(self, text: str) -> None:
        self.lines.append(f";{text}")

    def fold(self, title: str) -> None:
        self.lines.append(f";FOLD {title}")

    def end_fold(self, title: str = "") -> None:
        self.lines.append(f";ENDFOLD{f' ({title})' if title else ''}")

    def text(self) -> str:
        return _NEWLINE.join(self.lines) + _NEWLINE


# --- plan: validated program, named points, modules ------------------------------------------------
@dataclass(frozen=True)
class _PlannedPass:
    number: int                                    # 1-based in the program
    weld_pass: WeldPass
    point_numbers: tuple[int, ...]                 # approach, weld points..., retract
    poses: tuple[Frame, ...]                       # TCP in base, in the written tool frame
    configurations: tuple[Configuration | None, ...]
    is_last: bool

    # indices into poses: 0 the approach, WELD_START the arc-on point, weld_end the arc-off point
    WELD_START = 1

    @property
    def weld_end(self) -> int:
        return len(self.poses) - 2

    @property
    def retract(self) -> int:
        return len(self.poses) - 1

    def point(self, i: int) -> str:
        return f"{_POINT_PREFIX}{self.point_numbers[i]}"

    def point_weld_data(self, i: int) -> str:
        """ArcTech per-point data of pose ``i`` (W + the point's name, as the inline forms do)."""
        return f"{_POINT_WELD_DATA_PREFIX}{self.point_numbers[i]}"

    @property
    def title(self) -> str:
        wp = self.weld_pass
        title = f"PASS {self.number}: layer {wp.layer}, bead {wp.bead}, defect {wp.defect}"
        label = krl_comment(wp.label)
        return f"{title} - {label}" if label else title

    @property
    def arc_on_data(self) -> str:
        return f"{_WELD_DATA_PREFIX}{2 * self.number - 1}"

    @property
    def arc_off_data(self) -> str:
        return f"{_WELD_DATA_PREFIX}{2 * self.number}"


@dataclass(frozen=True)
class _Module:
    name: str
    passes: tuple[_PlannedPass, ...]
    calls: tuple[str, ...]
    is_main: bool


@dataclass(frozen=True)
class _Plan:
    program: RobotProgram
    options: KrlOptions
    arc_mode: str
    tool: Frame                                    # the written tool frame (flange -> TCP)
    modules: tuple[_Module, ...]                   # main first

    @property
    def home(self) -> str:
        return PROGRAM_HOME if self.options.home == "program" else CONTROLLER_HOME


def _finite(values, what: str) -> None:
    if not np.all(np.isfinite(np.asarray(values, float))):
        raise RemanuError(f"{what}: not finite")


def _check_speed(speed_mm_s: float, what: str) -> None:
    limit = MAX_VEL_CP_M_S * 1000.0
    if not (math.isfinite(speed_mm_s) and 0.0 < speed_mm_s <= limit):
        raise RemanuError(f"{what} {speed_mm_s!r} mm/s: expected a speed in (0, {limit:g}] mm/s")


def _check_program(program: RobotProgram, options: KrlOptions, arc_mode: str) -> None:
    if not program.passes:
        raise RemanuError(f"program {program.name}: no weld passes to write")
    _check_speed(program.air_speed_mm_s, "air speed")
    if not (math.isfinite(program.interpass_dwell_s) and program.interpass_dwell_s >= 0):
        raise RemanuError(f"interpass dwell {program.interpass_dwell_s!r} s: expected a time >= 0")
    if len(program.home_axes_deg) != 6:
        raise RemanuError(f"home position: expected 6 axis angles A1..A6 (deg), got {len(program.home_axes_deg)}")
    _finite(program.home_axes_deg, "home position")
    _finite(program.tool.matrix, "tool frame")
    _finite(program.base.matrix, "base frame")
    if options.frames == "bas":
        if not 1 <= program.tool_number <= _MAX_TOOL_NUMBER:
            raise RemanuError(f"tool number {program.tool_number}: TOOL_DATA[1..{_MAX_TOOL_NUMBER}]")
        if not 1 <= program.base_number <= _MAX_BASE_NUMBER:
            raise RemanuError(f"base number {program.base_number}: BASE_DATA[1..{_MAX_BASE_NUMBER}]")
    io = program.weld_io
    if arc_mode == "digital":
        if not 1 <= io.arc_on_output <= MAX_IO_INDEX:
            raise RemanuError(f"arc-on output $OUT[{io.arc_on_output}]: outside 1..{MAX_IO_INDEX}")
        if io.arc_ok_input is not None and not 1 <= io.arc_ok_input <= MAX_IO_INDEX:
            raise RemanuError(f"arc-ok input $IN[{io.arc_ok_input}]: outside 1..{MAX_IO_INDEX}")
        if not (math.isfinite(io.arc_ok_timeout_s) and 0 <= io.arc_ok_timeout_s <= _MAX_TIMER_S):
            raise RemanuError(f"arc-ok timeout {io.arc_ok_timeout_s!r} s: expected 0 (no limit) to {_MAX_TIMER_S:g} s")
        if io.arc_ok_timeout_s and not 1 <= io.arc_ok_timer <= MAX_TIMER_INDEX:
            raise RemanuError(f"arc-ok timer $TIMER[{io.arc_ok_timer}]: outside 1..{MAX_TIMER_INDEX}")
        for delay, what in ((io.arc_on_delay_s, "arc-on delay"), (io.arc_off_delay_s, "arc-off delay")):
            if not (math.isfinite(delay) and delay >= 0):
                raise RemanuError(f"{what} {delay!r} s: expected a time >= 0")
    for number, wp in enumerate(program.passes, start=1):
        what = f"pass {number} (layer {wp.layer}, bead {wp.bead})"
        if not wp.points:
            raise RemanuError(f"{what}: no weld points")
        _check_speed(wp.weld_speed_mm_s, f"{what}: weld speed")
        if wp.configurations is not None and len(wp.configurations) != len(wp.points) + 2:
            raise RemanuError(f"{what}: {len(wp.configurations)} configurations for "
                              f"{len(wp.points) + 2} poses (approach, weld points, retract)")
        for pose in wp.all_poses:
            _finite(pose.matrix, f"{what}: pose")


def _plan(program: RobotProgram, options: KrlOptions) -> _Plan:
    arc_mode = options.arc_mode or program.weld_io.mode
    if arc_mode not in ("digital", "arctech"):
        raise RemanuError(f"weld I/O mode {arc_mode!r}: expected digital or arctech")
    name = krl_name(program.name)
    _check_program(program, options, arc_mode)
    rotation = tool_direction_turn(options.tool_direction)
    planned, next_point = [], 1
    for number, wp in enumerate(program.passes, start=1):
        poses = tuple(pose @ rotation for pose in wp.all_poses)
        configurations = tuple(wp.configurations) if wp.configurations else (None,) * len(poses)
        planned.append(_PlannedPass(number, wp, tuple(range(next_point, next_point + len(poses))),
                                    poses, configurations, number == len(program.passes)))
        next_point += len(poses)
    groups = _group_passes(planned, options.max_points_per_module)
    if len(groups) == 1:
        modules = (_Module(name, groups[0], (), True),)
    else:
        suffix = len(f"_{len(groups)}")
        if len(name) + suffix > MAX_NAME_LENGTH:
            raise RemanuError(f"program name {name}: too long to split into {len(groups)} modules "
                              f"({name}_{len(groups)} would exceed {MAX_NAME_LENGTH} characters); "
                              f"use a name of at most {MAX_NAME_LENGTH - suffix} characters "
                              f"or raise max_points_per_module")
        names = tuple(f"{name}_{i}" for i in range(1, len(groups) + 1))
        modules = (_Module(name, (), names, True),
                   *(_Module(n, g, (), False) for n, g in zip(names, groups)))
    return _Plan(program, options, arc_mode, program.tool @ rotation, modules)


def _group_passes(passes: list[_PlannedPass], max_points: int) -> list[tuple[_PlannedPass, ...]]:
    """Whole passes into consecutive groups of at most ``max_points`` points (a bead is never
    split between modules: the arc stays on within one module)."""
    groups: list[list[_PlannedPass]] = [[]]
    count = 0
    for planned in passes:
        size = len(planned.poses)
        if size > max_points:
            raise RemanuError(f"pass {planned.number} (layer {planned.weld_pass.layer}, bead "
                              f"{planned.weld_pass.bead}) has {size} points, more than "
                              f"max_points_per_module = {max_points}: raise it or resample the bead")
        if count + size > max_points:
            groups.append([])
            count = 0
        groups[-1].append(planned)
        count += size
    return [tuple(g) for g in groups]


# --- rendering -------------------------------------------------------------------------------------
def _header(lines: _Lines) -> None:
    lines.lines.extend(["&ACCESS RVP", "&REL 1"])


def _describe(lines: _Lines, plan: _Plan, module: _Module) -> None:
    program, options = plan.program, plan.options
    lines.fold("REMANU weld repair program (generated; edit the plan, not this file)")
    if program.comment:
        lines.comment(f" comment: {krl_comment(program.comment)}")
    if module.is_main and module.calls:
        lines.comment(f" split into {len(module.calls)} modules of at most "
                      f"{options.max_points_per_module} points: {', '.join(module.calls)}")
    lines.comment(f" tool (flange to TCP, tool direction {options.tool_direction}): "
                  f"{_frame_literal(plan.tool, options.decimals)}")
    lines.comment(f" base (robot root to program base): {_frame_literal(program.base, options.decimals)}")
    if options.frames == "bas":
        lines.comment(f" TOOL_DATA[{program.tool_number}] and BASE_DATA[{program.base_number}] "
                      f"on the controller must hold these frames")
    if plan.arc_mode == "arctech":
        lines.comment(" arc: KUKA.ArcTech calls and stArcDat_T weld data: check on your controller")
    else:
        io = program.weld_io
        timed = (f" within {krl_real(io.arc_ok_timeout_s, 3)} s (else arc off and HALT)"
                 if io.arc_ok_timeout_s > 0 else "")
        lines.comment(f" arc: $OUT[{io.arc_on_output}] on/off"
                      + (f", arc established on $IN[{io.arc_ok_input}]{timed}" if io.arc_ok_input else ""))
    lines.end_fold()


def _initialisation(lines: _Lines, plan: _Plan) -> None:
    program, options = plan.program, plan.options
    lines.fold("INI")
    lines.code("GLOBAL INTERRUPT DECL 3 WHEN $STOPMESS==TRUE DO IR_STOPM( )")
    lines.code("INTERRUPT ON 3")
    lines.code("BAS(#INITMOV,0)")
    lines.end_fold("INI")
    lines.fold("SETUP tool, base, speeds")
    if options.frames == "bas":
        lines.code(f"BAS(#TOOL,{program.tool_number})", f"tool {program.tool_number}")
        lines.code(f"BAS(#BASE,{program.base_number})", f"base {program.base_number}")
    else:
        lines.code(f"$TOOL={_frame_literal(plan.tool, options.decimals)}")
        lines.code(f"$BASE={_frame_literal(program.base, options.decimals)}")
    lines.code(f"BAS(#VEL_PTP,{krl_real(options.ptp_velocity_percent, 1)})", "PTP speed %")
    if options.approximation_mm > 0:
        lines.code(f"$APO.CDIS={krl_real(options.approximation_mm, options.decimals)}", "C_DIS distance mm")
    lines.end_fold("SETUP")


def _weld_moves(lines: _Lines, planned: _PlannedPass, first: int, last: int, approximate: bool) -> None:
    """LIN to the weld points ``first`` .. ``last`` (indices into the pass's poses); C_DIS on all
    but the bead's final point, which is an exact stop where the arc goes off."""
    for i in range(first, last + 1):
        blend = " C_DIS" if approximate and i != planned.weld_end else ""
        lines.code(f"LIN {planned.point(i)}{blend}")


def _pass_digital(lines: _Lines, plan: _Plan, planned: _PlannedPass) -> None:
    io, wp = plan.program.weld_io, planned.weld_pass
    approximate = plan.options.approximation_mm > 0
    lines.code(f"LIN {planned.point(planned.WELD_START)}", "weld start")
    lines.code("WAIT SEC 0.0", "advance-run stop: arc on here, not on the way")
    if io.arc_ok_input is not None and io.arc_ok_timeout_s > 0:
        _arc_on_within(lines, io)
    else:
        lines.code(f"$OUT[{io.arc_on_output}]=TRUE", "arc on")
        if io.arc_ok_input is not None:
            lines.code(f"WAIT FOR $IN[{io.arc_ok_input}]", "arc established")
    lines.code(f"WAIT SEC {krl_real(io.arc_on_delay_s, 3)}", "arc-on dwell s")
    lines.code(f"$VEL.CP={_m_per_s(wp.weld_speed_mm_s)}", f"weld speed {krl_real(wp.weld_speed_mm_s, 3)} mm/s")
    _weld_moves(lines, planned, planned.WELD_START + 1, planned.weld_end, approximate)
    lines.code(f"WAIT SEC {krl_real(io.arc_off_delay_s, 3)}", "crater fill s (also an advance-run stop)")
    lines.code(f"$OUT[{io.arc_on_output}]=FALSE", "arc off")


def _arc_on_within(lines: _Lines, io) -> None:
    """Arc on, and its arc-ok input awaited for at most ``io.arc_ok_timeout_s``: $TIMER counts up
    in ms from minus the timeout and $TIMER_FLAG turns TRUE at 0. Without an arc by then the arc
    output goes off and the program halts where it stands, at the bead's start; resumed, it tries
    again there, so no bead is run without its arc and the operator is not left at a silent wait."""
    on, ok, timer = io.arc_on_output, io.arc_ok_input, io.arc_ok_timer
    timeout = krl_real(io.arc_ok_timeout_s, 3)
    lines.code("REPEAT", f"arc on, established within {timeout} s or halt")
    lines.code(f"$OUT[{on}]=TRUE", "arc on")
    lines.code(f"$TIMER[{timer}]=-{int(round(io.arc_ok_timeout_s * 1000))}", "ms: the flag turns TRUE at 0")
    lines.code(f"$TIMER_STOP[{timer}]=FALSE")
    lines.code(f"WAIT FOR $IN[{ok}] OR $TIMER_FLAG[{timer}]", "arc established, or the time is up")
    lines.code(f"$TIMER_STOP[{timer}]=TRUE")
    lines.code(f"IF NOT $IN[{ok}] THEN")
    lines.code(f"$OUT[{on}]=FALSE", f"no arc within {timeout} s: arc off")
    lines.code("HALT", "check torch, gas and wire; start again retries the arc here")
    lines.code("ENDIF")
    lines.code(f"UNTIL $IN[{ok}]")


def _pass_arctech(lines: _Lines, plan: _Plan, planned: _PlannedPass) -> None:
    wp = planned.weld_pass
    approximate = plan.options.approximation_mm > 0
    start, end = planned.WELD_START, planned.weld_end
    start_data, end_data = planned.point_weld_data(start), planned.point_weld_data(end)
    lines.fold(f"ARCON {planned.arc_on_data} LIN {planned.point(start)} (KUKA.ArcTech: check on your controller)")
    lines.code(f"ArcMainNG(#ArcOnBeforeMoveStd,{planned.arc_on_data},{start_data})")
    lines.code(f"LIN {planned.point(start)}", "weld start")
    lines.code(f"ArcMainNG(#ArcOnAfterMoveStd,{planned.arc_on_data},{start_data})")
    lines.end_fold()
    lines.code(f"$VEL.CP={_m_per_s(wp.weld_speed_mm_s)}", f"weld speed {krl_real(wp.weld_speed_mm_s, 3)} mm/s")
    _weld_moves(lines, planned, start + 1, end - 1, approximate)
    lines.fold(f"ARCOFF {planned.arc_off_data} LIN {planned.point(end)} (KUKA.ArcTech: check on your controller)")
    lines.code(f"ArcMainNG(#ArcOffBeforeMoveStd,{planned.arc_off_data},{end_data})")
    lines.code(f"LIN {planned.point(end)}", "weld end")
    lines.code(f"ArcMainNG(#ArcOffAfterMoveStd,{planned.arc_off_data},{end_data})")
    lines.end_fold()


def _pass(lines: _Lines, plan: _Plan, planned: _PlannedPass) -> None:
    program = plan.program
    lines.fold(planned.title)
    lines.code(f"PTP {planned.point(0)}", "approach")
    lines.code(f"$VEL.CP={_m_per_s(program.air_speed_mm_s)}", f"air speed {krl_real(program.air_speed_mm_s, 3)} mm/s")
    (_pass_arctech if plan.arc_mode == "arctech" else _pass_digital)(lines, plan, planned)
    lines.code(f"$VEL.CP={_m_per_s(program.air_speed_mm_s)}", "air speed")
    lines.code(f"LIN {planned.point(planned.retract)}", "retract")
    if program.interpass_dwell_s > 0 and not planned.is_last:
        lines.code(f"WAIT SEC {krl_real(program.interpass_dwell_s, 3)}", "interpass dwell s")
    lines.end_fold()


def _render_src(plan: _Plan, module: _Module) -> str:
    lines = _Lines()
    _header(lines)
    lines.code(f"DEF {module.name}( )")
    _describe(lines, plan, module)
    _initialisation(lines, plan)
    if module.is_main:
        lines.code(f"PTP {plan.home}", "home")
    for planned in module.passes:
        _pass(lines, plan, planned)
    for call in module.calls:
        lines.code(f"{call}( )")
    if module.is_main:
        lines.code(f"PTP {plan.home}", "home")
    lines.code("END")
    return lines.text()


def _render_dat(plan: _Plan, module: _Module) -> str:
    lines, decimals = _Lines(), plan.options.decimals
    _header(lines)
    lines.code(f"DEFDAT {module.name} PUBLIC")
    if module.is_main and plan.options.home == "program":
        lines.code(f"DECL E6AXIS {PROGRAM_HOME}={_e6axis_literal(plan.program.home_axes_deg, decimals)}")
    for planned in module.passes:
        lines.fold(planned.title)
        for i, pose in enumerate(planned.poses):
            lines.code(f"DECL E6POS {planned.point(i)}={_e6pos_literal(pose, planned.configurations[i], decimals)}")
        if plan.arc_mode == "arctech":
            lines.comment("KUKA.ArcTech weld data: teach them in the ARCON/ARCOFF inline forms "
                          "(check on your controller)")
            for data in (planned.arc_on_data, planned.arc_off_data):
                lines.code(f"DECL stArcDat_T {data}")
            for i in sorted({planned.WELD_START, planned.weld_end}):
                lines.code(f"DECL stArcDat_T {planned.point_weld_data(i)}")
        lines.end_fold()
    lines.code("ENDDAT")
    return lines.text()


def render_files(program: RobotProgram, options: KrlOptions | None = None) -> dict[str, str]:
    """Every file of the program, rendered in memory: {"NAME.src": text, "NAME.dat": text, and for
    a split program "NAME_1.src", ...}, the main module first. RemanuError for unusable input."""
    plan = _plan(program, options or KrlOptions())
    files: dict[str, str] = {}
    for module in plan.modules:
        files[f"{module.name}.src"] = _render_src(plan, module)
        files[f"{module.name}.dat"] = _render_dat(plan, module)
    return files


def render_program(program: RobotProgram, options: KrlOptions | None = None) -> tuple[str, str]:
    """(src_text, dat_text) of the main module. For a program split into modules the main only
    calls NAME_1..NAME_N: use render_files (or write_program) for the whole set."""
    files = render_files(program, options)
    main_src, main_dat = list(files)[:2]
    return files[main_src], files[main_dat]


# --- writing ---------------------------------------------------------------------------------------
def _new_file_mode(target: Path) -> int:
    if target.exists():
        return target.stat().st_mode & 0o7777
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def _discard(path: Path) -> None:
    try:
        path.unlink()
    except FileNotFoundError:
        pass
    except OSError:
        pass    # best effort while undoing; the original error is what the user sees


def write_files_atomically(files: dict[Path, str]) -> list[Path]:
    """Write a set of text files so that either all of them are replaced or none is: each is
    written to a temporary file beside its target, then moved into place with os.replace; if
    anything fails, the targets already replaced are restored (or removed when new) and every
    temporary file is deleted. Text is written as ASCII."""
    staged: list[tuple[Path, Path]] = []          # (temporary, target)
    backups: dict[Path, Path] = {}                 # target -> copy of its previous content
    replaced: list[Path] = []
    try:
        for target, text in files.items():
            data = text.encode("ascii")
            handle, temporary = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".part")
            staged.append((Path(temporary), target))
            with os.fdopen(handle, "wb") as stream:
                stream.write(data)
                stream.flush()
                os.fsync(stream.fileno())
            os.chmod(temporary, _new_file_mode(target))
        for _, target in staged:
            if target.exists():
                handle, backup = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".old")
                os.close(handle)
                backups[target] = Path(backup)
                Path(backup).write_bytes(target.read_bytes())
        for temporary, target in staged:
            os.replace(temporary, target)
            replaced.append(target)
    except BaseException:
        for target in reversed(replaced):
            try:
                if target in backups:
                    os.replace(backups.pop(target), target)
                else:
                    target.unlink()
            except OSError:
                pass
        for temporary, _ in staged:
            _discard(temporary)
        for backup in backups.values():
            _discard(backup)
        raise
    for backup in backups.values():
        _discard(backup)
    return [target for _, target in staged]


def _write_rendered(out_dir: Path, files: dict[str, str]) -> list[Path]:
    out_dir = Path(out_dir)
    created = not out_dir.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        return write_files_atomically({out_dir / name: text for name, text in files.items()})
    except BaseException as exc:
        if created:
            try:
                out_dir.rmdir()
            except OSError:
                pass
        if isinstance(exc, OSError):
            raise RemanuError(f"{out_dir}: cannot write the KRL program: {exc.strerror or exc}") from exc
        raise


def write_program(program: RobotProgram, out_dir: Path, options: KrlOptions | None = None) -> list[Path]:
    """Write the program's .src/.dat files (and its modules' when split) into ``out_dir``
    (created if missing), atomically as a set; returns the paths written, the main .src first."""
    return _write_rendered(out_dir, render_files(program, options))


def _robot_program(item) -> RobotProgram | None:
    """The RobotProgram an item of a post list stands for: the item itself, or what a document
    object's proxy gives through its ``robot_program(obj)`` method (the workbench's Program, Beads,
    Simulation and RepairJob objects have one); None for anything else."""
    if isinstance(item, RobotProgram):
        return item
    adapter = getattr(getattr(item, "Proxy", None), "robot_program", None)
    return adapter(item) if callable(adapter) else None


def post_files(objectslist, name: str | None, argstring: str = "", passed_over=lambda item: False) -> dict[str, str]:
    """The files (``{"NAME.src": text, ...}``, main .src first) of the one program in
    ``objectslist``, named ``name`` (None: the program's own name).

    An item is a RobotProgram or a document object whose proxy has ``robot_program(obj)`` (the
    Remanu workbench's Program, Beads, Simulation or RepairJob: that job's program, only when it
    passed simulation); items standing for the same program count once; items for which
    ``passed_over(item)`` is true are left out (a CAM face passes its tool controllers and
    fixtures). Anything else raises RemanuError, as do two different programs."""
    options = parse_arguments(argstring)
    programs, others = [], []
    for item in objectslist:
        program = _robot_program(item)
        if program is not None:
            if all(program is not known for known in programs):
                programs.append(program)
        elif not passed_over(item):
            others.append(item)
    if others:
        what = getattr(others[0], "Label", None) or type(others[0]).__name__
        raise RemanuError(f"KRL post: cannot post {what}: it takes a Remanu Program, Beads or repair job "
                          f"(or a RobotProgram)")
    if len(programs) != 1:
        raise RemanuError(f"KRL post: expected one robot program, got {len(programs)}")
    program = programs[0]
    if name is not None:
        program = replace(program, name=krl_name(name, "file name"))
    return render_files(program, options)


def export(objectslist, filename, argstring, passed_over=lambda item: False):
    """Post-processor entry point (FreeCAD CAM's script contract): post the one program in
    ``objectslist`` (see :func:`post_files`) to ``filename``, whose stem becomes the program name,
    writing the .src/.dat set atomically; ``"-"`` writes nothing. Returns the main .src text."""
    files = post_files(objectslist, None if filename == "-" else Path(filename).stem, argstring, passed_over)
    if filename != "-":
        _write_rendered(Path(filename).parent, files)
    return next(iter(files.values()))
