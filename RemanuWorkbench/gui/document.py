"""The repair as a FreeCAD document: the workbench's RepairJob, one object per stage.

In: a computed plan (engine/job.py) or a job description (JobSpec, a job file). Out: a FreeCAD
document (``repair.FCStd``; scanner frame, mm) holding the same RepairJob objects the workbench
makes (:mod:`.objects`), each showing its stage's result and recomputing when its inputs change.
From a plan, every object takes its result from the plan (nothing is computed twice); from a job
description, the objects compute the plan themselves.

Works inside FreeCAD (GUI, freecadcmd) and from a plain Python, where FreeCAD is imported through
:func:`cad.freecad_env.import_freecad`; :func:`write_repair_document` returns None without writing
when FreeCAD is not installed. Importing this module imports no FreeCAD.

Layers import downwards only: the faces (cli.py, Init*.py, freecadcmd) -> gui/ -> cad/ -> engine/.
The writer lives here, beside the document objects it builds, and the engine never imports it:
the faces hand :func:`write_repair_document` to ``job.write_outputs`` / ``job.run_job`` /
``job.run_demo`` / ``batch.run_batch`` as ``document_writer``, and :func:`run_job_file` saves its
own document.
"""
from __future__ import annotations

import os
from pathlib import Path

from ..cad.freecad_env import import_freecad
from ..engine.errors import RemanuError


def _recompute_and_save(doc, path: Path) -> None:
    doc.recompute()
    failed = [f"{o.Label}: {getattr(o, 'Status', '') or 'recompute failed'}" for o in doc.Objects
              if "Invalid" in o.State]
    if failed:
        raise RemanuError("the repair document did not recompute: " + "; ".join(failed))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    doc.saveAs(str(tmp))
    os.replace(tmp, path)


def write_repair_document(the_plan, path: Path, defects_step: Path | None = None) -> str | None:
    """Write ``the_plan`` as a RepairJob document at ``path`` (atomically); returns its file name,
    or None when FreeCAD is not installed. With ``defects_step``, the defect solids (Part solids,
    scanner frame, mm) are also exported there as one STEP file, for CAM or inspection software.
    What :func:`prepare_repair_document` made of the plan's inspection beforehand is taken."""
    App = import_freecad()
    if App is None:
        return None
    from .objects import Defect, build_job

    path = Path(path)
    doc = App.newDocument("Repair")
    try:
        build_job(doc, the_plan.spec, plan=the_plan)
        _recompute_and_save(doc, path)
        if defects_step is not None:
            solids = [o for o in doc.Objects if isinstance(getattr(o, "Proxy", None), Defect)]
            if solids:
                export_step([o.Shape for o in solids], Path(defects_step),
                            grids=[o.Proxy.cached()[1] for o in solids])
    finally:
        App.closeDocument(doc.Name)
    return path.name


#: The defects' STEP file :func:`prepare_repair_document` wrote ahead: {its grids' keys: its path}.
_STEP_AHEAD: dict = {}


def prepare_repair_document(inspection) -> None:
    """What the document of a plan needs of its ``inspection`` alone, made while the plan is: the
    solids of its defects and overbuild regions (:func:`cad.shapes.make_ahead`), the defects'
    STEP file (in a temporary folder, moved into place by :func:`export_step` when the document's
    solids are the same) and the scan's drawn points (:func:`cad.shapes.point_kernel` keeps them).
    ``replan`` hands it to the process that writes its document (``job.DocumentProcess.prepare``)
    before the rest is tuned: the 2 s this takes on the demo's re-plan are then spent on what the
    tuning leaves of the cores (that process runs niced), most of it before the plan is done."""
    if import_freecad() is None:
        return
    import tempfile

    from ..cad import shapes, stages
    from ..engine.defect import solid_grid

    if inspection.cloud is not None:
        shapes.point_kernel(shapes.display_points(inspection.cloud.points))
    grids = [solid_grid(inspection.map_of(d), d) for d in inspection.defects]
    shapes.make_ahead(grids + [stages.overbuild_solid(inspection, region) for region in inspection.overbuild])
    if grids:
        from multiprocessing.util import Finalize

        folder = tempfile.mkdtemp(prefix="remanu-step-")
        _forget_step_ahead()
        Finalize(None, _forget_step_ahead, exitpriority=0)     # gone at exit when no document took it
        made = _STEP_AHEAD[tuple(shapes.grid_key(g) for g in grids)] = Path(folder) / "defects.step"
        _export_compound([shapes.defect_shape(g) for g in grids], made)


def _forget_step_ahead() -> None:
    import shutil

    for made in _STEP_AHEAD.values():
        shutil.rmtree(made.parent, ignore_errors=True)
    _STEP_AHEAD.clear()


def export_step(shapes, path: Path, grids=None) -> None:
    """Write Part shapes as one STEP file, atomically (temporary file, then rename). ``grids``:
    the engine grids the shapes were made from, when they are defect solids: the file
    :func:`prepare_repair_document` wrote of the same grids is then taken instead."""
    import shutil

    from ..cad.shapes import grid_key

    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    made = None if grids is None or not _STEP_AHEAD else _STEP_AHEAD.get(tuple(grid_key(g) for g in grids))
    if made is not None:
        shutil.copyfile(made, tmp)
    else:
        _export_compound(shapes, tmp)
    _forget_step_ahead()
    os.replace(tmp, path)


def _export_compound(shapes, path: Path) -> None:
    import Part

    Part.Compound(list(shapes)).exportStep(str(path))


write_repair_document.prepare = prepare_repair_document     # see job.DocumentProcess.prepare


def run_job_file(job_file, out=None) -> Path:
    """Run a job file (``remanu run`` keys) as document objects: build the RepairJob, recompute
    it, write what ``remanu run`` writes (summary.json, report.html and, when the plan is safe,
    the KRL program) and save the document as ``repair.FCStd`` in the job's output folder.
    Returns the document's path. For ``freecadcmd``::

        freecadcmd -c "from RemanuWorkbench.gui.document import run_job_file; run_job_file('job.toml')"
    """
    App = import_freecad()
    if App is None:
        raise RemanuError("FreeCAD is not installed: the job cannot be run as a document")
    from ..engine.job import JobSpec, write_outputs
    from .objects import Program, build_job, stage

    spec = JobSpec.from_toml(Path(job_file))
    if out is not None:
        spec = spec.with_out(out)
    path = Path(spec.out).resolve() / "repair.FCStd"
    doc = App.newDocument("Repair")
    try:
        job = build_job(doc, spec)
        _recompute_and_save(doc, path)
        program = stage(job, Program)
        the_plan, _ = program.Proxy.result(program)
        outcome = write_outputs(the_plan, lambda line: App.Console.PrintMessage(line + "\n"))
        App.Console.PrintMessage(f"Remanu: {path} saved; exit status {outcome.exit_status}\n")
    finally:
        App.closeDocument(doc.Name)
    return path
