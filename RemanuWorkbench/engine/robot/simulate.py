"""Robot simulation of a repair program: one joint configuration per pass, reach, joint limits,
joint speeds, the motion between the points, collisions and clearance, cycle time, placement.

In: a :class:`~.model.RobotModel` and a :class:`~..program.RobotProgram` (TCP poses in the program
base frame, tool in flange coordinates; robot-base TCP = ``program.base @ pose``, flange = that
``@ program.tool.inverse()``). Out: a frozen :class:`Simulation` with the joint trajectory of every
pass, the problems found (one human line each) and a new program whose passes carry their KUKA
configurations.

How a pass gets its configuration: every pose (approach, weld points, retract) is solved in all
eight closed-form branches; a branch is followed along the pass continuously (no jump of 360 deg
between neighbouring points) and each axis gets the turn (multiple of 360 deg) that keeps it
inside its limits. One branch serves the whole pass, so Status S is the same at every point and
the arm never flips mid-weld; Turn T follows the axes (it changes only where an axis passes
through 0 deg, which a LIN move does without stopping). A branch is *valid* when every pose has a
solution at least ``limits_margin_deg`` from every limit and no axis needs more than its maximum
speed at the programmed travel speed; *comfortable* when it also keeps ``comfort_margin_deg``
from the limits and |A5| >= ``wrist_singularity_deg``. Among comfortable branches the one nearest
(in synchronous PTP time) to the previous pass's last configuration -- home for the first pass --
wins, then the one with the larger margin. Welding leaves the rotation about the torch (tool Z)
free: when no branch of the programmed poses is comfortable, all poses of the pass are rotated
about tool Z in ``tool_z_step_deg`` steps and the best rotation is kept (written into the returned
program).

Between the programmed points (:mod:`.motion`: LIN moves sampled every ``sample_step_mm``) the
pass must stay solvable in its branch, clear of the wrist singularity, inside the limit margin and
within the joint speeds; a candidate that fails there gives way to the next in order of preference
(other branches and rotations about tool Z, up to 12), else the pass is not valid. Then the whole
program is run densely -- the passes and the PTP air moves from home, between passes and back home
-- and at every sample the torch, the links and the cell's obstacles are checked for contact, with
the minimum clearance of torch and links to the obstacles (:mod:`.collision`). A pass whose own
move (approach, weld, retract) collides is given the next candidate in order of preference (up to
24: another branch or rotation about tool Z, valid between its points) whose move is clear, and
the program is run and checked again; a PTP air move that collides has its ends (the retract
before it, the approach after it) raised 50, then 100, then 200 mm further out until it is clear
(a raise that takes a pass out of reach is not made). A collision none of this avoids (the torch
itself in the part, an obstacle at home) is reported. When a pass is out of reach,
:mod:`.placement` says how far and which way to move the part.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import RemanuError
from ..frames import Frame
from ..program import Configuration, RobotProgram, WeldPass
from .collision import MotionCheck, check_motion, collision_scene
from .kinematics import inverse_many, joint_margins_deg, link_poses_many, status_turn
from .model import AXES, RobotModel
from .motion import (MotionSamples, lin_samples, pass_name, place_words, sample_motion, segment_speeds,
                     span_words)
from .placement import PlacementAdvice, placement_advice

_TURNS_DEG = np.arange(-2, 3) * 360.0       # turn offsets tried for every axis
_BETWEEN_POINTS_TRIES = 12                   # candidates tried when the preferred fails between points
_COLLISION_TRIES = 24                        # candidates tried for a pass whose weld move collides
_AIR_MOVE_LIFTS_MM = (50.0, 100.0, 200.0)     # an air move that collides: its ends raised by these, in turn
_SINGULAR_A5_DEG = 1.0                       # |A5| below this between the points: through the singularity
_WRIST_FLIP_DEG = 45.0                       # A4 turning more than this within one sample step: a flip


@dataclass(frozen=True, eq=False)
class PassMotion:
    """The robot motion of one pass. ``axes_deg`` is (n_poses, 6): approach, the weld points,
    retract, in degrees, NaN where a pose has no solution in the chosen branch."""

    layer: int
    bead: int
    label: str
    axes_deg: np.ndarray
    reachable: bool
    status: int | None                # KUKA S of the pass (None when no pose has a solution)
    turn: int | None                  # KUKA T at the approach pose (the PTP target)
    tool_z_rotation_deg: float        # rotation about tool Z applied to every pose of the pass
    min_joint_margin_deg: float       # over poses with a solution (NaN when none)
    min_abs_a5_deg: float             # closeness to the wrist singularity (NaN when none)
    max_joint_speed_ratio: float      # largest axis speed / its maximum over the pass
    problems: tuple[str, ...]
    branch: int | None = None         # closed-form branch k of inverse_many (None: no pose solved)


@dataclass(frozen=True, eq=False)
class Simulation:
    """Result of :func:`simulate`; times in s, angles in degrees."""

    model: str
    reachable: bool                   # every pass valid: reach, limits with margin, joint speeds, at and between the points
    min_joint_margin_deg: float       # over all passes (inf for a program without passes)
    limits_margin_deg: float
    problems: tuple[str, ...]
    passes: tuple[PassMotion, ...]
    program: RobotProgram             # passes with configurations filled (and poses rotated)
    cycle_time_s: float
    arc_time_s: float
    air_time_s: float
    dwell_time_s: float
    max_joint_speed_ratio: float
    collision_free: bool = True       # no contact at any sample (True when not checked)
    collisions_checked: bool = False
    collisions: tuple[dict, ...] = ()  # per run of contact: {"where", "bodies", "layer", "bead", "samples", "first_sample"}
    clearance: dict = field(default_factory=dict)   # "torch", "robot" -> {"mm", "where", "bodies"}
    samples: int = 0                  # motion samples checked between and at the programmed poses
    allowed_pairs: tuple[tuple[str, str], ...] = ()
    placement_advice: PlacementAdvice | None = None

    @property
    def safe(self) -> bool:
        """Reachable and collision free: what a controller file needs."""
        return self.reachable and self.collision_free

    @property
    def min_clearance_mm(self) -> float:
        """Nearest approach (mm) of torch or links to an obstacle; inf without obstacles."""
        return min((c["mm"] for c in self.clearance.values()), default=float("inf"))

    @property
    def trajectories(self) -> tuple[np.ndarray, ...]:
        """Joint trajectory (n_poses, 6) of every pass, degrees."""
        return tuple(p.axes_deg for p in self.passes)

    def to_json(self) -> dict:
        """JSON-safe summary (non-finite numbers become null)."""
        def number(v):
            return round(float(v), 4) if v is not None and np.isfinite(v) else None

        checks = ["reach", "joint limits", "joint speeds", "between points"]
        return {
            "model": self.model,
            "reachable": self.reachable,
            "collision_free": self.collision_free,
            "min_joint_margin_deg": number(self.min_joint_margin_deg),
            "limits_margin_deg": number(self.limits_margin_deg),
            "checks": checks + (["collisions", "clearance"] if self.collisions_checked else []),
            "collisions": [dict(c) for c in self.collisions],
            "min_clearance_mm": number(self.min_clearance_mm),
            "clearance": {k: {**c, "mm": number(c["mm"])} for k, c in self.clearance.items()},
            "samples": self.samples,
            "allowed_pairs": [list(p) for p in self.allowed_pairs],
            "placement_advice": None if self.placement_advice is None else self.placement_advice.to_json(),
            "problems": list(self.problems),
            "cycle_time_s": number(self.cycle_time_s),
            "arc_time_s": number(self.arc_time_s),
            "air_time_s": number(self.air_time_s),
            "dwell_time_s": number(self.dwell_time_s),
            "max_joint_speed_ratio": number(self.max_joint_speed_ratio),
            "passes": [{
                "layer": p.layer, "bead": p.bead, "label": p.label, "reachable": p.reachable,
                "status": p.status, "turn": p.turn, "branch": p.branch,
                "tool_z_rotation_deg": number(p.tool_z_rotation_deg),
                "min_joint_margin_deg": number(p.min_joint_margin_deg),
                "min_abs_a5_deg": number(p.min_abs_a5_deg),
                "max_joint_speed_ratio": number(p.max_joint_speed_ratio),
                "poses": int(len(p.axes_deg)),
            } for p in self.passes],
        }


# candidate trajectories of one pass -----------------------------------------------------------
@dataclass(frozen=True, eq=False)
class _Candidates:
    """Every (tool Z rotation r, branch b) trajectory of one pass and its figures of merit."""

    rotations_deg: np.ndarray     # (R,)
    axes_deg: np.ndarray          # (R, 8, P, 6)
    margins_deg: np.ndarray       # (R, 8, P, 6) distance of each axis to its nearer limit
    speed_ratio: np.ndarray       # (R, 8, P-1, 6) axis speed / maximum on each segment
    missing: np.ndarray           # (R, 8, P) pose has no solution in this branch
    min_margin_deg: np.ndarray    # (R, 8)
    min_abs_a5_deg: np.ndarray    # (R, 8)
    transfer_s: np.ndarray        # (R, 8) PTP time from the previous configuration
    valid: np.ndarray             # (R, 8)
    comfort: np.ndarray           # (R, 8) min(margin / comfort margin, |A5| / singularity limit)
    comfortable: np.ndarray       # (R, 8) valid and comfort >= 1

    def best(self) -> tuple[int, int]:
        """(r, b) of the preferred candidate (see the module docstring)."""
        return self.ranking()[0]

    def ranking(self) -> list[tuple[int, int]]:
        """Every (r, b), preferred first: comfortable, then valid, then the rest."""
        tier = np.where(self.comfortable, 0, np.where(self.valid, 1, 2)).ravel()
        rotated = (self.rotations_deg != 0)[:, None].repeat(8, 1).ravel()
        n_missing = self.missing.sum(-1).ravel()
        n_bad = ((self.margins_deg.min(-1) < 0).sum(-1)
                 + (self.speed_ratio.max(-1) > 1).sum(-1)).ravel()
        margin = np.nan_to_num(self.min_margin_deg.ravel(), nan=-1e9)
        transfer = np.nan_to_num(self.transfer_s.ravel(), nan=1e9)
        # keys per tier, most significant first; np.lexsort wants them last-first
        first = np.select([tier == 0, tier == 1], [rotated, -self.comfort.ravel()], n_missing)
        second = np.select([tier == 0, tier == 1], [transfer, transfer], n_bad)
        third = -margin
        return [divmod(int(k), 8) for k in np.lexsort((third, second, first, tier))]


def _forward_fill(values: np.ndarray) -> np.ndarray:
    """NaN entries along axis -2 replaced by the last value before them (leading NaN stay)."""
    index = np.where(np.isnan(values), 0, np.arange(values.shape[-2])[:, None])
    np.maximum.accumulate(index, axis=-2, out=index)
    return np.take_along_axis(values, index, axis=-2)


def _continuous(axes_deg: np.ndarray) -> np.ndarray:
    """Trajectories (..., P, 6) with 360-deg jumps between neighbouring poses removed."""
    steps = np.diff(_forward_fill(axes_deg), axis=-2)
    turns = np.nan_to_num(np.round(steps / 360.0)) * 360.0
    out = axes_deg.copy()
    out[..., 1:, :] -= np.cumsum(turns, axis=-2)
    return out


def _ptp_time_s(model: RobotModel, start_deg, end_deg) -> np.ndarray:
    """Synchronous PTP time (s) at full axis speed, no acceleration: max_j |dq_j| / v_max_j."""
    return np.fmax.reduce(np.abs(np.asarray(end_deg) - start_deg) / model.max_joint_speed_deg_s, axis=-1)


def _about_tool_z(angles_deg: np.ndarray) -> np.ndarray:
    """(R, 4, 4) rotations about Z by ``angles_deg`` (R,)."""
    m = np.tile(np.eye(4), (len(angles_deg), 1, 1))
    m[:, :3, :3] = Rotation.from_euler("z", np.reshape(angles_deg, (-1, 1)), degrees=True).as_matrix()
    return m


def _candidates(model: RobotModel, program: RobotProgram, weld_pass: WeldPass,
                rotations_deg: np.ndarray, previous_deg: np.ndarray, settings: dict) -> _Candidates:
    poses = np.array([f.matrix for f in weld_pass.all_poses])                      # (P, 4, 4)
    tcp = program.base.matrix @ poses[None] @ _about_tool_z(rotations_deg)[:, None]  # (R, P, 4, 4)
    flange = tcp @ program.tool.inverse().matrix
    n_rot, n_pose = len(rotations_deg), len(poses)
    solved = inverse_many(model, flange.reshape(-1, 4, 4)).reshape(n_rot, n_pose, 8, 6)
    axes = _continuous(np.moveaxis(solved, 2, 1))                                  # (R, 8, P, 6)

    # per axis, the turn that keeps the whole pass inside the limits, then nearest the previous
    shifted = axes[..., None] + _TURNS_DEG                                         # (R, 8, P, 6, K)
    lower, upper = model.lower_deg[:, None], model.upper_deg[:, None]
    turn_margin = np.fmin.reduce(np.minimum(shifted - lower, upper - shifted), axis=2)  # (R, 8, 6, K)
    turn_margin = np.nan_to_num(turn_margin, nan=-1e9)
    start = _forward_fill(axes[..., ::-1, :])[..., -1, :]                          # first solved pose
    distance = np.nan_to_num(np.abs(start[..., None] + _TURNS_DEG - previous_deg[:, None]), nan=0.0)
    tier = np.where(turn_margin >= settings["comfort_margin_deg"], 0,
                    np.where(turn_margin >= settings["limits_margin_deg"], 1, 2))
    score = tier * 1e9 + np.where(tier < 2, distance, -turn_margin)
    axes = axes + np.take(_TURNS_DEG, np.argmin(score, axis=-1))[..., None, :]

    missing = np.isnan(axes).any(-1)
    margins = joint_margins_deg(model, axes)
    lengths, speeds = segment_speeds(weld_pass, program.air_speed_mm_s)
    times = lengths / speeds
    moving = times > 0                       # coincident poses have no travel speed to check
    ratio = np.abs(np.diff(axes, axis=-2)) / np.where(moving, times, np.inf)[:, None]
    ratio = np.nan_to_num(ratio / model.max_joint_speed_deg_s, nan=0.0)
    min_margin = np.fmin.reduce(margins.min(-1), axis=-1)
    min_a5 = np.fmin.reduce(np.abs(axes[..., 4]), axis=-1)
    transfer = _ptp_time_s(model, previous_deg, start)
    valid = (~missing.any(-1) & (np.nan_to_num(min_margin, nan=-1e9) >= settings["limits_margin_deg"])
             & (ratio.max(axis=(-2, -1), initial=0.0) <= 1.0))
    comfort = np.nan_to_num(np.minimum(min_margin / settings["comfort_margin_deg"],
                                       min_a5 / settings["wrist_singularity_deg"]), nan=-1e9)
    return _Candidates(rotations_deg, axes, margins, ratio, missing, min_margin, min_a5,
                       transfer, valid, comfort, valid & (comfort >= 1.0))


# problems -------------------------------------------------------------------------------------
def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of True in a 1-D mask."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1))


def _pass_problems(model: RobotModel, weld_pass: WeldPass, cand: _Candidates, r: int, b: int,
                   status: int | None, limits_margin_deg: float, air_speed_mm_s: float) -> list[str]:
    where = pass_name(weld_pass)
    n_points = len(weld_pass.points)
    axes, margins = cand.axes_deg[r, b], cand.margins_deg[r, b]
    speeds = segment_speeds(weld_pass, air_speed_mm_s)[1]
    lines = []
    nowhere = cand.missing.all(axis=(0, 1))            # no branch at any rotation solves the pose
    for first, last in _runs(cand.missing[r, b] & nowhere):
        lines.append(f"{where} {span_words(first, last, n_points)}: out of reach")
    kept = f"S 'B{status:03b}'" if status is not None else "one configuration"
    for first, last in _runs(cand.missing[r, b] & ~nowhere):
        lines.append(f"{where} {span_words(first, last, n_points)}: not reachable in {kept}, "
                     f"which the rest of the pass needs")
    for j, axis in enumerate(AXES):
        with np.errstate(invalid="ignore"):
            close = margins[:, j] < limits_margin_deg
        for first, last in _runs(close):
            what = _limit_words(model, j, axes[first:last + 1, j], limits_margin_deg)
            lines.append(f"{where} {span_words(first, last, n_points)}: {what}")
        for first, last in _runs(cand.speed_ratio[r, b, :, j] > 1.0):
            worst = first + int(np.argmax(cand.speed_ratio[r, b, first:last + 1, j]))
            what = _speed_words(model, j, cand.speed_ratio[r, b, worst, j])
            lines.append(f"{where} {span_words(first, last + 1, n_points)}: {what}, at {speeds[worst]:g} mm/s")
    return lines


def _limit_words(model: RobotModel, j: int, run_deg: np.ndarray, limits_margin_deg: float) -> str:
    """Axis j's angles (deg) over a run of poses too near a limit, in words."""
    at_upper = np.nanmax(run_deg) - model.upper_deg[j] > model.lower_deg[j] - np.nanmin(run_deg)
    worst = np.nanmax(run_deg) if at_upper else np.nanmin(run_deg)
    limit = model.upper_deg[j] if at_upper else model.lower_deg[j]
    beyond = worst > limit if at_upper else worst < limit
    what = (f"{AXES[j]} beyond {limit:+g} deg" if beyond
            else f"{AXES[j]} within {limits_margin_deg:g} deg of its limit {limit:+g} deg")
    return f"{what} (reaches {worst:.1f})"


def _speed_words(model: RobotModel, j: int, ratio: float) -> str:
    return (f"{AXES[j]} needs {ratio * model.max_joint_speed_deg_s[j]:.0f} deg/s, "
            f"over its {model.max_joint_speed_deg_s[j]:g} deg/s")


# the simulation -------------------------------------------------------------------------------
def _tool_z_rotations(step_deg: float) -> np.ndarray:
    """0, +step, -step, +2 step, ... up to 180 deg, nearest first."""
    n = int(np.floor(180.0 / step_deg + 1e-9))
    steps = np.arange(1, n + 1) * step_deg
    both = np.column_stack([steps, -steps]).ravel()
    half_turn = [180.0] if n * step_deg >= 180.0 - 1e-9 else []
    return np.concatenate([[0.0], both[np.abs(both) < 180.0 - 1e-9], half_turn])


def _rotated_pass(weld_pass: WeldPass, angle_deg: float, configurations) -> WeldPass:
    spin = Frame(_about_tool_z(np.array([angle_deg]))[0])
    approach, *points, retract = (pose @ spin for pose in weld_pass.all_poses)
    return replace(weld_pass, approach=approach, points=tuple(points), retract=retract,
                   configurations=configurations)


def simulate(model: RobotModel, program: RobotProgram, limits_margin_deg: float = 5.0,
             comfort_margin_deg: float = 15.0, wrist_singularity_deg: float = 10.0,
             tool_z_step_deg: float = 15.0, *, environment=(), torch=None,
             check_collisions: bool = True, sample_step_mm: float = 5.0, sample_step_deg: float = 5.0,
             advise_placement: bool = True) -> Simulation:
    """Simulate ``program`` on ``model``: one configuration per pass, reach, limits, joint speeds,
    the motion between the programmed poses, collisions and clearance, cycle time.

    ``limits_margin_deg``: a pose closer than this to a joint limit is a problem.
    ``comfort_margin_deg``, ``wrist_singularity_deg``: below these (joint margin, |A5|) the pass is
    still valid but other branches and tool Z rotations are tried. ``tool_z_step_deg``: step of
    those rotations. ``environment``: obstacles in robot base coordinates
    (:class:`~.collision.Obstacle`, e.g. :func:`~.collision.plate_environment`); ``torch``: a
    :class:`~.model.TorchShape` or a trimesh mesh in flange coordinates (default: the model's);
    ``check_collisions``: False skips torch, links and obstacles (reach, limits and speeds between
    the points are still checked). ``sample_step_mm``, ``sample_step_deg``: sampling of the motion.
    ``advise_placement``: when a pass is out of reach, search a translation of the part that
    brings the program within reach with ``comfort_margin_deg`` (confirmed by a simulation).
    Cycle time = arc time (bead length / weld speed) + air moves (each the longer of its
    straight-line time at ``program.air_speed_mm_s`` and its PTP time at full axis speed, home ->
    first approach and last retract -> home by PTP time) + arc-on/off and interpass dwells;
    accelerations are ignored, so it is a lower bound.
    """
    settings = dict(limits_margin_deg=limits_margin_deg, comfort_margin_deg=comfort_margin_deg,
                    wrist_singularity_deg=wrist_singularity_deg)
    _check_inputs(program, comfort_margin_deg, wrist_singularity_deg, tool_z_step_deg,
                  sample_step_mm, sample_step_deg)
    every_rotation = _tool_z_rotations(tool_z_step_deg)
    sampling = (sample_step_mm, sample_step_deg)
    previous = np.asarray(program.home_axes_deg, float)
    motions, new_passes, chosen = [], [], []
    for weld_pass in program.passes:
        cand, r, b, between = _choose(model, program, weld_pass, previous, every_rotation, settings, sampling)
        motion, new_pass = _settled(model, program, weld_pass, cand, r, b, between, limits_margin_deg)
        motions.append(motion)
        new_passes.append(new_pass)
        chosen.append((cand, previous, (r, b)))
        if motion.reachable:
            previous = motion.axes_deg[-1]

    def run() -> MotionSamples:
        return sample_motion(model, program.with_passes(new_passes),
                             [m.branch if m.reachable else None for m in motions],
                             [m.axes_deg for m in motions], *sampling)

    samples = run()
    check = scene = None
    passes = list(program.passes)            # as planned, or with approach / retract raised
    if check_collisions:
        scene = collision_scene(model, program.tool, torch, environment)
        check = check_motion(scene, link_poses_many(model, samples.axes_deg))
        # a weld move that collides: another branch or rotation about tool Z whose own move is clear
        hit = {samples.moves[samples.move[i]].pass_index for i in check.contact_samples
               if samples.moves[samples.move[i]].kind == "LIN"}
        rescued = False
        for k in sorted(hit):
            cand, before, taken = chosen[k]
            if len(cand.rotations_deg) == 1:
                cand = _candidates(model, program, passes[k], every_rotation, before, settings)
            found = _clear_candidate(model, program, passes[k], cand, taken, scene, limits_margin_deg, sampling)
            if found is not None:
                motions[k], new_passes[k] = _settled(model, program, passes[k], cand, *found, [], limits_margin_deg)
                rescued = True
        if rescued:
            samples = run()
            check = check_motion(scene, link_poses_many(model, samples.axes_deg))
        # an air move that collides: its ends (the retract before, the approach after) raised
        lifted: dict = {}
        for lift_mm in _AIR_MOVE_LIFTS_MM:
            ends = _air_move_ends(samples, check)
            if not ends:
                break
            for k, end in ends:
                lifted.setdefault(k, set()).add(end)
            for k, raised in lifted.items():
                higher = _raised(program.passes[k], raised, lift_mm)
                cand, r, b, between = _choose(model, program, higher, chosen[k][1], every_rotation, settings, sampling)
                motion, new_pass = _settled(model, program, higher, cand, r, b, between, limits_margin_deg)
                if motion.reachable or not motions[k].reachable:     # raised out of reach: kept as it was
                    passes[k], motions[k], new_passes[k] = higher, motion, new_pass
            samples = run()
            check = check_motion(scene, link_poses_many(model, samples.axes_deg))
    collisions = _collision_runs(samples, check, passes) if check else ()
    problems = [line for m in motions for line in m.problems]
    problems += [f"{c['where']}: {c['bodies'][0]} collides with {c['bodies'][1]}" for c in collisions]

    advice = None
    reachable = all(m.reachable for m in motions)
    if advise_placement and not reachable:
        def confirms(moved: RobotProgram) -> bool:
            return simulate(model, moved, limits_margin_deg, comfort_margin_deg, wrist_singularity_deg,
                            tool_z_step_deg, check_collisions=False, advise_placement=False).reachable

        advice = placement_advice(model, program, margin_deg=comfort_margin_deg, accept=confirms)
        if advice is not None:
            problems.append(advice.text())

    arc, air, dwell = _cycle_times(model, program.with_passes(passes), motions)
    margins = [m.min_joint_margin_deg for m in motions if np.isfinite(m.min_joint_margin_deg)]
    return Simulation(
        model=model.name,
        reachable=reachable,
        min_joint_margin_deg=float(min(margins)) if margins else
        (float("inf") if not motions else float("nan")),
        limits_margin_deg=float(limits_margin_deg),
        problems=tuple(problems),
        passes=tuple(motions),
        program=program.with_passes(new_passes),
        cycle_time_s=arc + air + dwell, arc_time_s=arc, air_time_s=air, dwell_time_s=dwell,
        max_joint_speed_ratio=max((m.max_joint_speed_ratio for m in motions), default=0.0),
        collision_free=not collisions,
        collisions_checked=check is not None,
        collisions=collisions,
        clearance=_clearance_json(samples, check, program.passes) if check else {},
        samples=len(samples),
        allowed_pairs=scene.allowed_pairs if scene else (),
        placement_advice=advice,
    )


def _choose(model: RobotModel, program: RobotProgram, weld_pass: WeldPass, previous: np.ndarray,
            every_rotation: np.ndarray, settings: dict, sampling: tuple[float, float]):
    """The candidates of a pass and the one it takes: (cand, r, b, problems between its points).
    The programmed orientation first; all rotations about tool Z when no branch of it is
    comfortable, or when the preferred fails between the points (then the next in preference,
    up to :data:`_BETWEEN_POINTS_TRIES`)."""
    limits_margin_deg = settings["limits_margin_deg"]
    cand = _candidates(model, program, weld_pass, np.array([0.0]), previous, settings)
    r, b = cand.best()
    if not cand.comfortable[r, b]:
        cand = _candidates(model, program, weld_pass, every_rotation, previous, settings)
        r, b = cand.best()
    between = _between_points(model, program, weld_pass, cand, r, b, limits_margin_deg, sampling)
    if between and len(cand.rotations_deg) == 1:      # try the other rotations about tool Z too
        cand = _candidates(model, program, weld_pass, every_rotation, previous, settings)
    if between:
        for r2, b2 in cand.ranking()[:_BETWEEN_POINTS_TRIES]:
            if not cand.valid[r2, b2]:
                break
            if not _between_points(model, program, weld_pass, cand, r2, b2, limits_margin_deg, sampling):
                r, b, between = r2, b2, []
                break
    return cand, r, b, between


def _air_move_ends(samples: MotionSamples, check: MotionCheck) -> set[tuple[int, str]]:
    """(pass index, "retract" or "approach") of the ends of every PTP air move in contact: the
    pass before it (its retract) and the pass after it (its approach); home is no pass."""
    ends = set()
    for i in {int(samples.move[j]) for j in check.contact_samples}:
        if samples.moves[i].kind != "PTP":
            continue
        if i > 0 and samples.moves[i - 1].kind == "LIN":
            ends.add((samples.moves[i - 1].pass_index, "retract"))
        if i + 1 < len(samples.moves) and samples.moves[i + 1].kind == "LIN":
            ends.add((samples.moves[i + 1].pass_index, "approach"))
    return ends


def _raised(weld_pass: WeldPass, ends: set[str], lift_mm: float) -> WeldPass:
    """``weld_pass`` with its approach and/or retract (``ends``) moved ``lift_mm`` further out,
    away from the weld point it leads to or leaves."""
    def out(pose: Frame, weld: Frame) -> Frame:
        away = pose.translation - weld.translation
        norm = float(np.linalg.norm(away))
        if norm == 0.0:
            return pose
        return Frame.from_rt(pose.rotation, pose.translation + away / norm * lift_mm)

    approach = out(weld_pass.approach, weld_pass.points[0]) if "approach" in ends else weld_pass.approach
    retract = out(weld_pass.retract, weld_pass.points[-1]) if "retract" in ends else weld_pass.retract
    return replace(weld_pass, approach=approach, retract=retract)


def _settled(model: RobotModel, program: RobotProgram, weld_pass: WeldPass, cand: _Candidates, r: int, b: int,
             between: list[str], limits_margin_deg: float) -> tuple["PassMotion", WeldPass]:
    """The :class:`PassMotion` of candidate (r, b) of a pass (``between``: its problems between
    the programmed points) and the pass as the program runs it: turned about tool Z by the
    candidate's rotation, with its configurations, when reachable; else as given."""
    axes = cand.axes_deg[r, b]
    solved = ~cand.missing[r, b]
    status = turn = None
    if solved.any():
        s, t = status_turn(model, axes[solved])
        status, turn = int(s[0]), int(t[0])
    reachable = bool(cand.valid[r, b]) and not between
    problems = tuple(between) if cand.valid[r, b] else tuple(
        _pass_problems(model, weld_pass, cand, r, b, status, limits_margin_deg, program.air_speed_mm_s))
    angle = float(cand.rotations_deg[r])
    motion = PassMotion(
        layer=weld_pass.layer, bead=weld_pass.bead, label=weld_pass.label, axes_deg=axes,
        reachable=reachable, status=status, turn=turn, tool_z_rotation_deg=angle,
        min_joint_margin_deg=float(cand.min_margin_deg[r, b]),
        min_abs_a5_deg=float(cand.min_abs_a5_deg[r, b]),
        max_joint_speed_ratio=float(cand.speed_ratio[r, b].max(initial=0.0)),
        problems=problems, branch=int(b) if solved.any() else None)
    if not reachable:                            # an unreachable pass is handed back as given
        return motion, replace(weld_pass, configurations=None)
    statuses, turns = status_turn(model, axes)
    return motion, _rotated_pass(weld_pass, angle, tuple(
        Configuration(int(s), int(t), tuple(float(v) for v in q)) for s, t, q in zip(statuses, turns, axes)))


def _clear_candidate(model: RobotModel, program: RobotProgram, weld_pass: WeldPass, cand: _Candidates,
                     taken: tuple[int, int], scene, limits_margin_deg: float,
                     sampling: tuple[float, float]) -> tuple[int, int] | None:
    """The first (r, b) in ``cand``'s preference order, other than ``taken``, that is valid, keeps
    within limits, speeds and reach between its points, and whose weld move (approach, weld,
    retract, densely sampled) touches nothing in ``scene``; None if there is none."""
    for r, b in cand.ranking()[:_COLLISION_TRIES]:
        if not cand.valid[r, b]:
            break
        if (r, b) == tuple(taken) or _between_points(model, program, weld_pass, cand, r, b, limits_margin_deg,
                                                     sampling):
            continue
        rotated = _rotated_pass(weld_pass, float(cand.rotations_deg[r]), None)
        axes, _, _ = lin_samples(model, program, rotated, b, cand.axes_deg[r, b], *sampling)
        if check_motion(scene, link_poses_many(model, axes)).collision_free:
            return r, b
    return None


def _between_points(model: RobotModel, program: RobotProgram, weld_pass: WeldPass, cand: _Candidates,
                    r: int, b: int, limits_margin_deg: float, sampling: tuple[float, float]) -> list[str]:
    """What goes wrong between the programmed poses of candidate (r, b) of a pass, found on its
    dense LIN samples: leaving the branch's reach, passing the wrist singularity (|A5| below
    1 deg, or A4 turning more than 45 deg within one sample step), the limit margin, the joint
    speeds. Empty for a candidate that is not valid at its poses (those problems come first)."""
    if not cand.valid[r, b]:
        return []
    rotated = _rotated_pass(weld_pass, float(cand.rotations_deg[r]), None)
    axes, place, step_time = lin_samples(model, program, rotated, b, cand.axes_deg[r, b], *sampling)
    kept = f"S 'B{int(status_turn(model, cand.axes_deg[r, b][0])[0]):03b}'"
    lines = []

    def add(first, last, what):
        lines.append(f"{place_words(weld_pass, place[first], place[last])}: {what} between the programmed points")

    for first, last in _runs(np.isnan(axes).any(axis=1)):
        add(first, last, f"leaves the reach of {kept}")
    with np.errstate(invalid="ignore"):
        flip = np.concatenate([[False], np.abs(np.diff(axes[:, 3])) > _WRIST_FLIP_DEG])
        singular = (np.abs(axes[:, 4]) < _SINGULAR_A5_DEG) | flip | np.roll(flip, -1)
        close = joint_margins_deg(model, axes) < limits_margin_deg
        speed = np.abs(np.diff(axes, axis=0)) / np.where(step_time[1:] > 0, step_time[1:], np.inf)[:, None]
    for first, last in _runs(singular):
        add(first, last, f"passes the wrist singularity (|A5| down to {np.nanmin(np.abs(axes[first:last + 1, 4])):.1f} deg)")
    ratio = np.nan_to_num(speed / model.max_joint_speed_deg_s, nan=0.0)
    for j in range(6):
        for first, last in _runs(close[:, j]):
            add(first, last, _limit_words(model, j, axes[first:last + 1, j], limits_margin_deg))
        for first, last in _runs(ratio[:, j] > 1.0):           # step k runs from sample k to k + 1
            add(first, last + 1, _speed_words(model, j, ratio[first:last + 1, j].max()))
    return lines


def _collision_runs(samples: MotionSamples, check: MotionCheck, passes) -> tuple[dict, ...]:
    """Contacts grouped into runs of consecutive samples of one move and one pair of bodies."""
    runs = []
    pairs = sorted(set(check.contact_bodies))
    for pair in pairs:
        hits = check.contact_samples[[b == pair for b in check.contact_bodies]]
        breaks = np.flatnonzero((np.diff(hits) > 1) | (np.diff(samples.move[hits]) != 0))
        for first, last in zip(np.r_[0, breaks + 1], np.r_[breaks, len(hits) - 1]):
            move = samples.moves[samples.move[hits[first]]]
            weld_pass = passes[move.pass_index] if move.kind == "LIN" else None
            runs.append({"where": samples.where(hits[first], hits[last], passes), "bodies": list(pair),
                         "layer": weld_pass.layer if weld_pass else None,
                         "bead": weld_pass.bead if weld_pass else None,
                         "samples": int(last - first + 1), "first_sample": int(hits[first])})
    runs.sort(key=lambda r: r["first_sample"])
    return tuple(runs)


def _clearance_json(samples: MotionSamples, check: MotionCheck, passes) -> dict:
    out = {}
    for group, c in check.clearance.items():
        out[group] = {"mm": float(c.distance_mm), "bodies": list(c.bodies) if c.sample >= 0 else [],
                      "where": samples.where(c.sample, c.sample, passes) if c.sample >= 0 else None}
    return out


def _check_inputs(program: RobotProgram, *positive_settings: float) -> None:
    if min(positive_settings) <= 0:
        raise RemanuError("simulation: comfort margin, wrist singularity limit, tool Z step and "
                          "sampling steps must be positive, got "
                          f"{', '.join(f'{v:g}' for v in positive_settings)}")
    if not program.air_speed_mm_s > 0:
        raise RemanuError(f"program {program.name!r}: air speed must be positive, "
                          f"got {program.air_speed_mm_s:g} mm/s")
    for p in program.passes:
        if not p.weld_speed_mm_s > 0:
            raise RemanuError(f"layer {p.layer} bead {p.bead}: weld speed must be positive, "
                              f"got {p.weld_speed_mm_s:g} mm/s")
        if not p.points:
            raise RemanuError(f"layer {p.layer} bead {p.bead}: a pass needs at least one weld point")


def _cycle_times(model: RobotModel, program: RobotProgram,
                 motions: list[PassMotion]) -> tuple[float, float, float]:
    """(arc, air, dwell) times in s; see :func:`simulate`."""
    passes = program.passes
    if not passes:
        return 0.0, 0.0, 0.0
    arc = sum(p.length_mm / p.weld_speed_mm_s for p in passes)
    home = np.asarray(program.home_axes_deg, float)

    def air_move(start_pose, end_pose, start_deg, end_deg):
        straight = (np.linalg.norm(end_pose.translation - start_pose.translation)
                    / program.air_speed_mm_s if start_pose is not None else 0.0)
        joints = _ptp_time_s(model, start_deg, end_deg)
        return max(straight, float(joints) if np.isfinite(joints) else 0.0)

    air = air_move(None, passes[0].approach, home, motions[0].axes_deg[0])
    for k, (p, m) in enumerate(zip(passes, motions)):
        air += air_move(p.approach, p.points[0], m.axes_deg[0], m.axes_deg[1])
        air += air_move(p.points[-1], p.retract, m.axes_deg[-2], m.axes_deg[-1])
        if k + 1 < len(passes):
            air += air_move(p.retract, passes[k + 1].approach, m.axes_deg[-1], motions[k + 1].axes_deg[0])
    air += air_move(None, passes[-1].retract, motions[-1].axes_deg[-1], home)
    io = program.weld_io
    dwell = (len(passes) * (io.arc_on_delay_s + io.arc_off_delay_s)
             + (len(passes) - 1) * program.interpass_dwell_s)
    return float(arc), float(air), float(dwell)
