"""The safe expression language of problem specs.

User text is *parsed* into a small immutable syntax tree by a hand-written
tokenizer and recursive-descent parser; nothing a client sends is ever handed
to ``eval``, ``exec`` or a computer-algebra system.  Backends (NumPy here,
CasADi in ``solvers``) walk the tree with :func:`lower`.

Grammar (precedence low to high)::

    expr     := or_expr
    or_expr  := and_expr ("or" and_expr)*
    and_expr := not_expr ("and" not_expr)*
    not_expr := "not" not_expr | compare
    compare  := sum (("<" | "<=" | ">" | ">=" | "==" | "!=") sum)?
    sum      := product (("+" | "-") product)*
    product  := unary (("*" | "/") unary)*
    unary    := ("-" | "+") unary | power
    power    := atom (("^" | "**") unary)?          # right-associative
    atom     := NUMBER | NAME ("." NAME)? call? | "(" expr ")"
    call     := "(" [expr ("," expr)*] ")"

``name(t0)`` / ``name(tf)`` and ``phase.name(t0|tf)`` are endpoint values;
comparisons and logic are only meaningful as the condition of ``if``.

A spec's tables (``tables:``, :mod:`problems.tables`) are functions too: :func:`parse` takes
their names and numbers of arguments (``functions``), so ``CD0(M)`` parses to a :class:`Call`
like ``sin(M)``, and :func:`lower` asks ``resolve`` for the function of a call that is not a
builtin (a NumPy or CasADi function of the table, never text to run).
"""

from __future__ import annotations

import itertools
import math
import re
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator, Mapping

from rapidfuzz import fuzz, process
from rapidfuzz.distance import OSA, Prefix

MAX_LENGTH = 20_000
MAX_DEPTH = 80
MAX_NODES = 20_000
MAX_LITERAL_CHARS = 40
MAX_LITERAL_MAGNITUDE = 1e30
MAX_NAME = 64  # the longest identifier a spec may define
MAX_CANDIDATES = 2000  # names a "did you mean" hint is looked for among (the first ones given)
MAX_SUGGESTIONS = 100  # hints one validation looks for (suggestion_budget); later unknown names get none

#: name -> (minimum arity, maximum arity)
FUNCTIONS: dict[str, tuple[int, int]] = {
    "sin": (1, 1), "cos": (1, 1), "tan": (1, 1),
    "asin": (1, 1), "acos": (1, 1), "atan": (1, 1), "atan2": (2, 2),
    "sinh": (1, 1), "cosh": (1, 1), "tanh": (1, 1),
    "exp": (1, 1), "log": (1, 1), "sqrt": (1, 1), "abs": (1, 1),
    "min": (2, 8), "max": (2, 8), "sign": (1, 1),
    "if": (3, 3),
    # Smooth variants for Newton-type solvers; the last argument is a width.
    "smooth_abs": (2, 2),      # sqrt(x^2 + eps^2)
    "smooth_max": (3, 3),      # 0.5*(a + b + sqrt((a-b)^2 + eps^2))
    "smooth_min": (3, 3),
    "smooth_step": (2, 2),     # 0.5*(1 + tanh(x/width)), 0 below, 1 above
    "smooth_if": (4, 4),       # smooth_if(x, a, b, width): a for x<0, b for x>0
    "deg": (1, 1),             # degrees to radians, for readable bounds
}
BUILTIN_CONSTANTS = {"pi": math.pi, "e": math.e}
ENDPOINTS = ("t0", "tf")
KEYWORDS = {"and", "or", "not"}


class ExpressionError(ValueError):
    """A problem in an expression, with its 1-based column."""

    def __init__(self, message: str, column: int | None = None, hint: str = ""):
        self.message = message
        self.column = column
        self.hint = hint
        super().__init__(self.describe())

    def describe(self) -> str:
        where = "" if self.column is None else f" at column {self.column}"
        return f"{self.message}{where}{self.hint}"


# --------------------------------------------------------------------- syntax tree
@dataclass(frozen=True)
class Node:
    col: int


@dataclass(frozen=True)
class Num(Node):
    value: float


@dataclass(frozen=True)
class Name(Node):
    """A symbol: ``name`` or ``phase.name``."""

    name: str
    phase: str | None = None

    @property
    def qualified(self) -> str:
        return f"{self.phase}.{self.name}" if self.phase else self.name


@dataclass(frozen=True)
class Endpoint(Node):
    """A variable's value at the start or end of a phase: ``x(tf)``, ``p2.x(t0)``."""

    name: str
    which: str
    phase: str | None = None


@dataclass(frozen=True)
class Unary(Node):
    op: str  # "-" or "not"
    operand: Node


@dataclass(frozen=True)
class Binary(Node):
    op: str  # + - * / ^ < <= > >= == != and or
    left: Node
    right: Node


@dataclass(frozen=True)
class Call(Node):
    func: str
    args: tuple[Node, ...]


# ------------------------------------------------------------------------- tokens
_TOKEN = re.compile(
    r"""
    (?P<ws>[ \t\r\n]+)
  | (?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op>\*\*|<=|>=|==|!=|[-+*/^(),.<>])
    """,
    re.VERBOSE | re.ASCII,  # without ASCII, \d would accept other scripts' digits ('\uff11')
)


@dataclass(frozen=True)
class _Tok:
    kind: str
    text: str
    col: int


def _tokenize(text: str) -> list[_Tok]:
    toks: list[_Tok] = []
    pos = 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:
            ch = text[pos]
            col = pos + 1
            if ch in "\"'":
                raise ExpressionError("strings are not allowed", col)
            if ch in "[]{}":
                raise ExpressionError(f"'{ch}' is not allowed (no subscripts, lists or sets)", col)
            if ord(ch) > 127:
                hint = _ascii_lookalike(ch)
                extra = f" (looks like '{hint}')" if hint else ""
                raise ExpressionError(
                    f"non-ASCII character U+{ord(ch):04X}{extra}; names and operators must be ASCII", col)
            raise ExpressionError(f"unexpected character {ch!r}", col)
        kind = m.lastgroup
        if kind != "ws":
            toks.append(_Tok(kind, m.group(), pos + 1))
        pos = m.end()
    toks.append(_Tok("end", "", len(text) + 1))
    return toks


def _ascii_lookalike(ch: str) -> str | None:
    import unicodedata

    folded = unicodedata.normalize("NFKC", ch)
    if folded.isascii() and folded.strip():
        return folded
    table = {"\u2212": "-", "\u00d7": "*", "\u00b7": "*", "\u2013": "-", "\u2014": "-",
             "\u0430": "a", "\u0435": "e", "\u043e": "o", "\u0440": "p", "\u0441": "c",
             "\u0445": "x", "\u03c1": "rho", "\u03b1": "alpha", "\u03b2": "beta",
             "\u03b3": "gamma", "\u03c0": "pi", "\u03c8": "psi", "\u03b8": "theta"}
    return table.get(ch)


# ------------------------------------------------------------------------- parser
class _Parser:
    def __init__(self, text: str, functions: Mapping[str, int] | None = None):
        self.functions = functions or {}
        self.toks = _tokenize(text)
        self.i = 0
        self.depth = 0
        self.nodes = 0

    # helpers
    def peek(self) -> _Tok:
        return self.toks[self.i]

    def take(self) -> _Tok:
        tok = self.toks[self.i]
        self.i += 1
        return tok

    def accept(self, *texts: str) -> _Tok | None:
        tok = self.peek()
        if tok.kind in ("op", "name") and tok.text in texts:
            self.i += 1
            return tok
        return None

    def expect(self, text: str, what: str) -> _Tok:
        tok = self.peek()
        if tok.text != text or tok.kind not in ("op", "name"):
            found = "end of expression" if tok.kind == "end" else repr(tok.text)
            raise ExpressionError(f"expected {what}, found {found}", tok.col)
        return self.take()

    def node(self, node: Node) -> Node:
        self.nodes += 1
        if self.nodes > MAX_NODES:
            raise ExpressionError(f"expression has more than {MAX_NODES} terms", node.col)
        return node

    def enter(self, col: int) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise ExpressionError(f"expression nested deeper than {MAX_DEPTH} levels", col)

    # grammar
    def parse(self) -> Node:
        tree = self.or_expr()
        tok = self.peek()
        if tok.kind != "end":
            raise ExpressionError(f"unexpected {tok.text!r}", tok.col)
        return tree

    def or_expr(self) -> Node:
        left = self.and_expr()
        while (tok := self.accept("or")) is not None:
            left = self.node(Binary(tok.col, "or", left, self.and_expr()))
        return left

    def and_expr(self) -> Node:
        left = self.not_expr()
        while (tok := self.accept("and")) is not None:
            left = self.node(Binary(tok.col, "and", left, self.not_expr()))
        return left

    def not_expr(self) -> Node:
        if (tok := self.accept("not")) is not None:
            self.enter(tok.col)
            operand = self.not_expr()
            self.depth -= 1
            return self.node(Unary(tok.col, "not", operand))
        return self.compare()

    def compare(self) -> Node:
        left = self.sum()
        if (tok := self.accept("<", "<=", ">", ">=", "==", "!=")) is not None:
            right = self.sum()
            if self.peek().text in ("<", "<=", ">", ">=", "==", "!="):
                raise ExpressionError("chained comparisons are not allowed; use 'and'", self.peek().col)
            return self.node(Binary(tok.col, tok.text, left, right))
        return left

    def sum(self) -> Node:
        left = self.product()
        while (tok := self.accept("+", "-")) is not None:
            left = self.node(Binary(tok.col, tok.text, left, self.product()))
        return left

    def product(self) -> Node:
        left = self.unary()
        while (tok := self.accept("*", "/")) is not None:
            left = self.node(Binary(tok.col, tok.text, left, self.unary()))
        return left

    def unary(self) -> Node:
        if (tok := self.accept("-", "+")) is not None:
            self.enter(tok.col)
            operand = self.unary()
            self.depth -= 1
            if tok.text == "+":
                return operand
            if isinstance(operand, Num):
                return self.node(Num(tok.col, -operand.value))
            return self.node(Unary(tok.col, "-", operand))
        return self.power()

    def power(self) -> Node:
        base = self.atom()
        if (tok := self.accept("^", "**")) is not None:
            self.enter(tok.col)
            exponent = self.unary()
            self.depth -= 1
            return self.node(Binary(tok.col, "^", base, exponent))
        return base

    def atom(self) -> Node:
        tok = self.take()
        if tok.kind == "num":
            return self.node(Num(tok.col, _literal(tok)))
        if tok.kind == "name":
            return self.name(tok)
        if tok.text == "(":
            self.enter(tok.col)
            inner = self.or_expr()
            self.expect(")", "')'")
            self.depth -= 1
            return inner
        found = "end of expression" if tok.kind == "end" else repr(tok.text)
        raise ExpressionError(f"expected a number, a name or '(', found {found}", tok.col)

    def name(self, tok: _Tok) -> Node:
        if len(tok.text) > MAX_NAME:
            raise ExpressionError(f"name longer than {MAX_NAME} characters", tok.col)
        if tok.text in KEYWORDS:
            raise ExpressionError(f"'{tok.text}' needs an operand", tok.col)
        if tok.text.startswith("__"):
            raise ExpressionError(f"names starting with '__' are not allowed: {tok.text!r}", tok.col)
        phase = None
        name = tok.text
        if self.accept(".") is not None:
            attr = self.take()
            if attr.kind != "name":
                raise ExpressionError("expected a name after '.'", attr.col)
            if len(attr.text) > MAX_NAME:
                raise ExpressionError(f"name longer than {MAX_NAME} characters", attr.col)
            if attr.text.startswith("__"):
                raise ExpressionError(f"names starting with '__' are not allowed: {attr.text!r}", attr.col)
            if self.peek().text == ".":
                raise ExpressionError("only one '.' is allowed (phase.name)", self.peek().col)
            phase, name = tok.text, attr.text
        if self.peek().text == "(" and self.peek().kind == "op":
            open_tok = self.take()
            self.enter(open_tok.col)
            args: list[Node] = []
            if self.peek().text != ")":
                args.append(self.or_expr())
                while self.accept(",") is not None:
                    args.append(self.or_expr())
            self.expect(")", "')' or ','")
            self.depth -= 1
            if phase is None and name in FUNCTIONS:
                lo, hi = FUNCTIONS[name]
                if not lo <= len(args) <= hi:
                    want = str(lo) if lo == hi else f"{lo} to {hi}"
                    raise ExpressionError(
                        f"{name}() takes {want} argument{'s' if hi > 1 else ''}, got {len(args)}", tok.col)
                return self.node(Call(tok.col, name, tuple(args)))
            if phase is None and name in self.functions:
                want_n = self.functions[name]
                if want_n >= 0 and len(args) != want_n:
                    raise ExpressionError(
                        f"table {name}() takes {want_n} argument{'s' if want_n > 1 else ''} (one per axis), "
                        f"got {len(args)}", tok.col)
                return self.node(Call(tok.col, name, tuple(args)))
            if len(args) == 1 and isinstance(args[0], Name) and args[0].phase is None \
                    and args[0].name in ENDPOINTS:
                return self.node(Endpoint(tok.col, name, args[0].name, phase))
            if phase is None:
                raise ExpressionError(f"unknown function '{name}'", tok.col,
                                      suggest(name, [*FUNCTIONS, *self.functions]))
            raise ExpressionError(
                f"'{phase}.{name}(...)' must be an endpoint value such as {phase}.{name}(tf)", tok.col)
        return self.node(Name(tok.col, name, phase))


def _literal(tok: _Tok) -> float:
    if len(tok.text) > MAX_LITERAL_CHARS:
        raise ExpressionError(f"number literal longer than {MAX_LITERAL_CHARS} characters", tok.col)
    value = float(tok.text)
    if not math.isfinite(value) or abs(value) > MAX_LITERAL_MAGNITUDE:
        raise ExpressionError(f"number {tok.text} is out of range (|x| <= {MAX_LITERAL_MAGNITUDE:g})", tok.col)
    return value


def parse(text: str, functions: Mapping[str, int] | None = None) -> Node:
    """Parse an expression; raises :class:`ExpressionError` with a column.

    ``functions`` maps the names of a spec's tables to their numbers of arguments."""
    if not isinstance(text, str):
        raise ExpressionError("an expression must be a string or a number")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"expression longer than {MAX_LENGTH} characters")
    if not text.strip():
        raise ExpressionError("empty expression", 1)
    try:
        return _Parser(text, functions).parse()
    except RecursionError:
        # MAX_DEPTH keeps the parser's own recursion far below Python's limit, but a caller
        # that is itself deep in the stack may still run out: report it, never crash.
        raise ExpressionError("expression nested too deeply") from None


# ------------------------------------------------------------------------ queries
def walk(node: Node) -> Iterable[Node]:
    """All nodes of a tree, iteratively (trees may be deep)."""
    stack = [node]
    while stack:
        n = stack.pop()
        yield n
        if isinstance(n, Unary):
            stack.append(n.operand)
        elif isinstance(n, Binary):
            stack.extend((n.right, n.left))
        elif isinstance(n, Call):
            stack.extend(reversed(n.args))


def names(node: Node) -> list[Name]:
    return [n for n in walk(node) if isinstance(n, Name)]


def endpoints(node: Node) -> list[Endpoint]:
    return [n for n in walk(node) if isinstance(n, Endpoint)]


_suggestions_left: ContextVar[list[int] | None] = ContextVar("suggestions_left", default=None)


@contextmanager
def suggestion_budget(hints: int = MAX_SUGGESTIONS) -> Iterator[None]:
    """Within this block :func:`suggest` looks for at most ``hints`` hints, then gives none: the work
    of one validation is bounded whatever the document holds.  A nested block shares the outer budget."""
    if _suggestions_left.get() is not None:
        yield
        return
    token = _suggestions_left.set([hints])
    try:
        yield
    finally:
        _suggestions_left.reset(token)


def suggest(name: str, candidates: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest candidate, or an empty string.

    Bounded: names longer than :data:`MAX_NAME` get none, only the first :data:`MAX_CANDIDATES`
    candidates are looked at, the distances are rapidfuzz's (C, cut off at the largest distance
    that still counts as a typo), and inside :func:`suggestion_budget` only so many hints are looked for."""
    if not name or len(name) > MAX_NAME:  # no identifier is this long
        return ""
    left = _suggestions_left.get()
    if left is not None:
        if left[0] <= 0:
            return ""
        left[0] -= 1
    pool = [c for c in itertools.islice(candidates, MAX_CANDIDATES)
            if isinstance(c, str) and c != name and len(c) <= MAX_NAME]
    if not pool:
        return ""
    # Changing every character of a name is no typo ('w' -> 'e'): at most a third, and fewer than all.
    limit = min(max(1, len(name) // 3), len(name) - 1)
    # Case-insensitive optimal-string-alignment distance first (X for x is a typo; a transposition
    # counts once), then the exact one ('hh' -> 'h', not 'H1'); among equally close names one that
    # is the name cut or continued at its end ('sinn' -> 'sin', 'sqr' -> 'sqrt': a key doubled or
    # missed), then the longest common prefix (typos are rarely in the first letters: 'sinn' ->
    # 'sinh', not 'sign'), then the same length, then the name.
    lowered = [c.lower() for c in pool]
    low = name.lower()
    near = process.extract(low, lowered, scorer=OSA.distance, score_cutoff=limit, limit=None)
    scored = sorted((d, OSA.distance(name, pool[i]), not (low.startswith(lowered[i]) or lowered[i].startswith(low)),
                     -Prefix.similarity(low, lowered[i]), abs(len(pool[i]) - len(name)), pool[i])
                    for _, d, i in near if abs(len(pool[i]) - len(name)) <= limit)
    if scored:
        return f" (did you mean '{scored[0][5]}'?)"
    close = process.extractOne(name, pool, scorer=fuzz.ratio, score_cutoff=75)
    return f" (did you mean '{close[0]}'?)" if close else ""


def to_text(node: Node, rename: Callable[[Node], str | None] | None = None) -> str:
    """Render a tree back to fully parenthesised source text.

    ``rename`` may replace a :class:`Name` or :class:`Endpoint` by other text
    (returning ``None`` keeps it): how specs are rewritten, e.g. one phase into
    several arcs."""
    if isinstance(node, (Name, Endpoint)) and rename is not None:
        replaced = rename(node)
        if replaced is not None:
            return replaced
    if isinstance(node, Num):
        # copysign: -0.0 needs its parentheses too, or (-0.0)^-2 = inf would come back as -(0^-2) = -inf
        return repr(node.value) if math.copysign(1.0, node.value) > 0 else f"({node.value!r})"
    if isinstance(node, Name):
        return node.qualified
    if isinstance(node, Endpoint):
        prefix = f"{node.phase}." if node.phase else ""
        return f"{prefix}{node.name}({node.which})"
    if isinstance(node, Unary):
        inner = to_text(node.operand, rename)
        return f"(-{inner})" if node.op == "-" else f"(not {inner})"
    if isinstance(node, Binary):
        return f"({to_text(node.left, rename)} {node.op} {to_text(node.right, rename)})"
    if isinstance(node, Call):
        return f"{node.func}({', '.join(to_text(a, rename) for a in node.args)})"
    raise TypeError(node)


# ------------------------------------------------------------------------ lowering
class Ops:
    """The numeric operations a backend provides for :func:`lower`.

    The default implementation works on floats and NumPy arrays; the CasADi
    backend in ``solvers`` overrides what differs.
    """

    def __init__(self) -> None:
        import numpy as np

        self.np = np
        self.funcs: dict[str, Callable[..., Any]] = {
            "sin": np.sin, "cos": np.cos, "tan": np.tan, "asin": np.arcsin, "acos": np.arccos,
            "atan": np.arctan, "atan2": np.arctan2, "sinh": np.sinh, "cosh": np.cosh,
            "tanh": np.tanh, "exp": np.exp, "log": np.log, "sqrt": np.sqrt, "abs": np.abs,
            "sign": np.sign,
        }

    def power(self, a: Any, b: Any) -> Any:
        return self.np.power(a, b)

    # fmin/fmax (a NaN argument is ignored), as in C and CasADi, so both backends agree.
    def fmin(self, a: Any, b: Any) -> Any:
        return self.np.fmin(a, b)

    def fmax(self, a: Any, b: Any) -> Any:
        return self.np.fmax(a, b)

    def where(self, cond: Any, a: Any, b: Any) -> Any:
        return self.np.where(cond, a, b)

    def compare(self, op: str, a: Any, b: Any) -> Any:
        np = self.np
        return {"<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal,
                "==": np.equal, "!=": np.not_equal}[op](a, b)

    def logic(self, op: str, a: Any, b: Any | None = None) -> Any:
        np = self.np
        if op == "not":
            return np.logical_not(a)
        return np.logical_and(a, b) if op == "and" else np.logical_or(a, b)


def lower(node: Node, resolve: Callable[[Node], Any], ops: Ops | None = None) -> Any:
    """Turn a tree into a backend value.

    ``resolve`` maps :class:`Name` and :class:`Endpoint` nodes to values, and a :class:`Call` of
    a table to the table's function.
    Evaluated bottom-up with an explicit stack so deep trees cannot overflow
    Python's recursion limit.
    """
    ops = ops or Ops()
    memo: dict[int, Any] = {}
    stack: list[tuple[Node, bool]] = [(node, False)]
    while stack:
        n, ready = stack.pop()
        if id(n) in memo:
            continue
        children: tuple[Node, ...]
        if isinstance(n, Unary):
            children = (n.operand,)
        elif isinstance(n, Binary):
            children = (n.left, n.right)
        elif isinstance(n, Call):
            children = n.args
        else:
            children = ()
        if children and not ready:
            stack.append((n, True))
            stack.extend((c, False) for c in children)
            continue
        memo[id(n)] = _apply(n, [memo[id(c)] for c in children], resolve, ops)
    return memo[id(node)]


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float))


def _divide(a: float, b: float) -> float:
    """IEEE division of plain numbers (``1/0`` is inf, as in NumPy and CasADi, not an exception)."""
    try:
        return a / b
    except ZeroDivisionError:
        if a != a or a == 0:
            return math.nan
        return math.copysign(math.inf, a) * math.copysign(1.0, b)


def _div(a: Any, b: Any) -> Any:
    return _divide(a, b) if _is_number(a) and _is_number(b) else a / b


def _power(a: float, b: float) -> float:
    """IEEE power of plain numbers: Python's ``**`` raises for ``0**-1`` and is complex for ``(-8)**(1/3)``."""
    import numpy as np

    with np.errstate(all="ignore"):
        return float(np.power(float(a), float(b)))


def _apply(n: Node, args: list[Any], resolve: Callable[[Node], Any], ops: Ops) -> Any:
    if isinstance(n, Num):
        return n.value
    if isinstance(n, (Name, Endpoint)):
        return resolve(n)
    if isinstance(n, Unary):
        return -args[0] if n.op == "-" else ops.logic("not", args[0])
    if isinstance(n, Binary):
        a, b = args
        op = n.op
        if op == "+":
            return a + b
        if op == "-":
            return a - b
        if op == "*":
            return a * b
        if op == "/":
            return _div(a, b)
        if op == "^":
            return _power(a, b) if _is_number(a) and _is_number(b) else ops.power(a, b)
        if op in ("and", "or"):
            return ops.logic(op, a, b)
        return ops.compare(op, a, b)
    assert isinstance(n, Call)
    f = n.func
    if f in ops.funcs:
        return ops.funcs[f](*args)
    if f == "min" or f == "max":
        combine = ops.fmin if f == "min" else ops.fmax
        out = args[0]
        for a in args[1:]:
            out = combine(out, a)
        return out
    if f == "if":
        return ops.where(args[0], args[1], args[2])
    if f == "deg":
        return args[0] * (math.pi / 180.0)
    sqrt = ops.funcs["sqrt"]
    tanh = ops.funcs["tanh"]
    if f == "smooth_abs":
        return sqrt(args[0] * args[0] + args[1] * args[1])
    if f in ("smooth_max", "smooth_min"):
        a, b, eps = args
        root = sqrt((a - b) * (a - b) + eps * eps)
        return 0.5 * (a + b + root) if f == "smooth_max" else 0.5 * (a + b - root)
    if f == "smooth_step":
        return 0.5 * (1 + tanh(_div(args[0], args[1])))
    if f == "smooth_if":
        x, a, b, width = args
        s = 0.5 * (1 + tanh(_div(x, width)))
        return a + (b - a) * s
    # A table: resolve gives its function for this backend.
    return resolve(n)(*args)


def table_arities(values: Mapping[str, Any]) -> dict[str, int]:
    """The functions among ``values`` (objects with an ``arity``, such as a spec's tables)."""
    return {k: int(v.arity) for k, v in values.items() if callable(v) and hasattr(v, "arity")}


def evaluate(text_or_tree: str | Node, values: Mapping[str, Any]) -> Any:
    """Evaluate with NumPy, names looked up (qualified, ``x(tf)`` style) in ``values``; a table
    call ``CD0(M)`` calls ``values['CD0']`` (a :class:`problems.tables.TableFunction`)."""
    tree = parse(text_or_tree, table_arities(values)) if isinstance(text_or_tree, str) else text_or_tree

    def resolve(n: Node) -> Any:
        if isinstance(n, Call):
            fn = values.get(n.func)
            if not callable(fn):
                raise ExpressionError(f"unknown function '{n.func}'", n.col)
            return fn
        key = to_text(n)
        if key in values:
            return values[key]
        if isinstance(n, Name) and n.name in BUILTIN_CONSTANTS and n.phase is None:
            return BUILTIN_CONSTANTS[n.name]
        raise ExpressionError(f"unknown name '{key}'", n.col, suggest(key, values))

    return lower(tree, resolve)
