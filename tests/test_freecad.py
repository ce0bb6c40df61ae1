"""Runs the FreeCAD-side suite (TestRemanu.py) inside the real `freecadcmd`, where the workbench
is installed (make install links this checkout into FreeCAD's user Mod folder)."""
import shutil
import subprocess

import pytest


def test_freecadcmd_suite_passes():
    exe = shutil.which("freecadcmd")
    assert exe, "freecadcmd is not installed (make test installs freecad-python3)"
    proc = subprocess.run([exe, "-t", "TestRemanu"], capture_output=True, text=True, timeout=900)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    assert "OK" in out and "Ran " in out
    ran = int(out.split("Ran ")[1].split()[0])
    assert ran >= 1
