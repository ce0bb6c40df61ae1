"""The one base class of the Remanu document objects (FreeCAD CAM's ObjectOp pattern).

A subclass declares its FreeCAD type, its input links (:class:`Input`), its properties
(:class:`Prop`: parameters that map to engine arguments, and read-only results) and writes two
methods: ``compute`` (the engine call) and ``show`` (the result onto its properties and
geometry). The base class owns everything else: adding properties (and the ones missing from
older files), the life cycle (``execute``), errors (on the object and in the report view), the
in-memory cache of the engine result, and persistence (JSON-safe state only).

The cache is keyed by a signature of the object's parameters and of its inputs' signatures, so an
object recomputed by FreeCAD because something upstream changed computes again only when its own
inputs really changed, and an object restored from a file (no cache) computes its result on
demand when a downstream object needs it. FreeCAD's dependency graph (the links) decides which
objects recompute; the signature decides whether the engine must run.

Runs in the GUI, under freecadcmd and from a plain Python that imported FreeCAD: nothing here
imports FreeCADGui at module level.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass

import FreeCAD
from FreeCAD import Qt

from ..engine import progress
from ..engine.errors import RemanuError

QT_TRANSLATE_NOOP = Qt.QT_TRANSLATE_NOOP
#: Messages shown to the user are translated in context "Remanu" (property help: "App::Property", commands:
#: their own names); the contexts are written out at each call, as pylupdate5 needs them.
translate = Qt.translate
PREFERENCES = "User parameter:BaseApp/Preferences/Mod/Remanu"


class _StatusBarProgress:
    """FreeCAD's own progress indicator (the status bar's, with its cancel button) while an
    object's engine stages run, naming the object and the stage. FreeCAD handles the window's
    events each time it is started, so the GUI redraws between stages."""

    def __init__(self, label: str):
        self.label, self.bar = label, None
        self._start(f"Remanu: {label}")

    def _start(self, text: str) -> None:
        self.stop()
        self.bar = FreeCAD.Base.ProgressIndicator()
        self.bar.start(text, 0)

    def started(self, stage: str) -> None:
        self._start(f"Remanu: {self.label}: {progress.describe(stage)}")

    def finished(self, stage: str, seconds: float) -> None:
        self.stop()

    def stop(self) -> None:
        if self.bar is not None:
            self.bar.stop()
            self.bar = None


@dataclass(frozen=True)
class Prop:
    """One property. ``default``: a value or a callable of the :class:`Defaults`; ``arg``: the
    engine argument it is passed as (None: not passed, e.g. display settings and results);
    ``unit``: the unit the engine wants when it is not FreeCAD's internal one (mm, mm/s, deg);
    ``choices``: the values of an enumeration (or a callable giving them); ``output``: a read-only result;
    ``section``: its group in the property editor (default: Parameters, or Result for an output);
    ``quiet``: a display state (the robot's pose) whose change does not mark the object for recompute."""

    type: str
    name: str
    doc: str
    default: object = None
    arg: str | None = None
    unit: str | None = None
    choices: tuple = ()
    output: bool = False
    hidden: bool = False
    section: str | None = None
    quiet: bool = False

    @property
    def group(self) -> str:
        return self.section or ("Result" if self.output else "Parameters")

    def values(self) -> tuple:
        """The enumeration's values."""
        return tuple(self.choices() if callable(self.choices) else self.choices)


@dataclass(frozen=True)
class Input:
    """A link to the object this one takes its input from (FreeCAD's dependency graph);
    ``kind``: the class name of the objects it takes (default: the link's name)."""

    name: str
    doc: str
    required: bool = True
    kind: str | None = None

    @property
    def takes(self) -> str:
        return self.kind or self.name


@dataclass(frozen=True)
class Defaults:
    """Where parameter defaults come from: a process preset, a robot model, an output folder."""

    process: object
    preset: str
    robot: str
    output_folder: str

    @classmethod
    def from_preferences(cls, preset: str | None = None, robot: str | None = None,
                         output_folder: str | None = None) -> "Defaults":
        from ..engine.process import load_process

        params = FreeCAD.ParamGet(PREFERENCES)
        preset = preset or params.GetString("DefaultPreset", "paw-a3") or "paw-a3"
        try:
            process = load_process(preset)
        except RemanuError as exc:
            FreeCAD.Console.PrintWarning(translate("Remanu", "Remanu: preferred preset {preset}: {error}; using paw-a3")
                                         .format(preset=repr(preset), error=exc) + "\n")
            preset, process = "paw-a3", load_process("paw-a3")
        return cls(process=process, preset=str(preset),
                   robot=robot or params.GetString("DefaultRobot", "kr5_arc") or "kr5_arc",
                   output_folder=output_folder or params.GetString("OutputFolder", "") or "")


STATUS = Prop("App::PropertyString", "Status",
              QT_TRANSLATE_NOOP("App::Property", "Empty when the last recompute worked, else what went wrong"),
              default="", output=True)


class StageObject:
    """Base proxy of every Remanu document object; see the module docstring."""

    TYPE = "App::FeaturePython"
    NAME = "Stage"
    ICON = "remanu.svg"
    INPUTS: tuple[Input, ...] = ()
    PROPERTIES: tuple[Prop, ...] = ()
    VERSION = 1

    # --- what a subclass writes ------------------------------------------------------------------
    def compute(self, obj, args: dict, **inputs):
        """The engine call: ``args`` maps engine argument names to values (engine units),
        ``inputs`` the results of the linked objects by input name (None when not linked)."""
        raise NotImplementedError

    def show(self, obj, result, **inputs) -> None:
        """Put ``result`` onto the object's result properties and geometry."""

    def fingerprint(self, obj) -> object:
        """Anything besides the parameters that the result depends on (e.g. a file's time stamp)."""
        return None

    # --- creation --------------------------------------------------------------------------------
    def __init__(self, obj, defaults: Defaults | None = None):
        self._reset()
        obj.Proxy = self
        self.add_properties(obj, defaults or Defaults.from_preferences())

    @classmethod
    def create(cls, container, defaults: Defaults | None = None, inputs: dict | None = None, name=None, **values):
        """A new object in ``container`` (a RepairJob, or a document), linked to ``inputs``
        ({input name: object}; in a job, an input not given links the job's object of its kind),
        with parameters ``values`` ({property name: value}) on top of the ``defaults``."""
        in_job = not isinstance(container, FreeCAD.Document)
        doc = container.Document if in_job else container
        obj = doc.addObject(cls.TYPE, name or cls.NAME)
        proxy = cls(obj, defaults)
        inputs = dict(inputs or {})
        for link in cls.INPUTS:
            if link.name not in inputs and in_job:
                inputs[link.name] = container.Proxy.member(container, link.takes)
        for key, link in inputs.items():
            setattr(obj, key, link)
        for key, value in values.items():
            proxy.set(obj, key, value)
        if in_job:
            container.Proxy.adopt(container, obj)
        attach_view(obj)
        return obj

    def add_properties(self, obj, defaults: Defaults) -> list[str]:
        """Add the declared properties the object lacks (all of them for a new object, the newer
        ones for an object from an older file), set to their defaults, and give enumerations saved
        with other choices the declared ones; returns the names of the properties added."""
        added = []
        for link in self.INPUTS:
            if link.name not in obj.PropertiesList:
                obj.addProperty("App::PropertyLink", link.name, "Inputs", link.doc)
                added.append(link.name)
        for prop in self.PROPERTIES + (STATUS,):
            if prop.name not in obj.PropertiesList:
                obj.addProperty(prop.type, prop.name, prop.group, prop.doc)
                if prop.values():
                    setattr(obj, prop.name, list(prop.values()))
                value = prop.default(defaults) if callable(prop.default) else prop.default
                if value is not None:
                    self.set(obj, prop.name, value)
                added.append(prop.name)
            elif prop.values():
                # a file keeps the choices it was saved with: offer today's, and keep its value (one of
                # them, or added to them when it no longer is)
                value = getattr(obj, prop.name)
                choices = list(dict.fromkeys(prop.values() + (value,)))
                if list(obj.getEnumerationsOfProperty(prop.name)) != choices:
                    setattr(obj, prop.name, choices)
                    setattr(obj, prop.name, value)
            obj.setEditorMode(prop.name, 2 if prop.hidden else (1 if prop.output else 0))
            if prop.quiet:
                obj.setPropertyStatus(prop.name, "Output")
        return added

    def set(self, obj, name: str, value) -> None:
        """Set a property from an engine value (engine units; ``Prop.unit`` when it has one)."""
        prop = self.prop(name)
        if prop is not None and prop.unit and isinstance(value, (int, float)):
            value = FreeCAD.Units.Quantity(f"{float(value)!r} {prop.unit}")
        elif prop is not None and prop.type == "App::PropertyStringList":
            value = [str(v) for v in value]
        setattr(obj, name, value)

    def put(self, obj, **values) -> None:
        """Set result properties; unchanged values are left alone (no needless touch)."""
        for name, value in values.items():
            current = getattr(obj, name)
            if isinstance(current, FreeCAD.Units.Quantity) and isinstance(value, (int, float)):
                if current.Value == value:
                    continue
            elif current == value:
                continue
            self.set(obj, name, value)

    @classmethod
    def prop(cls, name: str) -> Prop | None:
        return next((p for p in cls.PROPERTIES + (STATUS,) if p.name == name), None)

    # --- parameters, signature, cache ------------------------------------------------------------
    def arguments(self, obj) -> dict:
        """{engine argument: value} of the parameters, in engine units."""
        args = {}
        for prop in self.PROPERTIES:
            if prop.arg is None or prop.output:
                continue
            value = getattr(obj, prop.name)
            if isinstance(value, FreeCAD.Units.Quantity):
                value = float(value.getValueAs(prop.unit)) if prop.unit else float(value.Value)
            elif isinstance(value, (list, tuple)):
                value = list(value)
            args[prop.arg] = value
        return args

    def linked(self, obj, link: Input):
        target = getattr(obj, link.name, None)
        if target is None:
            if link.required:
                raise RemanuError(translate("Remanu", "no {link} object is linked (property {link})")
                                  .format(link=link.name))
            return None
        if not isinstance(getattr(target, "Proxy", None), StageObject):
            raise RemanuError(translate("Remanu", "{link} links {label}, which is not a Remanu object")
                              .format(link=link.name, label=target.Label))
        return target

    def signature(self, obj) -> str:
        inputs = {}
        for link in self.INPUTS:
            target = self.linked(obj, link) if getattr(obj, link.name, None) is not None else None
            inputs[link.name] = target.Proxy.signature(target) if target is not None else None
        text = json.dumps([type(self).__name__, self.VERSION, self.arguments(obj), self.fingerprint(obj), inputs],
                          sort_keys=True, default=str)
        return hashlib.sha1(text.encode()).hexdigest()

    def input_results(self, obj) -> dict:
        results = {}
        for link in self.INPUTS:
            target = self.linked(obj, link)
            if target is None:
                results[link.name] = None
                continue
            try:
                results[link.name] = target.Proxy.result(target)
            except RemanuError as exc:
                raise RemanuError(translate("Remanu", "input {label} failed: {error}")
                                  .format(label=target.Label, error=exc)) from None
        return results

    def result(self, obj):
        """The engine result for the object's present parameters and inputs: from the cache when
        its signature matches, else computed (inputs first, recursively, in memory)."""
        key = self.signature(obj)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        value = self.compute(obj, self.arguments(obj), **self.input_results(obj))
        self.computations += 1
        self._cache = (key, value)
        return value

    def seed(self, obj, result) -> None:
        """Take ``result`` as the object's engine result for its present parameters (a document
        written from an already computed plan)."""
        self._cache = (self.signature(obj), result)

    def cached(self):
        """The cached result or None (for task panels that show what is known)."""
        return None if self._cache is None else self._cache[1]

    # --- FreeCAD life cycle ----------------------------------------------------------------------
    def execute(self, obj):
        self.executions += 1
        try:
            with progress.shown_by(_StatusBarProgress(obj.Label) if FreeCAD.GuiUp else None) as bar:
                try:
                    result = self.result(obj)
                finally:
                    if bar is not None:
                        bar.stop()
            self.show(obj, result, **self.input_results(obj))
            self._cache = (self.signature(obj), result)   # show may have set a parameter (a calibrated frame)
            self.put(obj, Status="")
        except Exception as exc:
            message = describe(exc)
            self.put(obj, Status=message)
            raise RemanuError(f"{obj.Label}: {message}") from (None if isinstance(exc, RemanuError) else exc)

    def onDocumentRestored(self, obj):
        added = self.add_properties(obj, Defaults.from_preferences())
        if added:
            FreeCAD.Console.PrintLog(translate("Remanu", "Remanu: {label}: added {names} (file of an older version)")
                                     .format(label=obj.Label, names=", ".join(added)) + "\n")
        attach_view(obj)

    def _reset(self):
        self._cache = None
        self.executions = 0      # FreeCAD recomputes of this object since it was made or opened
        self.computations = 0    # engine calls (a restored object computes on demand)

    # JSON-safe state only: FreeCAD 0.20 pickles with __getstate__, 0.21.2 and 1.x with dumps.
    def __getstate__(self):
        return {"type": type(self).__name__, "version": self.VERSION}

    def __setstate__(self, state):
        self._reset()

    def dumps(self):
        return self.__getstate__()

    def loads(self, state):
        self.__setstate__(state)


def describe(exc: Exception) -> str:
    """An error as the object's Status shows it: a RemanuError's message, else its type and message."""
    return str(exc) if isinstance(exc, RemanuError) else f"{type(exc).__name__}: {exc}"


class TypedState:
    """A proxy whose saved state is its type and version only (JSON-safe; ``dumps/loads`` for
    FreeCAD 1.x, ``__getstate__/__setstate__`` for 0.20): everything else is in properties."""

    STATE_VERSION = 1

    def __getstate__(self):
        return {"type": type(self).__name__, "version": self.STATE_VERSION}

    def __setstate__(self, state):
        pass

    def dumps(self):
        return self.__getstate__()

    def loads(self, state):
        self.__setstate__(state)


def attach_view(obj) -> None:
    """Give ``obj`` its view provider when the GUI is up (new objects and files written headless)."""
    if FreeCAD.GuiUp:
        from . import view_providers

        view_providers.attach(obj)


def file_stamp(path: str) -> list | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns]
