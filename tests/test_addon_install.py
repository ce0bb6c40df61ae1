"""The workbench as an Addon Manager user gets it, in FreeCAD 1.0 (the Debian 13 root): a copy of
the workbench in a fresh user profile's Mod folder (what the Addon Manager's git clone gives), no
venv. FreeCAD's Python lacks open3d, python-fcl, lark... (not on the Addon Manager's allow-list);
the workbench says which are missing, and its "Install Python dependencies" (the same call the
command makes, without its dialog) installs them with FreeCAD's own Python into
AdditionalPythonPackages/py313. At the next start the workbench loads: freecadcmd imports every
stage, and the GUI activates the workbench with all its commands."""
import shutil
import subprocess

from freecad_versions import FREECAD1, IN_ROOT, REPO

pytestmark = IN_ROOT

HOME = "/var/tmp/remanu-fresh"
MOD = HOME + "/.local/share/FreeCAD/Mod/Remanu"

GUI_CHECK = '''
import FreeCAD, FreeCADGui as Gui
missing = []
try:
    Gui.activateWorkbench("RemanuWorkbench")
    commands = set(Gui.listCommands())
    missing = [c for c in ("Remanu_Job", "Remanu_PlanAll", "Remanu_CamJob", "Remanu_InstallDependencies")
               if c not in commands]
    active = Gui.activeWorkbench().name() == "RemanuWorkbench"
    result = "WORKBENCH_LOADED" if not missing and active else "NOT %s" % missing
except Exception as exc:
    result = "FAILED %r" % exc
open("RESULT", "w").write(result)
import os
os._exit(0)
'''


def run(args, timeout=900):
    proc = subprocess.run(FREECAD1.command(["env", f"HOME={HOME}", *args], HOME), capture_output=True, text=True,
                          timeout=timeout)
    return proc.returncode, proc.stdout + proc.stderr


def test_fresh_freecad1_profile_installs_the_dependencies_and_loads_the_workbench():
    assert FREECAD1.missing() is None, FREECAD1.missing()
    home = FREECAD1.host_path(HOME)
    shutil.rmtree(home, ignore_errors=True)
    try:
        check_fresh_profile()
    finally:
        shutil.rmtree(home, ignore_errors=True)     # 1.3 GB of packages


def check_fresh_profile():
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                           capture_output=True, text=True, check=True).stdout.split("\n")
    for name in filter(None, files):
        if (REPO / name).is_file() and not name.startswith(("tests/", "benches/", "docs/")):
            target = FREECAD1.host_path(MOD) / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, target)
    assert not list(FREECAD1.host_path(MOD).glob(".venv*"))

    code, out = run(["freecadcmd", "-c", "from RemanuWorkbench.gui import dependencies as d; "
                     "print('MISSING=' + ','.join(p.pip for p in d.missing()))"])
    missing = out.split("MISSING=")[1].split()[0].split(",") if "MISSING=" in out else None
    assert missing and {"open3d", "python-fcl", "lark"} <= set(missing), out[-3000:]

    code, out = run(["freecadcmd", "-c", "from RemanuWorkbench.gui import dependencies as d; "
                     "print('INSTALLED=' + d.install(d.missing(optional=True), print))"])
    assert f"INSTALLED={HOME}/.local/share/FreeCAD/AdditionalPythonPackages/py313" in out, out[-3000:]

    code, out = run(["freecadcmd", "-c", "from RemanuWorkbench.gui import dependencies as d; "
                     "import RemanuWorkbench.gui.objects, RemanuWorkbench.engine.job; "
                     "import RemanuWorkbench.engine.robot.collision; "
                     "print('STILL_MISSING=[%s]' % ','.join(p.pip for p in d.missing(optional=True)))"])
    assert "STILL_MISSING=[]" in out, out[-3000:]

    FREECAD1.host_path(HOME + "/check.py").write_text(GUI_CHECK.replace("RESULT", HOME + "/gui_result.txt"))
    code, out = run(["env", "QTWEBENGINE_DISABLE_SANDBOX=1", "xvfb-run", "-a", "freecad", HOME + "/check.py"],
                    timeout=300)
    result = FREECAD1.host_path(HOME + "/gui_result.txt")
    assert result.is_file(), out[-3000:]
    assert result.read_text() == "WORKBENCH_LOADED", result.read_text() + out[-3000:]
