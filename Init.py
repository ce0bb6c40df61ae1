# Remanu workbench: FreeCAD runs this file at start-up (GUI and freecadcmd). Keep it thin.
import FreeCAD


def _remanu_python_path():
    """Put the workbench's Python dependencies on FreeCAD's path: the checkout's .venv (made by
    `make install`), whose numpy/scipy/open3d must win over Debian's, so they go first."""
    import glob
    import os
    import sys

    here = os.path.join(FreeCAD.getUserAppDataDir(), "Mod", "Remanu")
    here = os.path.realpath(here)
    for site in glob.glob(os.path.join(here, ".venv", "lib", "python3*", "site-packages")):
        if site not in sys.path:
            sys.path.insert(0, site)
    if here not in sys.path:
        sys.path.append(here)


_remanu_python_path()
# File > Open / Import of every scan format the engine reads: a RepairJob with a Scan object.
FreeCAD.addImportType("Remanu repair scan (*.ply *.pcd *.xyz *.asc *.csv *.txt *.pts *.e57 *.stl *.obj *.off)",
                      "RemanuWorkbench.gui.importer")
FreeCAD.__unit_test__ += ["TestRemanu"]
