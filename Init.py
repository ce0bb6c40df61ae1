# Remanu workbench: FreeCAD runs this file at start-up (GUI and freecadcmd). Keep it thin.
import FreeCAD


def _remanu_python_path():
    """Put the workbench's Python dependencies on FreeCAD's path, from wherever they were installed:
    - a venv in the checkout made by `make install` for this Python (``.venv`` for Debian 12's
      3.11, ``.venv-freecad1`` for the FreeCAD 1.0 root's 3.13: ``.venv*/lib/pythonX.Y``), whose
      numpy/scipy/open3d must win over the system's, so it goes first;
    - FreeCAD's ``AdditionalPythonPackages`` (cad/compat.py's dependency_folders: ``py<XY>``
      inside it since 1.0, in 1.1's versioned user folder too), where the Addon Manager and the
      workbench's "Install Python dependencies" command put packages; appended, as FreeCAD itself
      does, so FreeCAD's bundled packages win;
    - otherwise FreeCAD's own path (a bundle or the system's packages)."""
    import glob
    import os
    import sys

    here = next((os.path.realpath(p) for p in sys.path
                 if os.path.isfile(os.path.join(p, "RemanuWorkbench", "__init__.py"))
                 and os.path.isfile(os.path.join(p, "Init.py"))),
                os.path.realpath(os.path.join(FreeCAD.getUserAppDataDir(), "Mod", "Remanu")))
    version = "python%d.%d" % sys.version_info[:2]
    for site in sorted(glob.glob(os.path.join(here, ".venv*", "lib", version, "site-packages"))):
        if site not in sys.path:
            sys.path.insert(0, site)
    if here not in sys.path:
        sys.path.append(here)
    from RemanuWorkbench.cad import compat

    for folder in compat.dependency_folders():
        if os.path.isdir(folder) and folder not in sys.path:
            sys.path.append(folder)


_remanu_python_path()
# PySide2 5.15 renames typing's names when it loads, which breaks isinstance checks on Python 3.12+
# (matplotlib's figures, in FreeCAD 1.0 on Debian 13): load it now and repair (cad/compat.py).
from RemanuWorkbench.cad import compat as _remanu_compat  # noqa: E402

_remanu_compat.settle_pyside()
# File > Open / Import of every scan format the engine reads: a RepairJob with a Scan object.
FreeCAD.addImportType("Remanu repair scan (*.ply *.pcd *.xyz *.asc *.csv *.txt *.pts *.e57 *.stl *.obj *.off)",
                      "RemanuWorkbench.gui.importer")
FreeCAD.__unit_test__ += ["TestRemanu"]
