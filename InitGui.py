# Remanu workbench: FreeCAD runs this file when its GUI starts. It only registers the workbench;
# commands and objects are loaded when the workbench is first activated.
import FreeCADGui as Gui


class RemanuWorkbench(Gui.Workbench):
    import RemanuWorkbench as _package

    MenuText = "Remanu"
    ToolTip = "Robotic weld repair: scan, defects, layers, beads, robot simulation, KUKA KRL"
    Icon = str(_package.RESOURCES / "icons" / "remanu.svg")
    del _package

    def Initialize(self):
        from RemanuWorkbench.gui import commands

        self.appendToolbar("Remanu", commands.toolbar_commands())
        self.appendMenu("Remanu", commands.menu_commands())

    def Activated(self):
        pass

    def Deactivated(self):
        pass

    def GetClassName(self):
        return "Gui::PythonWorkbench"


Gui.addWorkbench(RemanuWorkbench())
