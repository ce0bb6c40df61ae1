# Remanu workbench: FreeCAD runs this file at start-up (GUI and freecadcmd). Keep it thin.
import FreeCAD

FreeCAD.__unit_test__ += ["TestRemanu"]
