# Remanu workbench: FreeCAD runs this file when its GUI starts. It only registers the workbench;
# commands, objects and panels are loaded when the workbench is first activated.
import FreeCADGui as Gui


class RemanuWorkbench(Gui.Workbench):
    import RemanuWorkbench as _package

    MenuText = "Remanu"
    ToolTip = "Robotic weld repair: scan, defects, layers, beads, robot simulation, KUKA KRL"
    Icon = str(_package.RESOURCES / "icons" / "remanu.svg")
    del _package

    def Initialize(self):
        import FreeCAD

        try:
            from RemanuWorkbench.gui import commands, preferences
        except ImportError as exc:   # a missing Python package: say which, never stop FreeCAD
            FreeCAD.Console.PrintError(
                f"Remanu: cannot load the workbench: {exc}. Install its Python packages "
                "(make install in the Remanu checkout, or pip install numpy scipy open3d trimesh "
                "shapely matplotlib plyfile pyyaml)\n")
            return
        self.appendToolbar("Remanu", commands.toolbar_commands())
        self.appendMenu("Remanu", commands.menu_commands())
        Gui.addPreferencePage(preferences.PreferencePage, "Remanu")

    def Activated(self):
        pass

    def Deactivated(self):
        pass

    def GetClassName(self):
        return "Gui::PythonWorkbench"


Gui.addWorkbench(RemanuWorkbench())
import FreeCAD  # noqa: E402

FreeCAD.__unit_test__ += ["TestRemanuGui"]   # the GUI suite: freecad -t TestRemanuGui (tests/test_gui.py)
