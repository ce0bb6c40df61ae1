"""The engine's pipeline cut at the FreeCAD document's stage boundaries.

In: what one document object holds (its parameters, in engine units: mm, mm/s, deg, s) and the
:class:`Stage` of the object it links to. Out: a new :class:`Stage` with that stage's result
added. One function per document object, each the piece of :func:`engine.job.plan` for that
stage, so that a job built as objects gives the numbers ``plan`` gives (TestRemanu checks it), and
:func:`from_plan` turns a computed plan back into the stages, so a document can be written from a
plan without computing again.

Nothing here imports FreeCAD. These functions are meant to move into ``engine/job.py`` (with
``plan`` composed of them); until then they are kept to the exact calls ``plan`` makes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

from ..engine import beads as beads_mod
from ..engine import cloud as cloud_mod
from ..engine import defect as defect_mod
from ..engine import layers as layers_mod
from ..engine import nominal as nominal_mod
from ..engine import toolpath
from ..engine.errors import RemanuError
from ..engine.frames import Frame
from ..engine.job import DefectPlan, Inspection, JobSpec, Plan
from ..engine.process import Process, load_process
from ..engine.program import RobotProgram, WeldIO


@dataclass(frozen=True, eq=False)
class Stage:
    """What the pipeline knows after a stage: every field a later stage may need. ``spec``
    gathers the job description piece by piece (scan, nominal, threshold, process, robot, tool,
    base, name), so the final :class:`Plan` carries the same spec ``job.plan`` would."""

    spec: JobSpec
    scan: cloud_mod.Cloud | None = None
    points_read: int = 0
    nominal: nominal_mod.PlaneNominal | None = None
    deviation: defect_mod.DeviationMap | None = None
    inspection: Inspection | None = None
    process: Process | None = None
    sliced: tuple = ()               # ((Defect, [Layer]), ...) per defect, largest first
    defect_plans: tuple = ()         # (DefectPlan, ...)
    plan: Plan | None = None


def with_values(process: Process, **values) -> Process:
    """``process`` with the given fields replaced, leaving a field alone when the new value equals
    it to 1e-9 (a value that went through a FreeCAD unit conversion and back)."""
    changed = {k: v for k, v in values.items()
               if not (isinstance(v, float) and math.isclose(v, getattr(process, k), rel_tol=1e-9, abs_tol=1e-12))
               and v != getattr(process, k)}
    return replace(process, **changed) if changed else process


# --- scan -> nominal -> deviation -> defects (job.inspect, one call each) ---------------------------
def read_scan(path, units: str | None = None, nb_neighbors: int = 16, std_ratio: float = 3.0) -> Stage:
    raw = cloud_mod.read_cloud(path, units=units)
    cleaned = cloud_mod.remove_statistical_outliers(raw, nb_neighbors=nb_neighbors, std_ratio=std_ratio)
    return Stage(spec=JobSpec(scan=Path(path), units=units), scan=cleaned, points_read=len(raw))


def fit_nominal(stage: Stage, kind: str = "plane") -> Stage:
    nominal = nominal_mod.fit_nominal(stage.scan.points, kind, source=str(stage.spec.scan),
                                      normals=stage.scan.normals)
    return replace(stage, nominal=nominal, spec=replace(stage.spec, nominal=kind))


def map_deviation(stage: Stage, cell_mm: float) -> Stage:
    return replace(stage, deviation=defect_mod.deviation_map(stage.scan.points, stage.nominal, cell_mm=cell_mm))


def find_defects(stage: Stage, threshold_mm: float, min_area_mm2: float, rim_mm: float = 3.0) -> Stage:
    if threshold_mm <= 0:
        raise RemanuError(f"the defect threshold must be positive, got {threshold_mm}")
    defects = defect_mod.find_defects(stage.deviation, threshold_mm=threshold_mm,
                                      min_area_mm2=min_area_mm2, rim_mm=rim_mm)
    inspection = Inspection(source=str(stage.spec.scan), cloud=stage.scan, nominal=stage.nominal,
                            deviation=stage.deviation, defects=defects, points_read=stage.points_read)
    return replace(stage, inspection=inspection, spec=replace(stage.spec, threshold_mm=threshold_mm))


# --- layers -> beads -> prediction (job.plan's "layers_beads" and "prediction") ---------------------
def slice_layers(stage: Stage, preset: str, heights: str = "even", **process_values) -> Stage:
    """The layers of every defect with the process ``preset`` (a bundled name or a JSON file),
    ``process_values`` overriding its fields (layer_height_mm, overbuild_mm, ...)."""
    process = with_values(load_process(preset), **process_values)
    sliced, next_layer = [], 1
    for d in stage.inspection.defects:
        layers = layers_mod.slice_defect(stage.inspection.deviation, d, process.layer_height_mm,
                                         process.overbuild_mm, first_index=next_layer, heights=heights)
        next_layer += len(layers)
        sliced.append((d, layers))
    return replace(stage, process=process, sliced=tuple(sliced), spec=replace(stage.spec, process=str(preset)))


def plan_beads(stage: Stage, pattern: str = "zigzag", alternate: str = "reverse",
               angle_deg: float | None = None, **process_values) -> Stage:
    """Beads per defect and the predicted surface; ``process_values`` override process fields
    (centre_spacing_mm, overlap_ratio, travel_speed_m_min, ...)."""
    process = with_values(stage.process, **process_values)
    plans = []
    for d, layers in stage.sliced:
        beads = toolpath.plan_beads(layers, process, pattern=pattern, angle_deg=angle_deg, alternate=alternate)
        plans.append(DefectPlan(d, layers, beads,
                                beads_mod.predict_deposition(stage.inspection.deviation, d, beads, process)))
    return replace(stage, process=process, defect_plans=tuple(plans))


# --- robot program and simulation (job.plan's frames, program and "simulation") ---------------------
def plan_program(stage: Stage, robot: str = "kr5_arc", tool: Frame | None = None,
                 base: Frame | None = None, name: str = "REPAIR") -> Stage:
    from ..engine.robot.model import load_robot
    from ..engine.robot.simulate import simulate

    model = load_robot(robot)
    process, inspection, defect_plans = stage.process, stage.inspection, list(stage.defect_plans)
    # Frames: with a base (scanner -> robot base) the program's points are in scanner coordinates;
    # without one they are in the part frame, placed at the robot's work position.
    part_frame = inspection.nominal.part_frame
    if base is not None:
        program_base, part_to_program, placement = base, part_frame, "calibrated base frame (scanner to robot)"
    else:
        program_base, part_to_program = model.work_position, Frame.identity()
        placement = "assumed: part frame at the robot's work position (no --base given)"
    passes = [p for dp in defect_plans for p in toolpath.weld_passes(dp.beads, part_to_program, process)]
    program = RobotProgram(
        name=name, tool=tool or model.default_tool, base=program_base, passes=tuple(passes),
        home_axes_deg=tuple(float(a) for a in model.home_axes_deg),
        air_speed_mm_s=process.air_speed_mm_s, interpass_dwell_s=process.interpass_dwell_s,
        weld_io=WeldIO(arc_on_delay_s=process.arc_on_delay_s, arc_off_delay_s=process.arc_off_delay_s),
        comment=f"Remanu repair of {Path(stage.spec.scan).name}, process {process.name}")
    problems, simulation = [], None
    if passes:
        simulation = simulate(model, program)
        program = simulation.program
        problems += list(simulation.problems)
        if not simulation.reachable and not simulation.problems:
            problems.append("the robot cannot reach the path")
    for dp in defect_plans:
        if dp.prediction.underfill_area_mm2 > 0:
            problems.append(f"defect {dp.defect.id}: predicted underfill {dp.prediction.underfill_area_mm2:.1f} mm2 "
                            f"(surface {-dp.prediction.min_overbuild_mm:.2f} mm below nominal)")
    spec = replace(stage.spec, robot=robot, tool=tool, base=base, name=name)
    the_plan = Plan(spec=spec, inspection=inspection, process=process, defect_plans=defect_plans,
                    program=program, simulation=simulation, placement=placement, problems=problems,
                    timings={})
    return replace(stage, plan=the_plan, spec=spec)


# --- post -------------------------------------------------------------------------------------------
def post_plan(stage: Stage, name: str, out, tool_number: int = 1, base_number: int = 1,
              **weld_io_values) -> Plan:
    """The plan as the post writes it: program name, tool and base numbers, weld I/O
    (``WeldIO`` fields) and output folder applied."""
    plan = stage.plan
    io = plan.program.weld_io
    changed_io = {k: v for k, v in weld_io_values.items() if getattr(io, k) != v}
    program = replace(plan.program, name=name, tool_number=tool_number, base_number=base_number,
                      weld_io=replace(io, **changed_io) if changed_io else io)
    return replace(plan, program=program, spec=replace(plan.spec, name=name, out=Path(out)))


def render_post(plan: Plan) -> dict[str, str]:
    """The KRL files of a plan that may be run ({} when it is not safe or has no pass)."""
    from ..engine.post import krl

    if not (plan.safe and plan.program.passes):
        return {}
    return krl.render_files(plan.program)


# --- a computed plan as stages ------------------------------------------------------------------------
def from_plan(plan: Plan) -> dict[str, Stage]:
    """The :class:`Stage` after each document stage of a plan computed by ``job.plan``: keys
    "scan", "nominal", "deviation", "defects", "layers", "beads", "simulation"."""
    ins = plan.inspection
    spec = plan.spec
    scan = Stage(spec=JobSpec(scan=Path(spec.scan), units=spec.units), scan=ins.cloud, points_read=ins.points_read)
    nominal = replace(scan, nominal=ins.nominal, spec=replace(scan.spec, nominal=spec.nominal))
    deviation = replace(nominal, deviation=ins.deviation)
    threshold = plan.process.defect_threshold_mm if spec.threshold_mm is None else spec.threshold_mm
    defects = replace(deviation, inspection=ins, spec=replace(deviation.spec, threshold_mm=threshold))
    layers = replace(defects, process=plan.process, spec=replace(defects.spec, process=spec.process),
                     sliced=tuple((dp.defect, dp.layers) for dp in plan.defect_plans))
    beads = replace(layers, defect_plans=tuple(plan.defect_plans))
    simulation = replace(beads, plan=plan, spec=plan.spec)
    return {"scan": scan, "nominal": nominal, "deviation": deviation, "defects": defects,
            "layers": layers, "beads": beads, "simulation": simulation}
