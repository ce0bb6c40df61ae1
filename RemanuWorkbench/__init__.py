"""Remanu: robotic weld repair of damaged metal parts, as a FreeCAD workbench and a command line.

The computation lives in :mod:`RemanuWorkbench.engine` (pure Python, never imports FreeCAD);
``cad`` adapts B-rep kernels, ``gui`` holds the FreeCAD objects, ``cli`` the ``remanu`` command.
"""
from pathlib import Path

__version__ = "0.1.0"

#: Run-time data of the product (presets, robot models, icons, task panels).
RESOURCES = Path(__file__).resolve().parent.parent / "resources"
