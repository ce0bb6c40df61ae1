"""From parse trees to the KRL program model: one :class:`Module` per file.

In: a :class:`~.syntax.ModuleSyntax` (the file's lines as Lark trees, its routines and DEFDAT).
Out: a :class:`Module`: declarations by scope (each routine's, the DEFDAT's), statements in text
order in canonical form, motions, calls, assignments, the names every routine reads (for the
name resolution in check.py), and the problems found while building it (bad numbers, a
declaration after the first statement, a statement in a .dat, ...).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from lark import Token as LarkToken
from lark import Tree

from .language import (INT_MAX, REAL_MAX, Declaration, Expr, NotConstant, Statement, Token,
                       constant_value)
from .syntax import DECLARATION_KINDS, ERROR, Line, ModuleSyntax, Problem, canonical

_INT = re.compile(r"\d+")
_REAL = re.compile(r"(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
_WORDS = re.compile(r"[A-Za-z_$][A-Za-z0-9_$]*")
_EXPRESSION_RULES = frozenset({"binary", "unary", "index", "member", "name", "function_call", "number",
                               "string", "bits", "enum", "boolean", "atom", "structure", "reference"})
_BITS = re.compile(r"'(B[01]+|H[0-9A-F]+)'", re.I)

# the Statement.kind of each line rule (what a reader of the program calls the statement)
STATEMENT_KIND = {
    "assignment": "assignment", "call": "call", "motion": "motion", "spline_motion": "motion",
    "wait_for": "WAIT FOR", "wait_sec": "WAIT SEC", "trigger": "TRIGGER", "interrupt_switch": "INTERRUPT",
    "interrupt_decl": "INTERRUPT DECL", "if_head": "IF", "else_": "ELSE", "endif": "ENDIF",
    "for_head": "FOR", "endfor": "ENDFOR", "while_head": "WHILE", "endwhile": "ENDWHILE",
    "loop_head": "LOOP", "endloop": "ENDLOOP", "repeat_head": "REPEAT", "until": "UNTIL",
    "switch_head": "SWITCH", "case": "CASE", "default": "DEFAULT", "endswitch": "ENDSWITCH",
    "spline_head": "SPLINE", "endspline": "ENDSPLINE", "time_block": "TIME_BLOCK",
    "const_vel": "CONST_VEL", "stop_when": "STOP WHEN", "halt": "HALT", "exit": "EXIT",
    "continue_": "CONTINUE", "resume": "RESUME", "on_error_proceed": "ON_ERROR_PROCEED",
    "return_": "RETURN", "brake": "BRAKE", "goto": "GOTO", "confirm": "CONFIRM", "label": "label",
    "anin_on": "ANIN", "anin_off": "ANIN", "anout_on": "ANOUT", "anout_off": "ANOUT",
    "asyptp": "ASYPTP", "asycont": "ASYCONT", "asystop": "ASYSTOP", "asycancel": "ASYCANCEL",
    "end_routine": "END", "end_function": "ENDFCT",
}


@dataclass(frozen=True)
class Reference:
    """A name a routine reads or calls: ``name`` upper-cased; ``routine`` True for a call."""

    name: str
    text: str
    line: int
    column: int
    routine: bool


@dataclass
class Routine:
    """One DEF or DEFFCT: its parameters, local declarations and what its statements read."""

    name: str
    kind: str                      # DEF or DEFFCT
    is_global: bool
    line: int
    column: int
    parameters: list = field(default_factory=list)       # upper-cased names
    declarations: list = field(default_factory=list)     # Declaration
    local_names: set = field(default_factory=set)        # declared here: variables, EXT, SIGNAL, ...
    references: list = field(default_factory=list)       # Reference
    labels: dict = field(default_factory=dict)           # NAME -> (line, column)
    gotos: list = field(default_factory=list)            # (NAME, line, column)


@dataclass
class Module:
    """One file's program model (a .src/.sub with routines, or a .dat with its DEFDAT)."""

    path: str
    is_dat: bool
    headers: list = field(default_factory=list)
    name: str = ""                 # DEF name of the first routine, or the DEFDAT name
    name_at: tuple | None = None   # (line, column) of that name
    public: bool = False
    routines: list = field(default_factory=list)
    declarations: list = field(default_factory=list)     # the DEFDAT's
    dat_names: set = field(default_factory=set)          # every name the DEFDAT declares
    global_names: dict = field(default_factory=dict)     # NAME -> 'variable' | 'routine' | 'type'
    elements: dict = field(default_factory=dict)         # (NAME, index tuple) -> value
    statements: list = field(default_factory=list)       # Statement
    motions: list = field(default_factory=list)          # (kind, target, auxiliary, approximation, Token)
    calls: list = field(default_factory=list)            # (name, line, column)
    assignments: list = field(default_factory=list)      # (target Expr, value Expr, Token)
    waits: list = field(default_factory=list)            # WAIT SEC value Expr
    bas_calls: list = field(default_factory=list)        # (args, Token)
    sequence: list = field(default_factory=list)         # ('motion', i) / ('call', i)
    type_names: set = field(default_factory=set)         # ENUM and STRUC types declared here
    type_uses: list = field(default_factory=list)        # Reference of each type a declaration names
    unreadable_words: set = field(default_factory=set)   # words of lines that did not parse
    problems: list = field(default_factory=list)         # Problem


MAX_NESTING = 150     # tree levels of one line; deeper lines are reported, not walked (recursion)


def _too_deep(tree: Tree) -> bool:
    stack = [(tree, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_NESTING:
            return True
        stack.extend((child, depth + 1) for child in node.children if isinstance(child, Tree))
    return False


def _readable(line: Line) -> bool:
    """Whether a parsed line is shallow enough to walk (only long lines can be deep)."""
    return line.tree is not None and (len(line.text) < 300 or not _too_deep(line.tree))


class _Builder:
    """Walks one module's line trees; ``line`` is the line being read (for token positions)."""

    def __init__(self, syntax: ModuleSyntax):
        self.syntax = syntax
        self.module = Module(syntax.path, syntax.is_dat, headers=list(syntax.headers))
        self.line: Line | None = None
        self.routine: Routine | None = None

    def problem(self, line: int, column: int, message: str, severity: str = ERROR) -> None:
        self.module.problems.append(Problem(line, column, message, severity))

    def token(self, tok: LarkToken) -> Token:
        line = self.line
        return Token(tok.type, tok.value, line.number, line.column + tok.column - 1)

    # --- expressions -------------------------------------------------------------------------
    def expr(self, node) -> Expr:
        if isinstance(node, LarkToken):
            return self.terminal(node)
        rule = node.data
        kids = node.children
        if rule == "binary":
            left, op, right = kids
            left = self.expr(left)
            return Expr("binary", left.token, op.value.upper(), (left, self.expr(right)))
        if rule == "unary":
            op, operand = kids
            return Expr("unary", self.token(op), op.value.upper(), (self.expr(operand),))
        if rule == "index":
            base = self.expr(kids[0])
            return Expr("index", base.token, None, (base, *self.indices(kids[2])))
        if rule == "member":
            base = self.expr(kids[0])
            return Expr("member", base.token, kids[2].value, (base,))
        if rule == "name":
            return Expr("name", self.token(kids[0]), kids[0].value)
        if rule == "function_call":
            name = kids[0]
            return Expr("call", self.token(name), name.value, tuple(self.arguments(kids[2])))
        if rule in ("number", "string", "bits", "enum", "boolean"):
            return self.terminal(kids[0])
        if rule == "atom":                                   # ( expr )
            return self.expr(kids[1])
        if rule == "structure":
            return self.structure(node)
        if rule == "reference":
            return self.reference(node)
        raise ValueError(f"no expression rule {rule}")

    def terminal(self, tok: LarkToken) -> Expr:
        at = self.token(tok)
        kind, text = tok.type, tok.value
        if kind == "NUMBER":
            if _INT.fullmatch(text):
                value = int(text)
                if value > INT_MAX:
                    self.problem(at.line, at.column, f"INT {text} is out of range (at most {INT_MAX})")
                return Expr("number", at, value)
            if _REAL.fullmatch(text):
                value = float(text)
                if not math.isfinite(value) or abs(value) > REAL_MAX:
                    self.problem(at.line, at.column, f"REAL {text} is not finite or out of range")
                return Expr("number", at, value)
            self.problem(at.line, at.column, f"bad number '{text}'")
            return Expr("number", at, 0)
        if kind == "STRING":
            return Expr("string", at, text[1:-1])
        if kind == "BITS":
            match = _BITS.fullmatch(text)
            if not match:
                self.problem(at.line, at.column, f"bad bit literal {text}: expected 'B0101' or 'H2A'")
                return Expr("bits", at, 0)
            digits = match.group(1)
            return Expr("bits", at, int(digits[1:], 2 if digits[0] in "bB" else 16))
        if kind == "ENUM":
            return Expr("enum", at, text[1:].strip().upper())
        if kind in ("TRUE", "FALSE"):
            return Expr("bool", at, kind == "TRUE")
        if kind == "NAME":
            return Expr("name", at, text)
        raise ValueError(f"no expression terminal {kind}")

    def indices(self, node) -> list[Expr]:
        """The expressions of an index list; an omitted one (``A[]``, ``A[1,]``) is kind 'empty'."""
        found, pending = [], True
        for child in node.children:
            if isinstance(child, LarkToken) and child.type in ("LSQB", "RSQB"):
                continue
            if isinstance(child, LarkToken) and child.type == "COMMA":
                if pending:
                    found.append(Expr("empty", self.token(child)))
                pending = True
            elif child is not None:
                found.append(self.expr(child))
                pending = False
        if pending and found:
            found.append(Expr("empty", found[-1].token))
        return found

    def arguments(self, node) -> list[Expr]:
        """Call arguments; an omitted one (``F(A, , 3)``) is kind 'empty'; ``F( )`` has none."""
        found = self.indices(node)
        return [] if not [c for c in node.children if c is not None] else found

    def structure(self, node: Tree) -> Expr:
        opener = self.token(node.children[0])
        type_name, fields = None, []
        for child in node.children:
            if isinstance(child, Tree) and child.data == "field":
                name = child.children[0]
                fields.append((name.value.upper(), self.expr(child.children[-1])))
            elif isinstance(child, LarkToken) and child.type == "NAME":
                type_name = child.value.upper()
        return Expr("struct", opener, type_name, tuple(fields))

    def reference(self, node: Tree) -> Expr:
        kids = node.children
        expr = Expr("name", self.token(kids[0]), kids[0].value)
        for selector in kids[1:]:
            if selector.data == "index":
                expr = Expr("index", expr.token, None, (expr, *self.indices(selector.children[1])))
            else:
                expr = Expr("member", expr.token, selector.children[1].value, (expr,))
        return expr

    # --- names a routine reads -----------------------------------------------------------------
    def read(self, expr: Expr) -> None:
        """Record the names an expression reads and the functions it calls."""
        if self.routine is None:
            return
        stack = [expr]
        while stack:
            node = stack.pop()
            if node.kind == "name":
                self.refer(node.value, node.token, routine=False)
            elif node.kind == "call":
                self.refer(node.value, node.token, routine=True)
                stack.extend(node.args)
            elif node.kind == "struct":
                stack.extend(value for _, value in node.args)
            elif node.kind in ("index", "member", "unary", "binary"):
                stack.extend(node.args)

    def refer(self, name: str, at: Token, routine: bool) -> None:
        self.routine.references.append(Reference(name.upper(), name, at.line, at.column, routine))

    # --- declarations ----------------------------------------------------------------------------
    def dims(self, node) -> tuple[int, ...]:
        if node is None:
            return ()
        sizes = []
        for expr in self.indices(node):
            try:
                size = constant_value(expr) if expr.kind != "empty" else 0
            except NotConstant:
                size = 0                  # sized by a constant declared elsewhere
            sizes.append(size if isinstance(size, int) and not isinstance(size, bool) else 0)
        return tuple(sizes)

    def declaration(self, tree: Tree, where: str) -> list[Declaration]:
        """Declarations of one line (``where`` is 'src' or 'dat'); also records global names."""
        kind = tree.data
        words = {c.type for c in tree.children if isinstance(c, LarkToken)}
        for child in tree.children:
            if isinstance(child, Tree) and child.data == "modifiers":
                words |= {c.type for c in child.children if isinstance(c, LarkToken)}
        is_global = "GLOBAL" in words
        is_const = "CONST" in words
        names = _children(tree, "NAME")
        declared: list[Declaration] = []
        if is_global and where == "dat" and not self.module.public and not self.module.name.startswith("$"):
            at = self.token(tree.children[0])
            self.problem(at.line, at.column, "GLOBAL declarations need DEFDAT ... PUBLIC")
        if kind == "variable_decl":
            type_name = names[0].value.upper()
            self.type_use(names[0])
            for variable in (c for c in tree.children if isinstance(c, Tree) and c.data == "variable"):
                name_tok, dims_node = variable.children[0], variable.children[1]
                value_node = variable.children[3] if len(variable.children) > 3 else None
                at = self.token(name_tok)
                value = None
                if value_node is not None:
                    value_expr = self.expr(value_node)
                    if where == "src":
                        eq = self.token(variable.children[2])
                        self.problem(eq.line, eq.column, "a .src declaration cannot give an initial value")
                    else:
                        self.read(value_expr)
                        value = _constant_or_none(value_expr)
                declared.append(Declaration(name_tok.value, type_name, self.dims(dims_node), value,
                                            is_global, is_const, self.module.path, at.line, at.column))
            return declared
        if kind in ("enum_decl", "struc_decl"):
            type_tok = names[0]
            self.module.type_names.add(type_tok.value.upper())
            if is_global or self.module.name.startswith("$"):     # a system data list's are global
                self.module.global_names[type_tok.value.upper()] = "type"
            for member in tree.children:
                if isinstance(member, Tree) and member.data == "typed_member":
                    self.type_use(member.children[0])
            return []
        if kind == "signal_decl":
            name_tok = names[0]
            at = self.token(name_tok)
            expressions = [c for c in tree.children if isinstance(c, Tree)]
            for expr in expressions:
                self.read(self.expr(expr))
            return [Declaration(name_tok.value, "SIGNAL", (), None, is_global, False,
                                self.module.path, at.line, at.column)]
        if kind == "external_decl":
            name_tok = names[-1]
            self.declare_local(name_tok.value)
            return []
        if kind == "channel_decl":
            self.declare_local(names[0].value)
            return []
        return []

    def type_use(self, tok: LarkToken) -> None:
        at = self.token(tok)
        self.module.type_uses.append(Reference(tok.value.upper(), tok.value, at.line, at.column, False))

    def declare_local(self, name: str) -> None:
        key = name.upper()
        if self.routine is not None:
            self.routine.local_names.add(key)
        else:
            self.module.dat_names.add(key)

    # --- lines -----------------------------------------------------------------------------------
    def readable(self, line: Line) -> bool:
        """Whether to read a line; the words of one that is not read may be names it declares,
        so check.py does not report their uses (the line's own problem is the one error)."""
        if line.tree is not None and _readable(line):
            return True
        if line.tree is not None:
            self.problem(line.number, line.column, f"expression nested more than {MAX_NESTING} levels deep")
        self.module.unreadable_words.update(w.upper() for w in _WORDS.findall(line.text))
        return False

    def build(self) -> Module:
        syntax, module = self.syntax, self.module
        if syntax.defdat is not None:
            self.dat_block()
        for block in syntax.routines:
            self.routine_block(block)
        if module.routines and not syntax.is_dat:
            module.name = module.routines[0].name
            module.name_at = (module.routines[0].line, module.routines[0].column)
        return module

    def block_lines(self, block):
        """The lines of a block that can be read, each with whether it declares (INTERRUPT DECL
        is a statement); ``self.line`` follows along for token positions."""
        for line in block.lines:
            self.line = line
            if self.readable(line):
                yield line, line.tree.data in DECLARATION_KINDS and line.tree.data != "interrupt_decl"

    def dat_block(self) -> None:
        block, module = self.syntax.defdat, self.module
        head = block.head
        self.line = head
        if head.tree is not None:
            name = _children(head.tree, "NAME")[0]
            module.name = name.value
            module.name_at = self.line.at(name)
            module.public = bool(_children(head.tree, "PUBLIC"))
        everything_global = module.name.startswith("$")      # $config.dat's (a system data list's) names
        for line, declares in self.block_lines(block):
            tree = line.tree
            if declares:
                found = self.declaration(tree, "dat")
                module.declarations.extend(found)
                module.dat_names.update(d.name.upper() for d in found)
                for decl in found:
                    if everything_global or (decl.is_global and module.public):
                        module.global_names[decl.name.upper()] = "variable"
            elif tree.data == "assignment" and self.array_element(tree):
                pass
            else:
                self.problem(line.number, line.column,
                             "only declarations and array elements (NAME[i]=...) belong in a .dat")

    def array_element(self, tree: Tree) -> bool:
        """Record a .dat line that fills one element of an array (TABLE[2]=..., how a CONST array
        gets its values); False when the line assigns anything else."""
        target = self.expr(tree.children[0])
        if target.kind != "index" or target.args[0].kind != "name":
            return False
        try:
            key = (str(target.args[0].value).upper(), tuple(constant_value(e) for e in target.args[1:]))
        except NotConstant:
            return True                # an index by a constant declared elsewhere
        self.module.elements[key] = _constant_or_none(self.expr(tree.children[2]))
        return True

    def routine_block(self, block) -> None:
        head = block.head
        self.line = head
        routine = Routine("", "DEF", False, head.number, head.column)
        if head.tree is None:
            self.readable(head)
        else:
            tree = head.tree
            routine.kind = "DEFFCT" if _children(tree, "DEFFCT") else "DEF"
            routine.is_global = bool(_children(tree, "GLOBAL"))
            names = _children(tree, "NAME")
            routine.name = names[-1].value if names else ""
            if names:
                routine.line, routine.column = head.at(names[-1])
            for child in tree.children:
                if isinstance(child, Tree) and child.data == "parameters":
                    for parameter in child.children:
                        if isinstance(parameter, Tree):
                            routine.parameters.append(parameter.children[0].value.upper())
            if routine.is_global:
                self.module.global_names[routine.name.upper()] = "routine"
        self.module.routines.append(routine)
        self.routine = routine
        seen_statement = False
        for line, declares in self.block_lines(block):
            if declares:
                if seen_statement:
                    self.problem(line.number, line.column,
                                 "declaration after the first statement: declarations come first")
                found = self.declaration(line.tree, "src")
                routine.declarations.extend(found)
                routine.local_names.update(d.name.upper() for d in found)
                continue
            seen_statement = True
            self.statement(line, line.tree)
        if block.end is not None and block.end.tree is not None:
            self.module.statements.append(Statement(STATEMENT_KIND.get(block.end.kind, block.end.kind),
                                                    canonical(block.end.tree), block.end.number, block.end.column))
        self.routine = None

    def statement(self, line: Line, tree: Tree) -> None:
        module = self.module
        kind = tree.data
        module.statements.append(Statement(STATEMENT_KIND.get(kind, kind), canonical(tree), line.number, line.column))
        handler = getattr(self, f"_{kind}", None)
        if handler is not None:
            handler(tree)
            return
        if kind == "stop_when":                # NAME WHEN PATH = expr [ONSTART] IF expr
            word = tree.children[0]
            if word.value.upper() != "STOP":
                at = self.token(word)
                self.problem(at.line, at.column, f"unexpected '{word.value}': expected a statement")
            for child in tree.children[1:]:
                if isinstance(child, Tree):
                    self.read(self.expr(child))
            return
        self.read_all(tree)

    def read_all(self, tree: Tree) -> None:
        """Read every expression a statement holds (its sub-clauses included)."""
        for child in tree.children:
            if not isinstance(child, Tree):
                continue
            if child.data in _EXPRESSION_RULES:
                self.read(self.expr(child))
            elif child.data == "arguments":
                for arg in self.arguments(child):
                    self.read(arg)
            else:
                self.read_all(child)

    def _assignment(self, tree: Tree) -> None:
        target = self.expr(tree.children[0])
        value = self.expr(tree.children[2])
        self.read(target)
        self.read(value)
        self.module.assignments.append((target, value, target.token))

    def _call(self, tree: Tree) -> None:
        name = tree.children[0]
        at = self.token(name)
        args = self.arguments(tree.children[2])
        self.refer(name.value, at, routine=True)
        for arg in args:
            self.read(arg)
        self.module.sequence.append(("call", len(self.module.calls)))
        self.module.calls.append((name.value, at.line, at.column))
        if name.value.upper() == "BAS":
            self.module.bas_calls.append((args, at))

    def _action(self, node) -> None:
        if isinstance(node, Tree) and node.data == "assignment":
            self._assignment(node)
        elif isinstance(node, Tree) and node.data == "call":
            name = node.children[0]
            self.refer(name.value, self.token(name), routine=True)
            for arg in self.arguments(node.children[2]):
                self.read(arg)
            self.module.calls.append((name.value, *self.line.at(name)))

    def _trigger(self, tree: Tree) -> None:
        for child in tree.children:
            if isinstance(child, Tree) and child.data in ("assignment", "call"):
                self._action(child)
            elif isinstance(child, Tree) and child.data in _EXPRESSION_RULES:
                self.read(self.expr(child))

    _interrupt_decl = _trigger

    def _motion(self, tree: Tree) -> None:
        word = tree.children[0]
        kind = word.value.upper()
        expressions = [c for c in tree.children[1:] if isinstance(c, Tree) and c.data not in ("motion_tail", "spline_tail")]
        tail = next((c for c in tree.children if isinstance(c, Tree) and c.data in ("motion_tail", "spline_tail")), None)
        exprs = [self.expr(e) for e in expressions]
        for expr in exprs:
            self.read(expr)
        if kind.startswith(("CIRC", "SCIRC")):
            auxiliary, target = exprs[0], exprs[1]
        else:
            auxiliary, target = None, exprs[0]
        approximation, frames = [], []
        if tail is not None:
            for item in tail.children:
                if isinstance(item, Tree) and item.data == "approximation":
                    approximation.append(self.token(item.children[0]))
                elif isinstance(item, Tree) and item.data == "with_list":
                    for with_item in item.children:
                        if isinstance(with_item, Tree):
                            self.read_all(with_item)
                elif isinstance(item, LarkToken) and item.type == "ENUM":
                    frames.append(self.token(item))
        self.check_motion_words(kind, approximation, frames)
        self.module.sequence.append(("motion", len(self.module.motions)))
        self.module.motions.append((kind, target, auxiliary, tuple(t.text.upper() for t in approximation),
                                    self.token(word)))

    _spline_motion = _motion

    def check_motion_words(self, kind: str, approximation: list[Token], frames: list[Token]) -> None:
        for tok in approximation:
            word = tok.text.upper()
            if kind.startswith(("LIN", "CIRC")) and word == "C_PTP":
                self.problem(tok.line, tok.column, f"{kind} takes C_DIS, C_ORI or C_VEL, not C_PTP")
            elif kind.startswith("S") and word not in ("C_SPL", "C_DIS", "C_PTP"):
                self.problem(tok.line, tok.column, f"{kind} is approximated with C_SPL")
            elif not kind.startswith("S") and word == "C_SPL":
                self.problem(tok.line, tok.column, f"C_SPL approximates spline motions, not {kind}")
        for tok in frames:
            if not kind.endswith("_REL") or tok.text.upper().replace(" ", "") not in ("#BASE", "#TOOL"):
                self.problem(tok.line, tok.column, f"{tok.text} after {kind}: only a _REL motion takes #BASE or #TOOL")

    def _wait_sec(self, tree: Tree) -> None:
        expr = self.expr(tree.children[2])
        self.read(expr)
        self.module.waits.append(expr)

    def _for_head(self, tree: Tree) -> None:
        variable = tree.children[1]
        self.refer(variable.value, self.token(variable), routine=False)
        for child in tree.children[2:]:
            if isinstance(child, Tree):
                self.read(self.expr(child))

    def _label(self, tree: Tree) -> None:
        name = tree.children[0]
        self.routine.labels[name.value.upper()] = self.line.at(name)

    def _goto(self, tree: Tree) -> None:
        name = tree.children[1]
        self.routine.gotos.append((name.value.upper(), *self.line.at(name)))



def _children(tree: Tree, terminal: str) -> list[LarkToken]:
    """The tokens of one terminal type directly under a tree node."""
    return [c for c in tree.children if isinstance(c, LarkToken) and c.type == terminal]


def _constant_or_none(expr: Expr):
    try:
        return constant_value(expr)
    except NotConstant:
        return None


def build_module(syntax: ModuleSyntax) -> Module:
    """The program model of one parsed file."""
    return _Builder(syntax).build()
