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

        from RemanuWorkbench.gui import dependencies

        dependencies.register()
        menu = Qt.QT_TRANSLATE_NOOP("Workbench", "Remanu")
        missing = dependencies.missing()
        if missing:   # say which packages, offer to install them; never stop FreeCAD
            FreeCAD.Console.PrintError(dependencies.missing_message(missing) + "\n")
            self.appendMenu(menu, ["Remanu_InstallDependencies"])
            return
        try:
            from RemanuWorkbench.gui import commands, preferences
        except ImportError as exc:   # a package that imports but is broken
            FreeCAD.Console.PrintError(Qt.translate(
                "Workbench", "Remanu: cannot load the workbench: {error}. Reinstall its Python packages "
                             "(Remanu > Install Python dependencies, or make install in the Remanu checkout)")
                .format(error=exc) + "\n")
            self.appendMenu(menu, ["Remanu_InstallDependencies"])
            return
        self.appendToolbar(Qt.QT_TRANSLATE_NOOP("Workbench", "Remanu"), commands.toolbar_commands())
        self.appendMenu(menu, commands.menu_commands() + ["Separator", "Remanu_InstallDependencies"])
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
