"""The engine's pipeline cut at the FreeCAD document's stage boundaries.

In: what one document object holds (its parameters, in engine units: mm, mm/s, deg, s) and the
:class:`Stage` of the object it links to. Out: a new :class:`Stage` with that stage's result
added. One function per document object, each the piece of :func:`engine.job.plan` for that
stage, so that a job built as objects gives the numbers ``plan`` gives (TestRemanu checks it), and
:func:`from_plan` turns a computed plan back into the stages, so a document can be written from a
plan without computing again.

Nothing here imports FreeCAD. Every stage calls the engine's own pieces of ``job.plan``
(``read_part``, ``fit_part_nominal``, ``map_part``, ``findings``, ``slice_defects``,
``plan_defect_beads``, ``robot_program``), and
:func:`robot_motion` the robot simulation's own motion sampling, for the robot shown in the document.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..engine import cloud as cloud_mod
from ..engine import defect as defect_mod
from ..engine import nominal as nominal_mod
from ..engine.frames import Frame
from ..engine.job import (Inspection, JobSpec, Plan, check_nominal_explains, findings, fit_part_nominal, map_part,
                          plan_defect_beads, program_frames, read_part, slice_defects)
from ..engine.process import Process, load_process
from .brep import read_face

if TYPE_CHECKING:   # the robot stage is imported when a plan reaches it (it loads the collision library)
    from ..engine.robot.model import RobotModel
    from ..engine.robot.motion import MotionSamples


@dataclass(frozen=True, eq=False)
class Stage:
    """What the pipeline knows after a stage: every field a later stage may need. ``spec``
    gathers the job description piece by piece (scan, nominal, threshold, process, robot, tool,
    base, name), so the final :class:`Plan` carries the same spec ``job.plan`` would."""

    spec: JobSpec
    scan: cloud_mod.Cloud | None = None
    points_read: int = 0
    markers: tuple = ()              # tooling balls found in the scan (their points left out)
    segmentation: object = None      # what was left out of the scan (crop box, table, clamps) and why
    nominal: nominal_mod.PlaneNominal | None = None
    material: object = None          # which side of the nominal is the material, and why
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
def read_scan(path, units: str | None = None, nb_neighbors: int = 16, std_ratio: float = 3.0,
              marker_diameter_mm: float | None = None, crop=None, segment: str = "auto",
              by_model: bool = False) -> Stage:
    """The scan read, the part separated and cleaned (:func:`job.read_part`; ``crop``: the
    (lower, upper) corners of a box, scan frame, mm, or None)."""
    from ..engine import segment as segment_mod

    crop = None if crop is None else segment_mod.parse_crop(crop, "crop box")
    cleaned, points_read, markers, segmentation = read_part(
        path, units=units, marker_diameter_mm=marker_diameter_mm, crop=crop,
        segment=segment_mod.check_mode(segment), by_model=by_model, nb_neighbors=nb_neighbors, std_ratio=std_ratio)
    return Stage(spec=JobSpec(scan=Path(path), units=units, marker_diameter_mm=marker_diameter_mm or None,
                              crop=crop, segment=segment),
                 scan=cleaned, points_read=points_read, markers=tuple(markers), segmentation=segmentation)


def fit_nominal(stage: Stage, kind: str = "plane") -> Stage:
    """The nominal ``kind`` (an analytic kind, or a CAD face / mesh file) fitted or registered to
    the scan (:func:`job.fit_part_nominal`; a CAD face read by this process's kernel, :mod:`.brep`)."""
    nominal, material, scan, segmentation = fit_part_nominal(stage.scan, kind, stage.segmentation,
                                                             segment=stage.spec.segment, source=str(stage.spec.scan),
                                                             brep_reader=read_face)
    return replace(stage, scan=scan, segmentation=segmentation, nominal=nominal, material=material,
                   spec=replace(stage.spec, nominal=kind))


def map_deviation(stage: Stage, cell_mm: float) -> Stage:
    return replace(stage, deviation=map_part(stage.nominal, stage.scan, cell_mm))


def find_defects(stage: Stage, threshold_mm: float, min_area_mm2: float, rim_mm: float = 3.0) -> Stage:
    defects, overbuild, fit = findings(stage.deviation, stage.nominal, stage.scan, threshold_mm, min_area_mm2, rim_mm)
    inspection = Inspection(source=str(stage.spec.scan), cloud=stage.scan, nominal=stage.nominal,
                            deviation=stage.deviation, defects=defects, points_read=stage.points_read,
                            markers=list(stage.markers), overbuild=overbuild, fit=fit, material=stage.material,
                            segmentation=stage.segmentation)
    return replace(stage, inspection=inspection, spec=replace(stage.spec, threshold_mm=threshold_mm))


def reconstruct_surface(stage: Stage, voxel_mm: float | None = None, depth: int = 8):
    """The cleaned scan as a surface mesh (trimesh, scanner frame, mm), as ``job.plan`` makes it
    (:func:`job.reconstruct_surface`: from the scan, the nominal and the map's cell only, so the
    stage after the deviation map is enough; the defects found do not change it)."""
    from ..engine.job import reconstruct_surface as reconstruct

    return reconstruct(stage.scan, stage.nominal, stage.deviation.cell_mm, voxel_mm=voxel_mm or None, depth=depth)


@dataclass(frozen=True)
class _Above:
    """A nominal seen from its other side (w -> -w): material above it reads as missing below."""

    nominal: object

    def from_surface(self, uvw: np.ndarray) -> np.ndarray:
        uvw = np.array(uvw, float)
        uvw[..., 2] *= -1.0
        return self.nominal.from_surface(uvw)


def overbuild_solid(inspection: Inspection, region) -> defect_mod.SolidGrid:
    """The material of an overbuild region (``Inspection.overbuild``: above the nominal) as the
    grid of its solid (:class:`defect.SolidGrid`, scanner frame, mm; ``.mesh()`` the closed
    triangle mesh): the nominal below, the scanned surface on top, made as a defect's is on the
    map turned over."""
    dmap = inspection.map_of(region)
    return defect_mod.solid_grid(replace(dmap, nominal=_Above(dmap.nominal)), region)


# --- layers -> beads -> prediction (job.plan's "layers_beads" and "prediction") ---------------------
def slice_layers(stage: Stage, preset: str, heights: str = "even", **process_values) -> Stage:
    """The layers of every defect with the process ``preset`` (a bundled name or a JSON file),
    ``process_values`` overriding its fields (layer_height_mm, overbuild_mm, ...)."""
    check_nominal_explains(stage.inspection, str(stage.spec.scan))
    process = with_values(load_process(preset), **process_values)
    sliced = slice_defects(stage.inspection, process, heights=heights)
    return replace(stage, process=process, sliced=tuple(sliced), spec=replace(stage.spec, process=str(preset)))


def plan_beads(stage: Stage, pattern: str = "zigzag", alternate: str = "reverse",
               angle_deg: float | None = None, **process_values) -> Stage:
    """Beads per defect and the predicted surface; ``process_values`` override process fields
    (centre_spacing_mm, overlap_ratio, travel_speed_m_min, ...)."""
    process = with_values(stage.process, **process_values)
    plans = plan_defect_beads(stage.inspection, list(stage.sliced), process, pattern=pattern,
                              alternate=alternate, angle_deg=angle_deg)
    return replace(stage, process=process, defect_plans=tuple(plans))


# --- robot program and simulation (job.plan's "robot") -----------------------------------------------
def plan_program(stage: Stage, robot: str = "kr5_arc", tool: Frame | None = None,
                 base: Frame | None = None, name: str = "REPAIR") -> Stage:
    from ..engine.job import robot_program
    from ..engine.robot.model import load_robot

    program, placement, simulation, problems = robot_program(
        stage.inspection, list(stage.defect_plans), stage.process, load_robot(robot), tool=tool, base=base,
        name=name, source=Path(stage.spec.scan).name)
    spec = replace(stage.spec, robot=robot, tool=tool, base=base, name=name)
    the_plan = Plan(spec=spec, inspection=stage.inspection, process=stage.process,
                    defect_plans=list(stage.defect_plans), program=program, simulation=simulation,
                    placement=placement, problems=problems, timings={})
    return replace(stage, plan=the_plan, spec=spec)


# --- the robot along the simulated motion ------------------------------------------------------------
def scanner_to_base(plan: Plan) -> Frame:
    """The map from scanner (document) coordinates to robot base coordinates that the plan's
    program uses: the calibrated base frame when the job has one, else the part's work frame
    placed at the robot's work position (the two cases of ``job.robot_program``)."""
    from ..engine.robot.model import load_robot

    program_base, scan_to_program, _ = program_frames(plan.inspection, load_robot(plan.spec.robot), plan.spec.base)
    return program_base @ scan_to_program


@dataclass(frozen=True, eq=False)
class RobotMotion:
    """The robot of a simulated plan, sample by sample: ``axes_deg`` (N, 6) are the motion the
    simulation checked (PTP from home, each pass's LIN moves, PTP between passes and home again);
    a plan without a simulated pass is the robot at home (N = 1). ``scanner_to_base`` places the
    robot in the document; ``tool`` is the TCP in flange coordinates."""

    model: RobotModel
    scanner_to_base: Frame
    tool: Frame
    axes_deg: np.ndarray
    samples: MotionSamples | None = None      # None: at home
    passes: tuple = ()

    def __len__(self) -> int:
        return len(self.axes_deg)

    def where(self, step: int) -> str:
        """What the robot does at sample ``step``: "layer 1 bead 2 points 3-4", "PTP from home to ..."."""
        if self.samples is None:
            return "home"
        return self.samples.where(step, step, self.passes)

    def link_poses(self, step: int) -> np.ndarray:
        """(L, 4, 4) pose of every link (``model.link_names``, base first, flange last) in robot
        base coordinates (mm) at sample ``step``."""
        from ..engine.robot.kinematics import link_poses_many

        return link_poses_many(self.model, self.axes_deg[step])


def robot_motion(stage: Stage) -> RobotMotion:
    """The robot motion of a simulated stage, sampled as the simulation sampled it (its passes'
    branches and joint trajectories, the simulation's default steps)."""
    from ..engine.robot.model import load_robot
    from ..engine.robot.motion import sample_motion

    plan = stage.plan
    model = load_robot(plan.spec.robot)
    sim = plan.simulation
    program = sim.program if sim is not None else plan.program
    home = np.asarray(program.home_axes_deg, float)[None]
    samples = None
    if sim is not None:
        samples = sample_motion(model, program, [m.branch if m.reachable else None for m in sim.passes],
                                [m.axes_deg for m in sim.passes])
    if samples is None or not len(samples):
        return RobotMotion(model, scanner_to_base(plan), program.tool, home)
    return RobotMotion(model, scanner_to_base(plan), program.tool, samples.axes_deg, samples, program.passes)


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
    "scan", "nominal", "deviation", "defects", "layers", "beads", "simulation"; and "surface",
    the reconstructed scan surface (None when the plan has none)."""
    ins = plan.inspection
    spec = plan.spec
    scan = Stage(spec=JobSpec(scan=Path(spec.scan), units=spec.units, marker_diameter_mm=spec.marker_diameter_mm,
                              crop=spec.crop, segment=spec.segment),
                 scan=ins.cloud, points_read=ins.points_read, markers=tuple(ins.markers),
                 segmentation=ins.segmentation)
    nominal = replace(scan, nominal=ins.nominal, material=ins.material, spec=replace(scan.spec, nominal=spec.nominal))
    deviation = replace(nominal, deviation=ins.deviation)
    threshold = plan.process.defect_threshold_mm if spec.threshold_mm is None else spec.threshold_mm
    defects = replace(deviation, inspection=ins, spec=replace(deviation.spec, threshold_mm=threshold))
    layers = replace(defects, process=plan.process, spec=replace(defects.spec, process=spec.process),
                     sliced=tuple((dp.defect, dp.layers) for dp in plan.defect_plans))
    beads = replace(layers, defect_plans=tuple(plan.defect_plans))
    simulation = replace(beads, plan=plan, spec=plan.spec)
    return {"scan": scan, "nominal": nominal, "deviation": deviation, "defects": defects,
            "layers": layers, "beads": beads, "simulation": simulation, "surface": plan.surface}
