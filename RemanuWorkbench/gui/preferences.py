"""The Remanu preference page (Edit > Preferences > Remanu): the defaults of new repair jobs.

Stored in ``User parameter:BaseApp/Preferences/Mod/Remanu`` (:data:`base.PREFERENCES`) as
DefaultPreset, DefaultRobot and OutputFolder; :meth:`base.Defaults.from_preferences` reads them.
"""
from __future__ import annotations

import FreeCAD
import FreeCADGui

from . import panels
from .base import PREFERENCES, Defaults, translate

UI = "preferences.ui"


class PreferencePage:
    def __init__(self, parent=None):
        self.form = FreeCADGui.PySideUic.loadUi(panels.ui_path(UI))
        panels.fill_combo(self.form.findChild(panels.QtGui.QComboBox, "preset"), panels.presets())
        panels.fill_combo(self.form.findChild(panels.QtGui.QComboBox, "robot"), panels.robots())
        self.form.findChild(panels.QtGui.QToolButton, "browseOutput").clicked.connect(self.browse)

    def w(self, name):
        return self.form.findChild(panels.QtCore.QObject, name)

    def browse(self):
        folder = panels.choose_folder(self.form, translate("Remanu", "Output folder"))
        if folder:
            self.w("outputFolder").setText(folder)

    def loadSettings(self):
        defaults = Defaults.from_preferences()
        panels.set_widget(self.w("preset"), defaults.preset)
        panels.set_widget(self.w("robot"), defaults.robot)
        self.w("outputFolder").setText(defaults.output_folder)

    def saveSettings(self):
        params = FreeCAD.ParamGet(PREFERENCES)
        params.SetString("DefaultPreset", self.w("preset").currentText())
        params.SetString("DefaultRobot", self.w("robot").currentText())
        params.SetString("OutputFolder", self.w("outputFolder").text().strip())
