"""cad/compat.py's repair of what PySide2 5.15 does to ``typing`` (see repair_typing_names): the
failure it prevents is reproduced for real in the FreeCAD 1.0 root (Debian 13's PySide2 on Python
3.13: a non-runtime protocol derived from Sized, as narwhals defines, makes every new isinstance
check against Sized raise), and the repair is checked to restore exactly what the renaming changed."""
import subprocess
import sys

from freecad_versions import FREECAD1, IN_ROOT, REPO


SIZED_CHECK = """
import collections.abc, typing, sys
sys.path.insert(0, "{repo}")
import PySide2.QtCore                       # shibokensupport renames typing's names as it loads
class NativeSeries(typing.Protocol, collections.abc.Sized):   # narwhals._native's shape
    def to_list(self): ...
def check(tag):
    class Fresh: pass                       # a class abc has not cached yet
    try:
        isinstance(Fresh(), collections.abc.Sized)
        print(tag, "ok")
    except TypeError as exc:
        print(tag, "TypeError", exc)
check("before")
from RemanuWorkbench.cad import compat
print("restored", compat.repair_typing_names())
check("after")
"""


@IN_ROOT
def test_pyside2_breaks_sized_checks_on_python313_and_the_repair_mends_them():
    assert FREECAD1.missing() is None, FREECAD1.missing()
    proc = subprocess.run(FREECAD1.command(["python3", "-c", SIZED_CHECK.format(repo=REPO)], "/tmp"),
                          capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert "before TypeError Instance and class checks can only be used with @runtime_checkable protocols" in out, out
    assert "after ok" in out, out


RENAME = """
import abc, functools, typing
before = {n: getattr(o, "__module__", None) for n, o in vars(typing).items()}
methods = {n: f.__module__ for n, f in vars(abc.ABCMeta).items() if hasattr(f, "__globals__")}
for name, obj in typing.__dict__.items():   # what shibokensupport/signature/loader.py does
    if hasattr(obj, "__module__"):
        try:
            obj.__module__ = "typing"
        except (TypeError, AttributeError):
            pass
for f in vars(abc.ABCMeta).values():        # as observed in FreeCAD 1.0: ABCMeta's methods renamed too
    if hasattr(f, "__globals__"):
        f.__module__ = "typing"
from RemanuWorkbench.cad import compat
n = compat.repair_typing_names()
after = {n: getattr(o, "__module__", None) for n, o in vars(typing).items()}
assert abc.ABCMeta.__module__ == "abc" and typing.ABCMeta.__module__ == "abc", abc.ABCMeta.__module__
assert {n: f.__module__ for n, f in vars(abc.ABCMeta).items() if hasattr(f, "__globals__")} == methods
functions = {k for k, o in vars(typing).items() if callable(o) and not isinstance(o, type)}
wrong = {k: (before[k], after[k]) for k in functions if before[k] != after[k]}
assert not wrong, wrong                       # every renamed function back home
print("RESTORED", n)
"""


def test_repair_restores_every_function_and_class_the_renaming_moved():
    proc = subprocess.run([sys.executable, "-c", RENAME], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert int(proc.stdout.split("RESTORED")[1]) >= 5


def test_button_flags_work_with_qt5_ints_and_qt6_enum_flags():
    """Qt5 (PySide2) button flags convert with int(); Qt6's are Python enum.Flag, which int()
    rejects (FreeCAD 1.1's bundles): both give the combined value."""
    import enum

    from RemanuWorkbench.cad import compat

    class Qt5(enum.IntFlag):
        Ok = 0x400
        Cancel = 0x400000

    class Qt6(enum.Flag):
        Ok = 0x400
        Cancel = 0x400000

    try:
        int(Qt6.Ok | Qt6.Cancel)
        raise AssertionError("enum.Flag converted with int(): the Qt6 case is not what it stands for")
    except TypeError:
        pass
    assert compat.button_flags(Qt5.Ok, Qt5.Cancel) == 0x400400
    assert compat.button_flags(Qt6.Ok, Qt6.Cancel) == 0x400400


def test_cam_setup_items_are_told_from_programs():
    """Both labels CAM gives its work-offset placeholder (0.20: "G54"...; 1.x: "Fixture"), and tool
    controllers, are passed over by the post; a document object named like one is not."""
    from types import SimpleNamespace

    from RemanuWorkbench.cad import compat

    for label in ("G54", "G59.3", "Fixture"):
        assert compat.is_cam_setup_item(SimpleNamespace(Label=label, Path=None))
    assert compat.is_cam_setup_item(SimpleNamespace(Label="TC: 5mm Endmill", ToolNumber=1))
    assert not compat.is_cam_setup_item(SimpleNamespace(Label="Fixture", Proxy=object()))
    assert not compat.is_cam_setup_item(SimpleNamespace(Label="Program"))
