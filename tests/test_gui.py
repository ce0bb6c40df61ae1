"""Runs the GUI suite (TestRemanuGui.py) in the real `freecad` under Xvfb: the workbench is
activated and the demo job is run through its commands and task panels; screenshots go to
docs/images/. A fresh user configuration keeps the test from the Start page (whose QtWebEngine
aborts as root) and from the Path workbench's modal velocity warning; the timeout keeps a hung
GUI from hanging CI."""
import os
import shutil
import signal
import subprocess
from pathlib import Path

import pytest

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
        </FCParamGroup>
      </FCParamGroup>
    </FCParamGroup>
  </FCParamGroup>
</FCParameters>
"""


def test_gui_suite_passes(tmp_path):
    freecad, xvfb = shutil.which("freecad"), shutil.which("xvfb-run")
    assert freecad and xvfb, "freecad and xvfb-run are needed (make install sets them up)"
    user_cfg = tmp_path / "user.cfg"
    user_cfg.write_text(USER_CFG)
    env = dict(os.environ, QTWEBENGINE_DISABLE_SANDBOX="1", REMANU_SCREENSHOTS=str(REPO / "docs" / "images"))
    proc = subprocess.Popen([xvfb, "-a", freecad, "-u", str(user_cfg), "-t", "TestRemanuGui"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=tmp_path,
                            start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)   # xvfb-run, Xvfb and FreeCAD together
        out, _ = proc.communicate()
        pytest.fail(f"the FreeCAD GUI test did not finish in {TIMEOUT_S} s:\n{out[-3000:]}")
    assert proc.returncode == 0, out[-6000:]
    assert "Ran 2 tests" in out and "\nOK" in out, out[-3000:]
    for name in ("deviation.png", "beads.png", "tcp_panel.png", "robot.png"):
        assert (REPO / "docs" / "images" / name).stat().st_size > 10000
