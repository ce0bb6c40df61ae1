"""KRL language facts and the program model shared by the post (krl.py) and the checker.

Facts: keywords, types, position fields, name rules and the sane bounds of a few system variables.
Model: expression nodes (:class:`Expr`) with constant folding, and the parsed program's
declarations, statements, motions, calls and assignments, in text order. Units as KRL has them:
mm, degrees, $VEL.CP in m/s, WAIT SEC in s.
"""
from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from ... import RESOURCES
from ..frames import Frame

# --- language facts (also used by the writer, krl.py) ---------------------------------------------
MAX_NAME_LENGTH = 24
MAX_VEL_CP_M_S = 3.0          # a sane ceiling for $VEL.CP; $VEL_MA.CP of arc robots is 2..3 m/s
REAL_MAX = 3.4028235e38       # KRL REAL is a 32-bit float
INT_MAX = 2**31 - 1
MAX_IO_INDEX = 4096           # $IN[1..4096], $OUT[1..4096] on KR C4
MAX_TIMER_INDEX = 32          # $TIMER[1..32]: what KR C2 and C4 both have (C4 may have more)

# The grammar is the one list of KRL's words; those with a meaning in one statement only (TRIGGER,
# INTERRUPT, WAIT, BRAKE, parameters...) are read in context and stay usable as names in KRL, though
# the post avoids them too.
GRAMMAR_FILE = Path(__file__).with_name("krl.lark")
CONTEXT_WORDS = frozenset("DELAY DISTANCE DISABLE ENABLE IN OFF ON OUT PATH PRIO SEC START PART F "
                          "MINIMUM MAXIMUM ONSTART".split())
KEYWORDS = frozenset(re.findall(r'^[A-Z_]+: "([A-Z_]+)"i$', GRAMMAR_FILE.read_text(encoding="utf-8"),
                                re.M)) - CONTEXT_WORDS
BUILTIN_TYPES = frozenset("INT REAL BOOL CHAR FRAME POS E6POS AXIS E6AXIS".split())

CARTESIAN_FIELDS = ("X", "Y", "Z", "A", "B", "C")
EXTERNAL_FIELDS = tuple(f"E{i}" for i in range(1, 7))
AXIS_FIELDS = tuple(f"A{i}" for i in range(1, 7))
# type -> (fields a declared value must have, fields it may have; S and T go together)
POSITION_FIELDS = {
    "FRAME": (CARTESIAN_FIELDS, ()),
    "POS": (CARTESIAN_FIELDS, ("S", "T")),
    "E6POS": (CARTESIAN_FIELDS + EXTERNAL_FIELDS, ("S", "T")),
    "AXIS": (AXIS_FIELDS, ()),
    "E6AXIS": (AXIS_FIELDS + EXTERNAL_FIELDS, ()),
}
CARTESIAN_TYPES = frozenset({"FRAME", "POS", "E6POS"})
_INT_FIELDS = frozenset({"S", "T"})

# Names a program may use without declaring them: the controller's $config.dat homes, KUKA's
# system functions and the subprograms of its standard modules and option packages, each with
# where it comes from, in resources/krl_known_names.csv.
KNOWN_NAMES_FILE = RESOURCES / "krl_known_names.csv"


@lru_cache(maxsize=1)
def known_names() -> dict[str, tuple[str, str, str]]:
    """NAME -> (kind, type, source) of the names KUKA's software provides (the data file)."""
    table: dict[str, tuple[str, str, str]] = {}
    with open(KNOWN_NAMES_FILE, newline="", encoding="utf-8") as handle:
        for row in csv.DictReader(line for line in handle if not line.startswith("#")):
            table[row["name"].upper()] = (row["kind"], row["type"], row["source"])
    return table


KNOWN_GLOBAL_POSITIONS = {name: type_name for name, (kind, type_name, _) in known_names().items()
                          if kind == "variable" and type_name in POSITION_FIELDS}
SYSTEM_SUBPROGRAMS = frozenset(name for name, (kind, _, _) in known_names().items()
                               if kind in ("subprogram", "function"))
# system variables of a position type (a motion target may be one)
SYSTEM_POSITIONS = {"$POS_ACT": "E6POS", "$POS_RET": "E6POS", "$POS_INT": "E6POS",
                    "$POS_BACK": "E6POS", "$POS_FOR": "E6POS", "$AXIS_ACT": "E6AXIS",
                    "$AXIS_RET": "E6AXIS", "$AXIS_INT": "E6AXIS", "$AXIS_BACK": "E6AXIS",
                    "$AXIS_FOR": "E6AXIS", "$NULLFRAME": "FRAME"}

# (system variable, lowest, highest, whether the lowest is allowed, unit) for constant assignments
SYSTEM_VARIABLE_BOUNDS = {
    "$VEL.CP": (0.0, None, False, "m/s"),          # the ceiling is the checker's max_vel_cp_m_s
    "$VEL.ORI1": (0.0, 1000.0, False, "deg/s"),
    "$VEL.ORI2": (0.0, 1000.0, False, "deg/s"),
    "$VEL_AXIS": (0.0, 100.0, False, "%"),
    "$ACC_AXIS": (0.0, 100.0, False, "%"),
    "$APO.CDIS": (0.0, 1000.0, True, "mm"),
    "$APO.CORI": (0.0, 360.0, True, "deg"),
    "$APO.CPTP": (0.0, 100.0, True, "%"),
    "$APO.CVEL": (0.0, 100.0, True, "%"),
}


def name_problem(name: str) -> str | None:
    """Why ``name`` cannot be a user name in KRL (None when it can): at most 24 characters of
    letters, digits, ``_`` and (not first) ``$``, not starting with a digit or ``$``, not a keyword."""
    if not name:
        return "a name cannot be empty"
    if name.startswith("$"):
        return f"name '{name}' starts with '$', which is reserved for system variables"
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_$]*", name):
        return f"name '{name}' has characters other than letters, digits and '_' or starts with a digit"
    if len(name) > MAX_NAME_LENGTH:
        return f"name '{name}' has {len(name)} characters; KRL allows at most {MAX_NAME_LENGTH}"
    if name.upper() in KEYWORDS | CONTEXT_WORDS | BUILTIN_TYPES:
        return f"name '{name}' is a KRL keyword"
    return None


# --- expressions ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Token:
    """Where an expression node starts and what it reads: ``kind`` the grammar's terminal (NAME,
    NUMBER, ...), ``text`` as written, line and column from 1."""

    kind: str
    text: str
    line: int
    column: int


@dataclass(frozen=True)
class Expr:
    """An expression node. ``kind``: number, bool, string, bits, enum, name, call, index, member,
    unary, binary, struct, or empty (an omitted argument or index: ``F(A, , 3)``, ``A[]``).
    ``value``: the literal, the name, the operator or the structure's type name; ``args``:
    sub-expressions (a structure's are (field, Expr) pairs)."""

    kind: str
    token: Token
    value: object = None
    args: tuple = ()


class NotConstant(Exception):
    def __init__(self, token: Token):
        self.token = token


def constant_value(expr: Expr):
    """Python value of a constant expression: int/float/bool/str, '#NAME' for enums, a dict of
    upper-cased field names for structures. Raises NotConstant otherwise."""
    if expr.kind in ("number", "bool", "string", "bits"):
        return expr.value
    if expr.kind == "enum":
        return "#" + str(expr.value)
    if expr.kind == "struct":
        return {name: constant_value(sub) for name, sub in expr.args}
    if expr.kind == "unary":
        operand = constant_value(expr.args[0])
        if expr.value in ("+", "-") and isinstance(operand, (int, float)) and not isinstance(operand, bool):
            return -operand if expr.value == "-" else operand
        if expr.value == "NOT" and isinstance(operand, bool):
            return not operand
    if expr.kind == "binary" and expr.value in ("+", "-", "*", "/"):
        left, right = (constant_value(e) for e in expr.args)
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (left, right))
        if numbers and not (expr.value == "/" and right == 0):
            return {"+": left + right, "-": left - right, "*": left * right,
                    "/": left / right if isinstance(left, float) or isinstance(right, float)
                    else int(left / right)}[expr.value]
    raise NotConstant(expr.token)


def path_text(expr: Expr) -> str:
    """Upper-cased text of a variable reference: '$VEL.CP', '$OUT[1]', 'XP[I]' ('' when not one)."""
    if expr.kind == "name":
        return str(expr.value).upper()
    if expr.kind == "member":
        return f"{path_text(expr.args[0])}.{str(expr.value).upper()}"
    if expr.kind == "index":
        parts = []
        for sub in expr.args[1:]:
            try:
                parts.append(str(constant_value(sub)))
            except NotConstant:
                parts.append("?")
        return f"{path_text(expr.args[0])}[{','.join(parts)}]"
    return ""


def root(expr: Expr) -> Expr:
    """The variable a reference starts from: XP in XP[3].X."""
    while expr.kind in ("member", "index"):
        expr = expr.args[0]
    return expr


def root_name(expr: Expr) -> str:
    start = root(expr)
    return str(start.value).upper() if start.kind == "name" else ""


# --- parsed model ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Declaration:
    """One declared name. ``type_name`` upper-cased; ``dims`` array sizes (() for a scalar);
    ``value`` the initial value (None when declared without one; a dict for structures)."""

    name: str
    type_name: str
    dims: tuple[int, ...]
    value: object
    is_global: bool
    is_const: bool
    file: str
    line: int
    column: int


@dataclass(frozen=True)
class Statement:
    """One statement line in canonical form (tokens re-joined, comments dropped)."""

    kind: str
    text: str
    line: int
    column: int


@dataclass(frozen=True)
class Call:
    """A subprogram call statement (also the DO part of TRIGGER and INTERRUPT)."""

    name: str
    file: str
    line: int
    column: int


@dataclass(frozen=True)
class Assignment:
    """``target = value``: ``target`` upper-cased ('$VEL.CP', '$OUT[1]'), ``value`` the constant
    (None when the expression is not constant)."""

    target: str
    value: object
    file: str
    line: int
    column: int


@dataclass(frozen=True)
class Motion:
    """A PTP/LIN/CIRC motion and its resolved target.

    ``values``: the target's components ({'X','Y','Z','A','B','C','S','T','E1'..} in mm and
    degrees, or {'A1'..}) when known; ``target_type`` FRAME/POS/E6POS/AXIS/E6AXIS or '' when
    unknown; ``approximation`` e.g. ('C_DIS',); CIRC also has an auxiliary point.
    """

    kind: str
    target: str
    target_type: str
    values: dict | None
    approximation: tuple[str, ...]
    file: str
    line: int
    column: int
    auxiliary: str | None = None
    auxiliary_values: dict | None = None

    @property
    def frame(self) -> Frame | None:
        """The Cartesian target as a Frame (its base frame to the TCP), None for axis targets."""
        if self.values is None or not all(k in self.values for k in CARTESIAN_FIELDS):
            return None
        return Frame.from_kuka(*(float(self.values[k]) for k in CARTESIAN_FIELDS))

    @property
    def status(self) -> int | None:
        return None if self.values is None else self.values.get("S")

    @property
    def turn(self) -> int | None:
        return None if self.values is None else self.values.get("T")

    @property
    def axes_deg(self) -> tuple[float, ...] | None:
        if self.values is None or not all(k in self.values for k in AXIS_FIELDS):
            return None
        return tuple(float(self.values[k]) for k in AXIS_FIELDS)


@dataclass(frozen=True)
class KrlProgram:
    """A parsed .src with its .dat: what the controller would run, in text order."""

    name: str
    src_path: Path | None
    dat_path: Path | None
    headers: tuple[str, ...]
    routines: tuple[str, ...]
    declarations: dict
    statements: tuple[Statement, ...]
    motions: tuple[Motion, ...]
    calls: tuple[Call, ...]
    assignments: tuple[Assignment, ...]
    sequence: tuple            # Motion and Call objects in text order

    @property
    def points(self) -> tuple[Declaration, ...]:
        """Declarations of a position type that carry a value."""
        return tuple(d for d in self.declarations.values()
                     if d.type_name in POSITION_FIELDS and d.value is not None)



# --- checks on the parsed program ------------------------------------------------------------------
def value_problems(decl: Declaration) -> list[str]:
    """Problems of a declaration's initial value against its type."""
    value, kind = decl.value, decl.type_name
    if value is None or decl.dims:
        return []
    if kind in POSITION_FIELDS:
        if not isinstance(value, dict):
            return [f"{decl.name}: a {kind} value is a structure {{...}}"]
        required, optional = POSITION_FIELDS[kind]
        problems = []
        missing = [f for f in required if f not in value]
        if missing:
            problems.append(f"{decl.name}: {kind} value lacks {', '.join(missing)}")
        unknown = [f for f in value if f not in required and f not in optional]
        if unknown:
            problems.append(f"{decl.name}: {kind} has no field {', '.join(unknown)}")
        if optional and sum(f in value for f in optional) == 1:
            problems.append(f"{decl.name}: {kind} gives S or T alone; give both or neither")
        for name, component in value.items():
            if name in _INT_FIELDS:
                if not isinstance(component, int) or isinstance(component, bool) or component < 0:
                    problems.append(f"{decl.name}: {name} must be a non-negative INT or bit literal")
            elif not isinstance(component, (int, float)) or isinstance(component, bool):
                problems.append(f"{decl.name}: {name} must be a number")
        return problems
    expected = {"INT": int, "REAL": (int, float), "BOOL": bool, "CHAR": str}.get(kind)
    if expected is None:
        return []
    ok = isinstance(value, expected) and (kind == "BOOL" or not isinstance(value, bool))
    return [] if ok else [f"{decl.name}: {value!r} is not a {kind} value"]


def inline_target_type(values: dict) -> str:
    if any(k in values for k in AXIS_FIELDS):
        return "E6AXIS" if any(k in values for k in EXTERNAL_FIELDS) else "AXIS"
    return "E6POS" if any(k in values for k in EXTERNAL_FIELDS) else "POS"



def constant_value_or_none(expr: Expr):
    try:
        return constant_value(expr)
    except NotConstant:
        return None


