"""Check KRL modules: syntax (the grammar), names resolved like the controller, and our limits.

In: a ``.src`` (its ``.dat`` beside it, and the modules it calls that lie beside it), or a folder
(a controller backup or project tree: every module under it). Out: a :class:`KrlReport` for a
file (the parsed program too, so the post's tests compare the written points with the plan) or a
:class:`TreeReport` for a path of either kind; problems as (file, line, column, message,
severity), lines and columns from 1.

Names are looked up as the controller does: the routine's parameters and declarations, the
module's .dat, GLOBAL declarations of the other modules in the tree (and every name of
``$config.dat``), system variables (``$...``) and the names KUKA's software provides
(resources/krl_known_names.csv, each with where it comes from). A name found nowhere is an error
only when the whole tree is known (a folder holding its ``$config.dat``) and the module is not
one of KUKA's own (R1/System, R1/TP, ...: those call option packages whose data a backup does
not hold); otherwise it may live in a module we were not given, and it is a warning.

Checks on the model beyond syntax (ours, for the programs we write, and real errors anywhere):
DEF name = file name, DEFDAT name = file name; declarations before statements and without
initial values in a .src; a name declared twice in one scope; FRAME/POS/E6POS/AXIS/E6AXIS values
complete; motion targets of a position type (LIN/CIRC Cartesian); approximation words that fit
the motion; $VEL.CP, $VEL.ORI, $APO, $VEL_AXIS, $ACC_AXIS within bounds; I/O indices in range;
no negative WAIT SEC; BAS arguments; GOTO to a label of the routine.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

from .language import (AXIS_FIELDS, BUILTIN_TYPES, CARTESIAN_FIELDS, CARTESIAN_TYPES, KEYWORDS, MAX_IO_INDEX,
                       MAX_NAME_LENGTH, MAX_VEL_CP_M_S, POSITION_FIELDS, SYSTEM_POSITIONS, SYSTEM_SUBPROGRAMS,
                       SYSTEM_VARIABLE_BOUNDS,
                       Assignment, Call, Declaration, Expr, KrlProgram, Motion, NotConstant,
                       constant_value, constant_value_or_none, inline_target_type, known_names,
                       name_problem, path_text, root, root_name, value_problems)
from ..errors import RemanuError
from .model import Module, build_module
from .syntax import ERROR, WARNING, Problem, decode, parse_module

MAX_PROBLEMS_PER_FILE = 50
SOURCE_SUFFIXES = (".src", ".sub")
MODULE_SUFFIXES = (".src", ".sub", ".dat")
# KUKA's own folders of a backup (their modules call option packages the backup may not hold)
_KUKA_FOLDERS = re.compile(r"/(R1/System|R1/TP|STEU|Roboter/Template|R1/Mada)/", re.I)


def is_kuka_module(path) -> bool:
    """Whether a file lies in one of KUKA's own folders of a backup (R1/System, R1/TP, ...)."""
    return bool(_KUKA_FOLDERS.search(str(path).replace("\\", "/")))


# --- files -----------------------------------------------------------------------------------------
def read_module(path: Path) -> Module:
    """Parse and model one file; an unreadable file is a module with one problem."""
    try:
        text = decode(path.read_bytes())
    except OSError as exc:
        module = Module(str(path), path.suffix.lower() == ".dat")
        module.problems.append(Problem(0, 0, f"cannot read: {exc.strerror or exc}"))
        return module
    if "\x00" in text:
        module = Module(str(path), path.suffix.lower() == ".dat")
        module.problems.append(Problem(0, 0, "not a text file (it holds NUL bytes)"))
        return module
    syntax = parse_module(text, str(path))
    try:
        module = build_module(syntax)
    except RecursionError:      # model.MAX_NESTING keeps real lines far from this; a last guard
        module = Module(str(path), syntax.is_dat)
        module.problems.append(Problem(0, 0, "expressions nested too deeply to read"))
    module.problems[:0] = syntax.problems
    return module


def _find_beside(directory: Path, file_name: str) -> Path | None:
    """``directory/file_name`` ignoring case, as the controller does; None when absent."""
    exact = directory / file_name
    if exact.is_file():
        return exact
    try:
        return next((p for p in directory.iterdir() if p.name.lower() == file_name.lower() and p.is_file()), None)
    except OSError:
        return None


# --- scopes ----------------------------------------------------------------------------------------
@dataclass
class Scope:
    """What names a module can see beyond its own: the tree's globals (NAME -> (kind, where)),
    and whether the tree is complete (then an unknown name is an error)."""

    globals: dict = field(default_factory=dict)
    complete: bool = False
    unreadable_words: set = field(default_factory=set)  # words of lines that did not parse, anywhere
    declarations: dict = field(default_factory=dict)   # NAME -> Declaration of global variables

    def add_module(self, module: Module) -> None:
        where = Path(module.path).name
        self.unreadable_words |= module.unreadable_words
        for name, kind in module.global_names.items():
            self.globals.setdefault(name, (kind, where))
        for decl in module.declarations:
            if decl.name.upper() in module.global_names:
                self.declarations.setdefault(decl.name.upper(), decl)
        if not module.is_dat and module.routines:
            # a module's main routine is called by the file's name from anywhere
            self.globals.setdefault(Path(module.path).stem.upper(), ("routine", where))


def _bad_user_name(name: str) -> bool:
    """A name the compiler refuses: a keyword, or longer than 24 characters (system files may
    declare $ names; the other rules of name_problem are the grammar's)."""
    return bool(name) and not name.startswith("$") and (name.upper() in KEYWORDS or len(name) > MAX_NAME_LENGTH)


# --- the checks of one module ----------------------------------------------------------------------
class ModuleChecker:
    """Semantic passes over one .src with its .dat (or a .dat alone): collects
    (file, line, column, message, severity) in ``problems``."""

    def __init__(self, src: Module | None, dat: Module | None, scope: Scope, max_vel_cp_m_s: float):
        self.src, self.dat, self.scope = src, dat, scope
        self.max_vel_cp_m_s = max_vel_cp_m_s
        self.problems: list[tuple] = []
        self.declarations: dict[str, Declaration] = {}
        self.reported: set[tuple[int, int]] = set()

    def add(self, file: str, line: int, column: int, message: str, severity: str = ERROR) -> None:
        self.problems.append((file, line, column, message, severity))

    @property
    def unresolved_severity(self) -> str:
        # KUKA's own folders call option packages whose data a backup does not hold
        system = self.src is not None and is_kuka_module(self.src.path)
        return ERROR if self.scope.complete and not system else WARNING

    def run(self) -> KrlProgram | None:
        for module in (self.src, self.dat):
            if module is not None:
                self.problems.extend((module.path, p.line, p.column, p.message, p.severity) for p in module.problems)
        self._declarations()
        self._file_names()
        self._types()
        if self.src is None:
            return None
        src = self.src
        motions = tuple(self._motion(*m) for m in src.motions)
        assignments = tuple(self._assignment(*a) for a in src.assignments)
        self._waits_and_bas()
        self._names()
        calls = tuple(Call(name, src.path, line, column) for name, line, column in src.calls)
        sequence = tuple(motions[i] if what == "motion" else calls[i] for what, i in src.sequence)
        return KrlProgram(
            name=src.name, src_path=Path(src.path), dat_path=Path(self.dat.path) if self.dat else None,
            headers=tuple(src.headers), routines=tuple(r.name for r in src.routines),
            declarations=dict(self.declarations), statements=tuple(src.statements),
            motions=motions, calls=calls, assignments=assignments, sequence=sequence)

    # declarations: one scope at a time (the .dat, then each routine)
    def _declarations(self) -> None:
        scopes = []
        if self.dat is not None:
            scopes.append(self.dat.declarations)
        if self.src is not None:
            scopes.extend(r.declarations for r in self.src.routines)
        for decls in scopes:
            seen: dict[str, Declaration] = {}
            for decl in decls:
                key = decl.name.upper()
                if key in seen:
                    first = seen[key]
                    self.add(decl.file, decl.line, decl.column,
                             f"{decl.name} is already declared at {Path(first.file).name}:{first.line}:{first.column}")
                    continue
                seen[key] = decl
                self.declarations.setdefault(key, decl)
                for message in value_problems(decl):
                    # KRL compiles a partial aggregate (the rest stays unset): a warning
                    self.add(decl.file, decl.line, decl.column, message, WARNING)
                if _bad_user_name(decl.name):
                    self.add(decl.file, decl.line, decl.column, name_problem(decl.name))

    def _file_names(self) -> None:
        src, dat = self.src, self.dat
        stem = Path((src or dat).path).stem
        if src is not None and src.routines:
            main = src.routines[0]
            if main.name and main.name.upper() != stem.upper():
                # the controller selects a module by its file name: a warning, as the driver repositories' programs show
                self.add(src.path, main.line, main.column,
                         f"DEF {main.name} does not match the file name {stem}{Path(src.path).suffix}", WARNING)
            for routine in src.routines:
                if _bad_user_name(routine.name):
                    self.add(src.path, routine.line, routine.column, name_problem(routine.name))
        if dat is not None and dat.name and dat.name_at is not None:
            expected = Path(dat.path).stem
            if dat.name.upper() != expected.upper():
                self.add(dat.path, *dat.name_at, f"DEFDAT {dat.name} does not match the program name {expected}", WARNING)

    def _types(self) -> None:
        """Each type a declaration names: built in, declared here (STRUC/ENUM), GLOBAL in the tree
        or KUKA's; a keyword is never one."""
        local = set().union(*(m.type_names for m in (self.src, self.dat) if m is not None))
        for module in (self.src, self.dat):
            if module is None:
                continue
            for use in module.type_uses:
                name = use.name
                if name in KEYWORDS:
                    self.add(module.path, use.line, use.column, f"{use.text} is a keyword, not a type")
                elif not self._type_known(name, local):
                    kuka = is_kuka_module(module.path) or module.name.startswith("$")   # a system data list
                    severity = WARNING if kuka or not self.scope.complete else ERROR
                    self.add(module.path, use.line, use.column,
                             f"type {use.text} is not declared (STRUC or ENUM here, GLOBAL in the tree, or KUKA's)",
                             severity)

    def _type_known(self, name: str, local: set) -> bool:
        return (name in BUILTIN_TYPES or name in local or name in self.scope.unreadable_words
                or self.scope.globals.get(name, ("",))[0] == "type" or known_names().get(name, ("",))[0] == "type")

    # names
    def _lookup(self, name: str, routine) -> str | None:
        """Where a name is declared ('local', 'dat', 'module', 'global', 'system', 'known', or
        'unreadable': a word of a line that did not parse), None when nowhere."""
        if name in routine.local_names or name in routine.parameters:
            return "local"
        if self.dat is not None and name in self.dat.dat_names:
            return "dat"
        if any(r.name.upper() == name for r in self.src.routines):
            return "module"
        if name in self.scope.globals:
            return "global"
        if name.startswith("$"):
            return "system"
        if name in known_names():
            return "known"
        if name in self.scope.unreadable_words or any(name in m.unreadable_words for m in (self.src, self.dat) if m):
            return "unreadable"        # maybe declared on a line that did not parse: one error is enough
        return None

    def _names(self) -> None:
        src = self.src
        reported: set[str] = set()
        for routine in src.routines:
            for ref in routine.references:
                if (ref.line, ref.column) in self.reported or ref.name in reported:
                    continue
                if ref.name in KEYWORDS:        # the grammar read it as a name where no keyword fits
                    self.add(src.path, ref.line, ref.column, f"{ref.text} is a keyword, not a name")
                    continue
                if self._lookup(ref.name, routine) is not None:
                    continue
                reported.add(ref.name)
                if ref.routine:
                    message = f"subprogram or function {ref.text} is not defined here, in the tree or by KUKA's software"
                else:
                    message = f"{ref.text} is not declared (locally, in the .dat, GLOBAL in the tree, or by the system)"
                self.add(src.path, ref.line, ref.column, message, self.unresolved_severity)
            for label, line, column in routine.gotos:
                if label not in routine.labels:
                    self.add(src.path, line, column, f"GOTO {label}: no label {label}: in {routine.name}")

    # motions
    def _declaration_of(self, name: str, at_line: int) -> Declaration | None:
        routine = next((r for r in reversed(self.src.routines) if r.line <= at_line), None)
        if routine is not None:
            for decl in routine.declarations:
                if decl.name.upper() == name:
                    return decl
            if name in routine.parameters:
                return None
        if self.dat is not None:
            for decl in self.dat.declarations:
                if decl.name.upper() == name:
                    return decl
        return self.scope.declarations.get(name)

    def _resolve(self, expr: Expr, line: int) -> tuple[str, str, dict | None, str | None, str]:
        """(target text, type, values, problem, severity) of a motion target expression."""
        if expr.kind == "struct":
            values = constant_value_or_none(expr)
            if values is None:
                return "", "", None, None, ERROR
            known = set(POSITION_FIELDS["E6POS"][0]) | {"S", "T"} | set(AXIS_FIELDS)
            unknown = [f for f in values if f not in known]
            if unknown:
                return "", "", values, f"a position has no field {', '.join(unknown)}", ERROR
            return "", inline_target_type(values), values, None, ERROR
        name = root_name(expr)
        text = path_text(expr) or expr.token.text
        if expr.kind not in ("name", "index") or not name:
            return text, "", None, None, ERROR        # a function call or a geometric expression
        decl = self._declaration_of(name, line)
        routine = next((r for r in reversed(self.src.routines) if r.line <= line), None)
        if decl is None:
            if name in SYSTEM_POSITIONS:
                return text, SYSTEM_POSITIONS[name], None, None, ERROR
            known = known_names().get(name)
            if known is not None:
                return text, known[1] if known[1] in POSITION_FIELDS else "", None, None, ERROR
            if name.startswith("$") or (routine is not None and self._lookup(name, routine) is not None):
                return text, "", None, None, ERROR
            stem = Path(self.src.path).stem
            where = f"{stem}.dat" if self.dat is not None else "a .dat (none found)"
            self.reported.add((expr.token.line, expr.token.column))
            return text, "", None, (f"motion target {text} is not declared (in {where}, the .src"
                                    f"{' or GLOBAL in the tree' if self.scope.complete else ''})"), \
                self.unresolved_severity
        if decl.type_name not in POSITION_FIELDS:
            if decl.type_name in ("INT", "REAL", "BOOL", "CHAR", "SIGNAL"):
                return text, decl.type_name, None, (f"motion target {text} is {decl.type_name}, "
                                                    f"not a position (FRAME, POS, E6POS, AXIS or E6AXIS)"), ERROR
            return text, "", None, None, ERROR       # a structure of the user's: not ours to judge
        if expr.kind == "index":
            values = None
            if self.dat is not None:
                try:
                    key = (name, tuple(constant_value(e) for e in expr.args[1:]))
                    values = self.dat.elements.get(key)
                except NotConstant:
                    pass
            return text, decl.type_name, values, None, ERROR
        return text, decl.type_name, decl.value if isinstance(decl.value, dict) else None, None, ERROR

    def _motion(self, kind, target, auxiliary, approximation, keyword) -> Motion:
        path = self.src.path
        text, target_type, values, problem, severity = self._resolve(target, keyword.line)
        at = root(target).token
        if problem:
            self.add(path, at.line, at.column, problem, severity)
        elif not kind.startswith(("PTP", "SPTP")) and target_type and target_type not in CARTESIAN_TYPES:
            self.add(path, at.line, at.column,
                     f"{kind} needs a Cartesian target (FRAME, POS or E6POS), {text or 'this'} is {target_type}")
        aux_text, aux_values = None, None
        if auxiliary is not None:
            aux_text, aux_type, aux_values, aux_problem, aux_severity = self._resolve(auxiliary, keyword.line)
            aux_at = root(auxiliary).token
            if aux_problem:
                self.add(path, aux_at.line, aux_at.column, aux_problem, aux_severity)
            elif aux_type and aux_type not in CARTESIAN_TYPES:
                self.add(path, aux_at.line, aux_at.column,
                         f"the CIRC auxiliary point must be Cartesian, {aux_text} is {aux_type}")
        return Motion(kind, text, target_type, values, approximation, path,
                      keyword.line, keyword.column, aux_text, aux_values)

    # assignments, waits, BAS
    def _assignment(self, target: Expr, value: Expr, tok) -> Assignment:
        path = path_text(target)
        constant = constant_value_or_none(value)
        bounds_key = path.split("[", 1)[0] if path.startswith(("$VEL_AXIS", "$ACC_AXIS")) else path
        if bounds_key in SYSTEM_VARIABLE_BOUNDS and constant is not None:
            self._bounds(bounds_key, constant, value.token)
        if path in ("$TOOL", "$BASE") and isinstance(constant, dict):
            missing = [f for f in CARTESIAN_FIELDS if f not in constant]
            extra = [f for f in constant if f not in CARTESIAN_FIELDS]
            if missing or extra:
                self.add(self.src.path, value.token.line, value.token.column,
                         f"{path} is a FRAME {{X, Y, Z, A, B, C}}"
                         + (f": lacks {', '.join(missing)}" if missing else "")
                         + (f": has no field {', '.join(extra)}" if extra else ""))
        if path.startswith(("$OUT[", "$IN[")) and target.kind == "index" and len(target.args) == 2:
            index = constant_value_or_none(target.args[1])
            if isinstance(index, int) and not isinstance(index, bool) and not 1 <= index <= MAX_IO_INDEX:
                at = target.args[1].token
                self.add(self.src.path, at.line, at.column, f"I/O index {index} is outside 1..{MAX_IO_INDEX}")
        return Assignment(path, constant, self.src.path, tok.line, tok.column)

    def _bounds(self, key: str, value, token) -> None:
        low, high, low_allowed, unit = SYSTEM_VARIABLE_BOUNDS[key]
        if key == "$VEL.CP":
            high = self.max_vel_cp_m_s
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            self.add(self.src.path, token.line, token.column, f"{key} takes a number ({unit})")
            return
        if value < low or (value == low and not low_allowed) or value > high:
            interval = f"{'[' if low_allowed else '('}{low:g}, {high:g}]"
            self.add(self.src.path, token.line, token.column, f"{key} = {value:g} {unit} is outside {interval} {unit}")

    def _waits_and_bas(self) -> None:
        path = self.src.path
        for expr in self.src.waits:
            seconds = constant_value_or_none(expr)
            if isinstance(seconds, (int, float)) and not isinstance(seconds, bool) and seconds < 0:
                self.add(path, expr.token.line, expr.token.column, f"WAIT SEC {seconds:g}: a wait cannot be negative")
        for args, tok in self.src.bas_calls:
            values = [constant_value_or_none(a) for a in args]
            if len(values) == 2 and values[0] in ("#VEL_PTP", "#ACC_PTP") \
                    and isinstance(values[1], (int, float)) and not 0 < values[1] <= 100:
                self.add(path, args[1].token.line, args[1].token.column,
                         f"BAS({values[0]}, {values[1]:g}): a PTP percentage is in (0, 100]")
            if len(values) == 2 and values[0] in ("#TOOL", "#BASE") and values[1] is not None \
                    and not (isinstance(values[1], int) and not isinstance(values[1], bool) and values[1] >= 0):
                self.add(path, args[1].token.line, args[1].token.column,
                         f"BAS({values[0]}, n) takes a tool or base number (INT >= 0)")


# --- reports ---------------------------------------------------------------------------------------
def _format(problems: Iterable[tuple]) -> list[str]:
    by_file: dict[str, list] = {}
    for problem in problems:
        by_file.setdefault(problem[0], []).append(problem)
    lines = []
    for file, found in by_file.items():
        found.sort(key=lambda p: (p[1], p[2]))
        lines.extend(f"{file}:{line}:{column}: {message}" if line else f"{file}: {message}"
                     for _, line, column, message, *_ in found[:MAX_PROBLEMS_PER_FILE])
        if len(found) > MAX_PROBLEMS_PER_FILE:
            lines.append(f"{file}: {len(found) - MAX_PROBLEMS_PER_FILE} more not shown")
    return lines


@dataclass
class KrlReport:
    """The result of check_file: ``errors`` and ``warnings`` ("FILE:LINE:COL: message"; "FILE:
    message" for a whole file), the parsed main program, and the modules it calls that were found
    beside it (checked too), by upper-cased name. ``problems`` holds them all as tuples."""

    src_path: Path
    errors: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    problems: list = field(default_factory=list)
    program: KrlProgram | None = None
    modules: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.errors

    def motions(self) -> list[Motion]:
        """Motions in text order, each call of a checked module replaced by that module's motions."""
        ordered: list[Motion] = []

        def expand(program: KrlProgram, active: tuple[str, ...]) -> None:
            for item in program.sequence:
                if isinstance(item, Motion):
                    ordered.append(item)
                    continue
                module = self.modules.get(item.name.upper())
                if module is not None and item.name.upper() not in active:
                    expand(module, active + (item.name.upper(),))

        if self.program is not None:
            expand(self.program, (self.program.name.upper(),))
        return ordered

    def lines(self) -> list[str]:
        """One OK summary line, or the errors one a line."""
        if not self.ok:
            return list(self.errors)
        motions = self.motions()
        kinds = {"PTP": 0, "LIN": 0, "CIRC": 0, "SPL": 0}
        for motion in motions:          # SPTP counts as PTP, SLIN as LIN, SCIRC as CIRC
            kind = motion.kind.split("_")[0]
            kinds[kind[1:] if kind in ("SPTP", "SLIN", "SCIRC") else kind] += 1
        points = sum(len(p.points) for p in [self.program, *self.modules.values()] if p is not None)
        modules = f", {len(self.modules)} module{'s' if len(self.modules) != 1 else ''} called" if self.modules else ""
        splines = f", {kinds['SPL']} SPL" if kinds["SPL"] else ""
        return [f"OK {self.src_path.name}: {len(motions)} moves ({kinds['PTP']} PTP, {kinds['LIN']} LIN, "
                f"{kinds['CIRC']} CIRC{splines}), {points} points{modules}"]


def check_file(src_path, *, follow_calls: bool = True, max_vel_cp_m_s: float = MAX_VEL_CP_M_S) -> KrlReport:
    """Check ``src_path`` (a .src or .sub) with the .dat beside it, and, with ``follow_calls``,
    every module it calls that lies beside it. Names not found there are warnings (the rest of
    the tree is unknown). Never raises for a bad or missing file: those are errors."""
    src_path = Path(src_path)
    report = KrlReport(src_path)
    problems: list[tuple] = []
    if src_path.suffix.lower() not in SOURCE_SUFFIXES:
        problems.append((str(src_path), 0, 0, "expected a KRL .src file", ERROR))
    elif not src_path.is_file():
        reason = "it is a folder" if src_path.is_dir() else "no such file"
        problems.append((str(src_path), 0, 0, f"cannot read: {reason}", ERROR))
    else:
        scope = Scope()
        pending = [src_path]
        loaded: dict[str, tuple[Module, Module | None]] = {}
        while pending:                      # the file and the modules it calls, found beside it
            path = pending.pop(0)
            key = path.stem.upper()
            if key in loaded:
                continue
            src = read_module(path)
            dat_path = _find_beside(path.parent, f"{path.stem}.dat")
            dat = read_module(dat_path) if dat_path is not None else None
            loaded[key] = (src, dat)
            scope.add_module(src)
            if dat is not None:
                scope.add_module(dat)
            if follow_calls:
                for name in sorted({name.upper() for name, _, _ in src.calls} - set(loaded) - {key}
                                   - set(SYSTEM_SUBPROGRAMS)):
                    beside = _find_beside(path.parent, f"{name}.src")
                    if beside is not None:
                        pending.append(beside)
        for key, (src, dat) in loaded.items():
            checker = ModuleChecker(src, dat, scope, max_vel_cp_m_s)
            program = checker.run()
            problems.extend(checker.problems)
            if dat is None:
                problems.append((src.path, 0, 0, f"{Path(src.path).stem}.dat not found beside it", WARNING))
            if key == src_path.stem.upper():
                report.program = program
            elif program is not None:
                report.modules[key] = program
    report.problems = problems
    report.errors = _format(p for p in problems if p[4] == ERROR)
    report.warnings = _format(p for p in problems if p[4] == WARNING)
    return report


@dataclass
class FileResult:
    """One file's verdict in a tree check."""

    path: str
    problems: list = field(default_factory=list)     # (line, column, message, severity)

    @property
    def ok(self) -> bool:
        return not any(p[3] == ERROR for p in self.problems)

    def as_json(self) -> dict:
        return {"path": self.path, "ok": self.ok,
                "problems": [{"line": line, "col": column, "message": message, "severity": severity}
                             for line, column, message, severity in self.problems]}


@dataclass
class TreeReport:
    """The verdict of check_path: one FileResult per module file, and whether the tree was
    complete (names resolved as errors) or not."""

    files: list = field(default_factory=list)
    complete: bool = False
    summary: list = field(default_factory=list)      # a single program's "OK NAME.src: ..." line

    @property
    def ok(self) -> bool:
        return all(f.ok for f in self.files)

    @property
    def accepted(self) -> int:
        return sum(f.ok for f in self.files)

    def as_json(self) -> dict:
        return {"files": [f.as_json() for f in self.files], "accepted": self.accepted,
                "total": len(self.files), "complete_tree": self.complete}

    def lines(self) -> list[str]:
        """Human-readable: each problem "FILE:LINE:COL: severity: message" (errors first, at most
        MAX_PROBLEMS_PER_FILE a file), then a summary."""
        out = []
        for result in self.files:
            ordered = sorted(result.problems, key=lambda p: (p[3] != ERROR, p[0], p[1]))
            for line, column, message, severity in ordered[:MAX_PROBLEMS_PER_FILE]:
                where = f"{result.path}:{line}:{column}" if line else result.path
                out.append(f"{where}: {severity}: {message}")
            if len(ordered) > MAX_PROBLEMS_PER_FILE:
                out.append(f"{result.path}: {len(ordered) - MAX_PROBLEMS_PER_FILE} more not shown")
        if self.summary and self.ok:
            return out + list(self.summary)
        out.append(f"{self.accepted} of {len(self.files)} files valid"
                   + ("" if self.complete else " (names outside the given files are warnings)"))
        return out


def _results(problems: list[tuple], paths: list[str]) -> list[FileResult]:
    results = {path: FileResult(path) for path in paths}
    for file, line, column, message, severity in problems:
        results.setdefault(file, FileResult(file)).problems.append((line, column, message, severity))
    for result in results.values():
        result.problems.sort(key=lambda p: (p[0], p[1]))
    return list(results.values())


def module_files(folder: Path) -> list[Path]:
    """Every .src/.sub/.dat under ``folder``, sorted."""
    found = []
    for directory, _, names in os.walk(folder):
        found.extend(Path(directory) / n for n in names if n.lower().endswith(MODULE_SUFFIXES))
    return sorted(found)


def check_tree(folder, *, max_vel_cp_m_s: float = MAX_VEL_CP_M_S) -> TreeReport:
    """Check every module under ``folder``; names resolve across the whole tree, and the tree
    counts as complete when it holds a ``$config.dat``. Raises RemanuError when the folder holds
    no module at all (a wrong PATH, not an invalid program)."""
    folder = Path(folder)
    paths = module_files(folder)
    if not paths:
        raise RemanuError(f"{folder}: no KRL module (.src, .sub, .dat) under it")
    modules = {p: read_module(p) for p in paths}
    scope = Scope(complete=any(p.name.lower() == "$config.dat" for p in paths))
    for module in modules.values():
        scope.add_module(module)
    problems: list[tuple] = []
    dats = {(p.parent, p.stem.lower()): m for p, m in modules.items() if p.suffix.lower() == ".dat"}
    paired = set()
    for path, module in modules.items():
        if path.suffix.lower() == ".dat":
            continue
        dat = dats.get((path.parent, path.stem.lower()))
        if dat is not None:
            paired.add(dat.path)
        checker = ModuleChecker(module, dat, scope, max_vel_cp_m_s)
        checker.run()
        problems.extend(checker.problems)
    for module in dats.values():
        if module.path not in paired:
            checker = ModuleChecker(None, module, scope, max_vel_cp_m_s)
            checker.run()
            problems.extend(checker.problems)
    return TreeReport(_results(problems, [str(p) for p in paths]), scope.complete)


def check_path(path, *, max_vel_cp_m_s: float = MAX_VEL_CP_M_S) -> TreeReport:
    """A folder: check_tree. A file: check_file (a .dat alone is checked as a data list).
    Raises RemanuError for a PATH that is no KRL at all (missing, another kind of file, a folder
    without modules); a KRL file that cannot be read or parsed is a problem in the report."""
    path = Path(path)
    if not path.exists():
        raise RemanuError(f"{path}: no such file or folder")
    if not path.is_dir() and path.suffix.lower() not in MODULE_SUFFIXES:
        raise RemanuError(f"{path}: expected a KRL .src, .sub or .dat file or a folder")
    if path.is_dir():
        return check_tree(path, max_vel_cp_m_s=max_vel_cp_m_s)
    if path.suffix.lower() == ".dat" and path.is_file():
        dat = read_module(path)
        checker = ModuleChecker(None, dat, Scope(), max_vel_cp_m_s)
        checker.run()
        return TreeReport(_results(checker.problems, [str(path)]))
    report = check_file(path, max_vel_cp_m_s=max_vel_cp_m_s)
    files = [str(path)]
    dat = _find_beside(path.parent, f"{path.stem}.dat") if path.is_file() else None
    if dat is not None:
        files.append(str(dat))
    return TreeReport(_results(report.problems, files), summary=report.lines() if report.ok else [])
