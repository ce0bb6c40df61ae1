"""KRL front end: the text of one module file in, its lines parsed by the grammar (krl.lark) and
its blocks matched, out.

In: the text of a ``.src``/``.sub`` or ``.dat`` file. Out: a :class:`ModuleSyntax`, the file's
lines in order (each a Lark tree, or None where the line does not parse), the routines and the
DEFDAT they form, and the syntax problems with their line and column (from 1).

KRL has no statement that spans lines, so the grammar reads one logical line at a time, and the
block words (DEF/END, IF/ELSE/ENDIF, FOR/ENDFOR, ...) are matched across lines here. A line that
does not parse is one problem; its first word still opens or closes its block, so an ENDIF after
a broken IF line is not a second error. Identical lines are parsed once (controller files repeat
many), which makes a whole backup quick to read.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from lark import Lark, Token, Tree
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from .language import GRAMMAR_FILE

ERROR, WARNING = "error", "warning"

# block openers -> what closes them (and what may stand between)
_CLOSERS = {
    "routine_head": ("end_routine", "end_function"), "defdat_head": ("end_dat",),
    "if_head": ("endif",), "for_head": ("endfor",), "while_head": ("endwhile",),
    "loop_head": ("endloop",), "repeat_head": ("until",), "switch_head": ("endswitch",),
    "spline_head": ("endspline",),
}
_MIDDLES = {"else_": "if_head", "case": "switch_head", "default": "switch_head"}
_WORD = {"routine_head": "DEF", "defdat_head": "DEFDAT", "if_head": "IF", "for_head": "FOR",
         "while_head": "WHILE", "loop_head": "LOOP", "repeat_head": "REPEAT", "switch_head": "SWITCH",
         "spline_head": "SPLINE", "end_routine": "END", "end_function": "ENDFCT", "end_dat": "ENDDAT",
         "endif": "ENDIF", "endfor": "ENDFOR", "endwhile": "ENDWHILE", "endloop": "ENDLOOP",
         "until": "UNTIL", "endswitch": "ENDSWITCH", "endspline": "ENDSPLINE", "else_": "ELSE",
         "case": "CASE", "default": "DEFAULT"}
_CLOSER_OF = {closer: opener for opener, closers in _CLOSERS.items() for closer in closers}
# the kind a line that does not parse is taken for, from its first word(s)
_GUESS = {"DEF": "routine_head", "DEFFCT": "routine_head", "DEFDAT": "defdat_head", "IF": "if_head",
          "FOR": "for_head", "WHILE": "while_head", "LOOP": "loop_head", "REPEAT": "repeat_head",
          "SWITCH": "switch_head", "SPLINE": "spline_head", "PTP_SPLINE": "spline_head",
          "END": "end_routine", "ENDFCT": "end_function", "ENDDAT": "end_dat", "ENDIF": "endif",
          "ENDFOR": "endfor", "ENDWHILE": "endwhile", "ENDLOOP": "endloop", "UNTIL": "until",
          "ENDSWITCH": "endswitch", "ENDSPLINE": "endspline", "ELSE": "else_", "CASE": "case",
          "DEFAULT": "default"}
DECLARATION_KINDS = frozenset({"variable_decl", "enum_decl", "struc_decl", "signal_decl",
                               "external_decl", "interrupt_decl", "channel_decl"})
_SINGLE_NAME = re.compile(r"[A-Za-z_$][A-Za-z0-9_$]*")
_LINE_BREAK = re.compile(r"\r\n|\r|\n")
_FOLD = re.compile(r";\s*(END)?FOLD\b", re.I)
_TERMINAL_TEXT = {"$END": "the end of the line", "NAME": "a name", "NUMBER": "a number",
                  "STRING": "a string", "ENUM": "an enum value (#NAME)", "LPAR": "'('", "RPAR": "')'",
                  "LSQB": "'['", "RSQB": "']'", "LBRACE": "'{'", "RBRACE": "'}'", "COMMA": "','",
                  "EQUAL": "'='", "COLON": "':'", "DOT": "'.'", "COMPARE": "a comparison",
                  "ADD_OP": "'+' or '-'", "MUL_OP": "'*' or '/'", "BITS": "a bit literal"}


@lru_cache(maxsize=1)
def parser() -> Lark:
    """The KRL line parser (LALR(1), contextual lexer), built once per process."""
    return Lark(GRAMMAR_FILE.read_text(encoding="utf-8"), parser="lalr", lexer="contextual",
                keep_all_tokens=True, maybe_placeholders=True)


@dataclass(frozen=True)
class Problem:
    """A problem at ``line``:``column`` (from 1; 0:0 for the whole file)."""

    line: int
    column: int
    message: str
    severity: str = ERROR


@dataclass
class Line:
    """One code line: ``tree`` its parse (None when it does not parse), ``kind`` the tree's rule
    or, for a broken line, the block word it starts with ('' otherwise). ``column`` is where the
    code starts; token columns in ``tree`` count from there."""

    number: int
    column: int
    text: str
    tree: Tree | None
    kind: str

    def at(self, token: Token) -> tuple[int, int]:
        """(line, column) of a token of this line's tree in the file."""
        return self.number, self.column + token.column - 1


@dataclass
class Block:
    """A DEF/DEFFCT routine or the DEFDAT of a module: its head line, its lines, its end line."""

    head: Line
    lines: list = field(default_factory=list)
    end: Line | None = None


@dataclass
class ModuleSyntax:
    """What the front end found in one file."""

    path: str
    is_dat: bool
    headers: list = field(default_factory=list)        # '&ACCESS RVP', ...
    lines: list = field(default_factory=list)          # every code line, in order
    routines: list = field(default_factory=list)       # Block per DEF/DEFFCT
    defdat: Block | None = None
    problems: list = field(default_factory=list)


@lru_cache(maxsize=32_768)      # bounded: a parsed line costs a few kB
def _parse_line(text: str):
    """The tree of one stripped code line, or the UnexpectedInput it raised."""
    try:
        return parser().parse(text)
    except UnexpectedInput as exc:
        return exc


def decode(data: bytes) -> str:
    """File bytes to text: UTF-8 when it is (a BOM is dropped), else Windows-1252 as KUKA writes
    (latin-1 where a byte has no cp1252 character)."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        try:
            return data.decode("cp1252")
        except UnicodeDecodeError:
            return data.decode("latin-1")


def _code_part(line: str) -> tuple[int, str]:
    """(column from 1, code text) of a physical line without leading blanks and comment."""
    stripped = line.lstrip(" \t\f\u00a0\ufeff")
    start = len(line) - len(stripped) + 1
    if not stripped or stripped.startswith(";"):
        return start, ""
    if ";" in stripped:
        # cut at the first ';' outside a string or bit literal
        quote = None
        for i, ch in enumerate(stripped):
            if quote:
                if ch == quote:
                    quote = None
            elif ch in "\"'":
                quote = ch
            elif ch == ";":
                stripped = stripped[:i]
                break
    return start, stripped.rstrip()


def _describe(token: Token) -> str:
    if token.type == "$END":
        return "end of line"
    return f"'{token.value}'"


_EXPRESSION_START = frozenset({"NAME", "NUMBER", "STRING", "BITS", "ENUM", "TRUE", "FALSE", "NOT", "B_NOT",
                               "ADD_OP", "LPAR", "LBRACE"})
_APPROXIMATIONS = frozenset({"C_PTP", "C_DIS", "C_ORI", "C_VEL", "C_SPL"})
_OPERATORS = frozenset({"ADD_OP", "MUL_OP", "COMPARE", "AND", "OR", "EXOR", "B_AND", "B_OR", "B_EXOR",
                        "COLON", "LSQB", "DOT", "LPAR"})


def _expected(names) -> str:
    """What the parser expected, in words: 'an expression' and 'an operator' stand for the many
    terminals that can start or continue one."""
    names = {n for n in names if not n.startswith("__")}
    words = []
    if {"NAME", "NUMBER"} <= names:
        names -= _EXPRESSION_START
        words.append("an expression")
    if names & (_OPERATORS - {"LPAR", "LSQB", "DOT", "COLON"}):
        names -= _OPERATORS
        words.append("an operator")
    if len(names & _APPROXIMATIONS) >= 3:
        names -= _APPROXIMATIONS
        words.append("an approximation (C_PTP, C_DIS, ...)")
    words += sorted(_TERMINAL_TEXT.get(n, n) for n in names)
    if len(words) > 6:
        words = words[:6] + ["..."]
    return " or ".join(words) if words else "something else"


def _syntax_problem(exc: UnexpectedInput, line: Line) -> Problem:
    if isinstance(exc, UnexpectedCharacters):
        column = line.column + exc.column - 1
        ch = line.text[exc.column - 1] if exc.column - 1 < len(line.text) else ""
        if ch == '"':
            return Problem(line.number, column, "unterminated string")
        if ch == "'":
            return Problem(line.number, column, "unterminated bit literal")
        return Problem(line.number, column, f"unexpected character {ch!r}")
    if isinstance(exc, UnexpectedToken):
        token = exc.token
        column = line.column + (token.column - 1 if token.type != "$END" else len(line.text))
        expected = set(exc.expected)
        try:            # what really fits here (LALR merges the lookaheads of similar states)
            expected = set(exc.interactive_parser.accepts()) or expected
        except Exception:   # noqa: BLE001 - only a better message is lost
            pass
        if token.type == "$END" and _SINGLE_NAME.fullmatch(line.text):
            return Problem(line.number, line.column,
                           f"'{line.text}' alone is not a statement (a call needs '( )', an assignment '=')")
        if "THEN" in expected and line.text.upper().startswith("IF"):
            return Problem(line.number, column, f"expected THEN after the IF condition, found {_describe(token)}")
        if expected == {"$END"}:
            return Problem(line.number, column, f"unexpected {_describe(token)}: expected the end of the line")
        return Problem(line.number, column, f"unexpected {_describe(token)}: expected {_expected(expected)}")
    if isinstance(exc, UnexpectedEOF):
        return Problem(line.number, line.column + len(line.text), "unexpected end of line")
    return Problem(line.number, line.column, "cannot read this line")


def parse_module(text: str, path: str = "MODULE.src", is_dat: bool | None = None) -> ModuleSyntax:
    """Parse one file's text; ``is_dat`` defaults from the path's suffix."""
    if is_dat is None:
        is_dat = Path(path).suffix.lower() == ".dat"
    module = ModuleSyntax(path, is_dat)
    text = text.lstrip("\ufeff").rstrip("\x1a")      # a BOM; DOS's end-of-file mark (old KR C files)
    physical = _LINE_BREAK.split(text)
    folds: list[tuple[int, int]] = []
    for number, raw in enumerate(physical, start=1):
        column, code = _code_part(raw)
        if not code:
            comment = raw.strip()
            marker = _FOLD.match(comment)
            if marker:
                if marker.group(1) is None:
                    folds.append((number, column))
                elif folds:
                    folds.pop()
                else:
                    module.problems.append(Problem(number, column, ";ENDFOLD without ;FOLD", WARNING))
            continue
        if code.startswith("&"):
            module.headers.append(code)
            line = Line(number, column, code, None, "header")
            module.lines.append(line)
            continue
        parsed = _parse_line(code)
        if isinstance(parsed, UnexpectedInput):
            line = Line(number, column, code, None, "")
            first = code.split(None, 1)[0].upper() if code.split() else ""
            if first == "GLOBAL" and len(code.split()) > 1:
                first = code.split()[1].upper()
            line.kind = _GUESS.get(re.split(r"[^A-Z_]", first)[0], "")
            module.problems.append(_syntax_problem(parsed, line))
        else:
            line = Line(number, column, code, parsed, parsed.data if isinstance(parsed, Tree) else "")
        module.lines.append(line)
    module.problems.extend(Problem(n, c, ";FOLD without ;ENDFOLD", WARNING) for n, c in folds)
    _match_blocks(module, len(physical), len(physical[-1]) + 1 if physical else 1)
    return module


def _opener_word(kind: str) -> str:
    """The block word a closing or middle word needs: ENDFCT needs DEFFCT, ENDIF IF, CASE SWITCH."""
    if kind == "end_function":
        return "DEFFCT"
    return _WORD[_CLOSER_OF.get(kind) or _MIDDLES[kind]]


def _is_function(head: Line) -> bool:
    """Whether a routine head line is a DEFFCT (GLOBAL DEFFCT ...)."""
    return "DEFFCT" in head.text.upper().split("(")[0].split()[:2]


def _match_blocks(module: ModuleSyntax, last_line: int, last_column: int) -> None:
    """Pair block words across lines; fill routines/defdat; report unpaired words once each."""
    stack: list[Line] = []
    current: Block | None = None
    problems = module.problems
    seen_header_end = False

    def report(line: Line, message: str) -> None:
        problems.append(Problem(line.number, line.column, message))

    def unterminated(opener: Line, here: str) -> None:
        word, closer = _WORD[opener.kind], _WORD[_CLOSERS[opener.kind][0]]
        if opener.kind == "routine_head" and _is_function(opener):
            word, closer = "DEFFCT", "ENDFCT"
        report(opener, f"{word} without {closer} (reached {here})")

    for line in module.lines:
        kind = line.kind
        if kind == "header":
            if seen_header_end:
                report(line, "a '&' header line belongs before DEF or DEFDAT")
            continue
        seen_header_end = True
        if kind in ("routine_head", "defdat_head"):
            while stack:                       # a module-level head closes whatever was left open
                unterminated(stack.pop(), f"'{line.text.split()[0]}' at {line.number}:{line.column}")
            if (kind == "defdat_head") != module.is_dat:
                what = "DEFDAT in a .src file" if kind == "defdat_head" else "DEF in a .dat file"
                report(line, what)
            current = Block(line)
            if kind == "routine_head":
                module.routines.append(current)
            elif module.defdat is None:
                module.defdat = current
            else:
                report(line, "a second DEFDAT: a .dat holds one data list")
            stack.append(line)
            continue
        if current is None:
            if line.kind in _CLOSER_OF or line.kind in _MIDDLES:
                report(line, f"{_WORD[line.kind]} without {_opener_word(line.kind)}")
            elif line.tree is not None:
                expected = "DEFDAT" if module.is_dat else "DEF"
                report(line, f"expected {expected}, found '{line.text.split()[0]}'")
            continue
        if kind in _CLOSER_OF:
            opener_kind = _CLOSER_OF[kind]
            depth = next((i for i in range(len(stack) - 1, -1, -1) if stack[i].kind == opener_kind), None)
            if depth is None:
                report(line, f"{_WORD[kind]} without {_opener_word(kind)}")
                current.lines.append(line)
                continue
            while len(stack) > depth + 1:
                unterminated(stack.pop(), f"'{line.text.split()[0]}' at {line.number}:{line.column}")
            opener = stack.pop()
            if opener_kind == "routine_head" and (kind == "end_function") != _is_function(opener):
                right = "ENDFCT" if _is_function(opener) else "END"
                report(line, f"{_WORD[kind]} closes the {'DEFFCT' if right == 'ENDFCT' else 'DEF'} "
                             f"at {opener.number}:{opener.column}: expected {right}")
            if opener_kind in ("routine_head", "defdat_head"):
                current.end = line
                current = None
            else:
                current.lines.append(line)
            continue
        if kind in _MIDDLES:
            if not stack or stack[-1].kind != _MIDDLES[kind]:
                report(line, f"{_WORD[kind]} without {_opener_word(kind)}")
        elif kind in _CLOSERS:
            stack.append(line)
        current.lines.append(line)
    while stack:
        unterminated(stack.pop(), f"end of file at {last_line}:{last_column}")


def tokens(tree) -> list[Token]:
    """The tokens of a tree, in text order."""
    found: list[Token] = []
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, Token):
            found.append(node)
        elif isinstance(node, Tree):
            stack.extend(reversed(node.children))
    return found


_WORDY = ("NAME", "NUMBER", "STRING", "BITS", "ENUM")


def canonical(tree) -> str:
    """A line's text from its tokens: one space between words, none around punctuation; keywords
    upper-cased ("BAS (#INITMOV,0 )" -> "BAS(#INITMOV,0)")."""
    parts: list[str] = []
    previous: Token | None = None
    for tok in tokens(tree):
        keyword = tok.type not in _WORDY and tok.value[:1].isalpha()
        text = tok.value.upper() if keyword else tok.value
        if previous is not None:
            previous_keyword = previous.type not in _WORDY and previous.value[:1].isalpha()
            if (previous.type in _WORDY or previous_keyword) and (tok.type in _WORDY or keyword) \
                    or (previous_keyword and tok.value not in (")", ",", "]")) \
                    or (keyword and previous.value in (")", "]", "}")):
                parts.append(" ")
        parts.append(text)
        previous = tok
    return "".join(parts)
