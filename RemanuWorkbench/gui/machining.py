"""The finish milling as a real FreeCAD CAM Job (Path in 0.20, CAM in 1.x), and its G-code.

In: a :class:`engine.machining.MachiningPlan` (machining frame: Z = 0 on the nominal, + away
from the part). Out: a document holding
- **Nominal**: the part as it should be, a block at the part's size whose top (Z = 0) is split
  along the regions to cut, so that each region is a face CAM operations can take;
- **Deposit**: the stock, the block with the deposit on it (stacked flat slabs of the height
  field, :meth:`engine.machining.Deposit.terraces`);
- a CAM **Job** over the Nominal with the Deposit as its stock (CAM's "existing solid"), one tool
  controller (the preset's flat end mill, feeds and spindle speed), and per region two of CAM's
  own pocket operations (Pocket Shape): **Roughing** from the stock's top in steps of the preset's
  step-down to the allowance plus the finish stock, and **Finish**, one pass at Z = allowance;
- the G-code from FreeCAD's own post (``linuxcnc`` by default; any post CAM lists).
Needs FreeCAD's CAM modules, which only FreeCAD's own start-up puts on the path: run it in
``freecadcmd`` or the GUI (the ``remanu machine`` command line re-runs itself in freecadcmd).
"""
from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path

from ..engine.errors import RemanuError

POST_ARGS = "--no-show-editor"


def _face(polygon, z: float = 0.0):
    """A planar Part face of a shapely polygon (with its holes) at height ``z``."""
    import FreeCAD
    import Part

    def wire(ring):
        points = [FreeCAD.Vector(float(x), float(y), z) for x, y in ring.coords]
        return Part.Wire(Part.makePolygon(points))

    return Part.Face([wire(polygon.exterior)] + [wire(r) for r in polygon.interiors])


def _polygons(geometry):
    return [g for g in getattr(geometry, "geoms", [geometry]) if g.area > 0]


def _block(plan):
    """The part as it should be: a block over its outline's bounds, Z from −thickness to 0."""
    import FreeCAD
    import Part

    x0, y0, x1, y1 = plan.outline.bounds
    return Part.makeBox(x1 - x0, y1 - y0, plan.thickness_mm, FreeCAD.Vector(x0, y0, -plan.thickness_mm))


def nominal_shape(plan):
    """The block at the part's size (Z from −thickness to 0), its top split along the regions;
    returns (shape, [(region index, face name)])."""
    import FreeCAD

    faces = [_face(p) for r in plan.regions for p in _polygons(r.polygon)]
    block = _block(plan)
    fused, _ = block.generalFuse(faces)
    solid = fused.Solids[0]
    tops = [(i, f) for i, f in enumerate(solid.Faces, start=1)
            if abs(f.BoundBox.ZMin) < 1e-6 and abs(f.BoundBox.ZMax) < 1e-6]
    named = []
    for k, r in enumerate(plan.regions):
        for polygon in _polygons(r.polygon):
            inner = polygon.representative_point()       # inside the polygon, whatever its shape
            at = FreeCAD.Vector(inner.x, inner.y, 0.0)
            named += [(k, f"Face{i}") for i, f in tops if f.isInside(at, 1e-6, True)]
    if len({k for k, _ in named}) != len(plan.regions):
        raise RemanuError("the regions to cut could not be laid on the nominal's top face")
    return solid, named


def stock_shape(plan, step_mm: float = 0.1):
    """The block with the deposit's slabs fused on it."""
    import FreeCAD

    block = _block(plan)
    slabs = [_face(p, z0).extrude(FreeCAD.Vector(0, 0, z1 - z0))
             for d in plan.deposits for z0, z1, area in d.terraces(step_mm) for p in _polygons(area)]
    return block.multiFuse(slabs).removeSplitter() if slabs else block


def build_machining_job(doc, plan, post: str = "linuxcnc"):
    """The Nominal, the Deposit and the CAM Job of ``plan`` in ``doc`` (module docstring);
    returns the Job."""
    from ..cad import compat

    solid, named = nominal_shape(plan)
    nominal = doc.addObject("Part::Feature", "Nominal")
    nominal.Shape = solid
    nominal.Label = "Nominal (machining frame)"
    deposit = doc.addObject("Part::Feature", "Deposit")
    deposit.Shape = stock_shape(plan)
    deposit.Label = f"Deposit ({plan.stock})"
    job = compat.cam_module("Path.Main.Job").Create("Job", [nominal], None)
    job.Label = f"Finish milling {plan.program}"
    compat.cam_stock_from_existing(job, deposit)
    tool = plan.tool
    controller = job.Tools.Group[0]
    controller.Label = tool.name
    controller.Tool.Label = tool.name
    controller.Tool.Diameter = tool.diameter_mm
    if hasattr(controller.Tool, "Flutes"):
        controller.Tool.Flutes = tool.flutes
    controller.SpindleSpeed = tool.spindle_rpm
    controller.HorizFeed = f"{tool.feed_mm_min} mm/min"
    controller.VertFeed = f"{tool.plunge_mm_min} mm/min"
    model = job.Model.Group[0]
    pocket = compat.cam_module("Path.Op.PocketShape")
    finish_top = plan.allowance_mm + tool.finish_stock_mm
    for k, region in enumerate(plan.regions):
        faces = [name for i, name in named if i == k]
        tag = "defect " + ", ".join(str(d) for d in region.defects)
        for role, start, final, step, over in (
                ("Roughing", None, finish_top, tool.step_down_mm, tool.step_over_percent),
                ("Finish", finish_top, plan.allowance_mm, max(tool.finish_stock_mm, 0.01),
                 tool.finish_step_over_percent)):
            op = pocket.Create(f"{role}{k + 1}", parentJob=job)
            op.Label = f"{role} ({tag})"
            op.Base = [(model, faces)]
            op.ToolController = controller
            for prop, value in (("StartDepth", start), ("FinalDepth", final), ("StepDown", step)):
                if value is not None:
                    op.setExpression(prop, None)
                    setattr(op, prop, value)
            op.StepOver = int(round(over))
    job.PostProcessor = post
    job.PostProcessorArgs = POST_ARGS if post in ("linuxcnc", "grbl", "centroid", "mach3_mach4") else ""
    return job


def operations_json(job) -> list:
    out = []
    for op in job.Operations.Group:
        out.append({"name": op.Label, "type": "pocket shape", "faces": list(op.Base[0][1]) if op.Base else [],
                    "start_depth_mm": round(float(op.StartDepth.Value), 4),
                    "final_depth_mm": round(float(op.FinalDepth.Value), 4),
                    "step_down_mm": round(float(op.StepDown.Value), 4), "step_over_percent": int(op.StepOver),
                    "commands": len(op.Path.Commands)})
    return out


def write_machining(plan, out: Path, post: str = "linuxcnc"):
    """Build the Job of ``plan``, recompute it, post it and save ``out``/machining.FCStd
    (atomically); returns (the G-code text, the operations' record). RemanuError when an
    operation does not recompute or makes no path, or the post gives no G-code."""
    import FreeCAD

    from ..cad import compat

    if post not in compat.available_posts():
        raise RemanuError(f"--post {post}: CAM has no such post (posts: {', '.join(sorted(compat.available_posts()))})")
    doc = FreeCAD.newDocument("Machining")
    try:
        job = build_machining_job(doc, plan, post)
        doc.recompute()
        bad = [f"{o.Label}: {', '.join(o.State)}" for o in doc.Objects if "Invalid" in o.State]
        empty = [op.Label for op in job.Operations.Group if not op.Path.Commands]
        if bad or empty:
            raise RemanuError("the CAM Job did not recompute: " + "; ".join(bad + [f"{e}: no path" for e in empty]))
        with contextlib.redirect_stdout(io.StringIO()):       # the posts print their progress
            gcode = compat.cam_post(job)
        if not gcode.strip():
            raise RemanuError(f"CAM's post {post} wrote no G-code")
        operations = operations_json(job)
        out.mkdir(parents=True, exist_ok=True)
        target = out / "machining.FCStd"
        tmp = target.with_name(".machining.tmp.FCStd")
        doc.saveAs(str(tmp))
        os.replace(tmp, target)
    finally:
        FreeCAD.closeDocument(doc.Name)
    return gcode, operations


def make_machining_job(repair_job, post: str = "linuxcnc", allowance_mm: float = 0.0):
    """The workbench's "Finish milling" command: the CAM Job of ``repair_job``'s present plan in
    its own document (in the machining frame: Z = 0 on the nominal, as the part stands on the
    mill), its stock the plan's predicted deposit; CAM's own Post Process then writes the G-code
    to ``<output folder>/machining/<program>.ngc``.
    The plan is first frozen into ``<output folder>/machining-plan`` (the job folder ``remanu
    machine`` reads). RemanuError when the job has no simulated plan, or it plans a re-scan's rest
    (machine that from the command line, ``remanu machine --scan``)."""
    from dataclasses import replace

    from ..engine.machining import plan_machining, write_predicted_deposit
    from .objects import Program, Simulation, freeze_plan, job_output_folder, stage

    folder = freeze_plan(repair_job, folder=Path(job_output_folder(repair_job)) / "machining-plan")
    simulation = stage(repair_job, Simulation)
    write_predicted_deposit(simulation.Proxy.result(simulation).plan, folder)
    plan = plan_machining(folder, allowance_mm=allowance_mm)
    program = stage(repair_job, Program)
    if program is not None and program.ProgramName:         # the G-code is named after the KRL program
        plan = replace(plan, program=program.ProgramName)
    job = build_machining_job(repair_job.Document, plan, post)
    output = Path(job_output_folder(repair_job)) / "machining"
    output.mkdir(parents=True, exist_ok=True)      # 0.20 asks for a file name when the folder is missing
    job.PostProcessorOutputFile = str(output / f"{plan.program}.ngc")
    repair_job.Document.recompute()
    return job
