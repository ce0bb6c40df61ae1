"""Remanu's KUKA KRL post for FreeCAD CAM's post menu.

`make install` links this file into FreeCAD's macro folder as ``remanu_krl_post.py``, where CAM
(0.20) looks for posts, so it is listed as "remanu_krl". It is the engine's post
(:func:`RemanuWorkbench.engine.post.krl.export`), which takes the workbench's Program, Beads,
Simulation and RepairJob objects (their job's program, when it passed simulation) or a
RobotProgram; a post that fails says why in the report view.
"""
import FreeCAD

from RemanuWorkbench.engine.errors import RemanuError
from RemanuWorkbench.engine.post import krl

TOOLTIP = krl.TOOLTIP
TOOLTIP_ARGS = krl.TOOLTIP_ARGS
parser = krl.parser


def export(objectslist, filename, argstring):
    try:
        return krl.export(objectslist, filename, argstring)
    except RemanuError as exc:
        FreeCAD.Console.PrintError(f"Remanu KRL post: {exc}\n")
        raise
