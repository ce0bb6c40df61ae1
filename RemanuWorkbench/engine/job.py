"""RepairJob: the whole pipeline as one call over a job description.

scan file -> cloud (clean) -> nominal -> deviation map and defects -> layers -> beads ->
deposition prediction -> robot program (tool, base) -> simulation -> controller files.

Every face (CLI, freecadcmd, the FreeCAD GUI) calls :func:`inspect` and :func:`plan` (or
:func:`run_job`) and gets the same numbers. Nothing is written before the plan is complete; the
controller files only for a plan that passed simulation and the prediction (no underfill).

Layers import downwards only: the faces (cli.py, Init*.py, freecadcmd) -> gui/ (the document
objects and the document writer) -> cad/ (the B-rep kernels) -> engine/. The engine imports
neither cad/ nor gui/: what it cannot do itself a face hands in, ``brep_reader`` (reads a CAD
face nominal: ``cad.brep.read_face``) and ``document_writer`` (writes repair.FCStd and
defects.step from the plan: ``gui.document.write_repair_document``). Without them a CAD face
nominal cannot be read and no document is written.
"""
from __future__ import annotations

import atexit
import json
import math
import os
import tempfile
import time
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from . import beads as beads_mod
from . import cloud as cloud_mod
from . import defect as defect_mod
from . import layers as layers_mod
from . import mesh_nominal
from . import nominal as nominal_mod
from . import progress
from . import segment as segment_mod
from . import toolpath
from .errors import DegenerateInputError, InputFileError, RemanuError
from .frames import Frame, parse_kuka_frame, plane_frame
from .mesh_nominal import BrepReader
from .process import Process, load_process
from .program import RobotProgram, WeldIO

#: Writes ``the_plan`` as a FreeCAD document at ``path`` (atomically) and, with ``defects_step``,
#: its defect solids as one STEP file: ``document_writer(the_plan, path, defects_step=...)``
#: returns the document's file name, or None when it wrote nothing (FreeCAD not installed).
DocumentWriter = Callable[..., str | None]


@dataclass(frozen=True)
class JobSpec:
    """What to do: the scan, the nominal, the process, the robot cell and where to write."""

    scan: Path
    nominal: str = "auto"
    threshold_mm: float | None = None
    units: str | None = None
    process: str = "paw-a3"
    robot: str = "kr5_arc"
    tool: Frame | None = None
    base: Frame | None = None
    out: Path = Path("remanu-out")
    name: str = "REPAIR"
    marker_diameter_mm: float | None = None
    part_thickness_mm: float = 20.0
    pattern: str = "zigzag"
    alternate: str = "reverse"
    raster_angle_deg: float | None = None   # None: along the defect's long axis
    flatness_target_mm: float | None = None  # given: tune each defect's layers and speed to it
    crop: tuple | None = None                # (lower, upper) corners, scan frame mm: only the points inside
    segment: str = "auto"                    # auto: leave out table, fixtures, clamps, strays; none: keep all

    def __post_init__(self):
        check_bead_options(self.pattern, self.alternate, self.raster_angle_deg)
        check_flatness_target(self.flatness_target_mm)
        segment_mod.check_mode(self.segment)

    @classmethod
    def from_options(cls, scan, nominal="auto", threshold_mm=None, units=None, process="paw-a3",
                     robot="kr5_arc", tool=None, base=None, calibration=None, out=Path("remanu-out"),
                     name="REPAIR", marker_diameter_mm=None, part_thickness_mm=20.0, pattern="zigzag",
                     alternate="reverse", raster_angle_deg=None, flatness_target_mm=None, crop=None,
                     segment="auto") -> "JobSpec":
        """From command-line style options: tool/base as "X,Y,Z,A,B,C" text, a calibration record;
        ``pattern``, ``alternate`` and ``raster_angle_deg`` as :func:`toolpath.plan_beads` takes them;
        ``flatness_target_mm`` as :func:`toolpath.tune` takes it (None: no tuning); ``crop`` as
        "X0,Y0,Z0,X1,Y1,Z1" text and ``segment`` as :func:`segment.separate_part` takes them."""
        tool_frame = parse_kuka_frame(tool, "--tool") if isinstance(tool, str) else tool
        base_frame = parse_kuka_frame(base, "--base") if isinstance(base, str) else base
        if calibration:
            from .calibration import read_calibration_record

            cal_tool, cal_base = read_calibration_record(Path(calibration))
            tool_frame = tool_frame or cal_tool
            base_frame = base_frame or cal_base
        return cls(scan=Path(scan), nominal=nominal or "auto", threshold_mm=threshold_mm,
                   units=units, process=process, robot=robot, tool=tool_frame, base=base_frame,
                   out=Path(out), name=name, marker_diameter_mm=marker_diameter_mm,
                   part_thickness_mm=float(part_thickness_mm), pattern=pattern or "zigzag",
                   alternate=alternate or "reverse",
                   raster_angle_deg=None if raster_angle_deg is None else _degrees(raster_angle_deg, "--raster-angle"),
                   flatness_target_mm=None if flatness_target_mm is None else _millimetres(flatness_target_mm,
                                                                                            "--flatness-target"),
                   crop=None if crop is None else segment_mod.parse_crop(crop, "--crop"),
                   segment=segment_mod.check_mode(segment or "auto", "--segment"))

    @classmethod
    def from_toml(cls, path: Path) -> "JobSpec":
        """A job file: keys named like the ``plan`` options (scan, nominal, threshold, units,
        process, robot, tool, base, calibration, out, name, marker_diameter, part_thickness,
        pattern, alternate, raster_angle, flatness_target, crop, segment); relative paths are taken
        from the job file's folder."""
        try:
            data = tomllib.loads(Path(path).read_text())
        except FileNotFoundError:
            raise InputFileError(path, "no such job file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise InputFileError(path, f"not a TOML job file: {exc}") from None
        known = {"scan", "nominal", "threshold", "units", "process", "robot", "tool", "base",
                 "calibration", "out", "name", "marker_diameter", "part_thickness", "pattern", "alternate",
                 "raster_angle", "flatness_target", "crop", "segment"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputFileError(path, f"unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})")
        if "scan" not in data:
            raise InputFileError(path, "the job names no scan (scan = \"part.ply\")")
        here = Path(path).resolve().parent

        def rel(p):
            return p if p is None or Path(p).is_absolute() else str(here / p)

        process = data.get("process", "paw-a3")
        if str(process).endswith(".json"):
            process = rel(process)
        try:
            check_bead_options(data.get("pattern", "zigzag"), data.get("alternate", "reverse"),
                               data.get("raster_angle"), keys=True)
            check_flatness_target(data.get("flatness_target"), key=True)
            crop = None if data.get("crop") is None else segment_mod.parse_crop(data["crop"], "crop")
            segment_mod.check_mode(data.get("segment", "auto"), "segment")
        except RemanuError as exc:
            raise InputFileError(path, str(exc)) from None
        return cls.from_options(scan=rel(data["scan"]), nominal=data.get("nominal", "auto"),
                                threshold_mm=data.get("threshold"), units=data.get("units"),
                                process=process, robot=data.get("robot", "kr5_arc"),
                                tool=data.get("tool"), base=data.get("base"),
                                calibration=rel(data.get("calibration")),
                                out=rel(data.get("out", "remanu-out")), name=data.get("name", "REPAIR"),
                                marker_diameter_mm=data.get("marker_diameter"),
                                part_thickness_mm=data.get("part_thickness", 20.0),
                                pattern=data.get("pattern", "zigzag"), alternate=data.get("alternate", "reverse"),
                                raster_angle_deg=data.get("raster_angle"),
                                flatness_target_mm=data.get("flatness_target"), crop=crop,
                                segment=data.get("segment", "auto"))

    def with_out(self, out: Path) -> "JobSpec":
        return replace(self, out=Path(out))


def check_bead_options(pattern, alternate, raster_angle_deg=None, keys: bool = False) -> None:
    """Refuse a pass pattern, layer alternation or raster angle that :func:`toolpath.plan_beads`
    would not take, before anything is read; the message names the option (``keys``: the job
    file's key)."""
    names = ("pattern", "alternate", "raster_angle") if keys else ("--pattern", "--alternate", "--raster-angle")
    if pattern not in toolpath.PATTERNS:
        raise RemanuError(f"{names[0]}: unknown pass pattern {pattern!r} (known: {', '.join(toolpath.PATTERNS)})")
    if alternate not in toolpath.ALTERNATIONS:
        raise RemanuError(f"{names[1]}: unknown layer alternation {alternate!r} "
                          f"(known: {', '.join(toolpath.ALTERNATIONS)})")
    if raster_angle_deg is not None:
        _degrees(raster_angle_deg, names[2])


def check_flatness_target(target_mm, key: bool = False) -> None:
    """Refuse a flatness target that is not a positive number of mm (None: no tuning)."""
    if target_mm is not None:
        _millimetres(target_mm, "flatness_target" if key else "--flatness-target")


def _degrees(value, what: str) -> float:
    """``value`` (an angle, deg) as a finite float, else a :class:`RemanuError` naming ``what``."""
    return _number(value, what, "a number of degrees")


def _millimetres(value, what: str) -> float:
    """``value`` (a length, mm) as a positive finite float, else a :class:`RemanuError` naming ``what``."""
    number = _number(value, what, "a positive number of mm")
    if number <= 0:
        raise RemanuError(f"{what}: expected a positive number of mm, got {value!r}")
    return number


def _number(value, what: str, expected: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if isinstance(value, bool) or not math.isfinite(number):
        raise RemanuError(f"{what}: expected {expected}, got {value!r}")
    return number


# --- results ---------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Inspection:
    """Nominal fit and defects of one scan (coordinates in the scan's own frame)."""

    source: str
    cloud: cloud_mod.Cloud
    nominal: nominal_mod.Nominal
    deviation: defect_mod.DeviationMap
    defects: list
    points_read: int
    timings: dict = field(default_factory=dict)
    markers: list = field(default_factory=list)
    overbuild: list = field(default_factory=list)   # material above the nominal: reported, never planned
    fit: nominal_mod.FitCheck | None = None         # does the nominal explain the scan?
    material: nominal_mod.MaterialSide | None = None  # which side is the material, and why
    segmentation: object = None                     # what was left out of the scan, and why

    def to_json(self) -> dict:
        nominal = self.nominal.to_json()
        if self.fit is not None:
            nominal["fit"] = self.fit.to_json()
            if self.fit.warning:
                nominal["warning"] = self.fit.warning
        if self.material is not None:
            nominal["material_side"] = self.material.to_json()
        if self.nominal.kind == "plane":
            nominal["frame"] = _matrix_json(self.nominal.part_frame)
        return {"points": int(self.points_read), "nominal": nominal,
                "defects": [self._defect_json(d) for d in self.defects],
                "overbuild": [defect_mod.overbuild_json(o) for o in self.overbuild],
                **({} if self.segmentation is None else {"segmentation": self.segmentation.to_json()})}

    def _defect_json(self, defect) -> dict:
        """A defect in the JSON; on a curved nominal with its local frame (INTERFACE.md): its own
        chart's, or the nominal's tangent frame at its centroid (Z out of the material, X along u)."""
        out = defect.to_json()
        if defect.chart is not None:
            out["frame"] = _matrix_json(defect.chart.part_frame)
        elif self.nominal.kind != "plane":
            out["frame"] = _matrix_json(tangent_frame(self.nominal, defect.centroid))
        return out

    def map_of(self, defect) -> defect_mod.DeviationMap:
        """The deviation map ``defect`` is measured, sliced and planned in (its own local chart
        on a nominal with none for the whole part, see :func:`defect.map_of`)."""
        return defect_mod.map_of(self.deviation, defect)

    def summary_lines(self) -> list[str]:
        n = self.nominal
        kept = (f"{len(self.cloud)} after clean-up" if self.cloud.counts is None else
                f"{len(self.cloud)} grid points after clean-up (standing for {self.cloud.points_measured})")
        lines = [f"{self.source}: {self.points_read} points, {kept}",
                 f"nominal {n.describe()}",
                 f"{len(self.defects)} defect(s)"]
        if self.segmentation is not None:
            lines.insert(1, self.segmentation.summary_line())
        for d in self.defects:
            lines.append(f"  defect {d.id}: volume {d.volume_mm3:.1f} mm3, max depth {d.max_depth_mm:.3f} mm, "
                         f"area {d.area_mm2:.1f} mm2, centroid {np.round(d.centroid, 2).tolist()}")
        for o in self.overbuild:
            lines.append(f"  overbuild {o.id} (above the nominal, not planned): volume {o.volume_mm3:.1f} mm3, "
                         f"max height {o.max_depth_mm:.3f} mm, area {o.area_mm2:.1f} mm2, "
                         f"centroid {np.round(o.centroid, 2).tolist()}")
        return lines


def markers_json(markers) -> list:
    """The tooling balls found in a scan as summary.json lists them (``"markers"``):
    ``[{"id", "centre_scanner" [x, y, z] mm in the frame of the scan the plan is in, "diameter_mm"}]``;
    ``remanu replan`` registers a re-scan on them."""
    return [{"id": m.id, "centre_scanner": [round(float(v), 4) for v in m.centre],
             "diameter_mm": None if m.diameter_mm is None else round(float(m.diameter_mm), 4)} for m in markers]


def _matrix_json(frame: Frame) -> list:
    """A 4x4 frame as a row-major list of lists (INTERFACE.md's "frame")."""
    return [[round(float(x), 6) for x in row] for row in frame.matrix]


def bead_totals(beads, process: Process) -> tuple[float, float, float]:
    """(welded length mm, arc-on time s, metal laid mm³) of ``beads``: each lays the deposition
    model's bead of ``process`` (:func:`beads.process_bead`: from the wire, when the process gives
    an efficiency) or its own ``area_mm2`` (a tuned defect's), at the travel speed that lays it
    with the same wire feed."""
    nominal_area = beads_mod.process_bead(process).area_mm2
    lengths = np.array([b.length_mm for b in beads])
    areas = np.array([nominal_area if b.area_mm2 is None else b.area_mm2 for b in beads])
    return (float(lengths.sum()), float(np.sum(lengths * areas / nominal_area)) / process.travel_speed_mm_s,
            float(np.sum(lengths * areas)))


@dataclass(frozen=True, eq=False)
class DefectPlan:
    """One defect's layers, beads and their predicted surface; ``tuning``: the
    :class:`toolpath.TuneResult` that chose its layers and speed, when the job asked for a
    flatness target."""

    defect: object
    layers: list
    beads: list
    prediction: object
    tuning: object = None

    def summary_line(self) -> str:
        """One line: layers, beads and what the prediction says of the repaired surface."""
        p = self.prediction
        underfill = (f"underfill {p.underfill_area_mm2:.1f} mm2" if p.underfill_area_mm2 > 0 else "no underfill")
        return (f"defect {self.defect.id}: {len(self.layers)} layers, {len(self.beads)} beads; predicted flatness "
                f"{p.flatness_mm:.3f} mm, {p.min_overbuild_mm:+.3f} to {p.max_overbuild_mm:+.3f} mm over the "
                f"nominal, {underfill}")

    def tuning_json(self) -> dict:
        t = self.tuning
        out = {"defect": self.defect.id, "flatness_target_mm": t.flatness_target_mm, "met": t.feasible,
               "reason": t.reason, "settings_tried": len(t.candidates)}
        if t.choice is not None:
            c = t.choice
            out.update(layers=c.layers, layer_height_mm=round(c.layer_height_mm, 4),
                       centre_spacing_mm=round(c.centre_spacing_mm, 4), travel_speed_m_min=round(c.travel_speed_m_min, 4),
                       bead_area_mm2=round(c.bead_area_mm2, 4), flatness_mm=round(c.flatness_mm, 4))
        return out


@dataclass(frozen=True, eq=False)
class Plan:
    """Everything the pipeline computed; ``safe`` tells whether controller files may be written."""

    spec: JobSpec
    inspection: Inspection
    process: Process
    defect_plans: list
    program: RobotProgram
    simulation: object
    placement: str
    problems: list
    timings: dict
    surface: object = None          # the scan reconstructed as a surface mesh (trimesh), scanner frame

    @property
    def safe(self) -> bool:
        return not self.problems

    def totals(self) -> dict:
        beads = [b for dp in self.defect_plans for b in dp.beads]
        path, arc_time, deposit = bead_totals(beads, self.process)
        return {"layers": sum(len(dp.layers) for dp in self.defect_plans), "beads": len(beads),
                "path_length_mm": round(path, 2), "arc_time_s": round(arc_time, 1),
                "cycle_time_s": round(float(getattr(self.simulation, "cycle_time_s", arc_time)), 1),
                "deposit_volume_mm3": round(deposit, 1),
                "defect_volume_mm3": round(sum(dp.defect.volume_mm3 for dp in self.defect_plans), 1)}

    def prediction_json(self) -> dict:
        preds = [dp.prediction for dp in self.defect_plans]
        if not preds:
            return {"flatness_mm": 0.0, "min_overbuild_mm": 0.0, "underfill_area_mm2": 0.0, "per_defect": []}
        per = [{"defect": dp.defect.id, "flatness_mm": round(p.flatness_mm, 4),
                "min_overbuild_mm": round(p.min_overbuild_mm, 4), "max_overbuild_mm": round(p.max_overbuild_mm, 4),
                "underfill_area_mm2": round(p.underfill_area_mm2, 3),
                "deposited_volume_mm3": round(p.deposited_mm3, 1), "missing_volume_mm3": round(p.missing_mm3, 1)}
               for dp, p in zip(self.defect_plans, preds)]
        return {"flatness_mm": max(x["flatness_mm"] for x in per),
                "min_overbuild_mm": min(x["min_overbuild_mm"] for x in per),
                "underfill_area_mm2": round(sum(x["underfill_area_mm2"] for x in per), 3),
                "per_defect": per}

    def summary(self, files: list[str]) -> dict:
        s = self.inspection.to_json()
        s["layers"] = [{"index": L.index, "defect": L.defect, "height_mm": round(L.height_mm, 4),
                        "base_mm": round(L.base_mm, 4),
                        "beads": [self._bead_json(b, self.inspection.map_of(dp.defect).nominal)
                                  for b in dp.beads if b.layer == L.index]}
                       for dp in self.defect_plans for L in dp.layers]
        s["totals"] = self.totals()
        s["prediction"] = self.prediction_json()
        if any(dp.tuning is not None for dp in self.defect_plans):
            s["tuning"] = [dp.tuning_json() for dp in self.defect_plans if dp.tuning is not None]
        robot = self.simulation.to_json() if self.simulation is not None else {}
        robot.update({"tool": self.program.tool.to_dict(), "base": self.program.base.to_dict(),
                      "placement": self.placement})
        robot.setdefault("collisions", [])
        s["robot"] = robot
        s["process"] = self.process.name
        # The part's thickness under the nominal: what the robot check and a milling model assume.
        s["part_thickness_mm"] = round(float(self.spec.part_thickness_mm), 4)
        s["safe"] = self.safe
        s["problems"] = list(self.problems)
        s["timings_s"] = {k: round(v, 3) for k, v in self.timings.items()}
        if self.inspection.markers:
            # What a re-scan is registered on (`remanu replan`): this scan's tooling balls.
            s["markers"] = markers_json(self.inspection.markers)
        s["files"] = files
        return s

    @staticmethod
    def _bead_json(bead, nominal) -> dict:
        """A bead in summary.json, scan frame mm: its length, start and end, and for a polyline
        bead (a contour ring) its ``path``, every point of its centre line; ``nominal``: the
        surface its (u, v, w) are over."""
        def to_scan(surface_points) -> list:
            # Rounded to 0.1 µm: [x, y, z] for one point, [[x, y, z], ...] for (k, 3).
            points = np.asarray(surface_points, float)
            scan = np.round(nominal.from_surface(np.atleast_2d(points)), 4).tolist()
            return scan[0] if points.ndim == 1 else scan

        fields = {"length_mm": round(bead.length_mm, 3), "start": to_scan(bead.start), "end": to_scan(bead.end)}
        if bead.path is not None:
            fields["path"] = to_scan(bead.path)
        if bead.area_mm2 is not None:       # laid at another travel speed than the process's
            fields["area_mm2"] = round(float(bead.area_mm2), 4)
        return fields


# --- stages ----------------------------------------------------------------------------------------
#: A scan is reduced to a grid of this share of the deviation map's cell (GRID_MM at the default
#: 1 mm cell): a defect's depth and edges are measured per cell, and a cell then still averages
#: about 16 grid points (the reduction's effect on volume and depth: tests/test_scale.py).
GRID_SHARE = 0.25
GRID_MM = GRID_SHARE * 1.0

def inspect(spec: JobSpec, process: Process | None = None, timings: dict | None = None,
            brep_reader: BrepReader | None = None) -> Inspection:
    """Read, separate and clean, fit the nominal and find the defects of ``spec.scan``: the four
    steps below, each also a stage of the FreeCAD document (cad/stages.py calls the same).
    ``brep_reader`` reads a CAD face nominal (:func:`mesh_nominal.read_reference`)."""
    process = process or load_process(spec.process)
    timings = {} if timings is None else timings
    threshold = process.defect_threshold_mm if spec.threshold_mm is None else spec.threshold_mm
    if threshold <= 0:
        raise RemanuError(f"--threshold must be positive, got {threshold}")
    cleaned, points_read, markers, segmentation = read_part(
        spec.scan, units=spec.units, marker_diameter_mm=spec.marker_diameter_mm, crop=spec.crop,
        segment=spec.segment, by_model=mesh_nominal.is_mesh_or_cad_reference(spec.nominal),
        resolution_mm=GRID_SHARE * process.map_cell_mm, timings=timings)
    with _timer(timings, "nominal"):
        nominal, material, cleaned, segmentation = fit_part_nominal(cleaned, spec.nominal, segmentation,
                                                                    segment=spec.segment, source=str(spec.scan),
                                                                    brep_reader=brep_reader)
    with _timer(timings, "defects"):
        dmap = map_part(nominal, cleaned, process.map_cell_mm)
        defects, overbuild, fit = findings(dmap, nominal, cleaned, threshold, process.min_defect_area_mm2)
    return Inspection(source=str(spec.scan), cloud=cleaned, nominal=nominal, deviation=dmap,
                      defects=defects, points_read=points_read, timings=timings, markers=markers,
                      overbuild=overbuild, fit=fit, material=material, segmentation=segmentation)


def read_part(path, units: str | None = None, marker_diameter_mm: float | None = None, crop=None,
              segment: str = "auto", by_model: bool = False, nb_neighbors: int = 16, std_ratio: float = 3.0,
              resolution_mm: float | None = GRID_MM, timings: dict | None = None):
    """The scan read and the part's points separated and cleaned: (cleaned cloud, points read,
    markers, segmentation report). With ``marker_diameter_mm`` the cell's tooling balls are found
    and left out first; then the points outside ``crop`` ((lower, upper), scan frame, mm) and,
    with ``segment`` "auto", the table, fixtures, clamps and strays (:func:`segment.separate_part`;
    not for a model nominal, ``by_model``: its registration is trimmed, so clutter does not pull
    it, and :func:`fit_part_nominal` then leaves out what lies far from the model; before it, a
    part's own features, such as a blade's platform, could pass for a support plane); then the
    statistical outliers (``nb_neighbors``, ``std_ratio``). Between the crop and the rest, a
    scan denser than ``resolution_mm`` is reduced to a grid of that edge
    (:func:`cloud.reduce_to_grid`): every later stage works at the resolution its results need,
    and none touches the full cloud again."""
    timings = {} if timings is None else timings
    with _timer(timings, "read"):
        scan = cloud_mod.read_cloud(path, units=units)
    points_read = len(scan)
    markers = []
    if marker_diameter_mm:
        with _timer(timings, "markers"):
            scan, markers = remove_markers(scan, marker_diameter_mm)
    balls = points_read - len(scan)
    with _timer(timings, "segment"):
        scan, cropped = segment_mod.separate_part(scan, crop=crop, auto=False, source=str(path))
    with _timer(timings, "reduce"):
        scan = cloud_mod.reduce_to_grid(scan, resolution_mm)
    with _timer(timings, "segment"):
        scan, segmentation = segment_mod.separate_part(scan, auto=segment == "auto" and not by_model,
                                                       source=str(path))
        dropped = ([segment_mod.DroppedPart(balls, f"tooling balls ({len(markers)} markers)")] if balls else [])
        segmentation = segmentation.with_dropped_first(dropped + list(cropped.parts))
    with _timer(timings, "clean"):
        cleaned = cloud_mod.remove_statistical_outliers(scan, nb_neighbors=nb_neighbors, std_ratio=std_ratio)
    if len(cleaned) < nominal_mod.MIN_POINTS <= len(scan):
        raise DegenerateInputError(f"{path}: outlier removal left {len(cleaned)} of its {len(scan)} points "
                                   "(many points coincide, or the scan is mostly isolated returns)")
    return cleaned, points_read, markers, segmentation


def fit_part_nominal(cleaned: cloud_mod.Cloud, kind: str, segmentation=None, segment: str = "auto",
                     source: str = "scan", brep_reader: BrepReader | None = None):
    """The nominal ``kind`` fitted (or a model registered) to the part's points, its material
    side decided by the scene (:func:`nominal.orient_material`), and for a model nominal the
    points far from it left out: (nominal, material side, cloud, segmentation report). A CAD face
    is read with ``brep_reader`` (:func:`nominal.fit_nominal`)."""
    model = mesh_nominal.is_mesh_or_cad_reference(kind)
    nominal = nominal_mod.fit_nominal(cleaned.points, kind, source=source, normals=cleaned.normals,
                                      brep_reader=brep_reader)
    nominal, material = nominal_mod.orient_material(nominal, cleaned.normals is not None,
                                                    air_direction=getattr(segmentation, "up", None))
    if model and segment == "auto":
        cleaned, segmentation = near_the_model(cleaned, nominal, segmentation)
    return nominal, material, cleaned, segmentation


def map_part(nominal, cleaned: cloud_mod.Cloud, cell_mm: float):
    """The deviation map of the part's points over ``nominal`` (:func:`defect.deviation_map`)."""
    points, normals = surface_points(nominal, cleaned.points, cleaned.normals)
    return defect_mod.deviation_map(points, nominal, cell_mm=cell_mm, normals=normals)


def findings(dmap, nominal, cleaned: cloud_mod.Cloud, threshold_mm: float, min_area_mm2: float,
             rim_mm: float = 3.0):
    """What the map shows: (defects, overbuild regions, the fit check), all at ``threshold_mm``
    and ``min_area_mm2`` (``rim_mm``: the defects' volume rim)."""
    overbuild, fit = overbuild_and_fit(dmap, nominal, cleaned, threshold_mm, min_area_mm2)
    defects = defect_mod.find_defects(dmap, threshold_mm=threshold_mm, min_area_mm2=min_area_mm2, rim_mm=rim_mm)
    return defects, overbuild, fit


def overbuild_and_fit(dmap, nominal, cleaned: cloud_mod.Cloud, threshold_mm: float, min_area_mm2: float):
    """Of :func:`findings`, all but the defects: (overbuild regions, the fit check), for a caller
    that finds its defects another way (a re-plan, :func:`replan.remaining_defects`)."""
    if threshold_mm <= 0:
        raise RemanuError(f"the defect threshold must be positive, got {threshold_mm}")
    overbuild = defect_mod.find_overbuild(dmap, threshold_mm=threshold_mm, min_area_mm2=min_area_mm2)
    return overbuild, check_fit(nominal, dmap, cleaned, threshold_mm)


MODEL_REACH_MM = 10.0       # scan points farther than this from a registered model are not the part


def near_the_model(cleaned: cloud_mod.Cloud, nominal, segmentation, reach_mm: float = MODEL_REACH_MM):
    """The scan points within ``reach_mm`` of a registered model nominal (mesh or CAD face: a
    defect is shallower than that, a table, clamp or stray return is farther), and the
    segmentation report with the rest listed as left out."""
    foot, _, _ = nominal.surface.closest(cleaned.points)
    near = np.linalg.norm(cleaned.points - foot, axis=1) <= reach_mm
    if near.all():
        return cleaned, segmentation
    dropped = segment_mod.DroppedPart(cleaned.measured(~near), f"farther than {reach_mm:g} mm from the registered "
                                                               "nominal model (table, fixtures, stray returns)")
    report = segment_mod.Segmentation(cleaned.measured(near), tuple(segmentation.parts) + (dropped,))
    return cleaned.subset(near), report


def reconstruct_surface(cleaned: cloud_mod.Cloud, nominal, cell_mm: float, voxel_mm: float | None = None,
                        depth: int = 8):
    """The cleaned scan as a surface mesh (``trimesh.Trimesh``, scanner frame, mm): screened
    Poisson trimmed where it invents surface (:func:`surface.poisson_mesh`) on the scan thinned
    to ``voxel_mm`` (default ``cell_mm``, the deviation map's cell: the resolution the defects
    are measured at), its normals estimated from the points and turned to the ``nominal``'s
    outward side (a consistent orientation without a slow propagation over the whole scan):
    :func:`surface_of_hinted` of :func:`hinted_points`."""
    return surface_of_hinted(hinted_points(cleaned, nominal, cell_mm, voxel_mm), depth)


def hinted_points(cleaned: cloud_mod.Cloud, nominal, cell_mm: float, voxel_mm: float | None = None):
    """The scan thinned to ``voxel_mm`` (default ``cell_mm``), each point with the ``nominal``'s
    outward normal at its foot (a hint :func:`surface_of_hinted` orients its normals by): plain
    arrays, which a helper process can be handed (a mesh nominal cannot: its ray caster does not
    pickle)."""
    points = cloud_mod.voxel_down_sample(cleaned.points, voxel_mm or cell_mm)
    if hasattr(nominal, "surface"):            # a mesh nominal: its normal at each point's foot
        _, triangle, weights = nominal.surface.closest(points)
        outward = nominal.surface.normals_at(triangle, weights)
    else:
        outward = nominal.normal_at(nominal.to_surface(points)[:, :2])
    return cloud_mod.Cloud(points=points, normals=np.nan_to_num(outward))


def surface_of_hinted(hinted: cloud_mod.Cloud, depth: int = 8):
    """:func:`surface.poisson_mesh` of ``hinted`` (:func:`hinted_points`), its normals estimated
    from the points and turned to the hinted side."""
    from . import surface as surface_mod

    return surface_mod.poisson_mesh(cloud_mod.estimate_normals(hinted, recompute=True), depth=depth)


def surface_beside(timings: dict, cleaned: cloud_mod.Cloud, nominal, cell_mm: float):
    """:func:`reconstruct_surface` started beside what comes next: the points hinted here, their
    surface built by :func:`_beside_process`; a future of the mesh, its time under "surface"."""
    t0 = time.perf_counter()
    try:
        hinted = hinted_points(cleaned, nominal, cell_mm)
    except Exception as exc:
        _raise_from_stage("surface", exc)
    finally:
        timings["surface"] = timings.get("surface", 0.0) + time.perf_counter() - t0
    return _beside_process(timings, "surface", surface_of_hinted, hinted)


def check_fit(nominal, dmap, cleaned: cloud_mod.Cloud, threshold_mm: float,
              sample: int = 50_000) -> nominal_mod.FitCheck:
    """:func:`nominal.check_fit` over at most ``sample`` of the part's surface points and their
    deviation: those an :class:`defect.AtlasMap` holds already, else :func:`surface_points`
    measured against the nominal."""
    if isinstance(dmap, defect_mod.AtlasMap):
        step = max(1, len(dmap.points) // sample)
        return nominal_mod.check_fit(nominal, dmap.points[::step], dmap.w[::step], threshold_mm)
    points, normals = surface_points(nominal, cleaned.points, cleaned.normals)
    step = max(1, len(points) // sample)
    deviation = nominal.signed_deviation(points[::step], None if normals is None else normals[::step])
    return nominal_mod.check_fit(nominal, points[::step], deviation, threshold_mm)


def plan(spec: JobSpec, report: Callable[[str], None] = lambda s: None,
         brep_reader: BrepReader | None = None) -> Plan:
    """The whole pipeline in memory; nothing is written. ``brep_reader``: as :func:`inspect`."""
    from .robot.model import load_robot

    timings: dict = {}
    process = load_process(spec.process)
    robot = load_robot(spec.robot)
    inspection = inspect(spec, process, timings, brep_reader=brep_reader)
    for line in inspection.summary_lines():
        report(line)
    check_nominal_explains(inspection, str(spec.scan))
    check_depth_within_part(inspection, spec.part_thickness_mm, str(spec.scan))
    # The surface mesh is built beside the planning, which needs nothing of it, in the helper
    # process: its "surface" time overlaps the next two stages'.
    surface = surface_beside(timings, inspection.cloud, inspection.nominal, inspection.deviation.cell_mm)
    with _timer(timings, "layers_beads_prediction"):
        if spec.flatness_target_mm is None:
            defect_plans = plan_defects(inspection, process, pattern=spec.pattern, alternate=spec.alternate,
                                        angle_deg=spec.raster_angle_deg)
        else:
            defect_plans = tune_defects(inspection, process, spec.flatness_target_mm, pattern=spec.pattern,
                                        alternate=spec.alternate, angle_deg=spec.raster_angle_deg)
            for dp in defect_plans:
                report(f"defect {dp.defect.id}: {'tuned' if dp.tuning.feasible else 'target not met'}: "
                       f"{dp.tuning.reason}")
    for dp in defect_plans:
        report(dp.summary_line())
    with _timer(timings, "robot"):
        program, placement, simulation, problems = robot_program(
            inspection, defect_plans, process, robot, tool=spec.tool, base=spec.base, name=spec.name,
            source=Path(spec.scan).name, part_thickness_mm=spec.part_thickness_mm)
    if simulation is not None:
        collisions = ("collisions not checked" if not simulation.collisions_checked else
                      "no collision" if simulation.collision_free else f"{len(simulation.collisions)} collision(s)")
        report(f"robot {simulation.model}: {'reachable' if simulation.reachable else 'NOT reachable'}, "
               f"{collisions}, cycle time {simulation.cycle_time_s:.0f} s")
    return Plan(spec=spec, inspection=inspection, process=process, defect_plans=defect_plans,
                program=program, simulation=simulation, placement=placement, problems=problems,
                timings=timings, surface=surface.result())


def check_nominal_explains(inspection: Inspection, source: str) -> None:
    """Refuse to plan against a nominal that is not the part's surface (its fit check warned):
    it would turn sound metal into phantom defects."""
    if inspection.fit is not None and inspection.fit.warning:
        raise RemanuError(f"{source}: {inspection.fit.warning}; nothing planned")


def check_depth_within_part(inspection: Inspection, part_thickness_mm: float, source: str) -> None:
    """Refuse a defect that reaches through the part: deposition from one side cannot rebuild a
    hole with nothing under it (it needs a backing plate or a different repair)."""
    if part_thickness_mm <= 0:
        raise RemanuError(f"--part-thickness must be positive, got {part_thickness_mm}")
    for d in inspection.defects:
        if d.max_depth_mm >= part_thickness_mm:
            raise RemanuError(f"{source}: defect {d.id} is {d.max_depth_mm:.2f} mm deep but the part is "
                              f"{part_thickness_mm:g} mm thick: it goes through, and deposition cannot "
                              "rebuild it without a backing (check --part-thickness)")


def remove_markers(scan: cloud_mod.Cloud, diameter_mm: float):
    """Tooling balls are part of the cell, not of the part: find them in ``scan`` and leave out
    every point within 2 mm of their surface. Returns (the scan without them, the markers)."""
    from .markers import find_markers

    markers = find_markers(scan.points, diameter_mm)
    keep = np.ones(len(scan), bool)
    for m in markers:
        keep &= np.linalg.norm(scan.points - m.centre, axis=1) > diameter_mm / 2 + 2.0
    return scan.subset(keep), markers


def slice_defects(inspection: Inspection, process: Process, heights: str = "even") -> list:
    """[(defect, its layers), ...]: every defect sliced, layers numbered over the whole job."""
    sliced, next_layer = [], 1
    for d in inspection.defects:
        layers = layers_mod.slice_defect(inspection.map_of(d), d, process.layer_height_mm,
                                         process.overbuild_mm, first_index=next_layer, heights=heights)
        next_layer += len(layers)
        sliced.append((d, layers))
    return sliced


def plan_defect_beads(inspection: Inspection, sliced: list, process: Process, pattern: str = "zigzag",
                      alternate: str = "reverse", angle_deg: float | None = None) -> list[DefectPlan]:
    """Beads in every layer of every sliced defect, and the deposition prediction they give.

    Under the default pattern (``zigzag``), a roundish defect shallow enough for one layer of level
    rings (:func:`toolpath.level_rings_fit`: a worn cap or spot) is also planned so
    (:func:`toolpath.plan_level_rings`), and that one layer replaces its sliced layers when it
    predicts flatter with no underfill; the layers of the defects after it are numbered on from
    it."""
    plans, removed = [], 0
    for d, layers in sliced:
        if removed:
            layers = [replace(layer, index=layer.index - removed) for layer in layers]
        beads = toolpath.plan_beads(layers, process, pattern=pattern, angle_deg=angle_deg, alternate=alternate)
        dmap = inspection.map_of(d)
        planned = DefectPlan(d, layers, beads, beads_mod.predict_deposition(dmap, d, beads, process))
        if layers and toolpath.level_rings_fit(dmap, d, process, pattern):
            rings = toolpath.plan_level_rings(dmap, d, process, first_layer=layers[0].index)
            if rings is not None:
                ringed = DefectPlan(d, *rings, beads_mod.predict_deposition(dmap, d, rings[1], process))
                if _flatter(ringed.prediction, planned.prediction):
                    removed += len(layers) - len(ringed.layers)
                    planned = ringed
        plans.append(planned)
    return plans


def _flatter(prediction, than) -> bool:
    """``prediction`` leaves no underfill and is flatter than ``than`` (or ``than`` underfills)."""
    return prediction.underfill_area_mm2 == 0.0 and (than.underfill_area_mm2 > 0.0
                                                      or prediction.flatness_mm < than.flatness_mm)


def plan_defects(inspection: Inspection, process: Process, pattern: str = "zigzag", alternate: str = "reverse",
                 angle_deg: float | None = None) -> list[DefectPlan]:
    """Layers (the process's heights), beads (``pattern``, ``alternate``, ``angle_deg`` as in
    :func:`plan_defect_beads`) and the deposition prediction of every defect."""
    return plan_defect_beads(inspection, slice_defects(inspection, process), process, pattern=pattern,
                             alternate=alternate, angle_deg=angle_deg)


def tune_defects(inspection: Inspection, process: Process, flatness_target_mm: float, pattern: str = "zigzag",
                 alternate: str = "reverse", angle_deg: float | None = None, travel_speeds_m_min=None,
                 wide: bool = True, layer_error_mm: float = 0.0, early_stop: bool = False,
                 extra_layers=(0, 1), beside: bool = False) -> list[DefectPlan]:
    """Every defect planned with the layer count and travel speed :func:`toolpath.tune` chooses
    within the process window for ``flatness_target_mm`` (the least metal that meets it, else
    the flattest without underfill: its ``tuning`` says which); a defect that every setting
    leaves underfilled keeps the process's own layers (the underfill then stops the program).
    ``travel_speeds_m_min``: the speeds tried (default the window's, :func:`toolpath.tune`);
    ``wide``: each setting's last layer searched wider (denser passes too), as a target asks;
    ``layer_error_mm``: the bead model's known error per layer, ``early_stop``: fewer layer counts
    tried with it, ``extra_layers``: the counts tried about the window's (:func:`toolpath.tune`).
    ``beside``: the defects after the first are tuned in the helper process (:func:`_beside_process`)
    while this one tunes the first, for a caller that gives the helper nothing else meanwhile
    (``replan``; ``plan``'s helper builds the surface then). Each defect is tuned alone, so the
    plans are the same either way (its layers numbered on afterwards)."""
    options = dict(travel_speeds_m_min=travel_speeds_m_min, pattern=pattern, alternate=alternate, angle_deg=angle_deg,
                   wide=wide, layer_error_mm=layer_error_mm, early_stop=early_stop, extra_layers=extra_layers)
    ahead = {}
    if beside and _helper_pool() is not None:        # (in a thread they would only take turns)
        for d in inspection.defects[1:]:
            ahead[d.id] = _beside_process({}, "layers_beads_prediction", _tune_alone, inspection.map_of(d), d,
                                          process, flatness_target_mm, options)
    plans, next_layer = [], 1
    for d in inspection.defects:
        if d.id in ahead:
            tuning = ahead.pop(d.id).result().renumbered(next_layer - 1)
        else:
            tuning = toolpath.tune(inspection.map_of(d), d, process, flatness_target_mm, first_layer=next_layer,
                                   **options)
        if tuning.choice is None:
            layers = layers_mod.slice_defect(inspection.map_of(d), d, process.layer_height_mm, process.overbuild_mm,
                                             first_index=next_layer)
            (planned,) = plan_defect_beads(inspection, [(d, layers)], process, pattern=pattern, alternate=alternate,
                                           angle_deg=angle_deg)
        else:
            planned = DefectPlan(d, tuning.layers, tuning.beads,
                                 beads_mod.predict_deposition(inspection.map_of(d), d, tuning.beads, process))
        next_layer += len(planned.layers)
        plans.append(replace(planned, tuning=tuning))
    return plans


def _tune_alone(dmap, defect, process: Process, flatness_target_mm: float, options: dict):
    """:func:`toolpath.tune` of one defect, its layers numbered from 1 (:func:`tune_defects`'s ``beside``)."""
    return toolpath.tune(dmap, defect, process, flatness_target_mm, first_layer=1, **options)


def robot_program(inspection: Inspection, defect_plans: list, process: Process, robot, tool: Frame | None = None,
                  base: Frame | None = None, name: str = "REPAIR", source: str = "scan",
                  part_thickness_mm: float = 20.0):
    """The robot program of the planned beads, simulated, and every reason it is not safe to run.

    Frames: with ``base`` (scanner -> robot base) the program's points are in scanner coordinates;
    without one they are in the part frame, placed at the robot's work position (and the summary
    says so). Returns (program with configurations, placement text, simulation or None, problems).
    """
    from .robot.simulate import simulate

    program_base, scan_to_program, placement = program_frames(inspection, robot, base)
    passes = [p for dp in defect_plans
              for p in toolpath.weld_passes(dp.beads, inspection.map_of(dp.defect).nominal, scan_to_program, process)]
    program = RobotProgram(
        name=name, tool=tool or robot.default_tool, base=program_base, passes=tuple(passes),
        home_axes_deg=tuple(float(a) for a in robot.home_axes_deg),
        air_speed_mm_s=process.air_speed_mm_s, interpass_dwell_s=process.interpass_dwell_s,
        weld_io=WeldIO(arc_on_delay_s=process.arc_on_delay_s, arc_off_delay_s=process.arc_off_delay_s),
        comment=f"Remanu repair of {source}, process {process.name}")
    problems, simulation = [], None
    if passes:
        part_in_base = program_base @ scan_to_program @ inspection.nominal.part_frame
        simulation = simulate(robot, program, environment=cell_environment(inspection, part_in_base,
                                                                           part_thickness_mm),
                              torch=torch_for(robot, defect_plans))
        program = simulation.program
        problems += list(simulation.problems)
        if not simulation.reachable and not simulation.problems:
            problems.append("the robot cannot reach the path")
    for dp in defect_plans:
        if dp.prediction.underfill_area_mm2 > 0:
            problems.append(f"defect {dp.defect.id}: predicted underfill {dp.prediction.underfill_area_mm2:.1f} mm2 "
                            f"(surface {-dp.prediction.min_overbuild_mm:.2f} mm below nominal)")
    return program, placement, simulation, problems


def program_frames(inspection: Inspection, robot, base: Frame | None = None):
    """The frames a program is written in: (its KUKA BASE in robot base coordinates, the map from
    scanner coordinates to that base, the placement in words). With a calibrated ``base``
    (scanner -> robot base) the points stay in scanner coordinates; without one they are in the
    part's :func:`work_frame`, placed at the robot's work position."""
    if base is not None:
        return base, Frame.identity(), "calibrated base frame (scanner to robot)"
    return (robot.work_position, work_frame(inspection).inverse(),
            "assumed: part frame at the robot's work position (no --base given)")


def surface_points(nominal, points: np.ndarray, normals: np.ndarray | None = None):
    """The scan points (and normals) that belong to the nominal surface: all of them, except for
    a CAD face, whose neighbouring faces' points are left out."""
    on_face = getattr(nominal, "on_face", None)
    if on_face is None:
        return points, normals
    keep = on_face(points)
    return points[keep], None if normals is None else normals[keep]


def work_frame(inspection: Inspection) -> Frame:
    """The part's own frame for a program without a calibrated base (scanner coordinates): a flat
    part's nominal frame; on a curved nominal, a frame on the nominal surface under the defects'
    centroid with Z along its outward normal and X along the surface's u direction."""
    if inspection.nominal.kind == "plane" or not inspection.defects:
        return inspection.nominal.part_frame
    # The largest defect's map: the scan's, or on a nominal with no single chart its own.
    nominal = inspection.map_of(inspection.defects[0]).nominal
    return tangent_frame(nominal, np.mean([d.centroid for d in inspection.defects], axis=0))


def tangent_frame(nominal, point: np.ndarray) -> Frame:
    """The frame on ``nominal`` under ``point`` (scanner frame): origin on the surface, Z its
    outward normal there, X along the surface's u direction."""
    uv = nominal.to_surface(np.asarray(point, float)[None])[0, :2]
    on_surface = nominal.from_surface(np.array([[uv[0], uv[1], 0.0], [uv[0] + 1.0, uv[1], 0.0]]))
    return plane_frame(on_surface[0], nominal.normal_at(uv[None])[0], x_hint=on_surface[1] - on_surface[0])


def cell_environment(inspection: Inspection, part_in_base: Frame, part_thickness_mm: float) -> tuple:
    """What the robot must not hit, in robot base coordinates: for a flat part, a plate of the
    scanned extent under the nominal surface (``part_thickness_mm`` thick: a scan of the face does
    not show it) and the table under it."""
    from .robot.collision import plate_environment

    if inspection.nominal.kind != "plane":
        return ()
    dmap = inspection.deviation
    ny, nx = dmap.shape
    return plate_environment(part_in_base, (dmap.u0, dmap.v0),
                             (dmap.u0 + nx * dmap.cell_mm, dmap.v0 + ny * dmap.cell_mm),
                             thickness_mm=part_thickness_mm)


def torch_for(robot, defect_plans: list):
    """The robot's torch with its tip zone (left out of the part check, since the tip works inside
    the groove, below the plate's top face) reaching 10 mm past the deepest defect."""
    deepest = max((dp.defect.max_depth_mm for dp in defect_plans), default=0.0)
    return replace(robot.torch, tip_exclusion_mm=max(robot.torch.tip_exclusion_mm, deepest + 10.0))


@dataclass(frozen=True)
class JobOutcome:
    exit_status: int
    files: list
    plan: Plan | None = None


def run_job(spec: JobSpec, report: Callable[[str], None] = lambda s: None, extra_summary: dict | None = None,
            document_writer: DocumentWriter | None = None, brep_reader: BrepReader | None = None) -> JobOutcome:
    """Plan (a CAD face nominal read with ``brep_reader``), then write summary.json, report.html,
    repair.FCStd and defects.step (with ``document_writer``) and (only when safe) the KRL pair."""
    the_plan = plan(spec, report, brep_reader=brep_reader)
    return write_outputs(the_plan, report, extra_summary, document_writer=document_writer)


def write_outputs(the_plan: Plan, report=lambda s: None, extra_summary=None,
                  document_writer: DocumentWriter | None = None,
                  document_beside: "bool | DocumentProcess" = False) -> JobOutcome:
    """Write what ``remanu plan`` writes for ``the_plan`` into its ``spec.out``: the KRL pair
    (only when safe), surface.ply (when built), report.html and its figures, repair.FCStd and
    defects.step when ``document_writer`` is given and writes them, then summary.json listing
    them all (with ``extra_summary`` added). ``report`` gets one line per thing to say.
    ``document_beside``: the document is written by a process of its own while this one writes
    the rest (True: started now; or a :class:`DocumentProcess` started earlier, warmed up: a
    command-line face's choice)."""
    from . import report as report_mod
    from .post import krl

    out = Path(the_plan.spec.out)
    out.mkdir(parents=True, exist_ok=True)
    document = None
    if document_writer is not None and document_beside:
        beside = document_beside if isinstance(document_beside, DocumentProcess) else DocumentProcess(document_writer)
        if beside.started:
            document = beside.submit(the_plan, out / "repair.FCStd", out / "defects.step")
    files = []
    if the_plan.safe and the_plan.program.passes:
        with _timer(the_plan.timings, "post"):
            files += [p.name for p in krl.write_program(the_plan.program, out)]
    elif not the_plan.program.passes:
        report("no defect to repair: no robot program written")
    if the_plan.surface is not None:
        the_plan.surface.export(out / "surface.ply")
        files.append("surface.ply")
    from .machining import write_predicted_deposit

    files += write_predicted_deposit(the_plan, out)
    files += write_deviation_map(the_plan, out)
    with _timer(the_plan.timings, "report"):
        files += report_mod.write_report(the_plan, out)
    if document_writer is not None:
        with _timer(the_plan.timings, "document" if document is None else "document_wait"):
            if document is None:
                name = document_writer(the_plan, out / "repair.FCStd", defects_step=out / "defects.step")
            else:
                name, seconds = document()
                the_plan.timings["document"] = seconds
            if name:
                files.append(name)
                if (out / "defects.step").is_file():
                    files.append("defects.step")
    files.append("summary.json")
    summary = the_plan.summary(files)
    if extra_summary:
        summary.update(extra_summary)
    write_json_atomic(out / "summary.json", summary)
    for p in the_plan.problems:
        report(f"problem: {p}")
    report(f"wrote {', '.join(files)} to {out}")
    status = 0 if the_plan.safe else 3
    if not the_plan.safe:
        report("the plan is not safe to run: no controller file written (exit 3)")
    return JobOutcome(exit_status=status, files=files, plan=the_plan)


def run_demo(out: Path, report: Callable[[str], None] = lambda s: None,
             document_writer: DocumentWriter | None = None) -> JobOutcome:
    """The bundled sample end to end, the paper's way: generate the plate, its scan and what the
    cell records; calibrate the torch (TCP) and the scanner-to-robot frame from that; plan the
    repair in robot base coordinates with the result; compare everything with the truth. The
    outputs as :func:`write_outputs` writes them (the document with ``document_writer``)."""
    from . import sample

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    case = sample.make_sample(with_cell=True)
    scan_path = out / "sample_scan.ply"
    cloud_mod.write_ply(scan_path, case.points)
    report(f"sample: A3 plate 300 x 200 x 20 mm with 2 grooves, {len(case.points)} scan points -> {scan_path}")
    calibration = calibrate_sample_cell(case, report)
    spec = JobSpec(scan=scan_path, tool=calibration["tool_frame"], base=calibration["base_frame"],
                   out=out, name="REPAIR", marker_diameter_mm=case.cell.ball_diameter_mm)
    the_plan = plan(spec, report)
    truth = compare_with_truth(the_plan.inspection, case.truth_in_scanner())
    for t in truth:
        report(f"  groove {t['truth']['kind']}: volume error {t['volume_error_percent']:+.2f} %, "
               f"depth error {t['max_depth_error_mm']:+.4f} mm")
    frame_cal = calibration["frame"]
    for d in the_plan.inspection.defects:
        true_pos = case.scanner_to_base.apply(d.centroid)
        cal_pos = frame_cal.frame.apply(d.centroid)
        calibration["json"]["frame"].setdefault("at_defects", []).append(
            {"defect": d.id, "expected_tre_mm": round(float(frame_cal.tre_at(d.centroid)), 4),
             "true_error_mm": round(float(np.linalg.norm(cal_pos - true_pos)), 4)})
    return write_outputs(the_plan, report, {"sample": {"truth": truth, "scan": scan_path.name},
                                            "calibration": calibration["json"]}, document_writer=document_writer)


def calibrate_sample_cell(case, report=lambda s: None) -> dict:
    """The paper's two calibrations on the sample cell's recordings: the TCP from the poses on
    the cone apex plus the pose perpendicular to the table; the frame from the tooling balls found
    in the scan and touched with the calibrated torch (ball centre = tip - radius along base Z)."""
    from . import calibration as cal

    cell = case.cell
    tcp = cal.calibrate_tcp(list(cell.pivot_poses), plane_pose=cell.plane_pose)
    tcp_error = float(np.linalg.norm(tcp.tool.translation - cell.true_tool.translation))
    from scipy.spatial.transform import Rotation

    angle_error = float(np.degrees(Rotation.from_matrix(tcp.tool.rotation.T @ cell.true_tool.rotation).magnitude()))
    report(f"TCP from {tcp.poses} poses: rms {tcp.rms_mm:.3f} mm; true error {tcp_error:.3f} mm, {angle_error:.3f} deg")
    markers = cal.find_markers(case.points, cell.ball_diameter_mm)
    radius = cell.ball_diameter_mm / 2
    touched = np.array([(f @ tcp.tool).translation - [0.0, 0.0, radius] for f in cell.ball_touch_poses])
    robot = cal.match_markers(markers, touched)
    frame = cal.calibrate_frame(markers, robot)
    centres_true = case.scanner_to_base.apply(np.array([m.centre for m in markers]))
    marker_error = float(np.sqrt(np.mean(np.sum((frame.frame.apply(np.array([m.centre for m in markers]))
                                                 - centres_true) ** 2, axis=1))))
    report(f"frame from {len(markers)} tooling balls: rms {frame.rms_mm:.3f} mm; true error at the balls "
           f"{marker_error:.3f} mm")
    tcp_json = tcp.to_json()
    tcp_json.update({"true_position_error_mm": round(tcp_error, 4), "true_orientation_error_deg": round(angle_error, 4)})
    frame_json = frame.to_json()
    frame_json.update({"true_error_at_markers_mm": round(marker_error, 4),
                       "markers": [{"id": m.id, "centre_scanner": [round(float(v), 4) for v in m.centre]}
                                   for m in markers]})
    return {"tool_frame": tcp.tool, "base_frame": frame.frame, "frame": frame,
            "json": {"tcp": tcp_json, "frame": frame_json}}


def compare_with_truth(inspection: Inspection, truth: list[dict]) -> list[dict]:
    """Match each true groove to the nearest found defect (centroid to groove centre)."""
    rows = []
    for t in truth:
        centre = np.array(t["centre_scanner"], float)
        best = min(inspection.defects, key=lambda d: np.linalg.norm(d.centroid - centre), default=None)
        row = {"truth": {k: (round(v, 4) if isinstance(v, float) else v) for k, v in t.items()
                         if k not in ("centre_scanner", "centre_xy")}}
        if best is not None:
            row.update({"defect": best.id,
                        "volume_error_percent": round(100 * (best.volume_mm3 / t["volume_mm3"] - 1), 3),
                        "max_depth_error_mm": round(best.max_depth_mm - t["max_depth_mm"], 4),
                        "area_error_percent": round(100 * (best.area_mm2 / t["area_mm2"] - 1), 3)})
        rows.append(row)
    return rows


# --- helpers ---------------------------------------------------------------------------------------
def _raise_from_stage(stage: str, exc: Exception):
    """Raise ``exc``, which escaped the stage ``stage``, as :func:`errors.stage_error` reports it."""
    from .errors import stage_error

    reported = stage_error(stage, exc)
    if reported is exc:
        raise exc
    raise reported from exc


def _beside(timings: dict, stage: str, work: Callable, *args):
    """``work(*args)`` started in a thread of its own: a future whose ``result()`` is its value,
    or the :class:`InternalError` naming ``stage`` (as :class:`_timer` raises it); its own time
    goes to ``timings[stage]``. Not announced to the progress listeners (they show one stage
    at a time)."""
    from concurrent.futures import ThreadPoolExecutor

    def timed():
        t0 = time.perf_counter()
        try:
            return work(*args)
        except Exception as exc:
            _raise_from_stage(stage, exc)
        finally:
            timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - t0

    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"remanu-{stage}")
    future = pool.submit(timed)
    pool.shutdown(wait=False)           # the thread ends with its one task
    return future


def _beside_process(timings: dict, stage: str, work: Callable, *args):
    """``work(*args)`` (a module-level function, its arguments and value picklable) in the helper
    process (:func:`_helper_pool`): a future whose ``result()`` is its value, or the error
    :func:`_beside` raises; its time, measured there, goes to ``timings[stage]``. Where no helper
    may be started (see :func:`allow_helper_process`) it runs in a thread, as :func:`_beside`.
    Why a process: Open3D's Poisson holds Python's lock while it builds (on the demo's surface
    the planning thread stood still for 2.8 of its 3.7 s), so in a thread it delays the planning
    beside it by as much as it takes."""
    pool = _helper_pool()
    if pool is None:
        return _beside(timings, stage, work, *args)
    future = pool.submit(_timed_work, work, args)
    return _HelperResult(future, timings, stage)


_HELPER = None
_HELPER_ALLOWED = False


def allow_helper_process(allowed: bool = True) -> None:
    """Let :func:`_beside_process` use a helper process in this interpreter. Off by default: a
    helper is a fresh Python (``spawn``) that imports this interpreter's main module again, which
    runs a user's script whose planning is not under ``if __name__ == "__main__":`` a second time
    (and fails); the command line, whose main module is known, turns it on. Even then none is
    started under an interpreter that is not Python (FreeCAD's, whose executable would start
    FreeCAD) or in a daemonic worker (Dask's, which may not have children)."""
    global _HELPER_ALLOWED
    _HELPER_ALLOWED = bool(allowed)


def _helper_pool():
    """The one helper process of this interpreter (``spawn``: nothing of this one's threads is
    inherited), started at the first use and kept for the next (its imports are paid once); None
    where none may be started (:func:`allow_helper_process`)."""
    global _HELPER
    import multiprocessing

    if _HELPER is None:
        if not _HELPER_ALLOWED or not _spawns_python() or multiprocessing.current_process().daemon:
            return None
        from concurrent.futures import ProcessPoolExecutor

        _HELPER = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
        atexit.register(_stop_helper)
    return _HELPER


def _spawns_python() -> bool:
    """Whether a ``spawn`` process started from here is a Python: not under an interpreter that
    is not Python (FreeCAD's own, whose executable would start FreeCAD)."""
    import sys

    return Path(sys.executable).name.lower().startswith("python")


def _stop_helper() -> None:
    """At exit: the helper process stopped while this interpreter is whole (left to the garbage
    collector, its pool's clean-up runs after the modules it needs are gone, and prints a traceback)."""
    global _HELPER
    if _HELPER is not None:
        _HELPER.shutdown(wait=True, cancel_futures=True)
        _HELPER = None


def _timed_work(work: Callable, args: tuple, keywords: dict | None = None):
    """``work(*args, **keywords)`` in a spawned process (the helper, a :class:`DocumentProcess`):
    (its value, its seconds, None), or (None, seconds, the message) of the :class:`RemanuError`
    it raised (which crosses back as text: its subclasses are built from other arguments than
    their message)."""
    t0 = time.perf_counter()
    try:
        value = work(*args, **(keywords or {}))
    except RemanuError as exc:
        return None, time.perf_counter() - t0, str(exc)
    return value, time.perf_counter() - t0, None


class _HelperResult:
    """The future :func:`_beside_process` returns."""

    def __init__(self, future, timings: dict, stage: str):
        self._future, self._timings, self._stage = future, timings, stage

    def result(self):
        from concurrent.futures.process import BrokenProcessPool

        global _HELPER
        try:
            value, seconds, refused = self._future.result()
        except Exception as exc:
            if isinstance(exc, BrokenProcessPool):  # the helper died (killed, out of memory): a new one next time
                broken, _HELPER = _HELPER, None
                if broken is not None:
                    broken.shutdown(wait=False, cancel_futures=True)
            _raise_from_stage(self._stage, exc)
        self._timings[self._stage] = self._timings.get(self._stage, 0.0) + seconds
        if refused is not None:
            raise RemanuError(refused)
        return value


def _ready(work: Callable) -> None:
    """Nothing: handed ``work`` (a document writer, a helper's work), the process has imported its
    module (and with it what the work needs) before the work comes."""


def start_helper() -> None:
    """Start the helper process now, where one may be (:func:`allow_helper_process`): its start
    and imports are then done, beside what this process does meanwhile, when the first work comes
    (``replan`` starts it once it has read the as-built scan, and tunes in it)."""
    pool = _helper_pool()
    if pool is not None:
        pool.submit(_ready, _tune_alone)


#: How much lower the document process runs than the planning (``os.nice``): what it makes ahead
#: (:meth:`DocumentProcess.prepare`) then takes what the tuning leaves of 2 cores, not half of it.
DOCUMENT_NICENESS = 10


def _yielding() -> None:
    """The document process's start: below the planning (:data:`DOCUMENT_NICENESS`)."""
    import os

    if hasattr(os, "nice"):
        os.nice(DOCUMENT_NICENESS)


class DocumentProcess:
    """A fresh Python process (``spawn``: nothing of this one's threads is inherited) that writes
    one plan's document with ``document_writer``: started early, it imports the writer's modules
    while this process plans; :meth:`submit` hands it the plan. FreeCAD holds Python's lock while
    it builds, so a thread would not overlap the rest of the writing; a process does. Under an
    interpreter that is not Python (FreeCAD's own, whose executable would start FreeCAD),
    ``started`` is False and the caller writes the document itself."""

    def __init__(self, document_writer: DocumentWriter):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.writer = document_writer
        self.started = _spawns_python()
        self._pool = None
        if self.started:
            self._pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_yielding)
            self._pool.submit(_ready, document_writer)

    def prepare(self, inspection: Inspection) -> None:
        """Hand the process the ``inspection`` the plan is being made from, so that it makes what
        the document needs of it alone (the writer's ``prepare``, when it has one) while this
        process plans. Nothing waits for it: :meth:`submit`'s work comes after it, and a failure
        in it only leaves the writer to do it all."""
        prepare = getattr(self.writer, "prepare", None)
        if self._pool is not None and prepare is not None:
            self._pool.submit(_timed_work, prepare, (inspection,))

    def submit(self, the_plan: Plan, path: Path, defects_step: Path) -> Callable:
        """Start writing; returns a function that waits for it: (the writer's value, its seconds),
        or raises what the writer raised (a :class:`RemanuError` with its message)."""
        future = self._pool.submit(_timed_work, self.writer, (the_plan, Path(path)),
                                   {"defects_step": Path(defects_step)})
        self.close()

        def result():
            name, seconds, refused = future.result()
            if refused is not None:
                raise RemanuError(refused)
            return name, seconds
        return result

    def close(self) -> None:
        """No more work for the process: it ends when its task is done."""
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None


class _timer:
    """One stage of the pipeline: its time (s) added to ``timings[stage]``; an unexpected exception
    escaping it raised as an :class:`InternalError` naming the stage (:func:`errors.stage_error`:
    a RemanuError and KeyboardInterrupt pass unchanged)."""

    def __init__(self, timings: dict, stage: str):
        self.timings, self.stage = timings, stage

    def __enter__(self):
        progress.started(self.stage)
        self.t0 = time.perf_counter()

    def __exit__(self, exc_type, exc, tb):
        seconds = time.perf_counter() - self.t0
        self.timings[self.stage] = self.timings.get(self.stage, 0.0) + seconds
        progress.finished(self.stage, seconds)
        if isinstance(exc, Exception):
            from .errors import stage_error

            reported = stage_error(self.stage, exc)
            if reported is not exc:
                raise reported from exc


#: The scan's deviation map in a job folder: what a re-scan's metal is measured against (``replan``).
DEVIATION_MAP = "deviation.npz"


def write_deviation_map(the_plan: Plan, out: Path) -> list[str]:
    """``out``/deviation.npz: the map of the scan the plan was made from (the as-built scan's, for
    a re-plan), on which ``replan`` measures what a later scan gained (:meth:`defect.DeviationMap.grid_arrays`);
    nothing for a map all round a closed surface or without a single chart."""
    dmap = the_plan.inspection.deviation
    if type(dmap) is not defect_mod.DeviationMap or dmap.closed:
        return []
    write_npz_atomic(Path(out) / DEVIATION_MAP, dmap.grid_arrays())
    return [DEVIATION_MAP]


def write_npz_atomic(path: Path, arrays: dict) -> None:
    """Write ``arrays`` as a compressed .npz through a temporary file in the same folder, then
    rename (never half a file), as :func:`write_json_atomic` writes JSON."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.npz")
    try:
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, path)
    except BaseException:
        if tmp.exists():
            tmp.unlink()
        raise


def write_json_atomic(path: Path, obj) -> None:
    """Write JSON through a temporary file in the same folder, then rename (never half a file)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(obj, fh, indent=2, default=_json_default)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
