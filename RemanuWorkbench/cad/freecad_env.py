"""Finding FreeCAD from a plain Python (the ``remanu`` command line): Debian installs its Python
modules in /usr/lib/freecad-python3/lib. Inside FreeCAD (GUI or freecadcmd) it is already loaded."""
from __future__ import annotations

import os
import re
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


def cam_available() -> bool:
    """True when FreeCAD's CAM modules import in this process: inside FreeCAD (GUI, freecadcmd),
    whose start-up puts its Mod folders on the path; a plain Python that imported FreeCAD lacks
    them (and CAM's tool bits, found through that start-up)."""
    import importlib.util

    if "FreeCAD" not in sys.modules:
        return False
    for name in ("Path.Main", "PathScripts"):        # 1.x's package; 0.20's (its Path is a C module)
        try:
            if importlib.util.find_spec(name) is not None:
                return True
        except (ImportError, ValueError):
            pass
    return False


def run_in_freecadcmd(argv: list) -> int:
    """Run ``remanu argv`` inside ``freecadcmd`` (``$REMANU_FREECADCMD``, else the one on PATH)
    and return its exit status; this checkout's package and, for the same Python version, this
    Python's packages are put on its path."""
    import shutil
    import subprocess
    from pathlib import Path

    from ..engine.errors import RemanuError

    exe = os.environ.get("REMANU_FREECADCMD") or shutil.which("freecadcmd") or shutil.which("FreeCADCmd")
    if not exe:
        raise RemanuError("this command needs FreeCAD's freecadcmd (FreeCAD 0.20 or later), which is not on PATH")
    package_parent = str(Path(__file__).resolve().parents[2])
    site = [p for p in sys.path if p.endswith("-packages") and os.path.isdir(p)]
    code = (f"import sys\nsys.path.insert(0, {package_parent!r})\n"
            f"if sys.version_info[:2] == {tuple(sys.version_info[:2])!r}:\n"
            f"    sys.path += [p for p in {site!r} if p not in sys.path]\n"
            f"from RemanuWorkbench.cli import main\ntry:\n    status = main({list(argv)!r})\n"
            f"finally:\n    sys.stdout.flush()\n    sys.stderr.flush()\nsys.exit(status)\n")
    child = subprocess.Popen([exe, "-c", code], stdout=subprocess.PIPE, text=True, errors="replace")
    for line in child.stdout:
        if not _SEQUENCER.fullmatch(line.strip()):
            sys.stdout.write(line)
            sys.stdout.flush()
    return child.wait()


#: What freecadcmd's console writes to stdout besides our lines: its progress bars (a title such as
#: "Recompute......", then "(6 %)" steps between tabs and carriage returns) and CAM's INFO log
#: lines ("PathSetupSheet.INFO: ..."); warnings and errors pass.
_SEQUENCER = re.compile(r"(?:[A-Z][\w ]*\.{4,}|[\s\r]*(?:\(\s*\d+\s*%\)[\s\r]*)*|\w+\.INFO: .*)")
