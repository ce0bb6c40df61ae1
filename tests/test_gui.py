"""Runs the GUI suite (TestRemanuGui.py) in the real `freecad` under Xvfb: the workbench is
activated and the demo job is run through its commands and task panels; screenshots go to
docs/images/ (0.20's). A fresh user configuration keeps the test from the Start page (whose QtWebEngine
aborts as root) and from the Path workbench's modal velocity warning; the timeout keeps a hung
GUI from hanging CI."""
import os
import shutil
import signal
import subprocess
from pathlib import Path

import pytest

from freecad_versions import parametrized

REPO = Path(__file__).resolve().parent.parent
TIMEOUT_S = 420

USER_CFG = """<?xml version="1.0" encoding="UTF-8" standalone="no" ?>
<FCParameters>
  <FCParamGroup Name="Root">
    <FCParamGroup Name="BaseApp">
      <FCParamGroup Name="Preferences">
        <FCParamGroup Name="General">
          <FCText Name="AutoloadModule">PartWorkbench</FCText>
        </FCParamGroup>
        <FCParamGroup Name="Mod">
          <FCParamGroup Name="Path">
            <FCBool Name="WarningSuppressVelocity" Value="1"/>
          </FCParamGroup>
          <FCParamGroup Name="CAM">
            <FCBool Name="WarningSuppressVelocity" Value="1"/>
          </FCParamGroup>
        </FCParamGroup>
      </FCParamGroup>
    </FCParamGroup>
  </FCParamGroup>
</FCParameters>
"""


@pytest.mark.parametrize("freecad", parametrized())
def test_gui_suite_passes(freecad, tmp_path):
    """0.20 writes the README's screenshots into docs/images; 1.0 writes its own into a folder of
    its root (checked the same way, not kept)."""
    assert freecad.missing() is None, freecad.missing()
    if freecad.root is None:
        assert shutil.which("freecad") and shutil.which("xvfb-run"), "freecad and xvfb-run are needed (make install)"
        work, images = str(tmp_path), REPO / "docs" / "images"
    else:
        work = "/var/tmp/remanu-gui"
        shutil.rmtree(freecad.host_path(work), ignore_errors=True)
        freecad.host_path(work).mkdir(parents=True)
        images = freecad.host_path(work + "/images")
    freecad.host_path(work + "/user.cfg").write_text(USER_CFG)
    seen_images = work + "/images" if freecad.root is not None else str(images)
    command = ["env", "QTWEBENGINE_DISABLE_SANDBOX=1", f"REMANU_SCREENSHOTS={seen_images}",
               "xvfb-run", "-a", "freecad", "-u", work + "/user.cfg", "-t", "TestRemanuGui"]
    proc = subprocess.Popen(freecad.command(command, work), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, cwd=tmp_path, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)   # xvfb-run, Xvfb and FreeCAD together
        out, _ = proc.communicate()
        pytest.fail(f"the FreeCAD {freecad.name} GUI test did not finish in {TIMEOUT_S} s:\n{out[-3000:]}")
    assert proc.returncode == 0, out[-6000:]
    assert "Ran 2 tests" in out and "\nOK" in out, out[-3000:]
    for name in ("deviation.png", "beads.png", "tcp_panel.png", "robot.png"):
        assert (images / name).stat().st_size > 10000
