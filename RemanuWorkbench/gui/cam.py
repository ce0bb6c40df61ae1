"""A repair program inside a FreeCAD CAM Job, so CAM's own Post Process writes the KRL pair.

CAM posts the operations of a Job, and only of a Job (its Post Process command is active for a
selected Job). :func:`make_cam_job` makes a CAM Job over a repair job's defect solids whose one
operation is a :class:`CamProgram`: a CAM path object standing for the repair job's Program (its
path is the weld beads' path, its ``robot_program`` the Program's). The Job's post is set to
``remanu_krl`` and its output file to the Program's ``<folder>/<ProgramName>.src``, so a CAM user
selects the Job, presses Post Process and gets the ``.src``/``.dat`` pair, under 0.20's and 1.x's
post contracts alike (gui/remanu_krl_post.py).
"""
from __future__ import annotations

import os

import FreeCAD

from ..cad import compat
from ..engine.errors import RemanuError
from .base import QT_TRANSLATE_NOOP, TypedState, attach_view, translate
from .objects import Beads, Defect, Program, find_job, stage

POST_NAME = "remanu_krl"


class CamProgram(TypedState):
    """A CAM operation standing for a Remanu Program: ``Program`` links it; the post asks its
    ``robot_program`` (only a plan that passed simulation has one)."""

    ICON = "program.svg"

    def __init__(self, obj, program):
        obj.addProperty("App::PropertyLink", "Program", "Remanu",
                        QT_TRANSLATE_NOOP("App::Property", "The Remanu Program this operation posts"))
        obj.addProperty("App::PropertyBool", "Active", "Path",
                        QT_TRANSLATE_NOOP("App::Property", "Make False, to prevent the operation from "
                                                           "generating code"))
        obj.Program, obj.Active = program, True
        obj.Proxy = self

    def execute(self, obj):
        """The operation's path is the repair job's weld beads' (what CAM shows and simulates)."""
        beads = stage(find_job(obj.Program), Beads) if obj.Program is not None else None
        if beads is not None:
            obj.Path = beads.Path

    def robot_program(self, obj):
        if obj.Program is None:
            raise RemanuError(translate("Remanu", "{label}: no Program linked").format(label=obj.Label))
        return obj.Program.Proxy.robot_program(obj.Program)


def make_cam_job(repair_job):
    """A CAM Job posting ``repair_job``'s Program with the KRL post (see the module's docstring).
    RemanuError when the job has no Program or no defect solid (CAM needs a model)."""
    program = stage(repair_job, Program)
    if program is None:
        raise RemanuError(translate("Remanu", "{label} has no Program: add one with KRL post... first")
                          .format(label=repair_job.Label))
    doc = repair_job.Document
    models = [o for o in doc.Objects if isinstance(getattr(o, "Proxy", None), Defect) and find_job(o) is repair_job]
    if not models:
        raise RemanuError(translate("Remanu", "{label} has no defect solid for CAM's model")
                          .format(label=repair_job.Label))
    if FreeCAD.ActiveDocument is not doc:
        FreeCAD.setActiveDocument(doc.Name)
    job = compat.create_cam_job(models)
    op = doc.addObject("Path::FeaturePython", f"{program.Name}Cam")
    CamProgram(op, program)
    op.Label = translate("Remanu", "{label} (KRL)").format(label=program.Label)
    attach_view(op)
    job.Operations.addObject(op)
    folder = Program.folder(program, program.OutputFolder)
    os.makedirs(folder, exist_ok=True)        # 0.20 asks for a file name when the folder is missing
    job.PostProcessor = POST_NAME
    job.PostProcessorArgs = ""
    job.PostProcessorOutputFile = os.path.join(folder, f"{program.ProgramName}.src")
    job.Label = translate("Remanu", "{label} CAM").format(label=repair_job.Label)
    doc.recompute()
    return job
