"""Runs the FreeCAD-side suite (TestRemanu.py) inside the real `freecadcmd` of each FreeCAD the
workbench supports (this machine's 0.20 and 1.0 in a Debian 13 root, see freecad_versions.py),
where the workbench is installed (make install links this checkout into FreeCAD's user Mod folder)."""
import subprocess

import pytest

from freecad_versions import parametrized


@pytest.mark.parametrize("freecad", parametrized())
def test_freecadcmd_suite_passes(freecad, tmp_path):
    assert freecad.missing() is None, freecad.missing()
    work = "/tmp" if freecad.root is not None else str(tmp_path)
    proc = subprocess.run(freecad.command(["freecadcmd", "-t", "TestRemanu"], work), capture_output=True, text=True,
                          timeout=900)
    out = proc.stdout + proc.stderr
    assert f"FreeCAD {freecad.name}" in out, out[-2000:]
    assert proc.returncode == 0, out[-4000:]
    assert "OK" in out and "Ran " in out
    ran = int(out.split("Ran ")[1].split()[0])
    assert ran >= 20
