"""The workbench's Python packages inside FreeCAD: which are missing, and installing them with
FreeCAD's own Python for what the Addon Manager will not install.

The Addon Manager installs only allow-listed pip packages (numpy, scipy, matplotlib, shapely,
trimesh are; open3d, plyfile, python-fcl, lark are not). This module imports nothing beyond the
standard library and FreeCAD, so the workbench can offer "Install Python dependencies" while the
packages it needs are missing. Packages go where FreeCAD and its Addon Manager put them
(``<user data>/AdditionalPythonPackages/py<XY>``, 1.1's versioned folder included), which Init.py
puts on the path at the next start (and :func:`install` at once).

package.xml lists the same packages (tests/test_packaging.py checks that the three lists agree:
this one, package.xml's and pyproject.toml's).
"""
from __future__ import annotations

import importlib
import importlib.util
import subprocess
import sys
from dataclasses import dataclass


@dataclass(frozen=True)
class Package:
    pip: str            # the name pip installs
    module: str         # the module the workbench imports
    optional: bool = False
    why: str = ""


#: What the workbench imports inside FreeCAD (the command line's own extras, OCP and Dask, are not
#: needed there).
PACKAGES = (
    Package("numpy", "numpy"),
    Package("scipy", "scipy"),
    Package("open3d", "open3d", why="point clouds, surface reconstruction"),
    Package("trimesh", "trimesh"),
    Package("manifold3d", "manifold3d", why="trimesh's mesh booleans"),
    Package("shapely", "shapely"),
    Package("matplotlib", "matplotlib"),
    Package("plyfile", "plyfile"),
    Package("python-fcl", "fcl", why="robot collision checks"),
    Package("lark", "lark", why="the KRL checker's parser"),
    Package("pye57", "pye57", optional=True, why="E57 scans"),
)


def missing(optional: bool = False) -> list[Package]:
    """The packages this FreeCAD's Python cannot import (the optional ones too with ``optional``)."""
    importlib.invalidate_caches()
    return [p for p in PACKAGES if (optional or not p.optional) and importlib.util.find_spec(p.module) is None]


def missing_message(packages: list[Package]) -> str:
    names = ", ".join(p.pip for p in packages)
    return (f"Remanu needs Python packages FreeCAD cannot import: {names}. Use Remanu > Install Python "
            f"dependencies (or `make install` in a Remanu checkout), then restart FreeCAD.")


def pip_command(packages: list[Package], python: str, target: str) -> list[str]:
    return [python, "-m", "pip", "install", "--disable-pip-version-check", "--no-input", "--target", target,
            *[p.pip for p in packages]]


def install(packages: list[Package], on_line=lambda line: None, cancelled=lambda: False) -> str:
    """Install ``packages`` with FreeCAD's own Python into FreeCAD's AdditionalPythonPackages
    folder and put it on this session's path; ``on_line`` gets pip's output line by line,
    ``cancelled()`` is asked between lines (True stops pip). Returns the folder. RuntimeError with
    a one-line reason when FreeCAD's Python or its pip is missing, pip fails or is cancelled."""
    import os

    from ..cad import compat

    python = compat.freecad_python()
    if python is None:
        raise RuntimeError("cannot find FreeCAD's own Python (python%d.%d): set it in Preferences > Python > "
                           "Console > external Python executable" % sys.version_info[:2])
    probe = subprocess.run([python, "-m", "pip", "--version"], capture_output=True, text=True)
    if probe.returncode != 0:
        raise RuntimeError(f"{python} has no pip: install it (Debian and Ubuntu: apt install python3-pip)")
    target = compat.pip_target()
    os.makedirs(target, exist_ok=True)
    command = pip_command(packages, python, target)
    on_line("$ " + " ".join(command))
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
    tail = []
    for line in process.stdout:
        line = line.rstrip()
        tail = (tail + [line])[-5:]
        on_line(line)
        if cancelled():
            process.kill()
            process.wait()
            raise RuntimeError("installation cancelled")
    if process.wait() != 0:
        last = next((t for t in reversed(tail) if t.strip()), "")
        raise RuntimeError(f"pip failed (exit {process.returncode}): {last}")
    if target not in sys.path:
        sys.path.append(target)
    importlib.invalidate_caches()
    return target


class InstallDependencies:
    """Remanu > Install Python dependencies: pip with FreeCAD's Python, in a progress dialog."""

    def GetResources(self):
        from FreeCAD import Qt

        return {"MenuText": Qt.translate("Remanu_InstallDependencies", "Install Python dependencies..."),
                "ToolTip": Qt.translate("Remanu_InstallDependencies",
                                        "Install the Python packages the workbench needs (open3d, python-fcl, ...) "
                                        "with FreeCAD's own Python, into FreeCAD's AdditionalPythonPackages")}

    def IsActive(self):
        return True

    def Activated(self):
        import FreeCAD
        from FreeCAD import Qt
        from PySide import QtCore, QtGui

        needed = missing(optional=True)
        if not needed:
            QtGui.QMessageBox.information(None, "Remanu", Qt.translate(
                "Remanu", "Every Python package the workbench uses can be imported."))
            return
        dialog = QtGui.QProgressDialog(Qt.translate("Remanu", "Installing {names}").format(
            names=", ".join(p.pip for p in needed)), Qt.translate("Remanu", "Cancel"), 0, 0)
        dialog.setWindowTitle("Remanu")
        dialog.setWindowModality(QtCore.Qt.WindowModality.ApplicationModal)
        dialog.setMinimumWidth(600)
        dialog.show()

        def on_line(line):
            FreeCAD.Console.PrintMessage(line + "\n")
            dialog.setLabelText(line[-100:])
            QtGui.QApplication.processEvents()

        try:
            target = install(needed, on_line, dialog.wasCanceled)
        except RuntimeError as exc:
            dialog.close()
            FreeCAD.Console.PrintError(f"Remanu: {exc}\n")
            QtGui.QMessageBox.warning(None, "Remanu", str(exc))
            return
        dialog.close()
        still = missing()
        text = (Qt.translate("Remanu", "Installed into {folder}. Restart FreeCAD to load the workbench.")
                .format(folder=target) if not still else missing_message(still))
        FreeCAD.Console.PrintMessage(f"Remanu: {text}\n")
        QtGui.QMessageBox.information(None, "Remanu", text)


def register() -> None:
    import FreeCADGui

    FreeCADGui.addCommand("Remanu_InstallDependencies", InstallDependencies())
