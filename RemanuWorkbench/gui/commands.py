"""FreeCAD GUI commands of the Remanu workbench, declared as a table (FreeCAD's CAM does the same).

A :class:`Stage` row says what a command needs in the active repair job, which objects it adds
when the job lacks them (each linked to its inputs by the job) and which task panel it opens.
One command class serves every row; the toolbar and the menu list the rows in order.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import FreeCAD
import FreeCADGui as Gui
from FreeCAD import Qt

from . import objects, panels
from .base import translate
from .view_providers import icon

QT_TRANSLATE_NOOP = Qt.QT_TRANSLATE_NOOP


@dataclass(frozen=True)
class Stage:
    """One command: ``needs`` the class name of the job object it works on ("RepairJob": a job
    is enough; None: nothing), ``creates`` the classes it adds, ``panel`` the panel it opens
    (a :mod:`panels` class name), ``run`` a function of this module instead of all that."""

    name: str
    icon: str
    menu: str
    tooltip: str
    needs: str | None = None
    creates: tuple[str, ...] = ()
    panel: str | None = None
    run: str | None = None


COMMANDS = (
    Stage("Remanu_Job", "job.svg", QT_TRANSLATE_NOOP("Remanu_Job", "New repair job..."),
          QT_TRANSLATE_NOOP("Remanu_Job", "A repair job from a scan file: the Scan, or every stage computed"),
          panel="JobPanel"),
    Stage("Remanu_Nominal", "nominal.svg", QT_TRANSLATE_NOOP("Remanu_Nominal", "Fit nominal"),
          QT_TRANSLATE_NOOP("Remanu_Nominal", "Fit the nominal surface to the job's scan"),
          needs="Scan", creates=("Nominal",)),
    Stage("Remanu_Deviation", "deviation.svg", QT_TRANSLATE_NOOP("Remanu_Deviation", "Deviation map"),
          QT_TRANSLATE_NOOP("Remanu_Deviation", "The scan's deviation from the nominal, shown as colours"),
          needs="Nominal", creates=("Deviation",)),
    Stage("Remanu_Defects", "defects.svg", QT_TRANSLATE_NOOP("Remanu_Defects", "Detect defects..."),
          QT_TRANSLATE_NOOP("Remanu_Defects", "Find the defects: threshold, margin, live preview; one solid per defect"),
          needs="Deviation", creates=("Defects",), panel="DefectsPanel"),
    Stage("Remanu_Layers", "layers.svg", QT_TRANSLATE_NOOP("Remanu_Layers", "Layers and beads..."),
          QT_TRANSLATE_NOOP("Remanu_Layers", "Slice the defects into layers and plan the beads; predicted flatness"),
          needs="Defects", creates=("Layers", "Beads"), panel="LayersPanel"),
    Stage("Remanu_CalibrateTcp", "tool.svg", QT_TRANSLATE_NOOP("Remanu_CalibrateTcp", "Calibrate TCP..."),
          QT_TRANSLATE_NOOP("Remanu_CalibrateTcp", "The torch TCP from flange poses touching one fixed tip"),
          needs="RepairJob", panel="TcpPanel"),
    Stage("Remanu_CalibrateFrame", "frame.svg", QT_TRANSLATE_NOOP("Remanu_CalibrateFrame", "Calibrate frame..."),
          QT_TRANSLATE_NOOP("Remanu_CalibrateFrame", "The scanner-to-robot frame from markers measured in both"),
          needs="RepairJob", panel="FramePanel"),
    Stage("Remanu_Simulate", "simulation.svg", QT_TRANSLATE_NOOP("Remanu_Simulate", "Simulate robot"),
          QT_TRANSLATE_NOOP("Remanu_Simulate", "The program on the robot: reach, joint limits, cycle time"),
          needs="Beads", creates=("Simulation",)),
    Stage("Remanu_Animate", "animate.svg", QT_TRANSLATE_NOOP("Remanu_Animate", "Animate robot"),
          QT_TRANSLATE_NOOP("Remanu_Animate", "Move the robot along the simulated motion; again to stop "
                                              "(the Simulation's Step is the pose shown)"),
          needs="Simulation", run="animate"),
    Stage("Remanu_Post", "post.svg", QT_TRANSLATE_NOOP("Remanu_Post", "KRL post..."),
          QT_TRANSLATE_NOOP("Remanu_Post", "Write the KUKA KRL program (.src/.dat) of a plan that is safe to run"),
          needs="Simulation", creates=("Program",), panel="PostPanel"),
    Stage("Remanu_CamJob", "post.svg", QT_TRANSLATE_NOOP("Remanu_CamJob", "CAM Job for the program"),
          QT_TRANSLATE_NOOP("Remanu_CamJob", "A FreeCAD CAM Job posting the repair program with the remanu_krl "
                                             "post: select it, CAM > Post Process writes the .src/.dat pair"),
          needs="Program", run="cam_job"),
    Stage("Remanu_PlanAll", "remanu.svg", QT_TRANSLATE_NOOP("Remanu_PlanAll", "Plan all stages"),
          QT_TRANSLATE_NOOP("Remanu_PlanAll", "Add every missing stage after the scan and compute the job"),
          needs="Scan", creates=("Nominal", "Deviation", "Defects", "Layers", "Beads", "Simulation", "Program")),
    Stage("Remanu_Demo", "demo.svg", QT_TRANSLATE_NOOP("Remanu_Demo", "Remanu demo"),
          QT_TRANSLATE_NOOP("Remanu_Demo", "Plan the paper's sample repair (A3 plate with two grooves) and open it"),
          run="run_demo"),
)

TOOLBAR = ("Remanu_Job", "Remanu_Nominal", "Remanu_Deviation", "Remanu_Defects", "Remanu_Layers",
           "Separator", "Remanu_CalibrateTcp", "Remanu_CalibrateFrame", "Separator", "Remanu_Simulate",
           "Remanu_Animate", "Remanu_Post")
MENU = TOOLBAR + ("Remanu_CamJob", "Separator", "Remanu_PlanAll", "Remanu_Demo")

# --- the closed loop (issue 15): a re-scan after some layers, the rest re-planned ----------------------
RESCAN = Stage("Remanu_Rescan", "asbuilt.svg", QT_TRANSLATE_NOOP("Remanu_Rescan", "Re-scan..."),
               QT_TRANSLATE_NOOP("Remanu_Rescan", "Import a scan taken after some layers were welded: the layers "
                                                  "done and the bead measured, and the job's layers, beads and "
                                                  "program re-planned for the rest"),
               needs="Simulation", panel="RescanPanel")
COMMANDS += (RESCAN,)
MENU = TOOLBAR + ("Separator", RESCAN.name) + MENU[len(TOOLBAR):]
TOOLBAR += ("Separator", RESCAN.name)

# --- finish milling (issue 16): a CAM Job milling the deposit back to the nominal -------------------
MACHINING = Stage("Remanu_Machining", "machining.svg",
                  QT_TRANSLATE_NOOP("Remanu_Machining", "Finish milling (CAM Job)"),
                  QT_TRANSLATE_NOOP("Remanu_Machining", "A FreeCAD CAM Job milling the predicted deposit back to the "
                                                        "nominal (machining frame: Z = 0 on the nominal): the "
                                                        "nominal as model, the deposit as stock, roughing and "
                                                        "finish pockets over the repaired regions"),
                  needs="Simulation", run="machining_job")
COMMANDS += (MACHINING,)
MENU = MENU[:MENU.index("Remanu_CamJob") + 1] + (MACHINING.name,) + MENU[MENU.index("Remanu_CamJob") + 1:]


def active_job():
    """The repair job of the selection, else the active document's first."""
    selection = Gui.Selection.getSelection()
    job = objects.find_job(selection[0]) if selection else None
    doc = FreeCAD.ActiveDocument
    if job is None and doc is not None:
        job = next((o for o in doc.Objects if objects.is_job(o)), None)
    return job


CLASSES = {cls.__name__: cls for cls in objects.STAGES}


class StageCommand:
    def __init__(self, stage: Stage):
        self.stage = stage

    def GetResources(self):
        return {"Pixmap": icon(self.stage.icon), "MenuText": self.stage.menu, "ToolTip": self.stage.tooltip}

    def IsActive(self):
        needs = self.stage.needs
        if needs is None:
            return True
        job = active_job()
        return job is not None and (needs == "RepairJob" or job.Proxy.member(job, needs) is not None)

    def Activated(self):
        if self.stage.run:
            return globals()[self.stage.run]()
        if Gui.Control.activeDialog():
            FreeCAD.Console.PrintError(translate("Remanu", "Remanu: close the open task panel first") + "\n")
            return None
        job = active_job() if self.stage.needs else None
        made = []
        for name in self.stage.creates:
            if job.Proxy.member(job, name) is None:
                made.append(CLASSES[name].create(job))
        if made:
            with panels.wait_cursor():
                job.Document.recompute()
                defects = job.Proxy.member(job, "Defects")
                if defects is not None and defects in made and "Invalid" not in defects.State:
                    defects.Proxy.sync(defects)
                    job.Document.recompute()
        if self.stage.panel:
            return panels.show(getattr(panels, self.stage.panel), job, made[0] if made else None, made)
        return None


def run_demo():
    """Build the bundled sample repair and open its document."""
    import tempfile

    from ..engine.errors import RemanuError
    from ..engine.job import run_demo as engine_demo
    from .document import write_repair_document

    out = os.path.join(tempfile.gettempdir(), "remanu-demo")
    try:
        with panels.wait_cursor():
            outcome = engine_demo(out, report=lambda s: FreeCAD.Console.PrintMessage(s + "\n"),
                                  document_writer=write_repair_document)
    except RemanuError as exc:
        FreeCAD.Console.PrintError(f"Remanu: {exc}\n")
        return
    fcstd = os.path.join(out, "repair.FCStd")
    if os.path.isfile(fcstd):
        FreeCAD.openDocument(fcstd)
        Gui.SendMsgToActiveView("ViewFit")
    FreeCAD.Console.PrintMessage(translate("Remanu", "Remanu demo: exit status {status}, files in {folder}")
                                 .format(status=outcome.exit_status, folder=out) + "\n")


def cam_job():
    """A CAM Job posting the active repair job's Program (gui/cam.py), selected for Post Process."""
    from . import cam

    return _selected_cam_job(cam.make_cam_job)


def machining_job():
    """The finish milling CAM Job of the active repair job (gui/machining.py), selected."""
    from . import machining

    return _selected_cam_job(machining.make_machining_job)


def _selected_cam_job(make):
    """``make(active repair job)``'s CAM Job, selected for CAM's Post Process, and where that writes;
    a refusal as one line in the report view (None)."""
    from ..engine.errors import RemanuError

    try:
        job = make(active_job())
    except (RemanuError, RuntimeError) as exc:
        FreeCAD.Console.PrintError(f"Remanu: {exc}\n")
        return None
    Gui.Selection.clearSelection()
    Gui.Selection.addSelection(job)
    FreeCAD.Console.PrintMessage(translate("Remanu", "Remanu: {label} made; CAM's Post Process writes {file}")
                                 .format(label=job.Label, file=job.PostProcessorOutputFile) + "\n")
    return job


def animate():
    """Start the robot animation of the active job's Simulation, or stop it when it runs."""
    from . import animation

    job = active_job()
    simulation = job.Proxy.member(job, "Simulation") if job is not None else None
    if simulation is not None:
        animation.toggle(simulation)


for _stage in COMMANDS:
    Gui.addCommand(_stage.name, StageCommand(_stage))


def toolbar_commands() -> list[str]:
    return list(TOOLBAR)


def menu_commands() -> list[str]:
    return list(MENU)
