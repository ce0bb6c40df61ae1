"""The Remanu document objects: a RepairJob group and one object per pipeline stage.

Scan -> Nominal -> Deviation -> Defects (-> Defect solids) -> Layers -> Beads -> Simulation (<- Tool,
Base) -> Program. Each links its input with a PropertyLink, so FreeCAD recomputes what depends
on a changed parameter and nothing else; each maps its properties to one call of
:mod:`..cad.stages` (the engine's pipeline cut at these boundaries) and shows the result through
:mod:`..cad.shapes`. Coordinates are the scanner's (the scan file's frame), mm.

The proxy classes' module path is stored in saved documents: keep this module where it is.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import FreeCAD

from ..cad import shapes, stages
from ..engine.errors import RemanuError
from ..engine.frames import Frame
from .base import QT_TRANSLATE_NOOP as _tr
from .base import Defaults, Input, Prop, StageObject, attach_view, file_stamp

FRAME_KEYS = ("X", "Y", "Z", "A", "B", "C")


def _frame_props(what: str, output_when: str) -> tuple[Prop, ...]:
    length, angle = "App::PropertyDistance", "App::PropertyAngle"
    doc = f"{what} (KUKA X, Y, Z mm, A, B, C deg); {output_when}"
    return tuple(Prop(length if k in "XYZ" else angle, k, doc, default=0.0, arg=k.lower()) for k in FRAME_KEYS)


def _units() -> tuple[str, ...]:
    from ..engine.cloud import UNIT_SCALE

    return tuple(UNIT_SCALE)


def _nominal_kinds() -> tuple[str, ...]:
    from ..engine.nominal import FITTERS

    return tuple(FITTERS)


def frame_values(frame: Frame | None) -> dict:
    """{"X": .., "C": ..} of a frame (for the factories)."""
    return {} if frame is None else dict(zip(FRAME_KEYS, frame.to_kuka()))


def _frame_of(args: dict) -> Frame:
    return Frame.from_kuka(*(args[k.lower()] for k in FRAME_KEYS))


class Scan(StageObject):
    """The scan file, read (units converted to mm) and cleaned of outliers."""

    TYPE, NAME, ICON = "Points::FeaturePython", "Scan", "scan.svg"
    PROPERTIES = (
        Prop("App::PropertyFile", "File",
             _tr("App::Property", "Scan file: PLY, PCD, XYZ/ASC/CSV/TXT/PTS point lists, STL or OBJ meshes"),
             default="", arg="path"),
        Prop("App::PropertyEnumeration", "Units",
             _tr("App::Property", "Length unit of the file (auto: mm unless the format or the part's size says else)"),
             default="auto", arg="units", choices=lambda: ("auto", *_units())),
        Prop("App::PropertyLength", "MarkerDiameter",
             _tr("App::Property", "Diameter of the cell's tooling balls, whose points are left out (0: none)"),
             default=0.0, arg="marker_diameter_mm"),
        Prop("App::PropertyInteger", "Neighbours",
             _tr("App::Property", "Outlier removal: neighbours whose mean distance is compared"),
             default=16, arg="nb_neighbors"),
        Prop("App::PropertyFloat", "StdRatio",
             _tr("App::Property", "Outlier removal: standard deviations above the mean that make an outlier"),
             default=3.0, arg="std_ratio"),
        Prop("App::PropertyInteger", "PointsRead", _tr("App::Property", "Points in the file"), default=0, output=True),
        Prop("App::PropertyInteger", "PointsKept", _tr("App::Property", "Points after outlier removal"),
             default=0, output=True),
        Prop("App::PropertyString", "UnitsNote", _tr("App::Property", "How the units were decided"),
             default="", output=True),
        Prop("App::PropertyInteger", "Markers", _tr("App::Property", "Tooling balls found and left out"),
             default=0, output=True),
    )

    def compute(self, obj, args, **inputs):
        units = None if args["units"] == "auto" else args["units"]
        return stages.read_scan(self.path(obj), units, args["nb_neighbors"], args["std_ratio"],
                                args["marker_diameter_mm"] or None)

    def show(self, obj, result, **inputs):
        obj.Points = shapes.point_kernel(shapes.display_points(result.scan.points))
        self.put(obj, PointsRead=int(result.points_read), PointsKept=len(result.scan),
                 UnitsNote=result.scan.units_note, Markers=len(result.markers))

    def fingerprint(self, obj):
        return file_stamp(self.path(obj))

    @staticmethod
    def path(obj) -> str:
        """The scan file; when it has moved with the document, the file of that name beside it."""
        path = obj.File
        if path and not os.path.isfile(path) and obj.Document.FileName:
            beside = os.path.join(os.path.dirname(obj.Document.FileName), os.path.basename(path))
            if os.path.isfile(beside):
                return beside
        if not path:
            raise RemanuError("no scan file given (property File)")
        return path


class Nominal(StageObject):
    """The surface the part should have, fitted to the scan (robust plane)."""

    TYPE, NAME, ICON = "Part::FeaturePython", "Nominal", "nominal.svg"
    INPUTS = (Input("Scan", _tr("App::Property", "The scan the nominal is fitted to")),)
    PROPERTIES = (
        Prop("App::PropertyEnumeration", "Kind",
             _tr("App::Property", "Nominal surface: plane, cylinder, sphere, cone, freeform or auto (the simplest that fits)"),
             default="plane", arg="kind", choices=lambda: tuple(_nominal_kinds())),
        Prop("App::PropertyLength", "Rms", _tr("App::Property", "RMS distance of the inliers from the fit"),
             default=0.0, output=True),
        Prop("App::PropertyFloat", "InlierFraction", _tr("App::Property", "Share of the points used in the fit"),
             default=0.0, output=True),
        Prop("App::PropertyVector", "Origin", _tr("App::Property", "Origin of the part frame (scanner frame, mm)"),
             output=True),
        Prop("App::PropertyVector", "Normal", _tr("App::Property", "Outward normal (out of the material)"),
             output=True),
    )

    def compute(self, obj, args, Scan):
        return stages.fit_nominal(Scan, args["kind"])

    def show(self, obj, result, **inputs):
        n = result.nominal
        obj.Shape = shapes.nominal_shape(n, shapes.display_points(result.scan.points, 20_000))
        self.put(obj, Rms=n.rms_mm, InlierFraction=n.inlier_fraction,
                 Origin=FreeCAD.Vector(*map(float, n.origin)), Normal=FreeCAD.Vector(*map(float, n.normal)))


class Deviation(StageObject):
    """The scan's signed deviation from the nominal on a grid; drawn as the scan points coloured
    by their deviation (blue: material missing)."""

    TYPE, NAME, ICON = "Points::FeaturePython", "Deviation", "deviation.svg"
    INPUTS = (Input("Nominal", _tr("App::Property", "The fitted nominal")),)
    PROPERTIES = (
        Prop("App::PropertyLength", "CellSize", _tr("App::Property", "Edge of the deviation map's cells"),
             default=lambda d: d.process.map_cell_mm, arg="cell_mm"),
        Prop("App::PropertyLength", "ColorRange",
             _tr("App::Property", "Deviation drawn at full colour (0: the deepest defect's depth)"), default=0.0),
        Prop("App::PropertyLength", "ColorBand",
             _tr("App::Property", "Deviations smaller than this are drawn grey"), default=0.1),
        Prop("App::PropertyDistance", "MinDeviation", _tr("App::Property", "Lowest cell of the map"),
             default=0.0, output=True),
        Prop("App::PropertyDistance", "MaxDeviation", _tr("App::Property", "Highest cell of the map"),
             default=0.0, output=True),
        Prop("App::PropertyColorList", "Colors", _tr("App::Property", "Colour of each drawn point"),
             output=True, hidden=True),
    )

    def compute(self, obj, args, Nominal):
        return stages.map_deviation(Nominal, args["cell_mm"])

    def show(self, obj, result, **inputs):
        import numpy as np

        points = shapes.display_points(result.scan.points)
        grid = result.deviation.deviation
        low, high = float(np.nanmin(grid)), float(np.nanmax(grid))
        limit = obj.ColorRange.Value or max(-low, 0.5)
        obj.Points = shapes.point_kernel(points)
        obj.Colors = shapes.deviation_colors(result.nominal.signed_deviation(points), limit, obj.ColorBand.Value)
        self.put(obj, MinDeviation=low, MaxDeviation=high)


class Defects(StageObject):
    """The defects: connected regions deeper than the threshold; outlined on the nominal. Each
    defect gets a Defect solid (made and removed as the count changes, see :meth:`sync`)."""

    TYPE, NAME, ICON = "Part::FeaturePython", "Defects", "defects.svg"
    INPUTS = (Input("Deviation", _tr("App::Property", "The deviation map")),)
    PROPERTIES = (
        Prop("App::PropertyLength", "Threshold", _tr("App::Property", "Depth below the nominal that is a defect"),
             default=lambda d: d.process.defect_threshold_mm, arg="threshold_mm"),
        Prop("App::PropertyArea", "MinArea", _tr("App::Property", "Smaller regions are not defects"),
             default=lambda d: d.process.min_defect_area_mm2, arg="min_area_mm2"),
        Prop("App::PropertyLength", "Margin",
             _tr("App::Property", "Rim around each region counted in its volume (the shallow edge)"),
             default=3.0, arg="rim_mm"),
        Prop("App::PropertyInteger", "Count", _tr("App::Property", "Defects found"), default=0, output=True),
        Prop("App::PropertyVolume", "TotalVolume", _tr("App::Property", "Missing material of all defects"),
             default=0.0, output=True),
        Prop("App::PropertyStringList", "Summary", _tr("App::Property", "One line per defect"),
             default=[], output=True),
    )

    def compute(self, obj, args, Deviation):
        return stages.find_defects(Deviation, **args)

    def show(self, obj, result, **inputs):
        from ..engine.layers import cells_to_region

        ins = result.inspection
        obj.Shape = shapes.outline_shape(ins.nominal, [
            (cells_to_region(ins.deviation, d.rows[d.core], d.cols[d.core]), 0.0) for d in ins.defects])
        self.put(obj, Count=len(ins.defects), TotalVolume=sum(d.volume_mm3 for d in ins.defects),
                 Summary=ins.summary_lines()[3:])

    def solids(self, obj) -> list:
        """The Defect objects that take their defect from this one, by id."""
        return sorted((o for o in obj.InList if isinstance(getattr(o, "Proxy", None), Defect)),
                      key=lambda o: o.DefectId)

    def sync(self, obj) -> list:
        """One Defect solid per defect found: made for new ids, removed for ids no longer found.
        Call outside a recompute (it adds and removes objects)."""
        count = len(self.result(obj).inspection.defects)
        solids = self.solids(obj)
        for extra in [o for o in solids if o.DefectId > count]:
            obj.Document.removeObject(extra.Name)
        have = {o.DefectId for o in solids}
        job = find_job(obj)
        for defect_id in range(1, count + 1):
            if defect_id not in have:
                Defect.create(job or obj.Document, inputs={"Defects": obj}, DefectId=defect_id,
                              name=f"Defect{defect_id}")
        return self.solids(obj)


class Defect(StageObject):
    """One defect's missing material as a solid (nominal on top, scanned surface below)."""

    TYPE, NAME, ICON = "Part::FeaturePython", "Defect", "defect.svg"
    INPUTS = (Input("Defects", _tr("App::Property", "The defects this one is taken from")),)
    PROPERTIES = (
        Prop("App::PropertyInteger", "DefectId", _tr("App::Property", "Number of the defect (1: the largest)"),
             default=1, arg="defect_id"),
        Prop("App::PropertyVolume", "Volume", _tr("App::Property", "Missing material (integral of the depth)"),
             default=0.0, output=True),
        Prop("App::PropertyLength", "MaxDepth", _tr("App::Property", "Depth at the bottom"), default=0.0, output=True),
        Prop("App::PropertyArea", "Area", _tr("App::Property", "Area below the nominal"), default=0.0, output=True),
        Prop("App::PropertyVector", "Centroid", _tr("App::Property", "Centroid (scanner frame)"), output=True),
    )

    def compute(self, obj, args, Defects):
        from ..engine.defect import defect_solid

        ins = Defects.inspection
        found = [d for d in ins.defects if d.id == args["defect_id"]]
        if not found:
            raise RemanuError(f"defect {args['defect_id']} is not found any more ({len(ins.defects)} defects)")
        return found[0], defect_solid(ins.deviation, found[0])

    def show(self, obj, result, **inputs):
        d, mesh = result
        obj.Shape = shapes.solid_from_mesh(mesh)
        self.put(obj, Volume=d.volume_mm3, MaxDepth=d.max_depth_mm, Area=d.area_mm2,
                 Centroid=FreeCAD.Vector(*map(float, d.centroid)))
        obj.Label = f"Defect {d.id}"


class Layers(StageObject):
    """Deposition layers parallel to the nominal; drawn as each layer's outline at its top."""

    TYPE, NAME, ICON = "Path::FeaturePython", "Layers", "layers.svg"
    INPUTS = (Input("Defects", _tr("App::Property", "The defects to fill")),)
    PROPERTIES = (
        Prop("App::PropertyString", "Preset", _tr("App::Property", "Process preset: a bundled name or a JSON file"),
             default=lambda d: d.preset, arg="preset"),
        Prop("App::PropertyLength", "LayerHeight", _tr("App::Property", "Height of one deposition layer"),
             default=lambda d: d.process.layer_height_mm, arg="layer_height_mm"),
        Prop("App::PropertyLength", "Overbuild", _tr("App::Property", "Material left above the nominal to machine off"),
             default=lambda d: d.process.overbuild_mm, arg="overbuild_mm"),
        Prop("App::PropertyEnumeration", "HeightRule",
             _tr("App::Property", "even: equal layers; remainder: the last takes what is left; full: all full height"),
             default="even", arg="heights", choices=("even", "remainder", "full")),
        Prop("App::PropertyInteger", "LayerCount", _tr("App::Property", "Layers of all defects"), default=0, output=True),
        Prop("App::PropertyFloatList", "Heights", _tr("App::Property", "Height of each layer (mm)"),
             default=[], output=True),
    )

    def compute(self, obj, args, Defects):
        return stages.slice_layers(Defects, **args)

    def show(self, obj, result, **inputs):
        layers = [layer for _, ls in result.sliced for layer in ls]
        obj.Path = shapes.outline_path(result.nominal, [(L.region, L.top_mm) for L in layers])
        self.put(obj, LayerCount=len(layers), Heights=[float(L.height_mm) for L in layers])


class Beads(StageObject):
    """Weld beads of every layer, planned against the predicted surface; drawn as the torch's
    path (A, B, C: its orientation), with the predicted flatness of the repaired surface."""

    TYPE, NAME, ICON = "Path::FeaturePython", "Beads", "beads.svg"
    INPUTS = (Input("Layers", _tr("App::Property", "The layers to fill with beads")),)
    PROPERTIES = (
        Prop("App::PropertyEnumeration", "Pattern",
             _tr("App::Property", "zigzag: every other pass backwards; one_way: all passes the same way"),
             default="zigzag", arg="pattern", choices=("zigzag", "one_way")),
        Prop("App::PropertyEnumeration", "Alternate",
             _tr("App::Property", "Between layers: reverse the start side, cross (also turn 90 deg) or none"),
             default="reverse", arg="alternate", choices=("reverse", "cross", "none")),
        Prop("App::PropertyBool", "AutoAngle",
             _tr("App::Property", "Raster along the defect's long axis (else RasterAngle)"), default=True, arg="auto_angle"),
        Prop("App::PropertyAngle", "RasterAngle", _tr("App::Property", "Pass direction from the part's u axis"),
             default=0.0, arg="angle_deg"),
        Prop("App::PropertyLength", "CentreSpacing", _tr("App::Property", "Distance between neighbouring bead centres"),
             default=lambda d: d.process.centre_spacing_mm, arg="centre_spacing_mm"),
        Prop("App::PropertyFloat", "OverlapRatio", _tr("App::Property", "Bead overlap (w - L) / w"),
             default=lambda d: d.process.overlap_ratio, arg="overlap_ratio"),
        Prop("App::PropertySpeed", "TravelSpeed", _tr("App::Property", "Welding travel speed"),
             default=lambda d: d.process.travel_speed_m_min, arg="travel_speed_m_min", unit="m/min"),
        Prop("App::PropertyInteger", "BeadCount", _tr("App::Property", "Beads of all layers"), default=0, output=True),
        Prop("App::PropertyLength", "PathLength", _tr("App::Property", "Welded length"), default=0.0, output=True),
        Prop("App::PropertyVolume", "DepositVolume", _tr("App::Property", "Metal laid (length x bead area)"),
             default=0.0, output=True),
        Prop("App::PropertyLength", "Flatness",
             _tr("App::Property", "Predicted peak-to-valley of the repaired surface (worst defect)"),
             default=0.0, output=True),
        Prop("App::PropertyDistance", "MinOverbuild",
             _tr("App::Property", "Predicted lowest point of the repair above the nominal"), default=0.0, output=True),
        Prop("App::PropertyArea", "UnderfillArea", _tr("App::Property", "Predicted area left below the nominal"),
             default=0.0, output=True),
        Prop("App::PropertyFloat", "ArcTime", _tr("App::Property", "Arc-on time (s)"), default=0.0, output=True),
    )

    def compute(self, obj, args, Layers):
        auto, angle = args.pop("auto_angle"), args.pop("angle_deg")
        return stages.plan_beads(Layers, angle_deg=None if auto else angle, **args)

    def show(self, obj, result, **inputs):
        from ..engine import toolpath
        from ..engine.frames import Frame

        beads = [b for dp in result.defect_plans for b in dp.beads]
        passes = toolpath.weld_passes(beads, result.nominal, Frame.identity(), result.process)
        obj.Path = shapes.weld_path(passes)
        preds = [dp.prediction for dp in result.defect_plans]
        length = sum(b.length_mm for b in beads)
        self.put(obj, BeadCount=len(beads), PathLength=length, DepositVolume=length * result.process.bead_area_mm2,
                 Flatness=max((p.flatness_mm for p in preds), default=0.0),
                 MinOverbuild=min((p.min_overbuild_mm for p in preds), default=0.0),
                 UnderfillArea=sum(p.underfill_area_mm2 for p in preds),
                 ArcTime=length / result.process.travel_speed_mm_s)


class Tool(StageObject):
    """The torch TCP in the flange frame (KUKA $TOOL): calibrated from flange poses touching one
    fixed tip when Poses are given (X..C then follow), else typed in."""

    NAME, ICON = "Tool", "tool.svg"
    PROPERTIES = _frame_props("TCP in the flange frame", "calibrated when Poses are given") + (
        Prop("App::PropertyString", "Poses",
             _tr("App::Property", "Flange poses touching the tip: JSON [[x, y, z, a, b, c], ...] (robot base frame)"),
             default="[]", arg="poses"),
        Prop("App::PropertyString", "PlanePose",
             _tr("App::Property", "Flange pose with the torch perpendicular to base XY: [x, y, z, a, b, c] or empty"),
             default="", arg="plane_pose"),
        Prop("App::PropertyLength", "Rms", _tr("App::Property", "RMS residual of the poses used"), default=0.0, output=True),
        Prop("App::PropertyLength", "MaxResidual", _tr("App::Property", "Largest residual of the poses used"),
             default=0.0, output=True),
        Prop("App::PropertyFloatList", "Residuals", _tr("App::Property", "Residual of each pose (mm)"),
             default=[], output=True),
        Prop("App::PropertyInteger", "SuspectPose", _tr("App::Property", "Pose left out as bad (1-based; 0: none)"),
             default=0, output=True),
        Prop("App::PropertyString", "Conditioning", _tr("App::Property", "How well the poses fix the TCP"),
             default="", output=True),
    )

    def compute(self, obj, args, **inputs):
        from ..engine.calibration import calibrate_tcp

        poses = _json(args["poses"], "Poses") or []
        if not poses:
            return _frame_of(args), None
        plane = _json(args["plane_pose"], "PlanePose")
        cal = calibrate_tcp([Frame.from_kuka(*row) for row in poses],
                            plane_pose=Frame.from_kuka(*plane) if plane else None)
        return cal.tool, cal

    def show(self, obj, result, **inputs):
        frame, cal = result
        for key in FRAME_KEYS:
            obj.setEditorMode(key, 1 if cal is not None else 0)
        if cal is None:
            self.put(obj, Rms=0.0, MaxResidual=0.0, Residuals=[], SuspectPose=0, Conditioning="")
            return
        self.put(obj, **frame_values(frame))
        self.put(obj, Rms=cal.rms_mm, MaxResidual=cal.max_residual_mm, Residuals=[float(r) for r in cal.residuals_mm],
                 SuspectPose=cal.suspect_pose or 0, Conditioning=cal.conditioning_words())


class CellFrame(StageObject):
    """The scanner frame in robot base coordinates (KUKA $BASE): calibrated from markers measured
    in both when Markers are given (X..C then follow), else typed in."""

    NAME, ICON = "Base", "frame.svg"
    INPUTS = (Input("Target", _tr("App::Property", "Defects: the expected error is given at the largest"),
                    required=False, kind="Defects"),)
    PROPERTIES = _frame_props("Scanner frame in robot base coordinates", "calibrated when Markers are given") + (
        Prop("App::PropertyString", "Markers",
             _tr("App::Property", 'Marker centres: JSON {"scanner": {id: [x, y, z]}, "robot": {id: [x, y, z]}}'),
             default="{}", arg="markers"),
        Prop("App::PropertyLength", "Fle",
             _tr("App::Property", "Marker localisation error if known (0: estimated from the residuals)"),
             default=0.0, arg="fle_mm"),
        Prop("App::PropertyLength", "Rms", _tr("App::Property", "RMS marker residual"), default=0.0, output=True),
        Prop("App::PropertyLength", "Tre", _tr("App::Property", "Expected error at the target (RMS)"),
             default=0.0, output=True),
        Prop("App::PropertyStringList", "Outliers", _tr("App::Property", "Markers left out as wrong"),
             default=[], output=True),
        Prop("App::PropertyStringList", "Residuals", _tr("App::Property", "Residual of each marker"),
             default=[], output=True),
    )

    def compute(self, obj, args, Target):
        from ..engine.calibration import calibrate_frame

        markers = _json(args["markers"], "Markers") or {}
        if not markers:
            return _frame_of(args), None
        defects = Target.inspection.defects if Target is not None else []
        cal = calibrate_frame(markers.get("scanner", {}), markers.get("robot", {}),
                              target=defects[0].centroid if defects else None, fle_mm=args["fle_mm"] or None)
        return cal.frame, cal

    def show(self, obj, result, **inputs):
        frame, cal = result
        for key in FRAME_KEYS:
            obj.setEditorMode(key, 1 if cal is not None else 0)
        if cal is None:
            self.put(obj, Rms=0.0, Tre=0.0, Outliers=[], Residuals=[])
            return
        self.put(obj, **frame_values(frame))
        self.put(obj, Rms=cal.rms_mm, Tre=cal.tre_mm, Outliers=cal.outliers,
                 Residuals=[f"{i} {r:.4f} mm" for i, r in zip(cal.ids, cal.residuals_mm)])


def _robots() -> tuple[str, ...]:
    from ..engine.robot.model import bundled_robots

    return tuple(bundled_robots())


class Simulation(StageObject):
    """The robot program on the robot: reach, joint limits and speeds, collisions and clearance,
    cycle time."""

    NAME, ICON = "Simulation", "simulation.svg"
    INPUTS = (Input("Beads", _tr("App::Property", "The beads to weld")),
              Input("Tool", _tr("App::Property", "Torch TCP (empty: the robot model's default tool)"), required=False),
              Input("Base", _tr("App::Property", "Scanner-to-robot frame (empty: part at the robot's work position)"),
                    required=False, kind="CellFrame"))
    PROPERTIES = (
        Prop("App::PropertyEnumeration", "Robot", _tr("App::Property", "Robot model"),
             default=lambda d: d.robot, arg="robot", choices=_robots),
        Prop("App::PropertyBool", "Reachable", _tr("App::Property", "Every pass reachable within limits and speeds"),
             default=False, output=True),
        Prop("App::PropertyBool", "Safe", _tr("App::Property", "Safe to run: the post writes a program"),
             default=False, output=True),
        Prop("App::PropertyAngle", "MinJointMargin", _tr("App::Property", "Smallest distance of an axis from its limit"),
             default=0.0, output=True),
        Prop("App::PropertyFloat", "MaxJointSpeedRatio", _tr("App::Property", "Largest axis speed over its maximum"),
             default=0.0, output=True),
        Prop("App::PropertyFloat", "CycleTime", _tr("App::Property", "Cycle time (s, a lower bound)"),
             default=0.0, output=True),
        Prop("App::PropertyFloat", "ArcTime", _tr("App::Property", "Arc-on time (s)"), default=0.0, output=True),
        Prop("App::PropertyFloat", "AirTime", _tr("App::Property", "Air moves (s)"), default=0.0, output=True),
        Prop("App::PropertyFloat", "DwellTime", _tr("App::Property", "Arc on/off and interpass dwells (s)"),
             default=0.0, output=True),
        Prop("App::PropertyBool", "CollisionFree", _tr("App::Property", "No contact of torch, links and obstacles"),
             default=True, output=True),
        Prop("App::PropertyLength", "Clearance",
             _tr("App::Property", "Smallest distance of torch and links from the obstacles (0: not checked)"),
             default=0.0, output=True),
        Prop("App::PropertyStringList", "ClearanceAt", _tr("App::Property", "Smallest clearance of each body and where"),
             default=[], output=True),
        Prop("App::PropertyInteger", "Passes", _tr("App::Property", "Weld passes"), default=0, output=True),
        Prop("App::PropertyString", "FramePlacement", _tr("App::Property", "Which base frame the program uses"),
             default="", output=True),
        Prop("App::PropertyStringList", "Problems", _tr("App::Property", "Why the plan is not safe to run"),
             default=[], output=True),
    )

    def compute(self, obj, args, Beads, Tool, Base):
        return stages.plan_program(Beads, robot=args["robot"], tool=Tool[0] if Tool else None,
                                   base=Base[0] if Base else None)

    def show(self, obj, result, **inputs):
        plan, sim = result.plan, result.plan.simulation
        self.put(obj, Safe=plan.safe, Problems=list(plan.problems), FramePlacement=plan.placement,
                 Passes=len(plan.program.passes))
        if sim is None:
            self.put(obj, Reachable=True, MinJointMargin=0.0, MaxJointSpeedRatio=0.0, CycleTime=0.0, ArcTime=0.0,
                     AirTime=0.0, DwellTime=0.0, CollisionFree=True, Clearance=0.0, ClearanceAt=[])
            return
        margin = sim.min_joint_margin_deg if math.isfinite(sim.min_joint_margin_deg) else 0.0
        clearance = sim.min_clearance_mm if math.isfinite(sim.min_clearance_mm) else 0.0
        self.put(obj, Reachable=sim.reachable, MinJointMargin=margin, MaxJointSpeedRatio=sim.max_joint_speed_ratio,
                 CycleTime=sim.cycle_time_s, ArcTime=sim.arc_time_s, AirTime=sim.air_time_s,
                 DwellTime=sim.dwell_time_s, CollisionFree=sim.collision_free, Clearance=clearance,
                 ClearanceAt=[f"{body}: {c['mm']:.1f} mm at {c.get('where', '?')}" for body, c in sim.clearance.items()])


class Program(StageObject):
    """The KUKA KRL program (the post's output), rendered in memory; :meth:`write` writes it. A
    plan that is not safe to run gets no program."""

    NAME, ICON = "Program", "program.svg"
    INPUTS = (Input("Simulation", _tr("App::Property", "The simulated plan")),)
    PROPERTIES = (
        Prop("App::PropertyString", "ProgramName", _tr("App::Property", "KRL program name (the .src/.dat file names)"),
             default="REPAIR", arg="name"),
        Prop("App::PropertyInteger", "ToolNumber", _tr("App::Property", "TOOL_DATA number the program selects"),
             default=1, arg="tool_number"),
        Prop("App::PropertyInteger", "BaseNumber", _tr("App::Property", "BASE_DATA number the program selects"),
             default=1, arg="base_number"),
        Prop("App::PropertyEnumeration", "ArcMode",
             _tr("App::Property", "Arc switching: digital outputs with waits, or KUKA.ArcTech"),
             default="digital", arg="mode", choices=("digital", "arctech")),
        Prop("App::PropertyInteger", "ArcOnOutput", _tr("App::Property", "$OUT number that starts the arc"),
             default=1, arg="arc_on_output"),
        Prop("App::PropertyInteger", "ArcOkInput",
             _tr("App::Property", "$IN number waited for after arc on (0: no wait)"), default=1, arg="arc_ok_input"),
        Prop("App::PropertyPath", "OutputFolder",
             _tr("App::Property", "Folder the program is written to (empty: the document's folder)"),
             default=lambda d: d.output_folder, arg="out"),
        Prop("App::PropertyStringList", "Files", _tr("App::Property", "Files of the program"), default=[], output=True),
        Prop("App::PropertyString", "Source", _tr("App::Property", "The main .src file"), default="", output=True),
        Prop("App::PropertyBool", "Safe", _tr("App::Property", "The plan passed simulation and prediction"),
             default=False, output=True),
    )

    def compute(self, obj, args, Simulation):
        args["arc_ok_input"] = args["arc_ok_input"] or None
        args["out"] = self.folder(obj, args["out"])
        plan = stages.post_plan(Simulation, **args)
        return plan, stages.render_post(plan)

    def show(self, obj, result, **inputs):
        plan, files = result
        self.put(obj, Files=list(files), Source=next(iter(files.values()), ""), Safe=plan.safe)

    def fingerprint(self, obj):
        return None if obj.OutputFolder else obj.Document.FileName

    @staticmethod
    def folder(obj, folder: str) -> str:
        if folder:
            return folder
        return os.path.dirname(obj.Document.FileName) if obj.Document.FileName else os.getcwd()

    def write(self, obj) -> list[str]:
        """Write the rendered program (nothing for an unsafe plan); returns the paths written."""
        from ..engine.post import krl

        plan, files = self.result(obj)
        if not files:
            return []
        out = Path(plan.spec.out)
        out.mkdir(parents=True, exist_ok=True)
        return [str(p) for p in krl.write_files_atomically({out / name: text for name, text in files.items()})]


def _json(text: str, what: str):
    if not text or not text.strip():
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise RemanuError(f"{what} is not JSON: {exc}") from None


STAGES = (Scan, Nominal, Deviation, Defects, Defect, Layers, Beads, Tool, CellFrame, Simulation, Program)


# --- the job -----------------------------------------------------------------------------------------
class RepairJob:
    """A repair job: the group holding one object per stage (like CAM's Job)."""

    ICON = "job.svg"

    def __init__(self, obj):
        obj.Proxy = self

    @classmethod
    def create(cls, doc, name: str = "RepairJob", label: str | None = None):
        obj = doc.addObject("App::DocumentObjectGroupPython", name)
        cls(obj)
        if label:
            obj.Label = label
        attach_view(obj)
        return obj

    def adopt(self, obj, child) -> None:
        """Take ``child`` into the job and link it as the input of the members that take its
        kind and have none yet (a Tool made after the Simulation)."""
        obj.addObject(child)
        kind = type(child.Proxy).__name__
        for member in obj.Group:
            for link in getattr(member.Proxy, "INPUTS", ()):
                if member is not child and link.takes == kind and getattr(member, link.name) is None:
                    setattr(member, link.name, child)

    def member(self, obj, kind: str):
        """The job's first object of class name ``kind``, or None."""
        return next((o for o in obj.Group if type(getattr(o, "Proxy", None)).__name__ == kind), None)

    def execute(self, obj):
        pass

    def onDocumentRestored(self, obj):
        attach_view(obj)

    def __getstate__(self):
        return {"type": "RepairJob", "version": 1}

    def __setstate__(self, state):
        pass

    def dumps(self):
        return self.__getstate__()

    def loads(self, state):
        self.__setstate__(state)


def is_job(obj) -> bool:
    return isinstance(getattr(obj, "Proxy", None), RepairJob)


def find_job(obj):
    """The RepairJob holding ``obj`` (or ``obj`` itself), or None."""
    if obj is None:
        return None
    if is_job(obj):
        return obj
    return next((o for o in obj.InList if is_job(o)), None)


def stage(job, cls):
    """The first object of type ``cls`` in ``job``, or None."""
    return job.Proxy.member(job, cls.__name__) if job else None


def build_job(doc, spec, plan=None, defaults: Defaults | None = None):
    """The whole job of ``spec`` (an engine JobSpec) as objects in ``doc``; with ``plan`` (that
    spec's computed plan) every object takes its result from the plan instead of computing it.
    Recompute the document afterwards."""
    defaults = defaults or Defaults.from_preferences(preset=str(spec.process), robot=spec.robot,
                                                     output_folder=str(spec.out))
    job = RepairJob.create(doc, label=f"Repair {Path(spec.scan).stem}")
    threshold = {} if spec.threshold_mm is None else {"Threshold": spec.threshold_mm}
    scan = Scan.create(job, defaults, File=str(Path(spec.scan).resolve()), Units=spec.units or "auto",
                       MarkerDiameter=spec.marker_diameter_mm or 0.0)
    nominal = Nominal.create(job, defaults, Kind=spec.nominal)
    deviation = Deviation.create(job, defaults)
    defects = Defects.create(job, defaults, **threshold)
    layers = Layers.create(job, defaults)
    beads = Beads.create(job, defaults)
    tool = Tool.create(job, defaults, **frame_values(spec.tool)) if spec.tool is not None else None
    base = CellFrame.create(job, defaults, **frame_values(spec.base)) if spec.base is not None else None
    simulation = Simulation.create(job, defaults, Robot=spec.robot)
    Program.create(job, defaults, ProgramName=spec.name, OutputFolder=str(Path(spec.out).resolve()))
    if plan is not None:
        seeded = stages.from_plan(plan)
        for obj, key in ((scan, "scan"), (nominal, "nominal"), (deviation, "deviation"), (defects, "defects"),
                         (layers, "layers"), (beads, "beads"), (simulation, "simulation")):
            obj.Proxy.seed(obj, seeded[key])
        for obj, frame in ((tool, spec.tool), (base, spec.base)):
            if obj is not None:
                obj.Proxy.seed(obj, (frame, None))
    defects.Proxy.sync(defects)
    return job
