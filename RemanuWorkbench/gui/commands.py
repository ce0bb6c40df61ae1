"""FreeCAD GUI commands of the Remanu workbench, declared as a table (FreeCAD's CAM does the
same). The stage commands arrive with the workbench issue; today the toolbar holds the demo."""
from __future__ import annotations

import os

import FreeCAD
import FreeCADGui as Gui

from .. import RESOURCES

ICON = str(RESOURCES / "icons" / "remanu.svg")


class _DemoCommand:
    """Build the bundled sample repair and open its document."""

    def GetResources(self):
        return {"Pixmap": ICON, "MenuText": "Remanu demo",
                "ToolTip": "Plan the paper's sample repair (A3 plate with two grooves) and open it"}

    def IsActive(self):
        return True

    def Activated(self):
        import tempfile

        from ..engine.errors import RemanuError
        from ..engine.job import run_demo

        out = os.path.join(tempfile.gettempdir(), "remanu-demo")
        try:
            outcome = run_demo(out, report=lambda s: FreeCAD.Console.PrintMessage(s + "\n"))
        except RemanuError as exc:
            FreeCAD.Console.PrintError(f"Remanu: {exc}\n")
            return
        fcstd = os.path.join(out, "repair.FCStd")
        if os.path.isfile(fcstd):
            FreeCAD.openDocument(fcstd)
            Gui.SendMsgToActiveView("ViewFit")
        FreeCAD.Console.PrintMessage(f"Remanu demo: exit status {outcome.exit_status}, files in {out}\n")


COMMANDS = {"Remanu_Demo": _DemoCommand}

for _name, _cls in COMMANDS.items():
    Gui.addCommand(_name, _cls())


def toolbar_commands() -> list[str]:
    return list(COMMANDS)


def menu_commands() -> list[str]:
    return list(COMMANDS)
