"""The ``remanu`` command line: a thin face over the engine (INTERFACE.md fixes its names).

Exit status: 0 done; 2 bad input or usage (one line on stderr, nothing written); 3 the plan was
computed but is not safe to run (summary.json written with the reasons, no controller file);
1 an internal failure (one line on stderr naming the stage and the input); 130 interrupted.

No input of any kind ends in a Python traceback: every failure goes through the one path in
:func:`main`, which prints ``remanu: <what and where>`` as a single line. ``--debug`` (before or
after the command) prints the full traceback instead, and lets library warnings through.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
import traceback
from pathlib import Path

from .cad.brep import read_face
from .engine.errors import InternalError, RemanuError, library_notices, stage_error
from .gui.document import write_repair_document

# This face hands the engine what it does not do itself: the B-rep kernel of this process (a CAD
# face nominal) and the FreeCAD document writer (repair.FCStd and defects.step; nothing when
# FreeCAD is not installed). Importing either imports no FreeCAD.


def _print_json(obj) -> None:
    json.dump(obj, sys.stdout, indent=2)
    sys.stdout.write("\n")


# --- pipeline ------------------------------------------------------------------------------------
def _cmd_demo(args) -> int:
    from .engine import job

    return job.run_demo(Path(args.out), report=print, document_writer=write_repair_document).exit_status


def _cmd_run(args) -> int:
    from .engine import job

    spec = job.JobSpec.from_toml(Path(args.job))
    if args.out:
        spec = spec.with_out(Path(args.out))
    return job.run_job(spec, report=print, document_writer=write_repair_document, brep_reader=read_face).exit_status


def _cmd_batch(args) -> int:
    from .engine import batch

    outcome = batch.run_batch(args.jobs, out=Path(args.out), scheduler=args.scheduler, workers=args.workers,
                              debug=getattr(args, "debug", False), report=print,
                              document_writer=write_repair_document, brep_reader=read_face)
    for result in outcome.results:
        if result.trace:
            print(result.trace, end="", file=sys.stderr)
    return outcome.exit_status


def _cmd_inspect(args) -> int:
    from .engine import job

    spec = job.JobSpec.from_options(scan=Path(args.scan), nominal=args.nominal,
                                    threshold_mm=args.threshold, units=args.units, crop=args.crop,
                                    segment=args.segment)
    inspection = job.inspect(spec, brep_reader=read_face)
    if inspection.fit.warning:
        print(f"remanu: warning: {spec.scan}: {inspection.fit.warning}", file=sys.stderr)
    if args.json:
        _print_json(inspection.to_json())
    else:
        for line in inspection.summary_lines():
            print(line)
    return 0


def _cmd_plan(args) -> int:
    from .engine import job

    spec = job.JobSpec.from_options(
        scan=Path(args.scan), nominal=args.nominal, threshold_mm=args.threshold, units=args.units,
        process=args.process, robot=args.robot, tool=args.tool, base=args.base,
        calibration=args.calibration, out=Path(args.out), name=args.name,
        part_thickness_mm=args.part_thickness, marker_diameter_mm=args.marker_diameter,
        pattern=args.pattern, alternate=args.alternate, raster_angle_deg=args.raster_angle,
        flatness_target_mm=args.flatness_target, crop=args.crop, segment=args.segment)
    return job.run_job(spec, report=print, document_writer=write_repair_document, brep_reader=read_face).exit_status


def _cmd_replan(args) -> int:
    from .engine import replan

    return replan.run_replan(
        Path(args.jobdir), Path(args.scan), out=None if args.out is None else Path(args.out), report=print,
        document_writer=write_repair_document, document_beside=True, process=args.process, robot=args.robot,
        marker_diameter_mm=args.marker_diameter, part_thickness_mm=args.part_thickness, tuning=args.tuning,
        **({} if args.flatness_target is None else {"flatness_target_mm": args.flatness_target})).exit_status


def _cmd_machine(args) -> int:
    from .cad.freecad_env import cam_available, run_in_freecadcmd

    if not cam_available():                  # FreeCAD's CAM modules need FreeCAD's own start-up
        options = (("scan", args.scan), ("allowance", args.allowance), ("tool-diameter", args.tool_diameter),
                   ("post", args.post), ("marker-diameter", args.marker_diameter), ("out", args.out))
        argv = ["machine", str(args.jobdir)] + [w for k, v in options if v is not None for w in (f"--{k}", str(v))]
        return run_in_freecadcmd(argv + (["--debug"] if getattr(args, "debug", False) else []))
    from .engine import machining
    from .gui.machining import write_machining

    return machining.run_machining(
        Path(args.jobdir), write_machining, scan=None if args.scan is None else Path(args.scan),
        out=None if args.out is None else Path(args.out), allowance_mm=args.allowance,
        tool_diameter_mm=args.tool_diameter, post=args.post, marker_diameter_mm=args.marker_diameter,
        report=print).exit_status


# --- calibration ---------------------------------------------------------------------------------
def _cmd_calibrate_tcp(args) -> int:
    from .engine import calibration
    from .engine.frames import parse_kuka_frame

    poses = calibration.read_poses_csv(Path(args.poses))
    plane_pose = parse_kuka_frame(args.plane_pose, "--plane-pose") if args.plane_pose else None
    normal = _parse_vector(args.plane_normal, "--plane-normal") if args.plane_normal else None
    result = calibration.calibrate_tcp(poses, plane_pose=plane_pose, plane_normal=normal)
    return _calibrated(args, result, "tcp", tool_number=args.tool_number)


def _cmd_calibrate_frame(args) -> int:
    from .engine import calibration

    scanner = calibration.read_markers_csv(Path(args.scanner))
    robot = calibration.read_markers_csv(Path(args.robot))
    target = _parse_vector(args.target, "--target") if args.target else None
    result = calibration.calibrate_frame(scanner, robot, target=target)
    return _calibrated(args, result, "frame", base_number=args.base_number)


def _calibrated(args, result, kind: str, **summary_options) -> int:
    """A calibration ``result`` (``kind`` "tcp" or "frame") into the ``--record`` file if asked,
    then printed as JSON (``--json``) or as its summary lines."""
    from .engine import calibration

    if args.record:
        calibration.write_calibration_record(Path(args.record), **{kind: result})
    if args.json:
        _print_json(result.to_json())
    else:
        for line in result.summary_lines(**summary_options):
            print(line)
    return 0


def _cmd_markers(args) -> int:
    from .engine import calibration
    from .engine.segment import parse_crop

    markers = calibration.find_markers_in_file(Path(args.scan), diameter_mm=args.diameter, units=args.units,
                                               crop=None if args.crop is None else parse_crop(args.crop, "--crop"))
    if args.json:
        _print_json(calibration.markers_to_json(markers))
    else:
        for line in calibration.markers_summary_lines(markers):
            print(line)
    return 0


# --- controller files ----------------------------------------------------------------------------
def _cmd_krl_check(args) -> int:
    from .engine.post import krl_check

    report = krl_check.check_path(Path(args.path))      # RemanuError for a PATH that is no KRL
    if args.json:
        _print_json(report.as_json())
    else:
        for line in report.lines():
            print(line)
    return 0 if report.ok else 2


def _parse_vector(text: str, what: str):
    try:
        v = [float(p) for p in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 3:
        raise RemanuError(f"{what}: expected X,Y,Z (three numbers), got {text!r}")
    return v


class _Parser(argparse.ArgumentParser):
    """The parser of ``remanu`` and of each of its commands: ``--debug`` on every one of them; a
    usage error as one line (exit 2); and ``inputs``, the dests of the command's positional
    arguments and required text options (its input files), which failures are reported on."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                          help="on failure, print the Python traceback (and let warnings through)")
        self.add_argument("--quiet", action="store_true", default=argparse.SUPPRESS,
                          help="no progress on stderr (shown only when stderr is a terminal)")

    def add_argument(self, *names, **options):
        action = super().add_argument(*names, **options)
        if not action.option_strings or (action.required and action.type is None):
            self.set_defaults(inputs=(*(self.get_default("inputs") or ()), action.dest))
        return action

    def error(self, message):
        command = self.prog.removeprefix("remanu").strip()
        self.exit(2, f"remanu: {command + ': ' if command else ''}{message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="remanu", description="Robotic weld repair: scan, defects, "
                "layers, beads, robot simulation and KUKA KRL.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    def scan_options(sp):
        sp.add_argument("--nominal", default="auto", metavar="KIND",
                        help="nominal surface: auto (default: the simplest that fits), plane, cylinder, sphere, "
                             "cone, freeform, a CAD face part.step#Face6 or a mesh good.stl")
        sp.add_argument("--threshold", type=float, default=None, metavar="MM",
                        help="deviation below the nominal that counts as a defect (default from the process)")
        sp.add_argument("--units", choices=["mm", "m", "in"], default=None,
                        help="units of the scan file (default: mm, or detected from its extent)")
        crop_option(sp)
        sp.add_argument("--segment", choices=["auto", "none"], default="auto",
                        help="auto (default): leave out the table or fixture plate under the part, clamps, "
                             "tooling balls and stray returns; none: keep every point")

    def crop_option(sp):
        sp.add_argument("--crop", default=None, metavar="X0,Y0,Z0,X1,Y1,Z1",
                        help="keep only the points inside this box (scan coordinates, mm, after unit conversion; "
                             "write --crop=-100,... when it starts with a minus)")

    sp = sub.add_parser("demo", help="the paper's plate with two grooves, planned end to end")
    sp.add_argument("--out", default="remanu-demo", metavar="DIR")
    sp.set_defaults(func=_cmd_demo)

    sp = sub.add_parser("run", help="the whole pipeline from a job file")
    sp.add_argument("job", metavar="JOB.toml")
    sp.add_argument("--out", default=None, metavar="DIR")
    sp.set_defaults(func=_cmd_run)

    sp = sub.add_parser("batch", help="many job files, each as `run`, on a Dask cluster (default: this machine)")
    sp.add_argument("jobs", nargs="+", metavar="JOB.toml")
    sp.add_argument("--scheduler", default="local", metavar="local|ADDRESS",
                    help="local (default): worker processes on this machine; ADDRESS: a running `dask scheduler`, "
                         "e.g. tcp://host:8786 (its workers must see the job files, scans and DIR at the same paths)")
    sp.add_argument("--workers", type=int, default=None, metavar="N",
                    help="worker processes of the local cluster, one job at a time each (default: one per core, "
                         "at most one per job)")
    sp.add_argument("--out", default="remanu-batch", metavar="DIR",
                    help="DIR/<job file stem> for each job, and DIR/index.json (default ./remanu-batch)")
    sp.set_defaults(func=_cmd_batch)

    sp = sub.add_parser("inspect", help="nominal fit and defects of one scan")
    sp.add_argument("scan", metavar="SCAN")
    scan_options(sp)
    sp.add_argument("--json", action="store_true", help="print JSON (INTERFACE.md)")
    sp.set_defaults(func=_cmd_inspect)

    sp = sub.add_parser("plan", help="defects -> layers -> beads -> simulation -> controller files")
    sp.add_argument("scan", metavar="SCAN")
    scan_options(sp)
    sp.add_argument("--process", default="paw-a3", metavar="PRESET|FILE")
    sp.add_argument("--robot", default="kr5_arc", metavar="MODEL|FILE")
    sp.add_argument("--tool", default=None, metavar="X,Y,Z,A,B,C", help="TCP in the flange frame")
    sp.add_argument("--base", default=None, metavar="X,Y,Z,A,B,C",
                    help="scan frame in robot base coordinates (KUKA BASE); default: the part is "
                         "assumed at the robot's standard work position")
    sp.add_argument("--calibration", default=None, metavar="FILE",
                    help="calibration record (JSON) with tool and/or base")
    sp.add_argument("--name", default="REPAIR", help="program name (KRL DEF name)")
    sp.add_argument("--marker-diameter", type=float, default=None, metavar="MM",
                    help="tooling balls of this diameter in the scan are found and left out of the part")
    sp.add_argument("--part-thickness", type=float, default=20.0, metavar="MM",
                    help="thickness of a flat part under its scanned face, for the collision check (default 20)")
    # Checked by JobSpec against toolpath.PATTERNS / ALTERNATIONS (one line, exit 2), not by argparse
    # (usage and a second line); the help names them without importing the planner (a test keeps them equal).
    sp.add_argument("--pattern", default="zigzag", metavar="PATTERN",
                    help="passes in a layer: zigzag (default; a shallow, roundish defect one layer of rings can "
                         "fill also gets level rings when they predict flatter), one_way, contour (rings along the "
                         "walls) or contour_raster (one ring, then raster passes inside it)")
    sp.add_argument("--alternate", default="reverse", metavar="HOW",
                    help="from one layer to the next: reverse (default: start from the other side), cross "
                         "(also turn 90 deg), offset (other side, shifted half a spacing) or none")
    sp.add_argument("--raster-angle", default=None, metavar="DEG",
                    help="direction of the raster passes from the part's u axis (default: the defect's long axis)")
    sp.add_argument("--flatness-target", default=None, metavar="MM",
                    help="tune each defect: the layer count and travel speed (within the process's window) "
                         "that give no underfill and this predicted flatness with the least metal")
    sp.add_argument("--out", default="remanu-out", metavar="DIR")
    sp.set_defaults(func=_cmd_plan)

    sp = sub.add_parser("replan", help="closed loop: an as-built scan after some layers -> the bead measured, "
                                       "the rest re-planned")
    sp.add_argument("jobdir", metavar="JOBDIR", help="the folder `plan`, `run` or `demo` wrote")
    sp.add_argument("--scan", required=True, metavar="AS_BUILT", help="the part scanned after some layers")
    sp.add_argument("--process", default=None, metavar="PRESET|FILE", help="default: the job's")
    sp.add_argument("--robot", default="kr5_arc", metavar="MODEL|FILE")
    sp.add_argument("--marker-diameter", type=float, default=None, metavar="MM",
                    help="tooling balls of this diameter: found in the as-built scan and, when the job lists "
                         "the first scan's, registered on (default: the diameter the job's summary lists)")
    sp.add_argument("--part-thickness", type=float, default=None, metavar="MM", help="default: the job's")
    sp.add_argument("--flatness-target", type=float, default=None, metavar="MM",
                    help="tune the rest's layers and speed to this predicted flatness (default 0.3; the speed "
                         "within the process's window, else 25 %% either way of its speed)")
    sp.add_argument("--tuning", choices=["seeded", "full"], default="seeded",
                    help="the settings the rest is tuned over: seeded (default: the layer counts at the fast end "
                         "of the speed window, from one fewer than the window's, until one more layer is expected "
                         "no flatter) or the full window")
    sp.add_argument("--out", default=None, metavar="DIR", help="default JOBDIR/replan-1, -2, ...")
    sp.set_defaults(func=_cmd_replan)

    sp = sub.add_parser("machine", help="finish milling of the deposit back to the nominal: a FreeCAD CAM Job "
                                        "and its G-code (runs in freecadcmd)")
    sp.add_argument("jobdir", metavar="JOBDIR", help="the folder `plan`, `run`, `demo` or `replan` wrote")
    sp.add_argument("--scan", default=None, metavar="AS_BUILT",
                    help="the welded part scanned: its measured surface is the stock (default: the predicted deposit)")
    sp.add_argument("--allowance", type=float, default=0.0, metavar="MM",
                    help="finish this far above the nominal (default 0)")
    sp.add_argument("--tool-diameter", type=float, default=None, metavar="MM",
                    help="the end mill's diameter (default: the machining preset's)")
    sp.add_argument("--post", default="linuxcnc", metavar="NAME", help="FreeCAD CAM's post (default linuxcnc)")
    sp.add_argument("--marker-diameter", type=float, default=None, metavar="MM",
                    help="tooling balls of this diameter in the as-built scan (with --scan)")
    sp.add_argument("--out", default=None, metavar="DIR", help="default JOBDIR/machining")
    sp.set_defaults(func=_cmd_machine)

    cal = sub.add_parser("calibrate", help="cell calibration: torch TCP and scanner-to-robot frame")
    calsub = cal.add_subparsers(dest="what", metavar="WHAT")
    calsub.required = True
    sp = calsub.add_parser("tcp", help="torch TCP from >= 3 flange poses touching one fixed tip")
    sp.add_argument("poses", metavar="POSES.csv")
    sp.add_argument("--plane-pose", default=None, metavar="X,Y,Z,A,B,C",
                    help="flange pose with the torch perpendicular to the reference plane")
    sp.add_argument("--plane-normal", default=None, metavar="NX,NY,NZ",
                    help="reference plane normal in base coordinates (default 0,0,1)")
    sp.add_argument("--tool-number", type=int, default=1, metavar="N")
    sp.add_argument("--record", default=None, metavar="CELL.json",
                    help="write (or update) the calibration record that plan/run take with --calibration")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=_cmd_calibrate_tcp)
    sp = calsub.add_parser("frame", help="scanner-to-robot-base transform from shared markers")
    sp.add_argument("--scanner", required=True, metavar="S.csv")
    sp.add_argument("--robot", required=True, metavar="R.csv")
    sp.add_argument("--target", default=None, metavar="X,Y,Z",
                    help="point (scanner frame) where the expected error is reported, e.g. the defect")
    sp.add_argument("--base-number", type=int, default=1, metavar="N")
    sp.add_argument("--record", default=None, metavar="CELL.json",
                    help="write (or update) the calibration record that plan/run take with --calibration")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=_cmd_calibrate_frame)

    sp = sub.add_parser("markers", help="centres of spherical / reference markers in a scan")
    sp.add_argument("scan", metavar="SCAN")
    sp.add_argument("--diameter", type=float, required=True, metavar="MM")
    sp.add_argument("--units", choices=["mm", "m", "in"], default=None)
    crop_option(sp)
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=_cmd_markers)

    krl = sub.add_parser("krl", help="KUKA KRL tools")
    krlsub = krl.add_subparsers(dest="what", metavar="WHAT")
    krlsub.required = True
    sp = krlsub.add_parser("check", help="validate KRL: a .src with its .dat beside it, or a controller backup folder")
    sp.add_argument("path", metavar="PATH", help="a .src/.sub/.dat file or a folder (every module under it)")
    sp.add_argument("--json", action="store_true", help="print the verdicts as JSON")
    sp.set_defaults(func=_cmd_krl_check)
    return p


class _StageView:
    """Per-stage progress on a terminal (rich): a spinner naming the running stage while it
    runs, then a line with its time (stages under 0.1 s are not listed). The command's own
    output on stdout is left as it is (printed between stages)."""

    def __init__(self):
        from rich.console import Console

        self.console = Console(stderr=True, highlight=False)
        self.live = None

    def started(self, stage: str) -> None:
        from rich.live import Live
        from rich.spinner import Spinner

        from .engine.progress import describe

        self.stop()
        self.live = Live(Spinner("dots", f"{describe(stage)}..."), console=self.console, transient=True,
                         redirect_stdout=False, redirect_stderr=False)
        self.live.start()

    def finished(self, stage: str, seconds: float) -> None:
        from .engine.progress import describe

        self.stop()
        if seconds >= 0.1:
            self.console.print(f"[dim]  {describe(stage)}: {seconds:.1f} s[/dim]")

    def stop(self) -> None:
        if self.live is not None:
            self.live.stop()
            self.live = None


@contextlib.contextmanager
def _progress_on_terminal(shown: bool):
    """The engine's stages shown on stderr while the block runs, when ``shown``."""
    from .engine import progress

    view = _StageView() if shown else None
    with progress.shown_by(view):
        yield view


def main(argv=None) -> int:
    """Run ``remanu`` with ``argv`` (default: the process's) and return its exit status."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0), or a usage error already printed as one line (2)
        return int(exc.code or 0)
    debug = getattr(args, "debug", False)
    if args.func in (_cmd_demo, _cmd_run, _cmd_plan, _cmd_replan):
        from .engine.job import allow_helper_process

        allow_helper_process()          # this module is the main one: safe to import again in a helper
    shown = not getattr(args, "quiet", False) and sys.stderr.isatty()
    try:
        with library_notices(shown=debug), _progress_on_terminal(shown) as view:
            try:
                return int(args.func(args) or 0)
            finally:
                if view is not None:
                    view.stop()
    except KeyboardInterrupt:
        print("remanu: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        failure = stage_error(_command(args), exc, _inputs(args))
        if debug:
            traceback.print_exception(failure, file=sys.stderr)
        else:
            hint = " (run with --debug for the traceback)" if isinstance(failure, InternalError) else ""
            print(f"remanu: {failure}{hint}", file=sys.stderr)
        return failure.exit_status


def _command(args) -> str:
    """The command as typed: "inspect", "calibrate tcp", ... (the stage of a failure outside the
    pipeline's own stages)."""
    return " ".join(str(c) for c in (args.command, getattr(args, "what", None)) if c)


def _inputs(args) -> str:
    """The files the command was given, as text ("" for the demo)."""
    values = [getattr(args, dest) for dest in getattr(args, "inputs", ())]
    flat = [v for value in values for v in (value if isinstance(value, (list, tuple)) else [value])]
    return " and ".join(str(v) for v in flat if v is not None)


if __name__ == "__main__":
    sys.exit(main())
