"""Remanu's KUKA KRL post for FreeCAD CAM's post menu.

`make install` links this file into FreeCAD's macro folder as ``remanu_krl_post.py``, where CAM
looks for posts, so it is listed as "remanu_krl". It is the engine's post
(:func:`RemanuWorkbench.engine.post.krl.post_files`), which takes the workbench's Program, Beads,
Simulation and RepairJob objects, and the CAM operation standing for a Program in a CAM Job
(gui/cam.py): their job's program, when it passed simulation. CAM's tool controllers and its
work-offset placeholders are passed over. A post that fails says why in the report view.

CAM calls it under two contracts (cad/compat.py):
- 0.20 passes the file name: the post writes ``NAME.src`` and ``NAME.dat`` (atomically, as a set).
- 1.0 and later pass ``"-"`` and write the returned text to the file they name themselves. The
  post asks CAM which file that is (the Job's output file, CAM's own name generator), names the
  program after it (a KRL module's DEF must match its file name), writes the ``.dat`` (and a split
  program's modules) beside it, and returns the ``.src`` text for CAM to write. When CAM will ask
  the user for the file name (a dialog output policy), the ``.dat`` cannot be placed: the post says
  so and returns the ``.src`` alone.
"""
import FreeCAD

from RemanuWorkbench.cad import compat
from RemanuWorkbench.engine.errors import RemanuError
from RemanuWorkbench.engine.post import krl

TOOLTIP = krl.TOOLTIP
TOOLTIP_ARGS = krl.TOOLTIP_ARGS
parser = krl.parser


def export(objectslist, filename, argstring):
    try:
        if filename != "-":
            return krl.export(objectslist, filename, argstring, passed_over=compat.is_cam_setup_item)
        job = compat.cam_job_of(objectslist)
        target = compat.cam_output_file(job) if job is not None else None
        if target is None:
            if job is not None:
                FreeCAD.Console.PrintWarning(
                    "Remanu KRL post: CAM asks for the file name after posting, so the .dat cannot be written "
                    "beside it: set the CAM output policy to overwrite or append a unique ID\n")
            return krl.export(objectslist, "-", argstring, passed_over=compat.is_cam_setup_item)
        if target.suffix.lower() != ".src":
            FreeCAD.Console.PrintWarning(
                f"Remanu KRL post: CAM writes the program to {target.name}; a KUKA controller loads it only as "
                f"{target.stem}.src: set the Job's output file to end in .src (Remanu > CAM Job for the program "
                f"does)\n")
        files = krl.post_files(objectslist, target.stem, argstring, passed_over=compat.is_cam_setup_item)
        (main, text), *others = files.items()
        target.parent.mkdir(parents=True, exist_ok=True)
        krl.write_files_atomically({target.parent / name: body for name, body in others})
        FreeCAD.Console.PrintMessage(f"Remanu KRL post: {', '.join(name for name, _ in others)} written to "
                                     f"{target.parent}; CAM writes {target.name}\n")
        return text
    except RemanuError as exc:
        FreeCAD.Console.PrintError(f"Remanu KRL post: {exc}\n")
        raise
    except OSError as exc:
        FreeCAD.Console.PrintError(f"Remanu KRL post: cannot write the KRL program: {exc}\n")
        raise
