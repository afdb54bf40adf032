"""The expression language: parsing, and the NumPy and CasADi backends agreeing with
each other and with hand-written NumPy on random points."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from problems import expressions as ex
from solvers.symbolic import lower_names

N_POINTS = 25
RNG_SEED = 20240611

#: Sampling ranges of the variables used below; each expression keeps to its domain.
DOMAINS = {
    "x": (-2.0, 2.0), "y": (-2.0, 2.0), "a": (-3.0, 3.0), "b": (-3.0, 3.0),
    "z": (0.1, 3.0), "w": (0.1, 3.0),            # positive: log, sqrt, fractional powers
    "s": (-0.95, 0.95),                          # asin, acos
    "eps": (0.05, 1.0),                          # widths of the smooth variants
    "x(tf)": (-2.0, 2.0), "x(t0)": (-2.0, 2.0), "p2.x(t0)": (-2.0, 2.0), "p1.tf": (0.5, 5.0),
    "p2.x(tf)": (-2.0, 2.0), "p1.t0": (0.0, 0.4),
}


def _step(x, width):
    return 0.5 * (1 + np.tanh(x / width))


def _b(v):
    """Truth values as 1.0/0.0, the way both backends return them."""
    return np.asarray(v, dtype=float)


#: (expression, hand-written NumPy of the same, with ``v`` the dict of sampled arrays)
CASES: list[tuple[str, object]] = [
    # every function
    ("sin(x)", lambda v: np.sin(v["x"])),
    ("cos(x)", lambda v: np.cos(v["x"])),
    ("tan(s)", lambda v: np.tan(v["s"])),
    ("asin(s)", lambda v: np.arcsin(v["s"])),
    ("acos(s)", lambda v: np.arccos(v["s"])),
    ("atan(x)", lambda v: np.arctan(v["x"])),
    ("atan2(y, x)", lambda v: np.arctan2(v["y"], v["x"])),
    ("sinh(x)", lambda v: np.sinh(v["x"])),
    ("cosh(x)", lambda v: np.cosh(v["x"])),
    ("tanh(x)", lambda v: np.tanh(v["x"])),
    ("exp(x)", lambda v: np.exp(v["x"])),
    ("log(z)", lambda v: np.log(v["z"])),
    ("sqrt(z)", lambda v: np.sqrt(v["z"])),
    ("abs(x)", lambda v: np.abs(v["x"])),
    ("min(x, y)", lambda v: np.minimum(v["x"], v["y"])),
    ("min(x, y, a, b, z, w, s, eps)",
     lambda v: np.min([v[k] for k in ("x", "y", "a", "b", "z", "w", "s", "eps")], axis=0)),
    ("max(x, y)", lambda v: np.maximum(v["x"], v["y"])),
    ("max(x, y, a)", lambda v: np.maximum(np.maximum(v["x"], v["y"]), v["a"])),
    ("sign(x)", lambda v: np.sign(v["x"])),
    ("sign(x - x)", lambda v: np.zeros_like(v["x"])),
    ("if(x < y, a, b)", lambda v: np.where(v["x"] < v["y"], v["a"], v["b"])),
    ("smooth_abs(x, eps)", lambda v: np.sqrt(v["x"] ** 2 + v["eps"] ** 2)),
    ("smooth_max(a, b, eps)",
     lambda v: 0.5 * (v["a"] + v["b"] + np.sqrt((v["a"] - v["b"]) ** 2 + v["eps"] ** 2))),
    ("smooth_min(a, b, eps)",
     lambda v: 0.5 * (v["a"] + v["b"] - np.sqrt((v["a"] - v["b"]) ** 2 + v["eps"] ** 2))),
    ("smooth_step(x, eps)", lambda v: _step(v["x"], v["eps"])),
    ("smooth_if(x, a, b, eps)", lambda v: v["a"] + (v["b"] - v["a"]) * _step(v["x"], v["eps"])),
    ("deg(x)", lambda v: v["x"] * math.pi / 180),
    ("deg(180)", lambda v: np.full_like(v["x"], math.pi)),
    # constants
    ("pi*x + e", lambda v: math.pi * v["x"] + math.e),
    # precedence and associativity
    ("x + y*a", lambda v: v["x"] + v["y"] * v["a"]),
    ("x*y + a", lambda v: v["x"] * v["y"] + v["a"]),
    ("x - y - a", lambda v: (v["x"] - v["y"]) - v["a"]),
    ("x - (y - a)", lambda v: v["x"] - (v["y"] - v["a"])),
    ("x / z / w", lambda v: (v["x"] / v["z"]) / v["w"]),
    ("x / z * w", lambda v: (v["x"] / v["z"]) * v["w"]),
    ("(x + y) * a", lambda v: (v["x"] + v["y"]) * v["a"]),
    ("z ^ w ^ 0.5", lambda v: v["z"] ** (v["w"] ** 0.5)),       # right-associative
    ("(z ^ w) ^ 0.5", lambda v: (v["z"] ** v["w"]) ** 0.5),
    ("z ** w", lambda v: v["z"] ** v["w"]),
    ("2 ^ 3 ^ 2 + 0*x", lambda v: np.full_like(v["x"], 512.0)),
    ("-x^2", lambda v: -(v["x"] ** 2)),                           # unary minus binds looser than ^
    ("-x^2 + x^2", lambda v: np.zeros_like(v["x"])),
    ("(-x)^2", lambda v: v["x"] ** 2),
    ("-2^2 + 0*x", lambda v: np.full_like(v["x"], -4.0)),
    ("z^-1", lambda v: 1 / v["z"]),
    ("z^-w", lambda v: v["z"] ** -v["w"]),
    ("x^3", lambda v: v["x"] ** 3),
    ("x^4 - x^2", lambda v: v["x"] ** 4 - v["x"] ** 2),
    ("x*-y", lambda v: v["x"] * -v["y"]),
    ("--x", lambda v: v["x"]),
    ("+x - -y", lambda v: v["x"] + v["y"]),
    ("-sin(x)^2", lambda v: -(np.sin(v["x"]) ** 2)),
    ("2*x^2/z", lambda v: 2 * v["x"] ** 2 / v["z"]),
    ("1.5e-1*x + .5 + 1. + 2E2", lambda v: 0.15 * v["x"] + 0.5 + 1.0 + 200.0),
    # comparisons, the condition of if(), and/or/not
    ("x < y", lambda v: _b(v["x"] < v["y"])),
    ("x <= y", lambda v: _b(v["x"] <= v["y"])),
    ("x > y", lambda v: _b(v["x"] > v["y"])),
    ("x >= y", lambda v: _b(v["x"] >= v["y"])),
    ("x == x", lambda v: np.ones_like(v["x"])),
    ("x != x", lambda v: np.zeros_like(v["x"])),
    ("x != y", lambda v: _b(v["x"] != v["y"])),
    ("x <= x", lambda v: np.ones_like(v["x"])),
    ("if(x + 1 > y*2, 1, 0)", lambda v: _b(v["x"] + 1 > v["y"] * 2)),   # arithmetic binds tighter
    ("if(x < y and y < a, 1, 0)", lambda v: _b((v["x"] < v["y"]) & (v["y"] < v["a"]))),
    ("if(x < y or y < a, 1, 0)", lambda v: _b((v["x"] < v["y"]) | (v["y"] < v["a"]))),
    ("if(not x < y, 1, 0)", lambda v: _b(~(v["x"] < v["y"]))),
    ("if(x < 0 or y < 0 and a < 0, 1, 0)",                           # and binds tighter than or
     lambda v: _b((v["x"] < 0) | ((v["y"] < 0) & (v["a"] < 0)))),
    ("if((x < 0 or y < 0) and a < 0, 1, 0)",
     lambda v: _b(((v["x"] < 0) | (v["y"] < 0)) & (v["a"] < 0))),
    ("if(not x < 0 and y < 0, 1, 0)", lambda v: _b((~(v["x"] < 0)) & (v["y"] < 0))),
    ("if(not not x < 0, 1, 0)", lambda v: _b(v["x"] < 0)),
    ("if(x < y, if(a < b, 1, 2), 3)",
     lambda v: np.where(v["x"] < v["y"], np.where(v["a"] < v["b"], 1.0, 2.0), 3.0)),
    ("if(x > 0, sqrt(z), -x)", lambda v: np.where(v["x"] > 0, np.sqrt(v["z"]), -v["x"])),
    # endpoint values and phase-qualified names
    ("x(tf) - x(t0)", lambda v: v["x(tf)"] - v["x(t0)"]),
    ("p2.x(t0) + p1.tf", lambda v: v["p2.x(t0)"] + v["p1.tf"]),
    ("p1.tf - p1.t0 + 2*p2.x(tf)^2", lambda v: v["p1.tf"] - v["p1.t0"] + 2 * v["p2.x(tf)"] ** 2),
]


@pytest.fixture(scope="module")
def points() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(RNG_SEED)
    return {k: rng.uniform(lo, hi, N_POINTS) for k, (lo, hi) in DOMAINS.items()}


def _numpy(tree: ex.Node, v: dict[str, np.ndarray]) -> np.ndarray:
    out = ex.evaluate(tree, v)
    return np.broadcast_to(np.asarray(out, dtype=float), (N_POINTS,))


def _casadi(tree: ex.Node, v: dict[str, np.ndarray]) -> np.ndarray:
    """Lower to an SX graph over symbols named like the keys, then evaluate point by point."""
    used = sorted({ex.to_text(n) for n in ex.walk(tree) if isinstance(n, (ex.Name, ex.Endpoint))}
                  - set(ex.BUILTIN_CONSTANTS))
    symbols = {k: ca.SX.sym(k.replace(".", "_").replace("(", "_").replace(")", "")) for k in used}
    expr = lower_names(tree, symbols)
    f = ca.Function("f", [symbols[k] for k in used], [ca.SX(expr)])
    return np.array([float(f.call([v[k][i] for k in used])[0]) for i in range(N_POINTS)])


def test_cases_cover_every_function():
    used = {n.func for text, _ in CASES for n in ex.walk(ex.parse(text)) if isinstance(n, ex.Call)}
    assert used == set(ex.FUNCTIONS)


@pytest.mark.parametrize("text, expected", CASES, ids=[c[0] for c in CASES])
def test_numpy_casadi_and_hand_written_agree(text, expected, points):
    tree = ex.parse(text)
    want = np.broadcast_to(np.asarray(expected(points), dtype=float), (N_POINTS,))
    got_np = _numpy(tree, points)
    got_ca = _casadi(tree, points)
    assert np.all(np.isfinite(want)), "the sample domains should keep every case finite"
    np.testing.assert_allclose(got_np, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got_ca, want, rtol=1e-12, atol=1e-12)


def test_conditions_take_both_branches_on_the_sample(points):
    """The random points exercise both outcomes of the comparisons used above."""
    for key_a, key_b in (("x", "y"), ("y", "a"), ("a", "b")):
        less = points[key_a] < points[key_b]
        assert less.any() and (~less).any()


# ------------------------------------------------------------------ tree shapes
def test_unary_minus_applies_to_the_power():
    tree = ex.parse("-x^2")
    assert isinstance(tree, ex.Unary) and tree.op == "-"
    assert isinstance(tree.operand, ex.Binary) and tree.operand.op == "^"
    assert ex.evaluate("-x^2", {"x": 3.0}) == -9.0


def test_power_is_right_associative_and_accepts_signed_exponents():
    assert ex.to_text(ex.parse("a^b^c")) == "(a ^ (b ^ c))"
    assert ex.to_text(ex.parse("a**b^c")) == "(a ^ (b ^ c))"
    assert ex.evaluate("2^3^2", {}) == 512.0
    assert ex.evaluate("2^-1", {}) == 0.5
    assert ex.evaluate("2^-2^2", {}) == 2.0 ** -4


def test_negative_literals_fold_but_keep_their_sign():
    tree = ex.parse("-3")
    assert tree == ex.Num(1, -3.0)
    assert ex.evaluate("-3^2", {}) == -9.0
    assert ex.evaluate("(-3)^2", {}) == 9.0


def test_endpoint_and_qualified_name_nodes():
    assert ex.parse("x(tf)") == ex.Endpoint(1, "x", "tf", None)
    assert ex.parse("p2.x(t0)") == ex.Endpoint(1, "x", "t0", "p2")
    assert ex.parse("p1.tf") == ex.Name(1, "tf", "p1")
    tree = ex.parse("p1.tf + x(tf) - p2.x(t0)")
    assert [ex.to_text(n) for n in ex.endpoints(tree)] == ["x(tf)", "p2.x(t0)"]
    assert [n.qualified for n in ex.names(tree)] == ["p1.tf"]


def test_endpoint_needs_t0_or_tf():
    with pytest.raises(ex.ExpressionError, match="unknown function 'x'") as err:
        ex.parse("x(t)")
    assert err.value.column == 1
    with pytest.raises(ex.ExpressionError, match=r"must be an endpoint value such as p2\.x\(tf\)"):
        ex.parse("p2.x(1)")


def test_comparisons_do_not_chain():
    with pytest.raises(ex.ExpressionError, match="chained comparisons") as err:
        ex.parse("0 < x < 1")
    assert err.value.column == 7
    assert ex.evaluate("if(0 < x and x < 1, 1, 2)", {"x": 0.5}) == 1.0


def test_to_text_is_fully_parenthesised_and_reparses():
    text = "-x^2 + if(not a < b or c >= d, p1.tf, x(tf)) * min(1, 2, 3) / -2"
    tree = ex.parse(text)
    rendered = ex.to_text(tree)
    assert rendered == ("((-(x ^ 2.0)) + ((if(((not (a < b)) or (c >= d)), p1.tf, x(tf)) * "
                        "min(1.0, 2.0, 3.0)) / (-2.0)))")
    assert ex.to_text(ex.parse(rendered)) == rendered


def test_negative_zero_round_trips():
    """(-0)^-2 is +inf; rendering -0.0 without parentheses made it -(0^-2) = -inf."""
    tree = ex.parse("(-0)^(-2)")
    assert ex.evaluate(tree, {}) == math.inf
    assert ex.evaluate(ex.to_text(tree), {}) == math.inf


@pytest.mark.parametrize("text, column, message", [
    ("x + * y", 5, "expected a number, a name or '('"),
    ("sin(x", 6, "expected ')' or ','"),
    ("sin x", 5, "unexpected 'x'"),
    ("(x + 1", 7, "expected ')'"),
    ("x +", 4, "found end of expression"),
    ("foo(x)", 1, "unknown function 'foo'"),
    ("sqr(x)", 1, "(did you mean 'sqrt'?)"),
    ("atan2(x)", 1, "atan2() takes 2 arguments, got 1"),
    ("min(x)", 1, "min() takes 2 to 8 arguments, got 1"),
    ("if(x, 1)", 1, "if() takes 3 arguments, got 2"),
    ("smooth_if(x, 1, 2)", 1, "smooth_if() takes 4 arguments, got 3"),
    ("x and", 6, "found end of expression"),
    ("and x", 1, "'and' needs an operand"),
    ("a.b.c", 4, "only one '.' is allowed"),
    ("a.", 3, "expected a name after '.'"),
    ("1.2.3", 4, "unexpected '.3'"),
    ("2x", 2, "unexpected 'x'"),
    ("", 1, "empty expression"),
    ("   ", 1, "empty expression"),
    ("x = 1", 3, "unexpected character '='"),
    ("x % 2", 3, "unexpected character '%'"),
])
def test_syntax_errors_have_columns(text, column, message):
    with pytest.raises(ex.ExpressionError) as err:
        ex.parse(text)
    assert err.value.column == column
    assert message in err.value.describe()
    assert f"at column {column}" in str(err.value)


def test_division_and_power_of_constants_follow_ieee():
    """Constant subexpressions are plain floats; they must not raise where NumPy/CasADi give inf/nan."""
    assert ex.evaluate("1/0", {}) == math.inf
    assert ex.evaluate("-1/0", {}) == -math.inf
    assert math.isnan(ex.evaluate("0/0", {}))
    assert ex.evaluate("0^-1", {}) == math.inf
    assert math.isnan(ex.evaluate("(-8)^(1/3)", {}))
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [lower_names(ex.parse("x + 1/(1 - 1) + 0^-1"), {"x": x})])
    assert float(f(1.0)) == math.inf


def test_evaluate_reports_unknown_names_with_a_hint():
    with pytest.raises(ex.ExpressionError, match=r"unknown name 'rh0' at column 5 \(did you mean 'rho'\?\)"):
        ex.evaluate("2 + rh0", {"rho": 1.0, "v": 2.0})


def test_suggest():
    assert ex.suggest("rh0", ["rho", "v"]) == " (did you mean 'rho'?)"
    assert ex.suggest("dynamcis", ["dynamics", "states"]) == " (did you mean 'dynamics'?)"
    assert ex.suggest("X", ["x", "y"]) == " (did you mean 'x'?)"
    assert ex.suggest("w", ["e", "h"]) == ""          # replacing the whole name is no typo
    assert ex.suggest("velocity", ["h", "m"]) == ""
    assert ex.suggest("a" * 5000, ["a", "b"]) == ""


def test_deep_trees_lower_without_recursion():
    """lower() walks with an explicit stack: a long flat chain (depth ~ 6000) is fine."""
    text = "+".join(["x"] * 6000)
    assert ex.evaluate(text, {"x": 1.0}) == 6000.0
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [lower_names(ex.parse(text), {"x": x})])
    assert float(f(0.5)) == 3000.0


# --------------------------------------------------------- random trees (hypothesis)
VARS = ("x", "y", "z")
UNARY_FUNCS = ("sin", "cos", "tan", "atan", "sinh", "cosh", "tanh", "exp", "log", "sqrt", "abs", "sign",
               "asin", "acos", "deg")
NUMBERS = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False) | \
    st.sampled_from([0.0, -0.0, 1.0, -1.0, 2.0, 0.5, 3.0])


def _leaf() -> st.SearchStrategy[ex.Node]:
    return st.one_of(
        NUMBERS.map(lambda v: ex.Num(1, v)),
        st.sampled_from(VARS).map(lambda n: ex.Name(1, n)),
        st.sampled_from(["pi", "e"]).map(lambda n: ex.Name(1, n)),
        st.just(ex.Name(1, "tf", "p1")),
        st.just(ex.Endpoint(1, "x", "tf", None)),
        st.just(ex.Endpoint(1, "x", "t0", "p2")),
    )


def _extend(children: st.SearchStrategy[ex.Node]) -> st.SearchStrategy[ex.Node]:
    arith = st.sampled_from(["+", "-", "*", "/", "^"])
    compare = st.sampled_from(["<", "<=", ">", ">=", "==", "!="])
    cond = st.one_of(
        st.tuples(compare, children, children).map(lambda t: ex.Binary(1, t[0], t[1], t[2])),
    )
    cond = st.one_of(
        cond,
        st.tuples(st.sampled_from(["and", "or"]), cond, cond).map(lambda t: ex.Binary(1, t[0], t[1], t[2])),
        cond.map(lambda c: ex.Unary(1, "not", c)),
    )
    return st.one_of(
        st.tuples(arith, children, children).map(lambda t: ex.Binary(1, t[0], t[1], t[2])),
        children.map(lambda c: ex.Unary(1, "-", c)),
        st.tuples(st.sampled_from(UNARY_FUNCS), children).map(lambda t: ex.Call(1, t[0], (t[1],))),
        st.tuples(st.sampled_from(["min", "max"]), st.lists(children, min_size=2, max_size=4))
        .map(lambda t: ex.Call(1, t[0], tuple(t[1]))),
        st.tuples(children, children).map(lambda t: ex.Call(1, "atan2", t)),
        st.tuples(cond, children, children).map(lambda t: ex.Call(1, "if", t)),
        st.tuples(st.sampled_from(["smooth_abs", "smooth_step"]), children, children)
        .map(lambda t: ex.Call(1, t[0], (t[1], t[2]))),
        st.tuples(st.sampled_from(["smooth_max", "smooth_min"]), children, children, children)
        .map(lambda t: ex.Call(1, t[0], (t[1], t[2], t[3]))),
        st.tuples(children, children, children, children).map(lambda t: ex.Call(1, "smooth_if", t)),
    )


TREES = st.recursive(_leaf(), _extend, max_leaves=12)
POINT = st.fixed_dictionaries({k: st.floats(-3, 3) for k in VARS + ("p1.tf", "x(tf)", "p2.x(t0)")})


def _value(tree: ex.Node, values) -> float:
    with np.errstate(all="ignore"):
        return float(np.asarray(ex.evaluate(tree, values), dtype=float))


def _near_discontinuity(tree: ex.Node, values, tol: float) -> bool:
    """Whether a comparison, sign(), if(), truth value, pole (division by ~0, zero widths,
    0^negative) or atan2 branch cut is decided by less than ``tol`` at this point: there a
    last-bit difference between libm implementations (or CasADi folding -0.0 to 0.0) may
    legitimately flip the result."""
    def near_zero(node: ex.Node) -> bool:
        v = _value(node, values)
        return not math.isfinite(v) or abs(v) <= tol

    for n in ex.walk(tree):
        if isinstance(n, ex.Binary) and n.op in ("<", "<=", ">", ">=", "==", "!="):
            d = _value(n.left, values) - _value(n.right, values)
            if not math.isfinite(d) or abs(d) <= tol:
                return True
        elif isinstance(n, ex.Binary) and n.op in ("and", "or"):
            if near_zero(n.left) or near_zero(n.right):
                return True
        elif isinstance(n, ex.Unary) and n.op == "not":
            if near_zero(n.operand):
                return True
        elif isinstance(n, ex.Call) and n.func in ("sign", "if"):
            if near_zero(n.args[0]):
                return True
        elif isinstance(n, ex.Binary) and n.op == "/" or isinstance(n, ex.Call) and n.func == "smooth_step":
            if near_zero(n.right if isinstance(n, ex.Binary) else n.args[1]):   # a pole: +-inf
                return True
        elif isinstance(n, ex.Binary) and n.op == "^":
            if near_zero(n.left):
                return True
        elif isinstance(n, ex.Call) and n.func == "smooth_if":
            if near_zero(n.args[3]):
                return True
        elif isinstance(n, ex.Call) and n.func == "atan2":
            if near_zero(n.args[0]) and _value(n.args[1], values) <= tol:
                return True
    return False


def _scale(tree: ex.Node, values) -> float:
    """The largest finite magnitude among all subtrees: the scale of rounding differences."""
    subs = [abs(v) for v in (_value(n, values) for n in ex.walk(tree)) if math.isfinite(v)]
    return max(subs, default=0.0)


def _casadi_value(tree: ex.Node, values) -> float:
    keys = sorted(values)
    symbols = {k: ca.SX.sym(f"v{i}") for i, k in enumerate(keys)}
    f = ca.Function("f", [symbols[k] for k in keys], [ca.SX(lower_names(tree, symbols))])
    return float(f.call([values[k] for k in keys])[0])


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tree=TREES, point=POINT)
def test_random_trees_round_trip_and_backends_agree(tree, point):
    text = ex.to_text(tree)
    back = ex.parse(text)
    # The parser folds '-' into literals, so the first round may change the tree; after
    # that the text is a fixed point.
    again = ex.to_text(back)
    assert ex.to_text(ex.parse(again)) == again
    values = {k: np.float64(v) for k, v in point.items()}
    a, b = _value(tree, values), _value(back, values)
    assert a == b or (math.isnan(a) and math.isnan(b)), (text, a, b)
    c = _casadi_value(back, point)
    scale = _scale(back, values)
    tol = 1e-9 * (1.0 + scale)
    if scale > 1e12 or _near_discontinuity(back, values, tol):
        event("not compared: large or near a discontinuity")
        return
    event("compared" if math.isfinite(a) else "not compared: NumPy value not finite")
    if math.isfinite(a):
        # (Not the converse: CasADi simplifies x - x and 0*y to 0 symbolically, so it may be
        # finite where NumPy, computing every step, meets 0*nan.)
        assert math.isfinite(c) and abs(a - c) <= tol, (text, a, c)


def _osa(a: str, b: str) -> int:
    """Reference optimal-string-alignment distance (pure Python), to check rapidfuzz's against."""
    prev2: list[int] = []
    prev = list(range(len(b) + 1))
    for i, ca_ in enumerate(a, 1):
        cur = [i] + [0] * len(b)
        for j, cb in enumerate(b, 1):
            cur[j] = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (ca_ != cb))
            if i > 1 and j > 1 and ca_ == b[j - 2] and a[i - 2] == cb:
                cur[j] = min(cur[j], prev2[j - 2] + 1)
        prev2, prev = prev, cur
    return prev[-1]


def test_suggest_picks_the_closest_by_optimal_string_alignment():
    import random
    rnd = random.Random(7)
    names = ["".join(rnd.choice("abcdxyz_") for _ in range(rnd.randint(3, 12))) for _ in range(200)]
    for name in names[:40]:
        typo = name[:1] + name[2:1:-1] + name[1:2] + name[3:] if len(name) > 3 else name + "q"
        hint = ex.suggest(typo, names)
        if hint:  # the hint is a candidate at the smallest case-insensitive distance
            picked = hint.split("'")[1]
            best = min(_osa(typo.lower(), c.lower()) for c in names if c != typo)
            assert _osa(typo.lower(), picked.lower()) == best
    assert ex.suggest("gamam", ["gamma", "g"]) == " (did you mean 'gamma'?)"  # a transposition is one edit
    assert ex.suggest("", ["a"]) == ""


@pytest.mark.parametrize("typo, meant", [
    ("sinn", "sin"),     # sin, sinh and sign are one edit away: the name with a key doubled comes first
    ("sqr", "sqrt"),     # ... or with the last key missed
    ("tanhh", "tanh"),
    ("sigm", "sign"),    # then the longest common prefix
    ("smooth_mx", "smooth_max"),
])
def test_suggest_prefers_the_name_cut_or_continued_at_its_end(typo, meant):
    assert ex.suggest(typo, ex.FUNCTIONS) == f" (did you mean '{meant}'?)"


def test_an_unknown_function_suggests_sin_for_sinn():
    with pytest.raises(ex.ExpressionError) as err:
        ex.parse("v*sinn(theta)")
    assert err.value.describe() == "unknown function 'sinn' at column 3 (did you mean 'sin'?)"


def test_suggest_is_bounded():
    """A hostile spec (issue 19, item 1) may hold thousands of long names and thousands of unknown
    ones: only the first MAX_CANDIDATES candidates are looked at, and one validation looks for at most
    MAX_SUGGESTIONS hints."""
    far = [f"n{i:05d}" + "q" * 50 for i in range(ex.MAX_CANDIDATES)]
    assert ex.suggest("target_name", far + ["target_nam"]) == ""  # past the cap
    assert ex.suggest("target_name", ["target_nam"] + far) == " (did you mean 'target_nam'?)"
    with ex.suggestion_budget(3):
        hints = [ex.suggest("rh0", ["rho"]) for _ in range(5)]
        with ex.suggestion_budget(100):  # a nested block shares the outer budget
            assert ex.suggest("rh0", ["rho"]) == ""
    assert hints == [" (did you mean 'rho'?)"] * 3 + ["", ""]
    assert ex.suggest("rh0", ["rho"]) == " (did you mean 'rho'?)"  # outside a budget: no count
