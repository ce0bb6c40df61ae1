# Remanu workbench: FreeCAD runs this file when its GUI starts. It only registers the workbench and
# its translations; commands, objects and panels are loaded when the workbench is first activated.
import FreeCADGui as Gui


def _remanu_translations():
    """Let FreeCAD load resources/translations/Remanu_<language>.qm for the user's language."""
    import RemanuWorkbench

    Gui.addLanguagePath(str(RemanuWorkbench.RESOURCES / "translations"))
    Gui.updateLocale()


_remanu_translations()


class RemanuWorkbench(Gui.Workbench):
    import RemanuWorkbench as _package
    from FreeCAD import Qt as _qt

    MenuText = _qt.translate("Workbench", "Remanu")
    ToolTip = _qt.translate("Workbench",
                            "Robotic weld repair: scan, defects, layers, beads, robot simulation, KUKA KRL")
    Icon = str(_package.RESOURCES / "icons" / "remanu.svg")
    del _package, _qt

    def Initialize(self):
        import FreeCAD
        from FreeCAD import Qt

        try:
            from RemanuWorkbench.gui import commands, preferences
        except ImportError as exc:   # a missing Python package: say which, never stop FreeCAD
            FreeCAD.Console.PrintError(Qt.translate(
                "Workbench", "Remanu: cannot load the workbench: {error}. Install its Python packages (make install "
                             "in the Remanu checkout, or pip install numpy scipy open3d trimesh shapely matplotlib "
                             "plyfile pyyaml)").format(error=exc) + "\n")
            return
        self.appendToolbar(Qt.QT_TRANSLATE_NOOP("Workbench", "Remanu"), commands.toolbar_commands())
        self.appendMenu(Qt.QT_TRANSLATE_NOOP("Workbench", "Remanu"), commands.menu_commands())
        Gui.addPreferencePage(preferences.PreferencePage, Qt.QT_TRANSLATE_NOOP("QObject", "Remanu"))

    def Activated(self):
        pass

    def Deactivated(self):
        pass

    def GetClassName(self):
        return "Gui::PythonWorkbench"


Gui.addWorkbench(RemanuWorkbench())
import FreeCAD  # noqa: E402

FreeCAD.__unit_test__ += ["TestRemanuGui"]   # the GUI suite: freecad -t TestRemanuGui (tests/test_gui.py)
