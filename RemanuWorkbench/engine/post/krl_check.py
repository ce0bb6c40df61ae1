"""Validate KUKA KRL programs: a tokenizer and a recursive-descent parser, then checks on the model.

In: a ``NAME.src`` path with its ``NAME.dat`` beside it. Out: a :class:`KrlReport` with the errors
(``"FILE:LINE:COL: message"``, lines and columns from 1) and the parsed program: declarations,
statements and motions in text order with their target values, so a test can compare the points
in a written program with the planned poses.

The grammar covers the KRL that :mod:`.krl` writes and the constructs usually found around it:
``&`` header lines, DEF/END and DEFFCT/ENDFCT, DEFDAT/ENDDAT (PUBLIC), DECL (built-in and user
types, arrays, GLOBAL, CONST), EXT/EXTFCT, SIGNAL, ENUM, STRUC, structure literals, assignments
(system variables included), subprogram calls, PTP/LIN/CIRC (+ _REL) with C_PTP/C_DIS/C_ORI/C_VEL,
WAIT FOR/SEC, IF/ELSE/ENDIF, FOR/TO/STEP/ENDFOR, LOOP, WHILE, REPEAT/UNTIL, SWITCH/CASE, TRIGGER,
INTERRUPT, HALT/RETURN/EXIT/CONTINUE/BRAKE, GOTO and labels, ;FOLD/;ENDFOLD comments, and
expressions with KUKA's operator priorities (NOT, B_NOT > * / > + - > AND > EXOR > OR > comparisons).

Checks beyond syntax: motion targets declared (in the .dat or the .src) and of a position type
(LIN/CIRC need a Cartesian one); names at most 24 characters, legal, not keywords; DEF name =
file name = DEFDAT name; declarations before the first statement, no initial values in a .src;
FRAME/POS/E6POS/AXIS/E6AXIS values complete; numbers finite and in range; $VEL.CP and a few other
system variables within sane bounds; ;FOLD/;ENDFOLD balanced; called subprograms defined here,
known to the controller, or present beside the file (a split program's modules), and those
modules checked too. Units as KRL has them: mm, degrees, $VEL.CP in m/s, WAIT SEC in s.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..frames import Frame

# --- language facts (also used by the writer, krl.py) ---------------------------------------------
MAX_NAME_LENGTH = 24
MAX_VEL_CP_M_S = 3.0          # a sane ceiling for $VEL.CP; $VEL_MA.CP of arc robots is 2..3 m/s
REAL_MAX = 3.4028235e38       # KRL REAL is a 32-bit float
INT_MAX = 2**31 - 1
MAX_ERRORS_PER_FILE = 50
MAX_IO_INDEX = 4096           # $IN[1..4096], $OUT[1..4096] on KR C4
MAX_TIMER_INDEX = 32          # $TIMER[1..32]: what KR C2 and C4 both have (C4 may have more)

KEYWORDS = frozenset("""
    AND B_AND B_EXOR B_NOT B_OR BRAKE C_DIS C_ORI C_PTP C_SPL C_VEL CA CASE CIRC CIRC_REL CONST
    CONTINUE DECL DEF DEFAULT DEFDAT DEFFCT DO ELSE END ENDDAT ENDFCT ENDFOR ENDIF ENDLOOP ENDSPLINE
    ENDSWITCH ENDWHILE ENUM EXIT EXOR EXT EXTFCT FALSE FOR GLOBAL GOTO HALT IF INTERRUPT LIN
    LIN_REL LOOP NOT OR PTP PTP_REL PUBLIC REPEAT RESUME RETURN SCIRC SIGNAL SLIN SPLINE SPTP STEP
    STRUC SWITCH THEN TO TRIGGER TRUE UNTIL WAIT WHEN WHILE
""".split())
# Words with a meaning in one statement only (TRIGGER, INTERRUPT, WAIT, DEF parameters): the parser
# reads them in context; a user name must still avoid them.
CONTEXT_WORDS = frozenset("DELAY DISTANCE DISABLE ENABLE IN OFF ON OUT PATH PRIO SEC".split())
BUILTIN_TYPES = frozenset("INT REAL BOOL CHAR FRAME POS E6POS AXIS E6AXIS".split())

_CARTESIAN = ("X", "Y", "Z", "A", "B", "C")
_EXTERNAL = tuple(f"E{i}" for i in range(1, 7))
_AXES = tuple(f"A{i}" for i in range(1, 7))
# type -> (fields a declared value must have, fields it may have; S and T go together)
POSITION_FIELDS = {
    "FRAME": (_CARTESIAN, ()),
    "POS": (_CARTESIAN, ("S", "T")),
    "E6POS": (_CARTESIAN + _EXTERNAL, ("S", "T")),
    "AXIS": (_AXES, ()),
    "E6AXIS": (_AXES + _EXTERNAL, ()),
}
CARTESIAN_TYPES = frozenset({"FRAME", "POS", "E6POS"})
_INT_FIELDS = frozenset({"S", "T"})

# Names a program may use without declaring them: the controller's $config.dat homes, positions
# kept by the system, and the subprograms of KUKA's BAS package and KUKA.ArcTech.
KNOWN_GLOBAL_POSITIONS = {"XHOME": "E6AXIS", "HOME": "AXIS",
                          **{f"XHOME{i}": "E6AXIS" for i in range(1, 6)},
                          **{f"HOME{i}": "AXIS" for i in range(1, 6)}}
SYSTEM_POSITIONS = {"$POS_ACT": "E6POS", "$POS_RET": "E6POS", "$POS_INT": "E6POS",
                    "$POS_BACK": "E6POS", "$POS_FOR": "E6POS", "$AXIS_ACT": "E6AXIS",
                    "$AXIS_RET": "E6AXIS", "$AXIS_INT": "E6AXIS", "$AXIS_BACK": "E6AXIS",
                    "$AXIS_FOR": "E6AXIS", "$NULLFRAME": "FRAME"}
SYSTEM_SUBPROGRAMS = frozenset({"BAS", "IR_STOPM", "SET_CD_PARAMS", "USER_INI", "ARCMAINNG",
                                "ARCGETDELAY", "ARCGETPATH", "P00", "PLC_MANAGER"})

_MOTIONS = frozenset({"PTP", "LIN", "CIRC", "PTP_REL", "LIN_REL", "CIRC_REL"})
_APPROXIMATIONS = ("C_PTP", "C_DIS", "C_ORI", "C_VEL")
_BLOCK_ENDS = frozenset({"END", "ENDFCT", "ENDIF", "ELSE", "ENDFOR", "ENDLOOP", "ENDWHILE",
                         "UNTIL", "ENDSWITCH", "CASE", "DEFAULT", "ENDDAT"})
_BLOCK_OPENER = {"ENDIF": "IF", "ELSE": "IF", "ENDFOR": "FOR", "ENDLOOP": "LOOP",
                 "ENDWHILE": "WHILE", "UNTIL": "REPEAT", "ENDSWITCH": "SWITCH", "CASE": "SWITCH",
                 "DEFAULT": "SWITCH", "END": "DEF", "ENDFCT": "DEFFCT", "ENDDAT": "DEFDAT"}
_DECLARATION_WORDS = frozenset({"DECL", "EXT", "EXTFCT", "SIGNAL", "STRUC", "ENUM", "CONST"})

# (system variable, lowest, highest, whether the lowest is allowed, unit) for constant assignments
_SYSTEM_VARIABLE_BOUNDS = {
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
    letters, digits and ``_``, not starting with a digit or ``$``, not a keyword."""
    if not name:
        return "a name cannot be empty"
    if name.startswith("$"):
        return f"name '{name}' starts with '$', which is reserved for system variables"
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        return f"name '{name}' has characters other than letters, digits and '_' or starts with a digit"
    if len(name) > MAX_NAME_LENGTH:
        return f"name '{name}' has {len(name)} characters; KRL allows at most {MAX_NAME_LENGTH}"
    if name.upper() in KEYWORDS | CONTEXT_WORDS | BUILTIN_TYPES:
        return f"name '{name}' is a KRL keyword"
    return None


# --- tokens ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Token:
    """One lexical token; ``kind`` is name, number, string, bits, enum, op, header, nl or eof."""

    kind: str
    text: str
    line: int
    column: int
    value: object = None
    word: str = ""        # upper-cased text of a name token, '' for any other kind (KRL ignores case)

    def describe(self) -> str:
        if self.kind == "nl":
            return "end of line"
        if self.kind == "eof":
            return "end of file"
        return f"'{self.text}'"


@dataclass(frozen=True)
class Comment:
    """A ``;`` comment: ``text`` is what follows the semicolon."""

    text: str
    line: int
    column: int


_TOKEN_RE = re.compile(r"""
     (?P<ws>[ \t]+)
    |(?P<comment>;.*)
    |(?P<number>(?:\d+(?:\.\d+)?|\.\d+)(?:[eE][+-]?\d+)?)(?P<numtail>[A-Za-z0-9_$.]*)
    |(?P<name>[A-Za-z_$][A-Za-z0-9_$]*)
    |(?P<enum>\#[A-Za-z_$][A-Za-z0-9_$]*)
    |(?P<string>"[^"]*")
    |(?P<bits>'[^']*')
    |(?P<op>==|<>|<=|>=|[=<>+\-*/()\[\]{},:.])
""", re.X | re.A)
_LINE_BREAK = re.compile(r"\r\n|\r|\n")


def tokenize(text: str) -> tuple[list[Token], list[Comment], list[tuple[int, int, str]]]:
    """Tokens (with one ``nl`` after each line that has any, and a final ``eof``), the comments,
    and the lexical problems as (line, column, message)."""
    tokens: list[Token] = []
    comments: list[Comment] = []
    problems: list[tuple[int, int, str]] = []
    lines = _LINE_BREAK.split(text)
    for number, line in enumerate(lines, start=1):
        count_before = len(tokens)
        stripped = line.lstrip(" \t")
        if stripped.startswith("&"):
            tokens.append(Token("header", stripped.rstrip(), number, len(line) - len(stripped) + 1))
        else:
            _tokenize_line(line, number, tokens, comments, problems)
        if len(tokens) > count_before:
            tokens.append(Token("nl", "", number, len(line) + 1))
    last = lines[-1] if lines else ""
    tokens.append(Token("eof", "", max(len(lines), 1), len(last) + 1))
    return tokens, comments, problems


def _tokenize_line(line, number, tokens, comments, problems) -> None:
    pos = 0
    while pos < len(line):
        m = _TOKEN_RE.match(line, pos)
        column = pos + 1
        if m is None:
            ch = line[pos]
            if ch in "\"'":
                # the rest of the line is taken as the literal, so the parser still sees a value
                what = "string" if ch == '"' else "bit literal"
                problems.append((number, column, f"unterminated {what}"))
                kind, value = ("string", line[pos + 1:]) if ch == '"' else ("bits", 0)
                tokens.append(Token(kind, line[pos:], number, column, value))
                return
            problems.append((number, column, f"unexpected character {ch!r}"))
            pos += 1
            continue
        pos = m.end()
        group = m.lastgroup            # "numtail" closes last in a number match
        text = m.group(group) if group != "numtail" else m.group("number")
        if group == "ws":
            continue
        if group == "comment":
            comments.append(Comment(text[1:], number, column))
            return
        if group == "numtail":
            tokens.append(_number_token(text, m.group("numtail"), number, column, problems))
        elif group == "name":
            tokens.append(Token("name", text, number, column, None, text.upper()))
        elif group == "enum":
            tokens.append(Token("enum", text, number, column, text[1:].upper()))
        elif group == "string":
            tokens.append(Token("string", text, number, column, text[1:-1]))
        elif group == "bits":
            tokens.append(_bits_token(text, number, column, problems))
        else:
            tokens.append(Token("op", text, number, column))


def _number_token(digits, tail, line, column, problems) -> Token:
    text = digits + tail
    if tail:
        problems.append((line, column, f"bad number '{text}'"))
        return Token("number", text, line, column, 0)
    if digits.isdigit():
        value = int(digits)
        if value > INT_MAX:
            problems.append((line, column, f"INT {digits} is out of range (at most {INT_MAX})"))
        return Token("number", text, line, column, value)
    value = float(digits)
    if not math.isfinite(value) or abs(value) > REAL_MAX:
        problems.append((line, column, f"REAL {digits} is not finite or out of range"))
        value = 0.0
    return Token("number", text, line, column, value)


def _bits_token(text, line, column, problems) -> Token:
    body = text[1:-1].upper()
    if re.fullmatch(r"B[01]+", body):
        return Token("bits", text, line, column, int(body[1:], 2))
    if re.fullmatch(r"H[0-9A-F]+", body):
        return Token("bits", text, line, column, int(body[1:], 16))
    problems.append((line, column, f"bad bit literal {text}: expected 'B0101' or 'H1F'"))
    return Token("bits", text, line, column, 0)


# --- syntax tree -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Expr:
    """An expression node. ``kind``: number, bool, string, bits, enum, name, call, index, member,
    unary, binary, struct. ``value``: the literal, the name, the operator or the structure's type
    name; ``args``: sub-expressions (a structure's are (field, Expr) pairs)."""

    kind: str
    token: Token
    value: object = None
    args: tuple = ()


class _NotConstant(Exception):
    def __init__(self, token: Token):
        self.token = token


def constant_value(expr: Expr):
    """Python value of a constant expression: int/float/bool/str, '#NAME' for enums, a dict of
    upper-cased field names for structures. Raises _NotConstant otherwise."""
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
    raise _NotConstant(expr.token)


def _path_text(expr: Expr) -> str:
    """Upper-cased text of a variable reference: '$VEL.CP', '$OUT[1]', 'XP[I]' ('' when not one)."""
    if expr.kind == "name":
        return str(expr.value).upper()
    if expr.kind == "member":
        return f"{_path_text(expr.args[0])}.{str(expr.value).upper()}"
    if expr.kind == "index":
        parts = []
        for sub in expr.args[1:]:
            try:
                parts.append(str(constant_value(sub)))
            except _NotConstant:
                parts.append("?")
        return f"{_path_text(expr.args[0])}[{','.join(parts)}]"
    return ""


def _root(expr: Expr) -> Expr:
    """The variable a reference starts from: XP in XP[3].X."""
    while expr.kind in ("member", "index"):
        expr = expr.args[0]
    return expr


def _root_name(expr: Expr) -> str:
    root = _root(expr)
    return str(root.value).upper() if root.kind == "name" else ""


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
        if self.values is None or not all(k in self.values for k in _CARTESIAN):
            return None
        return Frame.from_kuka(*(float(self.values[k]) for k in _CARTESIAN))

    @property
    def status(self) -> int | None:
        return None if self.values is None else self.values.get("S")

    @property
    def turn(self) -> int | None:
        return None if self.values is None else self.values.get("T")

    @property
    def axes_deg(self) -> tuple[float, ...] | None:
        if self.values is None or not all(k in self.values for k in _AXES):
            return None
        return tuple(float(self.values[k]) for k in _AXES)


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


# --- parser ----------------------------------------------------------------------------------------
class _SyntaxError(Exception):
    def __init__(self, token: Token, message: str):
        super().__init__(message)
        self.token = token
        self.message = message


@dataclass
class _Routine:
    name: str
    kind: str
    token: Token | None          # the name token; None when the DEF line could not be read
    parameters: list = field(default_factory=list)
    declarations: list = field(default_factory=list)
    seen_statement: bool = False


@dataclass
class SrcParse:
    """What parse_src_text found in a .src (targets not yet resolved against the .dat)."""

    file: str
    headers: list = field(default_factory=list)
    routines: list = field(default_factory=list)
    statements: list = field(default_factory=list)
    motions: list = field(default_factory=list)      # (kind, target Expr, aux Expr|None, approx, token)
    calls: list = field(default_factory=list)
    assignments: list = field(default_factory=list)  # (target Expr, value Expr, token)
    waits: list = field(default_factory=list)        # WAIT SEC value Expr
    bas_calls: list = field(default_factory=list)    # (args, token)
    externals: set = field(default_factory=set)
    sequence: list = field(default_factory=list)
    comments: list = field(default_factory=list)
    errors: list = field(default_factory=list)       # (line, column, message)

    @property
    def name(self) -> str:
        return self.routines[0].name if self.routines else ""

    @property
    def declarations(self) -> list:
        return [d for r in self.routines for d in r.declarations]


@dataclass
class DatParse:
    """What parse_dat_text found in a .dat."""

    file: str
    headers: list = field(default_factory=list)
    name: str = ""
    name_token: Token | None = None
    public: bool = False
    declarations: list = field(default_factory=list)
    elements: dict = field(default_factory=dict)     # (NAME, index tuple) -> value
    comments: list = field(default_factory=list)
    errors: list = field(default_factory=list)


class _Parser:
    """Recursive descent over the token list; one method per construct."""

    _LOOKAHEAD = 3

    def __init__(self, tokens: list[Token], file: str, errors: list):
        self.tokens = tokens + [tokens[-1]] * self._LOOKAHEAD     # peek(k) past the end is eof
        self.pos = 0
        self.file = file
        self.errors = errors
        self.open_terminators: list[frozenset] = []
        self.src: SrcParse | None = None
        self.routine: _Routine | None = None

    # tokens -------------------------------------------------------------------------------------
    def peek(self, ahead: int = 0) -> Token:
        return self.tokens[self.pos + ahead]

    def advance(self) -> Token:
        tok = self.peek()
        if tok.kind != "eof":
            self.pos += 1
        return tok

    def at_op(self, *ops: str) -> bool:
        tok = self.peek()
        return tok.kind == "op" and tok.text in ops

    def take_op(self, op: str) -> Token | None:
        return self.advance() if self.at_op(op) else None

    def take_word(self, *words: str) -> Token | None:
        return self.advance() if self.peek().word in words else None

    def expect_op(self, op: str, context: str) -> Token:
        if not self.at_op(op):
            raise _SyntaxError(self.peek(), f"expected '{op}' {context}, found {self.peek().describe()}")
        return self.advance()

    def expect_word(self, word: str, context: str) -> Token:
        if self.peek().word != word:
            raise _SyntaxError(self.peek(), f"expected {word} {context}, found {self.peek().describe()}")
        return self.advance()

    def expect_name(self, what: str) -> Token:
        tok = self.peek()
        if tok.kind != "name":
            raise _SyntaxError(tok, f"expected {what}, found {tok.describe()}")
        if tok.word in KEYWORDS:
            raise _SyntaxError(tok, f"expected {what}, found the keyword {tok.text}")
        return self.advance()

    def expect_line_end(self) -> None:
        tok = self.peek()
        if tok.kind not in ("nl", "eof"):
            raise _SyntaxError(tok, f"unexpected {tok.describe()}: expected the end of the line")
        self.advance()

    def skip_to_line_end(self) -> None:
        while self.peek().kind not in ("nl", "eof"):
            self.advance()
        self.advance()

    def skip_blank(self) -> None:
        while self.peek().kind == "nl":
            self.advance()

    def report(self, token: Token, message: str) -> None:
        self.errors.append((token.line, token.column, message))

    def headers(self) -> list[str]:
        found = []
        self.skip_blank()
        while self.peek().kind == "header":
            found.append(self.advance().text)
            self.skip_blank()
        return found

    def line_parsed(self, parse: Callable[[], None]) -> None:
        """Run one line's parse; on a syntax error report it and resume at the next line."""
        try:
            parse()
            self.expect_line_end()
        except _Unwound:
            pass                      # reported; the enclosing block's terminator is next
        except _SyntaxError as exc:
            self.report(exc.token, exc.message)
            self.skip_to_line_end()

    def stray_header(self) -> None:
        tok = self.advance()
        self.report(tok, "a '&' header line must come before DEF or DEFDAT")

    # expressions (KUKA priorities, lowest first) ------------------------------------------------
    def expression(self) -> Expr:
        left = self._or()
        while self.at_op("==", "<>", "<", ">", "<=", ">="):
            op = self.advance()
            left = Expr("binary", op, op.text, (left, self._or()))
        return left

    def _binary_words(self, words: tuple[str, ...], operand: Callable[[], Expr]) -> Expr:
        left = operand()
        while self.peek().word in words:
            op = self.advance()
            left = Expr("binary", op, op.word, (left, operand()))
        return left

    def _or(self) -> Expr:
        return self._binary_words(("OR", "B_OR"), self._exor)

    def _exor(self) -> Expr:
        return self._binary_words(("EXOR", "B_EXOR"), self._and)

    def _and(self) -> Expr:
        return self._binary_words(("AND", "B_AND"), self._additive)

    def _binary_ops(self, ops: tuple[str, ...], operand: Callable[[], Expr]) -> Expr:
        left = operand()
        while self.at_op(*ops):
            op = self.advance()
            left = Expr("binary", op, op.text, (left, operand()))
        return left

    def _additive(self) -> Expr:
        return self._binary_ops(("+", "-"), self._multiplicative)

    def _multiplicative(self) -> Expr:
        return self._binary_ops(("*", "/"), self._geometric)

    def _geometric(self) -> Expr:
        return self._binary_ops((":",), self._unary)

    def _unary(self) -> Expr:
        tok = self.peek()
        if tok.word in ("NOT", "B_NOT") or self.at_op("-", "+"):
            self.advance()
            return Expr("unary", tok, tok.word or tok.text, (self._unary(),))
        return self._postfix(self._primary())

    def _postfix(self, expr: Expr) -> Expr:
        while True:
            if self.at_op("["):
                tok = self.advance()
                indices = [self.expression()]
                while self.take_op(","):
                    indices.append(self.expression())
                self.expect_op("]", "after an array index")
                expr = Expr("index", tok, None, (expr, *indices))
            elif self.at_op("."):
                tok = self.advance()
                member = self.peek()
                if member.kind != "name":
                    raise _SyntaxError(member, f"expected a structure member after '.', found {member.describe()}")
                self.advance()
                expr = Expr("member", tok, member.text, (expr,))
            else:
                return expr

    def _primary(self) -> Expr:
        tok = self.peek()
        if tok.kind in ("number", "string", "bits", "enum"):
            self.advance()
            return Expr(tok.kind, tok, tok.value)
        if tok.word in ("TRUE", "FALSE"):
            self.advance()
            return Expr("bool", tok, tok.word == "TRUE")
        if self.at_op("{"):
            return self.structure()
        if self.at_op("("):
            self.advance()
            inner = self.expression()
            self.expect_op(")", "to close '('")
            return inner
        if tok.kind == "name" and tok.word not in KEYWORDS:
            self.advance()
            if self.at_op("("):
                return Expr("call", tok, tok.text, tuple(self.call_arguments()))
            return Expr("name", tok, tok.text)
        raise _SyntaxError(tok, f"expected an expression, found {tok.describe()}")

    def call_arguments(self) -> list[Expr]:
        self.expect_op("(", "to open the argument list")
        args = []
        if not self.at_op(")"):
            args.append(self.expression())
            while self.take_op(","):
                args.append(self.expression())
        self.expect_op(")", "to close the argument list")
        return args

    def structure(self) -> Expr:
        """``{[TYPE:] FIELD value, ...}``; a CHAR-array field may be written ``NAME[] "text"``."""
        opening = self.expect_op("{", "")
        type_name = None
        if self.peek().kind == "name" and self.peek(1).kind == "op" and self.peek(1).text == ":":
            type_name = self.advance().word
            self.advance()
        fields: list[tuple[str, Expr]] = []
        seen: set[str] = set()
        while True:
            name = self.peek()
            if name.kind != "name":
                raise _SyntaxError(name, f"expected a structure field name, found {name.describe()}")
            self.advance()
            if self.at_op("[") and self.peek(1).text == "]":
                self.advance()
                self.advance()
            value = self._literal_field_value() or self.expression()
            if name.word in seen:
                self.report(name, f"field {name.text} given twice")
            seen.add(name.word)
            fields.append((name.word, value))
            if self.take_op(","):
                continue
            self.expect_op("}", "or ',' in a structure value")
            return Expr("struct", opening, type_name, tuple(fields))

    def _literal_field_value(self) -> Expr | None:
        """A field value that is just a (signed) literal followed by ',' or '}': the common case
        in a .dat, read without the full expression descent. None for anything else."""
        sign = 1 if self.at_op("-") else 0
        tok, after = self.peek(sign), self.peek(sign + 1)
        if tok.kind not in ("number", "bits", "enum", "string") or after.kind != "op" or after.text not in (",", "}"):
            return None
        if sign and tok.kind != "number":
            return None
        literal = Expr(tok.kind, tok, tok.value)
        if sign:
            literal = Expr("unary", self.advance(), "-", (literal,))
        self.advance()
        return literal

    # declarations -------------------------------------------------------------------------------
    def at_declaration(self) -> bool:
        tok, after = self.peek(), self.peek(1)
        if tok.word in _DECLARATION_WORDS:
            return True
        if tok.word == "GLOBAL":
            return after.word in ("DECL", "STRUC", "ENUM", "SIGNAL")
        return tok.word in BUILTIN_TYPES and after.kind == "name"

    def declaration(self, where: str, dat_public: bool = True) -> list[Declaration]:
        """One declaration line; ``where`` is 'src' (no initial values) or 'dat'."""
        first = self.peek()
        is_global = bool(self.take_word("GLOBAL"))
        if self.take_word("EXT"):
            self._external(is_function=False)
            return []
        if self.take_word("EXTFCT"):
            self._external(is_function=True)
            return []
        if self.peek().word == "SIGNAL":
            return [self._signal(is_global)]
        if self.peek().word == "ENUM":
            return [self._enum(is_global)]
        if self.peek().word == "STRUC":
            return [self._struc(is_global)]
        explicit = bool(self.take_word("DECL"))
        is_const = False
        while self.peek().word in ("GLOBAL", "CONST"):
            is_global |= self.peek().word == "GLOBAL"
            is_const |= self.advance().word == "CONST"
        if is_global and where == "dat" and not dat_public:
            self.report(first, "GLOBAL declarations need DEFDAT ... PUBLIC")
        type_tok = self.expect_name("a data type")
        if not explicit and type_tok.word not in BUILTIN_TYPES:
            raise _SyntaxError(type_tok, f"DECL is needed before the user type {type_tok.text}")
        if is_const and where == "src":
            self.report(first, "CONST declarations belong in the .dat")
        found = []
        while True:
            name = self.expect_name("a variable name")
            dims = self._dimensions()
            value = None
            if self.at_op("="):
                equals = self.advance()
                expr = self.expression()
                if where == "src":
                    self.report(equals, "a .src declaration cannot give an initial value: "
                                        "initialise it in the .dat or assign it after the declarations")
                else:
                    try:
                        value = constant_value(expr)
                    except _NotConstant as exc:
                        self.report(exc.token, "an initial value in a .dat must be a constant")
            elif is_const:
                self.report(name, f"CONST {name.text} needs a value")
            found.append(Declaration(name.text, type_tok.word, dims, value, is_global, is_const,
                                     self.file, name.line, name.column))
            if not self.take_op(","):
                return found

    def _dimensions(self) -> tuple[int, ...]:
        if not self.at_op("["):
            return ()
        self.advance()
        dims = []
        while True:
            tok = self.peek()
            if tok.kind != "number" or not isinstance(tok.value, int) or tok.value < 1:
                raise _SyntaxError(tok, f"an array size must be a positive INT, found {tok.describe()}")
            dims.append(self.advance().value)
            if not self.take_op(","):
                break
        self.expect_op("]", "after the array size")
        return tuple(dims)

    def _parameters(self) -> list[str]:
        """``(A:IN, B:OUT)`` after DEF, or ``(REAL:IN, INT:OUT)`` after EXT."""
        self.expect_op("(", "to open the parameter list")
        names = []
        while not self.at_op(")"):
            names.append(self.expect_name("a parameter").text)
            self._dimensions_optional_empty()
            if self.take_op(":"):
                direction = self.peek()
                if direction.word not in ("IN", "OUT"):
                    raise _SyntaxError(direction, f"expected IN or OUT after ':', found {direction.describe()}")
                self.advance()
            if not self.take_op(","):
                break
        self.expect_op(")", "to close the parameter list")
        return names

    def _dimensions_optional_empty(self) -> None:
        # array parameters are written NAME[] in EXT lists
        if self.at_op("[") and self.peek(1).text == "]":
            self.advance()
            self.advance()

    def _external(self, is_function: bool) -> None:
        if is_function:
            self.expect_name("the function's return type")
        name = self.expect_name("a subprogram name")
        self._parameters()
        if self.src is not None:
            self.src.externals.add(name.word)

    def _signal(self, is_global: bool) -> Declaration:
        self.expect_word("SIGNAL", "")
        name = self.expect_name("a signal name")
        self.expression()
        if self.take_word("TO"):
            self.expression()
        return Declaration(name.text, "SIGNAL", (), None, is_global, False, self.file, name.line, name.column)

    def _enum(self, is_global: bool) -> Declaration:
        self.expect_word("ENUM", "")
        name = self.expect_name("an ENUM type name")
        members = [self.expect_name("an ENUM value").text]
        while self.take_op(","):
            members.append(self.expect_name("an ENUM value").text)
        return Declaration(name.text, "ENUM", (), tuple(members), is_global, False, self.file, name.line, name.column)

    def _struc(self, is_global: bool) -> Declaration:
        self.expect_word("STRUC", "")
        name = self.expect_name("a STRUC type name")
        members = {}
        member_type = self.expect_name("a member type").word
        while True:
            member = self.expect_name("a member name")
            self._dimensions()
            members[member.word] = member_type
            if not self.take_op(","):
                break
            if self.peek(1).kind == "name":   # "INT A, REAL B": a new member type
                member_type = self.expect_name("a member type").word
        return Declaration(name.text, "STRUC", (), members, is_global, False, self.file, name.line, name.column)

    # .src ---------------------------------------------------------------------------------------
    def parse_src(self, src: SrcParse) -> None:
        self.src = src
        src.headers = self.headers()
        if self.peek().kind == "eof":
            self.report(self.peek(), "empty program: expected DEF NAME( )")
        while self.peek().kind != "eof":
            tok = self.peek()
            if tok.kind == "header":
                self.stray_header()
            elif tok.word in ("DEF", "DEFFCT") or (tok.word == "GLOBAL" and self.peek(1).word in ("DEF", "DEFFCT")):
                self.routine_block()
            else:
                self.report(tok, f"expected DEF, found {tok.describe()}")
                self.skip_to_line_end()
            self.skip_blank()

    def routine_block(self) -> None:
        self.take_word("GLOBAL")
        opener = self.advance()
        try:
            if opener.word == "DEFFCT":
                self.expect_name("the function's return type")
            name = self.expect_name("the program name")
            parameters = self._parameters()
            self.expect_line_end()
        except _SyntaxError as exc:
            self.report(exc.token, exc.message)
            self.skip_to_line_end()
            name, parameters = None, []
        routine = _Routine(name.text if name else "", opener.word, name, parameters)
        self.src.routines.append(routine)
        self.routine = routine
        terminator = "END" if opener.word == "DEF" else "ENDFCT"
        found = self.block({terminator})
        if found is None:
            self.unterminated(opener, terminator)
        else:
            self.src.statements.append(Statement(found.word, found.text.upper(), found.line, found.column))
            self.line_parsed(lambda: None)

    def unterminated(self, opener: Token, terminator: str) -> None:
        here = self.peek()
        self.report(opener, f"{opener.text.upper()} without {terminator} "
                            f"(reached {here.describe()} at {here.line}:{here.column})")

    def block(self, terminators: set[str]) -> Token | None:
        """Lines up to one of ``terminators`` (consumed and returned); None when the file ends or
        an enclosing block's terminator comes first (left for the enclosing block)."""
        self.open_terminators.append(frozenset(terminators))
        try:
            while True:
                self.skip_blank()
                tok = self.peek()
                if tok.kind == "eof":
                    return None
                if tok.word in terminators:
                    return self.advance()
                if any(tok.word in outer for outer in self.open_terminators[:-1]):
                    return None
                if tok.word in _BLOCK_ENDS:
                    self.report(tok, f"{tok.text} without {_BLOCK_OPENER[tok.word]}")
                    self.skip_to_line_end()
                    continue
                if tok.kind == "header":
                    self.stray_header()
                    continue
                self.line_parsed(self.body_line)
        finally:
            self.open_terminators.pop()

    def body_line(self) -> None:
        routine = self.routine
        if self.at_declaration():
            tok = self.peek()
            if routine.seen_statement:
                self.report(tok, "declaration after the first statement: declarations come first")
            routine.declarations.extend(self.declaration("src"))
            return
        routine.seen_statement = True
        self.statement()

    # statement keyword -> method; a simple statement's method returns its kind
    _SIMPLE = {"WAIT": "_wait", "TRIGGER": "_trigger", "INTERRUPT": "_interrupt", "HALT": "_no_operand",
               "EXIT": "_no_operand", "CONTINUE": "_no_operand", "RESUME": "_no_operand",
               "RETURN": "_return", "BRAKE": "_brake", "GOTO": "_goto"}
    _BLOCKS = {"IF": "_if", "FOR": "_for", "LOOP": "_loop", "WHILE": "_while", "REPEAT": "_repeat",
               "SWITCH": "_switch"}

    def statement(self) -> None:
        start = self.pos
        tok = self.peek()
        word = tok.word
        if word in _MOTIONS:
            kind = self._motion()
        elif word == "GLOBAL" and self.peek(1).word == "INTERRUPT":
            self.advance()
            kind = self._interrupt()
        elif word in self._SIMPLE:
            kind = getattr(self, self._SIMPLE[word])()
        elif word in self._BLOCKS:
            getattr(self, self._BLOCKS[word])()     # records its own header and terminator lines
            return
        elif tok.kind == "name" and word not in KEYWORDS:
            kind = self._assignment_or_call()
        else:
            raise _SyntaxError(tok, f"expected a statement, found {tok.describe()}")
        self.src.statements.append(Statement(kind, _canonical(self.tokens[start:self.pos]), tok.line, tok.column))

    def _header_statement(self, kind: str, start: int) -> None:
        tok = self.tokens[start]
        self.src.statements.append(Statement(kind, _canonical(self.tokens[start:self.pos]), tok.line, tok.column))

    def _closing(self, opener: Token, terminator: str, found: Token | None) -> None:
        """Record the block's terminator; when it is missing, report it at the opener and unwind."""
        if found is None:
            self.unterminated(opener, terminator)
            raise _Unwound()
        if found.word != "UNTIL":
            self.src.statements.append(Statement(found.word, found.text.upper(), found.line, found.column))

    # simple statements
    def _no_operand(self) -> str:
        return self.advance().word

    def _return(self) -> str:
        self.advance()
        if self.peek().kind not in ("nl", "eof"):
            self.expression()
        return "RETURN"

    def _brake(self) -> str:
        self.advance()
        if self.peek().word == "F":
            self.advance()
        return "BRAKE"

    def _goto(self) -> str:
        self.advance()
        self.expect_name("a label")
        return "GOTO"

    def _motion(self) -> str:
        keyword = self.advance()
        kind = keyword.word
        target = self.expression()
        auxiliary = None
        if kind.startswith("CIRC"):
            auxiliary = target
            self.expect_op(",", "between the auxiliary point and the target of CIRC")
            target = self.expression()
            if self.take_op(","):
                self.expect_word("CA", "(circular angle) after the CIRC target")
                self.expression()
        approximation = []
        while self.peek().word in _APPROXIMATIONS:
            approximation.append(self.advance())
        self._check_approximation(kind, approximation)
        self.src.motions.append((kind, target, auxiliary, tuple(t.word for t in approximation), keyword))
        self.src.sequence.append(("motion", len(self.src.motions) - 1))
        return kind

    def _check_approximation(self, kind: str, approximation: list[Token]) -> None:
        words = [t.word for t in approximation]
        for i, tok in enumerate(approximation):
            if tok.word in words[:i]:
                self.report(tok, f"{tok.text} given twice")
        if kind.startswith("PTP"):
            if words and words[0] != "C_PTP":
                self.report(approximation[0], f"a PTP is approximated with C_PTP (then optionally "
                                              f"C_DIS, C_ORI or C_VEL), not {approximation[0].text} alone")
            for tok in approximation[2:]:
                self.report(tok, "a PTP takes C_PTP and at most one CP criterion")
        else:
            for tok in approximation:
                if tok.word == "C_PTP":
                    self.report(tok, f"{kind} takes C_DIS, C_ORI or C_VEL, not C_PTP")
            for tok in approximation[1:]:
                self.report(tok, f"{kind} takes one approximation criterion")

    def _wait(self) -> str:
        self.advance()
        if self.take_word("FOR"):
            self.expression()
            return "WAIT FOR"
        sec = self.peek()
        if sec.word != "SEC":
            raise _SyntaxError(sec, f"expected FOR or SEC after WAIT, found {sec.describe()}")
        self.advance()
        self.src.waits.append(self.expression())
        return "WAIT SEC"

    def _action(self) -> None:
        """The DO part of TRIGGER / INTERRUPT: an assignment or a subprogram call."""
        self._assignment_or_call()

    def _trigger(self) -> str:
        self.advance()
        self.expect_word("WHEN", "after TRIGGER")
        when = self.peek()
        if when.word not in ("DISTANCE", "PATH"):
            raise _SyntaxError(when, f"expected DISTANCE or PATH after TRIGGER WHEN, found {when.describe()}")
        self.advance()
        self.expect_op("=", f"after {when.text}")
        value = self.expression()
        if when.word == "DISTANCE":
            try:
                if constant_value(value) not in (0, 1):
                    self.report(value.token, "TRIGGER WHEN DISTANCE is 0 (start point) or 1 (end point)")
            except _NotConstant:
                pass
        self.expect_word("DELAY", "in TRIGGER")
        self.expect_op("=", "after DELAY")
        self.expression()
        self.expect_word("DO", "in TRIGGER")
        self._action()
        if self.take_word("PRIO"):
            self.expect_op("=", "after PRIO")
            self.expression()
        return "TRIGGER"

    def _interrupt(self) -> str:
        self.advance()
        if self.take_word("DECL"):
            self.expression()
            self.expect_word("WHEN", "in INTERRUPT DECL")
            self.expression()
            self.expect_word("DO", "in INTERRUPT DECL")
            self._action()
            return "INTERRUPT DECL"
        action = self.peek()
        if action.word not in ("ON", "OFF", "ENABLE", "DISABLE"):
            raise _SyntaxError(action, f"expected DECL, ON, OFF, ENABLE or DISABLE after INTERRUPT, "
                                       f"found {action.describe()}")
        self.advance()
        if self.peek().kind not in ("nl", "eof"):
            self.expression()
        return "INTERRUPT"

    def _assignment_or_call(self) -> str:
        name = self.peek()
        if name.kind != "name" or name.word in KEYWORDS:
            raise _SyntaxError(name, f"expected an assignment or a call, found {name.describe()}")
        if self.peek(1).kind == "op" and self.peek(1).text == "(":
            self.advance()
            args = self.call_arguments()
            self.src.calls.append(Call(name.text, self.file, name.line, name.column))
            self.src.sequence.append(("call", len(self.src.calls) - 1))
            if name.word == "BAS":
                self.src.bas_calls.append((args, name))
            return "call"
        if self.peek(1).kind == "op" and self.peek(1).text == ":" and self.peek(2).kind in ("nl", "eof"):
            self.advance()
            self.advance()
            return "label"
        self.advance()
        target = self._postfix(Expr("name", name, name.text))
        self.expect_op("=", f"after {name.text} (an assignment) or '(' (a call)")
        value = self.expression()
        self.src.assignments.append((target, value, name))
        return "assign"

    # blocks
    def _if(self) -> None:
        start = self.pos
        opener = self.advance()
        self.expression()
        if self.peek().word == "THEN":
            self.advance()
        else:   # keep the block: its ENDIF would otherwise be reported as well
            self.report(self.peek(), f"expected THEN after the IF condition, found {self.peek().describe()}")
            while self.peek().kind not in ("nl", "eof"):
                self.advance()
        self._header_statement("IF", start)
        self.expect_line_end()
        found = self.block({"ELSE", "ENDIF"})
        if found is not None and found.word == "ELSE":
            self.src.statements.append(Statement("ELSE", "ELSE", found.line, found.column))
            self.expect_line_end()
            found = self.block({"ENDIF"})
        self._closing(opener, "ENDIF", found)

    def _for(self) -> None:
        start = self.pos
        opener = self.advance()
        self.expect_name("the FOR counter")
        self.expect_op("=", "after the FOR counter")
        self.expression()
        self.expect_word("TO", "in FOR")
        self.expression()
        if self.take_word("STEP"):
            step = self.expression()
            try:
                value = constant_value(step)
                if not isinstance(value, int) or isinstance(value, bool) or value == 0:
                    raise _NotConstant(step.token)
            except _NotConstant:
                self.report(step.token, "the FOR STEP must be a constant INT other than 0")
        self._header_statement("FOR", start)
        self.expect_line_end()
        self._closing(opener, "ENDFOR", self.block({"ENDFOR"}))

    def _loop(self) -> None:
        start = self.pos
        opener = self.advance()
        self._header_statement("LOOP", start)
        self.expect_line_end()
        self._closing(opener, "ENDLOOP", self.block({"ENDLOOP"}))

    def _while(self) -> None:
        start = self.pos
        opener = self.advance()
        self.expression()
        self._header_statement("WHILE", start)
        self.expect_line_end()
        self._closing(opener, "ENDWHILE", self.block({"ENDWHILE"}))

    def _repeat(self) -> None:
        start = self.pos
        opener = self.advance()
        self._header_statement("REPEAT", start)
        self.expect_line_end()
        found = self.block({"UNTIL"})
        self._closing(opener, "UNTIL", found)
        until = self.pos - 1
        self.expression()
        self._header_statement("UNTIL", until)

    def _switch(self) -> None:
        start = self.pos
        opener = self.advance()
        self.expression()
        self._header_statement("SWITCH", start)
        self.expect_line_end()
        self.skip_blank()
        found = self.take_word("CASE", "DEFAULT", "ENDSWITCH")
        if found is None:
            raise _SyntaxError(self.peek(), f"expected CASE, DEFAULT or ENDSWITCH, found {self.peek().describe()}")
        while found is not None and found.word != "ENDSWITCH":
            self.src.statements.append(Statement(found.word, found.text.upper(), found.line, found.column))
            if found.word == "CASE":
                self.expression()
                while self.take_op(","):
                    self.expression()
            self.expect_line_end()
            found = self.block({"CASE", "DEFAULT", "ENDSWITCH"})
        self._closing(opener, "ENDSWITCH", found)

    # .dat ---------------------------------------------------------------------------------------
    def parse_dat(self, dat: DatParse) -> None:
        dat.headers = self.headers()
        opener = self.peek()
        try:
            self.expect_word("DEFDAT", "at the start of a .dat")
            name = self.expect_name("the data list name")
            dat.name, dat.name_token = name.text, name
            dat.public = bool(self.take_word("PUBLIC"))
            self.expect_line_end()
        except _SyntaxError as exc:
            self.report(exc.token, exc.message)
            return
        while True:
            self.skip_blank()
            tok = self.peek()
            if tok.kind == "eof":
                self.report(tok, f"end of file before ENDDAT (DEFDAT {dat.name} at {opener.line}:{opener.column})")
                return
            if tok.word == "ENDDAT":
                self.advance()
                self.line_parsed(lambda: None)
                break
            if tok.kind == "header":
                self.stray_header()
                continue
            self.line_parsed(lambda: self._dat_line(dat))
        self.skip_blank()
        if self.peek().kind != "eof":
            self.report(self.peek(), f"unexpected {self.peek().describe()} after ENDDAT")

    def _dat_line(self, dat: DatParse) -> None:
        tok = self.peek()
        if self.at_declaration():
            dat.declarations.extend(self.declaration("dat", dat_public=dat.public))
            return
        if tok.kind == "name" and self.peek(1).text == "[":
            # element initialisation of a declared array: NAME[i]=value
            self.advance()
            target = self._postfix(Expr("name", tok, tok.text))
            self.expect_op("=", "in a .dat initialisation")
            value = self.expression()
            try:
                indices = tuple(constant_value(e) for e in target.args[1:]) if target.kind == "index" else ()
                dat.elements[(tok.word, indices)] = constant_value(value)
            except _NotConstant as exc:
                self.report(exc.token, "an initial value in a .dat must be a constant")
            return
        raise _SyntaxError(tok, f"only declarations belong in a .dat, found {tok.describe()}")


class _Unwound(_SyntaxError):
    """A block ended without its terminator (already reported): abandon the opener's line."""

    def __init__(self):
        super().__init__(Token("eof", "", 0, 0), "")


def _canonical(tokens: list[Token]) -> str:
    """Statement text from its tokens: single spaces between words, none around punctuation."""
    wordy = ("name", "number", "string", "bits", "enum")
    parts: list[str] = []
    previous: Token | None = None
    for tok in tokens:
        if tok.kind in ("nl", "eof"):
            continue
        if previous is not None and (
                (previous.kind in wordy and tok.kind in wordy)
                or (previous.word in KEYWORDS and tok.text not in (")", ",", "]"))
                or (tok.word in KEYWORDS and previous.text in (")", "]", "}"))):
            parts.append(" ")
        parts.append(tok.text)
        previous = tok
    return "".join(parts)


_FOLD_RE = re.compile(r"(END)?FOLD\b", re.I)


def _fold_problems(comments: list[Comment]) -> list[tuple[int, int, str]]:
    """;FOLD and ;ENDFOLD must pair up (the KUKA editor builds its folds from them); a marker is
    the comment's first word, right after the semicolon."""
    problems, open_folds = [], []
    for comment in comments:
        marker = _FOLD_RE.match(comment.text)
        if marker and not marker.group(1):
            open_folds.append(comment)
        elif marker:
            if open_folds:
                open_folds.pop()
            else:
                problems.append((comment.line, comment.column, ";ENDFOLD without ;FOLD"))
    problems.extend((c.line, c.column, ";FOLD without ;ENDFOLD") for c in open_folds)
    return problems


def _parse(text: str, file: str, result, method: str):
    tokens, comments, lexical = tokenize(text)
    result.comments = comments
    syntax: list = []
    parser = _Parser(tokens, file, syntax)
    getattr(parser, method)(result)
    result.errors = sorted(lexical + syntax + _fold_problems(comments))
    return result


def parse_src_text(text: str, file: str = "PROGRAM.src") -> SrcParse:
    """Parse the text of a .src; syntax problems are in ``.errors`` as (line, column, message)."""
    return _parse(text, file, SrcParse(file), "parse_src")


def parse_dat_text(text: str, file: str = "PROGRAM.dat") -> DatParse:
    """Parse the text of a .dat; syntax problems are in ``.errors`` as (line, column, message)."""
    return _parse(text, file, DatParse(file), "parse_dat")


# --- checks on the parsed program ------------------------------------------------------------------
def _value_problems(decl: Declaration) -> list[str]:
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


def _inline_target_type(values: dict) -> str:
    if any(k in values for k in _AXES):
        return "E6AXIS" if any(k in values for k in _EXTERNAL) else "AXIS"
    return "E6POS" if any(k in values for k in _EXTERNAL) else "POS"


class _ProgramChecker:
    """Resolves one .src against its .dat and collects semantic problems (file, line, col, msg)."""

    def __init__(self, src: SrcParse, dat: DatParse | None, stem: str | None,
                 find_module: Callable[[str], Path | None] | None, max_vel_cp_m_s: float):
        self.src, self.dat, self.stem = src, dat, stem
        self.find_module = find_module
        self.max_vel_cp_m_s = max_vel_cp_m_s
        self.problems: list[tuple[str, int, int, str]] = []
        self.declarations: dict[str, Declaration] = {}
        self.modules_called: list[tuple[str, Path]] = []

    def problem(self, file: str, line: int, column: int, message: str) -> None:
        self.problems.append((file, line, column, message))

    def run(self, src_path: Path | None, dat_path: Path | None) -> KrlProgram:
        self._declare()
        self._names()
        # names that get a value in the program: assigned, or passed in as DEF parameters
        assigned = {_root_name(target) for target, _, _ in self.src.assignments}
        assigned |= {p.upper() for routine in self.src.routines for p in routine.parameters}
        motions = tuple(self._motion(*m, assigned=assigned) for m in self.src.motions)
        assignments = tuple(self._assignment(*a) for a in self.src.assignments)
        self._waits_and_bas()
        self._calls()
        sequence = tuple(motions[i] if what == "motion" else self.src.calls[i] for what, i in self.src.sequence)
        return KrlProgram(
            name=self.src.name, src_path=src_path, dat_path=dat_path,
            headers=tuple(self.src.headers), routines=tuple(r.name for r in self.src.routines),
            declarations=dict(self.declarations), statements=tuple(self.src.statements),
            motions=motions, calls=tuple(self.src.calls), assignments=assignments, sequence=sequence)

    def _declare(self) -> None:
        ordered = list(self.dat.declarations if self.dat else []) + self.src.declarations
        for decl in ordered:
            key = decl.name.upper()
            if key in self.declarations:
                first = self.declarations[key]
                self.problem(decl.file, decl.line, decl.column,
                             f"{decl.name} is already declared at {Path(first.file).name}:{first.line}:{first.column}")
                continue
            self.declarations[key] = decl
            for message in _value_problems(decl):
                self.problem(decl.file, decl.line, decl.column, message)

    def _names(self) -> None:
        for decl in self.declarations.values():
            problem = name_problem(decl.name)
            if problem:
                self.problem(decl.file, decl.line, decl.column, problem)
        for routine in self.src.routines:
            problem = name_problem(routine.name)
            if problem and routine.token is not None:
                self.problem(self.src.file, routine.token.line, routine.token.column, problem)
        main = self.src.routines[0] if self.src.routines else None
        if main is not None and self.stem is not None and main.token is not None \
                and main.name.upper() != self.stem.upper():
            self.problem(self.src.file, main.token.line, main.token.column,
                         f"DEF {main.name} does not match the file name {self.stem}.src")
        if self.dat is not None and self.dat.name_token is not None:
            tok = self.dat.name_token
            problem = name_problem(self.dat.name)
            if problem:
                self.problem(self.dat.file, tok.line, tok.column, problem)
            expected = self.stem or (main.name if main and main.token else None)
            if expected is not None and self.dat.name.upper() != expected.upper():
                self.problem(self.dat.file, tok.line, tok.column,
                             f"DEFDAT {self.dat.name} does not match the program name {expected}")

    def _resolve(self, expr: Expr, assigned: set[str]) -> tuple[str, str, dict | None, str | None]:
        """(target text, type, values, problem) of a motion target expression."""
        if expr.kind == "struct":
            values = constant_value_or_none(expr)
            if values is None:
                return "", "", None, None
            known = set(POSITION_FIELDS["E6POS"][0]) | {"S", "T"} | set(_AXES)
            unknown = [f for f in values if f not in known]
            if unknown:
                return "", "", values, f"a position has no field {', '.join(unknown)}"
            return "", _inline_target_type(values), values, None
        root = _root_name(expr)
        text = _path_text(expr) or expr.token.text
        if expr.kind not in ("name", "index") or not root:
            return text, "", None, None       # a function call or a geometric expression
        decl = self.declarations.get(root)
        if decl is None:
            if root in SYSTEM_POSITIONS:
                return text, SYSTEM_POSITIONS[root], None, None
            if root in KNOWN_GLOBAL_POSITIONS:
                return text, KNOWN_GLOBAL_POSITIONS[root], None, None
            if root.startswith("$"):
                return text, "", None, None
            where = f"{self.stem or self.src.name}.dat" if self.dat is not None else "a .dat (none found)"
            return text, "", None, f"motion target {text} is not declared (in {where} or the .src)"
        if decl.type_name not in POSITION_FIELDS:
            return text, decl.type_name, None, (f"motion target {text} is {decl.type_name}, "
                                                f"not a position (FRAME, POS, E6POS, AXIS or E6AXIS)")
        if expr.kind == "index":
            values = None
            if self.dat is not None:
                try:
                    key = (root, tuple(constant_value(e) for e in expr.args[1:]))
                    values = self.dat.elements.get(key)
                except _NotConstant:
                    pass
            return text, decl.type_name, values, None
        if decl.value is None and root not in assigned:
            return text, decl.type_name, None, f"motion target {text} is declared without a value"
        return text, decl.type_name, decl.value if isinstance(decl.value, dict) else None, None

    def _motion(self, kind, target, auxiliary, approximation, keyword, assigned) -> Motion:
        text, target_type, values, problem = self._resolve(target, assigned)
        at = _root(target).token
        if problem:
            self.problem(self.src.file, at.line, at.column, problem)
        elif not kind.startswith("PTP") and target_type and target_type not in CARTESIAN_TYPES:
            self.problem(self.src.file, at.line, at.column,
                         f"{kind} needs a Cartesian target (FRAME, POS or E6POS), {text or 'this'} is {target_type}")
        aux_text, aux_values = None, None
        if auxiliary is not None:
            aux_text, aux_type, aux_values, aux_problem = self._resolve(auxiliary, assigned)
            aux_at = _root(auxiliary).token
            if aux_problem:
                self.problem(self.src.file, aux_at.line, aux_at.column, aux_problem)
            elif aux_type and aux_type not in CARTESIAN_TYPES:
                self.problem(self.src.file, aux_at.line, aux_at.column,
                             f"the CIRC auxiliary point must be Cartesian, {aux_text} is {aux_type}")
        return Motion(kind, text, target_type, values, approximation, self.src.file,
                      keyword.line, keyword.column, aux_text, aux_values)

    def _assignment(self, target: Expr, value: Expr, tok: Token) -> Assignment:
        path = _path_text(target)
        constant = constant_value_or_none(value)
        bounds_key = path.split("[", 1)[0] if path.startswith(("$VEL_AXIS", "$ACC_AXIS")) else path
        if bounds_key in _SYSTEM_VARIABLE_BOUNDS and constant is not None:
            self._bounds(bounds_key, constant, value.token)
        if path in ("$TOOL", "$BASE") and isinstance(constant, dict):
            missing = [f for f in _CARTESIAN if f not in constant]
            extra = [f for f in constant if f not in _CARTESIAN]
            if missing or extra:
                self.problem(self.src.file, value.token.line, value.token.column,
                             f"{path} is a FRAME {{X, Y, Z, A, B, C}}"
                             + (f": lacks {', '.join(missing)}" if missing else "")
                             + (f": has no field {', '.join(extra)}" if extra else ""))
        if path.startswith(("$OUT[", "$IN[")):
            self._io_index(target, tok)
        return Assignment(path, constant, self.src.file, tok.line, tok.column)

    def _bounds(self, key: str, value, token: Token) -> None:
        low, high, low_allowed, unit = _SYSTEM_VARIABLE_BOUNDS[key]
        if key == "$VEL.CP":
            high = self.max_vel_cp_m_s
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            self.problem(self.src.file, token.line, token.column, f"{key} takes a number ({unit})")
            return
        if value < low or (value == low and not low_allowed) or value > high:
            interval = f"{'[' if low_allowed else '('}{low:g}, {high:g}]"
            self.problem(self.src.file, token.line, token.column,
                         f"{key} = {value:g} {unit} is outside {interval} {unit}")

    def _io_index(self, target: Expr, tok: Token) -> None:
        if target.kind != "index" or len(target.args) != 2:
            return
        index = constant_value_or_none(target.args[1])
        if isinstance(index, int) and not isinstance(index, bool) and not 1 <= index <= MAX_IO_INDEX:
            self.problem(self.src.file, target.args[1].token.line, target.args[1].token.column,
                         f"I/O index {index} is outside 1..{MAX_IO_INDEX}")

    def _waits_and_bas(self) -> None:
        for expr in self.src.waits:
            seconds = constant_value_or_none(expr)
            if isinstance(seconds, (int, float)) and not isinstance(seconds, bool) and seconds < 0:
                self.problem(self.src.file, expr.token.line, expr.token.column,
                             f"WAIT SEC {seconds:g}: a wait cannot be negative")
        for args, tok in self.src.bas_calls:
            values = [constant_value_or_none(a) for a in args]
            if len(values) == 2 and values[0] in ("#VEL_PTP", "#ACC_PTP") \
                    and isinstance(values[1], (int, float)) and not 0 < values[1] <= 100:
                self.problem(self.src.file, args[1].token.line, args[1].token.column,
                             f"BAS({values[0]}, {values[1]:g}): a PTP percentage is in (0, 100]")
            if len(values) == 2 and values[0] in ("#TOOL", "#BASE") \
                    and not (isinstance(values[1], int) and values[1] >= 0):
                self.problem(self.src.file, args[1].token.line, args[1].token.column,
                             f"BAS({values[0]}, n) takes a tool or base number (INT >= 0)")

    def _calls(self) -> None:
        local = {r.name.upper() for r in self.src.routines}
        checked: set[str] = set()
        for call in self.src.calls:
            key = call.name.upper()
            if key in local or key in self.src.externals or key in SYSTEM_SUBPROGRAMS or key in checked:
                continue
            checked.add(key)
            if self.find_module is None:
                continue
            path = self.find_module(call.name)
            if path is None:
                self.problem(call.file, call.line, call.column,
                             f"subprogram {call.name} is not defined here, not a known KUKA routine, "
                             f"and {call.name}.src is not beside {Path(self.src.file).name}")
            else:
                self.modules_called.append((key, path))


def constant_value_or_none(expr: Expr):
    try:
        return constant_value(expr)
    except _NotConstant:
        return None


# --- files and the report --------------------------------------------------------------------------
@dataclass
class KrlReport:
    """The result of check_file: ``errors`` ("FILE:LINE:COL: message", lines and columns from 1;
    "FILE: message" for a problem with a whole file, such as a missing .dat), the parsed main
    program, and the modules it calls that were found beside it (checked too), by upper-cased name."""

    src_path: Path
    errors: list[str] = field(default_factory=list)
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
        kinds = {kind: sum(m.kind.startswith(kind) for m in motions) for kind in ("PTP", "LIN", "CIRC")}
        points = sum(len(p.points) for p in [self.program, *self.modules.values()] if p is not None)
        modules = f", {len(self.modules)} module{'s' if len(self.modules) != 1 else ''} called" if self.modules else ""
        return [f"OK {self.src_path.name}: {len(motions)} moves ({kinds['PTP']} PTP, {kinds['LIN']} LIN, "
                f"{kinds['CIRC']} CIRC), {points} points{modules}"]


def _read_text(path: Path) -> str:
    # KUKA controllers write Windows-1252; latin-1 reads every byte, and only comments and
    # strings may hold non-ASCII characters anyway.
    return path.read_bytes().decode("latin-1")


def _find_beside(directory: Path, file_name: str) -> Path | None:
    """``directory/file_name`` ignoring case, as the controller does; None when absent."""
    exact = directory / file_name
    if exact.is_file():
        return exact
    try:
        return next((p for p in directory.iterdir() if p.name.lower() == file_name.lower() and p.is_file()), None)
    except OSError:
        return None


def _format(problems: list[tuple[str, int, int, str]]) -> list[str]:
    by_file: dict[str, list] = {}
    for problem in problems:
        by_file.setdefault(problem[0], []).append(problem)
    lines = []
    for file, found in by_file.items():
        found.sort(key=lambda p: (p[1], p[2]))
        lines.extend(f"{file}:{line}:{column}: {message}" if line else f"{file}: {message}"
                     for _, line, column, message in found[:MAX_ERRORS_PER_FILE])
        if len(found) > MAX_ERRORS_PER_FILE:
            lines.append(f"{file}: {len(found) - MAX_ERRORS_PER_FILE} more errors not shown")
    return lines


def check_file(src_path, *, follow_calls: bool = True,
               max_vel_cp_m_s: float = MAX_VEL_CP_M_S) -> KrlReport:
    """Check ``src_path`` (a .src) with the .dat beside it, and, with ``follow_calls``, every
    module it calls that lies beside it. Never raises for a bad or missing file: those are errors."""
    src_path = Path(src_path)
    report = KrlReport(src_path)
    problems: list[tuple[str, int, int, str]] = []
    program = _check_one(src_path, problems, max_vel_cp_m_s, report, follow_calls, visited=set())
    report.program = program
    report.errors = _format(problems)
    return report


def _check_one(src_path: Path, problems: list, max_vel_cp_m_s: float, report: KrlReport,
               follow_calls: bool, visited: set[str]) -> KrlProgram | None:
    visited.add(src_path.stem.upper())
    if src_path.suffix.lower() != ".src":
        problems.append((str(src_path), 0, 0, "expected a KRL .src file"))
        return None
    try:
        src_text = _read_text(src_path)
    except OSError as exc:
        problems.append((str(src_path), 0, 0, f"cannot read: {exc.strerror or exc}"))
        return None
    src = parse_src_text(src_text, str(src_path))
    problems.extend((src.file, line, column, message) for line, column, message in src.errors)
    dat_path = _find_beside(src_path.parent, f"{src_path.stem}.dat")
    dat = None
    if dat_path is None:
        problems.append((str(src_path), 0, 0, f"{src_path.stem}.dat not found beside it"))
    else:
        try:
            dat = parse_dat_text(_read_text(dat_path), str(dat_path))
            problems.extend((dat.file, line, column, message) for line, column, message in dat.errors)
        except OSError as exc:
            problems.append((str(dat_path), 0, 0, f"cannot read: {exc.strerror or exc}"))
    checker = _ProgramChecker(src, dat, src_path.stem,
                              lambda name: _find_beside(src_path.parent, f"{name}.src"), max_vel_cp_m_s)
    program = checker.run(src_path, dat_path)
    problems.extend(checker.problems)
    if follow_calls:
        for key, module_path in checker.modules_called:
            if key in visited:
                continue
            module = _check_one(module_path, problems, max_vel_cp_m_s, report, follow_calls, visited)
            if module is not None:
                report.modules[key] = module
    return program
