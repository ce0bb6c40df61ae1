"""Where FreeCAD 0.20, 1.0 and 1.1 differ, and nowhere else.

Read from FreeCAD's own sources (1.0.0's, and the main branch's for 1.1):
- CAM: 0.20's ``PathScripts`` became ``Path`` (0.21) inside the CAM workbench (1.0). CAM's Post
  Process calls a script post as ``export(objects, "-", args)`` since 1.0 and writes the returned
  text itself; 0.20 passed the file name and let the post write. The work-offset placeholder CAM
  hands the post is labelled "G54" (0.20) or "Fixture" (1.0).
- Qt: Qt6 builds (1.1's bundles) reject ``int()`` of a button flag combination.
- Folders: 1.1 keeps user data in versioned folders (``.../FreeCAD/v1-1``), which
  ``FreeCAD.getUserAppDataDir()`` names; the Addon Manager installs pip packages into
  ``AdditionalPythonPackages`` (0.20) or ``AdditionalPythonPackages/py<XY>`` (1.0 and later).
- Python: PySide2 5.15 renames ``typing``'s names, which breaks isinstance checks on 3.12+.

FreeCAD is imported inside the functions: :func:`repair_typing_names` also serves a plain Python
that loaded FreeCAD (the ``remanu`` command line).
"""
from __future__ import annotations

import os
import re
import shutil
import sys
from pathlib import Path

#: Labels of the work-offset placeholders CAM puts before the operations it posts.
FIXTURE_LABEL = re.compile(r"G5[4-9](\.[1-9])?|G59\.[1-9]|Fixture")


# --- Python environment ----------------------------------------------------------------------------
def repair_typing_names() -> int:
    """Undo what PySide2 5.15's ``shibokensupport`` does when it loads: it sets ``__module__ =
    "typing"`` on everything in ``typing``'s namespace, ``abc.ABCMeta`` and its methods included.
    From Python 3.12 on, ``typing`` tells the ``abc`` machinery (which may check any protocol) from
    user code by the *module name of the calling function* (``sys._getframemodulename``); renamed,
    ``ABCMeta.__subclasscheck__`` counts as user code, and ``isinstance(x, collections.abc.Sized)``
    raises "Instance and class checks can only be used with @runtime_checkable protocols" as soon
    as a non-runtime protocol derives from ``Sized`` (narwhals' ``NativeSeries``, imported through
    open3d -> plotly). matplotlib asks exactly that while laying out a figure, so reports failed
    inside FreeCAD 1.0 on Debian 13 (Python 3.13). Python 3.11 reads the caller's globals and is
    not affected, but the renaming happens there too.

    Every renamed function gets back the name of the module it was defined in (its globals say),
    every class the module of its own methods. Returns how many names were restored."""
    typing = sys.modules.get("typing")
    if typing is None:
        return 0
    restored = 0

    def home(function) -> str | None:
        """The module a function was defined in: its globals' name (Python), its module (C)."""
        if hasattr(function, "__globals__"):
            module = function.__globals__.get("__name__")
        else:
            module = getattr(getattr(function, "__self__", None), "__name__", None)
        return module if isinstance(module, str) and module != "typing" else None

    def is_function(obj) -> bool:
        return hasattr(obj, "__globals__") or type(obj).__name__ == "builtin_function_or_method"

    for obj in list(vars(typing).values()):
        functions = [obj] if is_function(obj) else \
            [f for f in vars(obj).values() if hasattr(f, "__globals__")] if isinstance(obj, type) else []
        for function in functions:
            module = home(function)
            if module and function.__module__ == "typing":
                function.__module__ = module
                restored += 1
        if isinstance(obj, type) and obj.__module__ == "typing":
            modules = {home(f) for f in functions}
            if len(modules) == 1 and None not in modules:
                try:
                    obj.__module__ = modules.pop()
                    restored += 1
                except (TypeError, AttributeError):
                    pass
    return restored


def settle_pyside() -> None:
    """Load FreeCAD's PySide now (its shibokensupport renames ``typing``'s names when it loads,
    see :func:`repair_typing_names`) and repair what it did, so that no later import of PySide
    breaks ``isinstance`` checks: FreeCAD's own modules import PySide lazily, in the middle of a
    job. Without PySide (a FreeCAD built without it) there is nothing to repair."""
    import importlib

    try:
        importlib.import_module("PySide.QtCore")        # FreeCAD's shim: PySide2 or PySide6
    except ImportError:
        pass
    repair_typing_names()


def dependency_folders() -> list[str]:
    """Where FreeCAD and its Addon Manager put pip packages for this Python, newest layout first:
    ``<user data>/AdditionalPythonPackages/py<XY>`` (1.0 and later; 1.1's versioned user folder
    included, since getUserAppDataDir() names it) and ``<user data>/AdditionalPythonPackages``
    (0.20)."""
    import FreeCAD

    base = os.path.join(FreeCAD.getUserAppDataDir(), "AdditionalPythonPackages")
    return [os.path.join(base, "py%d%d" % sys.version_info[:2]), base]


def pip_target() -> str:
    """The folder the workbench's "Install Python dependencies" installs into: 1.0's layout,
    which :func:`dependency_folders` (and Init.py) put on the path in every version."""
    return dependency_folders()[0]


def freecad_python() -> str | None:
    """FreeCAD's own Python interpreter (the one running FreeCAD, which is not ``sys.executable``:
    that is the FreeCAD binary), found as 1.x's Addon Manager finds it: the
    ``PythonConsole/ExternalPythonExecutable`` preference, ``python3``/``python`` beside FreeCAD's
    binaries, then ``python3`` on PATH; only one of this Python's version. None when none is."""
    try:
        from freecad.utils import get_python_exe     # 1.0 and later
        found = get_python_exe()
        candidates = [found] if found else []
    except ImportError:                                # 0.20: the same search, by hand
        import FreeCAD

        preference = FreeCAD.ParamGet("User parameter:BaseApp/Preferences/PythonConsole") \
            .GetString("ExternalPythonExecutable", "")
        home = FreeCAD.getHomePath()
        candidates = [preference, os.path.join(home, "bin", "python3"), os.path.join(home, "bin", "python"),
                      shutil.which("python3"), shutil.which("python")]
    candidates += [shutil.which("python%d.%d" % sys.version_info[:2])]
    for exe in candidates:
        if exe and os.path.isfile(exe) and _python_version(exe) == sys.version_info[:2]:
            return exe
    return None


def _python_version(exe: str):
    import subprocess

    try:
        out = subprocess.run([exe, "-c", "import sys; print(*sys.version_info[:2])"], capture_output=True,
                             text=True, timeout=30).stdout.split()
        return tuple(int(v) for v in out[:2]) if len(out) >= 2 else None
    except (OSError, ValueError, subprocess.SubprocessError):
        return None


def user_mod_folder() -> str:
    """FreeCAD's user Mod folder (``~/.local/share/FreeCAD/Mod``, ``.../FreeCAD/v1-1/Mod`` in
    1.1), where ``make install`` links the checkout and the Addon Manager installs."""
    import FreeCAD

    return os.path.join(FreeCAD.getUserAppDataDir(), "Mod")


# --- Qt ------------------------------------------------------------------------------------------
def button_flags(*buttons) -> int:
    """``QDialogButtonBox`` standard buttons as the int FreeCAD's task dialogs want: Qt5's flags
    convert with ``int()``, Qt6's (Python ``enum.Flag``) only through ``.value`` (FreeCAD's own
    fix)."""
    combined = buttons[0]
    for button in buttons[1:]:
        combined = combined | button
    try:
        return int(combined)
    except TypeError:
        return combined.value


# --- CAM -----------------------------------------------------------------------------------------
def cam_module(name: str):
    """A CAM module under its 1.x name (``Path.Main.Job``, ``Path.Preferences``,
    ``Path.Post.Processor``, ``Path.Dressup.Utils``...) or its 0.20 one (``PathScripts.PathJob``,
    ``PathScripts.PathPreferences``, ``PathScripts.PathPostProcessor``)."""
    import importlib

    old = {"Path.Main.Job": "PathScripts.PathJob", "Path.Preferences": "PathScripts.PathPreferences",
           "Path.Post.Processor": "PathScripts.PathPostProcessor", "Path.Base.Util": "PathScripts.PathUtil",
           "PathUtils": "PathScripts.PathUtils", "Path.Main.Stock": "PathScripts.PathStock",
           "Path.Op.PocketShape": "PathScripts.PathPocketShape"}
    try:
        return importlib.import_module(name)
    except ImportError:
        if name not in old:
            raise
        return importlib.import_module(old[name])


def available_posts() -> list[str]:
    """The post names CAM's post menu lists (``remanu_krl`` among them once installed)."""
    return list(cam_module("Path.Preferences").allAvailablePostProcessors())


def is_cam_fixture(item) -> bool:
    """True for the work-offset placeholder CAM puts before the operations it posts."""
    return FIXTURE_LABEL.fullmatch(str(getattr(item, "Label", ""))) is not None and not hasattr(item, "Proxy")


def is_cam_setup_item(item) -> bool:
    """True for what CAM puts around the operations it posts: tool controllers and fixtures."""
    return hasattr(item, "ToolNumber") or is_cam_fixture(item)


def cam_job_of(items):
    """The CAM Job the posted items belong to (1.x hands its fixture placeholder the job in
    ``InList``; operations are found through CAM's own lookup), or None."""
    find = cam_module("PathUtils").findParentJob
    for item in items:
        job = find(item) if not is_cam_setup_item(item) and hasattr(item, "Document") else None
        if job is not None:
            return job
    for item in items:                   # 1.x's placeholders share one InList: the newest job is last
        jobs = [o for o in getattr(item, "InList", []) if hasattr(o, "PostProcessorOutputFile")] \
            if is_cam_fixture(item) else []
        if jobs:
            return jobs[-1]
    return None


def cam_output_file(job) -> Path | None:
    """The file 1.x's Post Process command writes the returned text to (its FilenameGenerator, and
    its "Append Unique ID on conflict" policy); None for 0.20, which passes the file name to the
    post, and when the policy opens a file dialog (the user picks the name after the post ran)."""
    try:
        from Path.Post.Utils import FilenameGenerator
    except ImportError:
        return None
    policy = cam_module("Path.Preferences").defaultOutputPolicy()
    if policy in ("Open File Dialog", "Open File Dialog on conflict"):
        return None
    generator = FilenameGenerator(job=job)
    generator.set_subpartname("")
    name = next(generator.generate_filenames())
    if policy == "Append Unique ID on conflict":
        while os.path.isfile(name):
            base, ext = os.path.splitext(name)
            name = f"{base}-1{ext}"
    return Path(name)


def create_cam_job(models: list):
    """A CAM Job over ``models`` (objects with a shape) in the active document, made as CAM's own
    Job command makes it (with its view provider when the GUI is up, without its task panel)."""
    import FreeCAD

    if FreeCAD.GuiUp:
        import importlib

        try:
            gui = importlib.import_module("Path.Main.Gui.Job")
        except ImportError:
            gui = importlib.import_module("PathScripts.PathJobGui")
        job = gui.Create(models, None, openTaskPanel=False)
        if job is None:
            raise RuntimeError("FreeCAD CAM could not create a Job (see the report view)")
        return job
    return cam_module("Path.Main.Job").Create("Job", models, None)


def cam_workbench() -> str:
    """CAM's workbench: "CAMWorkbench" (1.0 and later) or "PathWorkbench" (0.20)."""
    import FreeCADGui

    return "CAMWorkbench" if "CAMWorkbench" in FreeCADGui.listWorkbenches() else "PathWorkbench"


def cam_post_command() -> str:
    """CAM's Post Process command (registered once CAM's workbench was activated)."""
    import FreeCADGui

    return "CAM_Post" if "CAM_Post" in FreeCADGui.listCommands() else "Path_Post"


def cam_stock_from_existing(job, solid_object):
    """Make ``solid_object``'s shape the Job's stock, as CAM's Job editor does for "Existing
    solid" (a resource clone of it, stock type Unknown) in 0.20 and 1.x; the old stock is removed."""
    job_module, stock_module = cam_module("Path.Main.Job"), cam_module("Path.Main.Stock")
    clone = job_module.createResourceClone(job, solid_object, "Stock", "Stock")
    stock_module.SetupStockObject(clone, stock_module.StockType.Unknown)
    clone.Proxy.execute(clone)
    if job.Stock is not None:
        job.Document.removeObject(job.Stock.Name)
    job.Stock = clone
    return clone


def cam_post(job) -> str:
    """The G-code of ``job`` from its post (``job.PostProcessor``, with ``job.PostProcessorArgs``),
    the files of a split output joined: 1.x's post factory, or 0.20's post list and script post
    (both called with "-": the post returns the text and writes nothing)."""
    try:
        from Path.Post.Processor import PostProcessorFactory          # 1.0 and later
    except ImportError:
        from PathScripts.PathPost import CommandPathPost
        from PathScripts.PathPostProcessor import PostProcessor

        processor = PostProcessor.load(job.PostProcessor)
        return "".join(processor.export(items, "-", job.PostProcessorArgs) or ""
                       for items in CommandPathPost().buildPostList(job))
    processor = PostProcessorFactory.get_post_processor(job, job.PostProcessor)
    if processor is None:
        raise RuntimeError(f"CAM has no post processor {job.PostProcessor!r}")
    return "".join(gcode or "" for _, gcode in processor.export() or [])
