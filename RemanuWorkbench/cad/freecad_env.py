"""Finding FreeCAD from a plain Python (the ``remanu`` command line): Debian installs its Python
modules in /usr/lib/freecad-python3/lib. Inside FreeCAD (GUI or freecadcmd) it is already loaded."""
from __future__ import annotations

import os
import sys

FREECAD_LIB_DIRS = ("/usr/lib/freecad-python3/lib", "/usr/lib/freecad/lib", "/usr/local/lib/freecad/lib")


def import_freecad():
    """The FreeCAD module, or None when FreeCAD is not installed."""
    if "FreeCAD" in sys.modules:
        return sys.modules["FreeCAD"]
    extra = [d for d in os.environ.get("REMANU_FREECAD_LIB", "").split(os.pathsep) if d]
    for d in extra + list(FREECAD_LIB_DIRS):
        if os.path.isdir(d) and d not in sys.path:
            sys.path.append(d)
    try:
        import FreeCAD  # noqa: F401
    except ImportError:
        return None
    from .compat import settle_pyside

    settle_pyside()
    return sys.modules["FreeCAD"]
