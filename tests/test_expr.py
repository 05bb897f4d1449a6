"""Tests of the safe expression compiler used by scenario files."""

import ast
import builtins
import contextlib
import functools
import math

import jax

jax.config.update("jax_enable_x64", True)

import hypothesis.strategies as st  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402

from mascot._errors import ScenarioError  # noqa: E402
from mascot._scenario import _expr  # noqa: E402
from mascot._scenario._expr import Expression, ExpressionError, compile_expression  # noqa: E402

SETTINGS = settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
VARIABLES = ("x1", "x2", "t")
PARAMETERS = ("i", "W")
CONSTANTS = {"k": 0.75}

# --------------------------------------------------------------------------------------------
# An independent reference interpreter over the syntax tree, in NumPy float64. With `jitter`,
# every computed value is perturbed by a relative 1e-13 (about 450 ulps) of random sign: how far
# that moves the result measures how much rounding differences between NumPy and XLA (a few ulps
# per operation) can move it, so ill-conditioned points are compared with a matching tolerance.

_NP_FUNCTIONS = {
    **{n: getattr(np, n) for n in ("sin", "cos", "tan", "sinh", "cosh", "tanh", "exp", "log")},
    **{n: getattr(np, n) for n in ("log10", "sqrt", "abs", "arcsin", "arccos", "arctan", "sign")},
    "arctan2": np.arctan2,
    "asin": np.arcsin,
    "acos": np.arccos,
    "atan": np.arctan,
    "atan2": np.arctan2,
    "min": lambda *a: functools.reduce(np.minimum, a),
    "max": lambda *a: functools.reduce(np.maximum, a),
}
_NP_BINARY = {ast.Add: np.add, ast.Sub: np.subtract, ast.Mult: np.multiply}
_NP_BINARY |= {ast.Div: np.divide, ast.Pow: np.power}


def reference(node, env, jitter=None, seen=None):
    """The value of ``node`` at ``env`` in NumPy (each operation's result scaled by
    ``1 +- 1e-13`` with a ``jitter`` generator); each operation's result is appended to
    ``seen``."""
    if isinstance(node, ast.Expression):
        node = node.body
    if isinstance(node, ast.Constant):
        assert type(node.value) in (int, float), f"compiler accepted literal {node.value!r}"
        value = np.float64(node.value)
    elif isinstance(node, ast.Name):
        value = np.float64(env[node.id])
    elif isinstance(node, ast.UnaryOp):
        assert type(node.op) in (ast.UAdd, ast.USub), f"compiler accepted {node.op}"
        value = reference(node.operand, env, jitter, seen)
        value = -value if isinstance(node.op, ast.USub) else value
        if seen is not None:
            seen.append(value)
    else:
        if isinstance(node, ast.BinOp):
            a, b = reference(node.left, env, jitter, seen), reference(node.right, env, jitter, seen)
            value = _NP_BINARY[type(node.op)](a, b)
        elif isinstance(node, ast.Call):
            assert not node.keywords, "compiler accepted keyword arguments"
            args = [reference(arg, env, jitter, seen) for arg in node.args]
            value = np.float64(_NP_FUNCTIONS[node.func.id](*args))
        else:
            raise AssertionError(f"compiler accepted {ast.dump(node)}")
        if jitter is not None:
            value = value * (1 + 1e-13 * jitter.choice([-1.0, 1.0]))
        if seen is not None:
            seen.append(value)
    return value


def _subnormal(values) -> bool:
    """Whether one of ``values`` is subnormal: XLA on CPU flushes it to zero
    (``x1 / (0.001*W)`` at ``W = 2.2e-308`` is 0/0 there), the accepted difference from NumPy
    that ``_floats`` keeps out of the inputs."""
    magnitudes = np.abs(np.asarray(values, dtype=np.float64))
    return bool(np.any((magnitudes > 0.0) & (magnitudes < np.finfo(np.float64).tiny)))


def check_against_reference(expr, tree, envs):
    """Evaluates `expr` at every env, with JAX and with NumPy (`Expression.numpy`), and compares
    both with `reference`. (Eager calls: compiling each random expression with `jax.jit` would
    cost more than it saves.)"""
    for env in envs:
        for evaluate in (expr, expr.numpy):
            check_one(expr, tree, env, evaluate)


def check_one(expr, tree, env, evaluate):
    """`evaluate(values, params)` at one env against `reference`."""
    values = np.array([env[n] for n in expr.variables])
    got = np.asarray(evaluate(values, np.array([env[n] for n in expr.parameters])))
    env = dict(env, k=0.75, pi=math.pi, e=math.e)
    seen: list = []
    with np.errstate(all="ignore"):
        want = reference(tree, env, seen=seen)
        if _subnormal(seen):
            return
        jittered = [reference(tree, env, np.random.default_rng(s)) for s in range(2)]
    if not all(np.isfinite(jittered)) or not np.isfinite(want):
        if all(not np.isfinite(w) for w in jittered) and not np.isfinite(want):
            assert not np.isfinite(got), (expr.text, env, got, want)
        return  # at a singularity or an overflow threshold: nothing to compare
    spread = max(abs(w - want) for w in jittered)
    assert abs(got - want) <= 1e-9 * max(1.0, abs(want)) + spread, (expr.text, env, got, want)


def compile_all(text):
    return compile_expression(text, variables=VARIABLES, parameters=PARAMETERS, constants=CONSTANTS)


def _floats(low, high):
    # XLA on CPU flushes subnormal numbers to zero (so arctan2(1e-310, 0) is 0, not pi/2), an
    # accepted difference from NumPy that is not the compiler's: keep them out of the inputs.
    return st.floats(low, high, allow_subnormal=False)


envs_strategy = st.lists(
    st.fixed_dictionaries(
        {
            "x1": _floats(-3, 3),
            "x2": _floats(-3, 3),
            "t": _floats(0, 10),
            "i": st.integers(1, 6).map(float),
            "W": _floats(-2, 2),
        }
    ),
    min_size=1,
    max_size=1,
)

# --------------------------------------------------------------------------------------------
# Values, gradients, vmap, jit.

_CASES = [
    ("cos(x1)", ("x1",), (), lambda x, p: np.cos(x[0])),
    ("x1*sin(x2)", ("x1", "x2"), (), lambda x, p: x[0] * np.sin(x[1])),
    ("x2**3", ("x1", "x2"), (), lambda x, p: x[1] ** 3),
    ("(0.6 - 0.1*i)*sin(t)", ("t",), ("i",), lambda x, p: (0.6 - 0.1 * p[0]) * np.sin(x[0])),
    ("0.4 - 0.05*i", ("t",), ("i",), lambda x, p: 0.4 - 0.05 * p[0]),
    ("exp(-0.05*t)", ("t",), (), lambda x, p: np.exp(-0.05 * x[0])),
    ("-x1**2", ("x1",), (), lambda x, p: -(x[0] ** 2)),
    ("2**-1 + x1", ("x1",), (), lambda x, p: 0.5 + x[0]),
    ("x1**0.5 + x1**-2", ("x1",), (), lambda x, p: np.sqrt(x[0]) + x[0] ** -2.0),
    ("1e-3*x1 + 1_000", ("x1",), (), lambda x, p: 1e-3 * x[0] + 1000.0),
    ("2**3**2", (), (), lambda x, p: 2.0**9),
    ("x1 - x2 - 1", ("x1", "x2"), (), lambda x, p: x[0] - x[1] - 1),
    ("x1 / x2 / 2", ("x1", "x2"), (), lambda x, p: x[0] / x[1] / 2),
    ("+x1 * -x2", ("x1", "x2"), (), lambda x, p: x[0] * -x[1]),
    (
        "tanh(W*x1) + sinh(x2) - cosh(x1)",
        ("x1", "x2"),
        ("W",),
        lambda x, p: np.tanh(p[0] * x[0]) + np.sinh(x[1]) - np.cosh(x[0]),
    ),  # fmt: skip
    (
        "atan(x1) + arctan(x2) + tan(x1/4)",
        ("x1", "x2"),
        (),
        lambda x, p: np.arctan(x[0]) + np.arctan(x[1]) + np.tan(x[0] / 4),
    ),  # fmt: skip
    (
        "arctan2(x1, x2) + atan2(x2, x1)",
        ("x1", "x2"),
        (),
        lambda x, p: np.arctan2(x[0], x[1]) + np.arctan2(x[1], x[0]),
    ),  # fmt: skip
    (
        "log(abs(x1) + 1) + log10(x2**2 + 1) + sqrt(abs(x2))",
        ("x1", "x2"),
        (),
        lambda x, p: np.log(abs(x[0]) + 1) + np.log10(x[1] ** 2 + 1) + np.sqrt(abs(x[1])),
    ),  # fmt: skip
    (
        "sign(x1) * min(x1, x2) + max(x1, x2, 0.25)",
        ("x1", "x2"),
        (),
        lambda x, p: np.sign(x[0]) * min(x[0], x[1]) + max(x[0], x[1], 0.25),
    ),  # fmt: skip
    (
        "asin(x1/4) + acos(x2/4) + arcsin(0.5) + arccos(0.5)",
        ("x1", "x2"),
        (),
        lambda x, p: np.arcsin(x[0] / 4) + np.arccos(x[1] / 4) + np.arcsin(0.5) + np.arccos(0.5),
    ),  # fmt: skip
    ("pi*e + W*M", ("t",), ("W", "M"), lambda x, p: np.pi * np.e + p[0] * p[1]),
    ("  (x1 +\n  x2)  ", ("x1", "x2"), (), lambda x, p: x[0] + x[1]),
]


@pytest.mark.parametrize("text, variables, parameters, function", _CASES)
def test_values_against_numpy(text, variables, parameters, function):
    expr = compile_expression(text, variables=variables, parameters=parameters)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.uniform(0.1, 3.0, len(variables))
        p = rng.uniform(0.5, 4.0, len(parameters))
        got = expr(jnp.asarray(x), jnp.asarray(p))
        assert got.shape == () and got.dtype == jnp.float64
        np.testing.assert_allclose(got, function(x, p), rtol=1e-12, atol=1e-12)


def test_constants_and_builtin_constants():
    expr = compile_expression("a*t + b - pi", variables=("t",), constants={"a": 2, "b": 0.5})
    assert expr.names_used == frozenset({"a", "b", "t", "pi"})
    assert float(expr(jnp.array([3.0]))) == pytest.approx(6.5 - math.pi)
    assert float(compile_expression("e", variables=())()) == pytest.approx(math.e)


def test_scalar_and_integer_inputs():
    expr = compile_expression("t**2", variables=("t",))
    assert float(expr(3.0)) == 9.0
    out = expr(jnp.array([3]))
    assert out.dtype == jnp.float64 and float(out) == 9.0
    assert expr(jnp.array([3.0], dtype=jnp.float32)).dtype == jnp.float32
    assert compile_expression("2", variables=("t",))(1.0).dtype == jnp.float64


def test_number_instead_of_text():
    assert float(compile_expression(0.4, variables=("t",))(1.0)) == 0.4
    assert float(compile_expression(3, variables=("t",))(1.0)) == 3.0
    assert float(compile_expression(-2.5e-3, variables=("t",))(1.0)) == -2.5e-3
    assert compile_expression(np.float64(0.5), variables=("t",)).text == "0.5"
    assert compile_expression(np.int64(7), variables=("t",)).text == "7"
    for bad in (True, float("inf"), float("nan"), 10**400, 10**5000, None, ["x1"], b"x1"):
        with pytest.raises(ExpressionError):
            compile_expression(bad, variables=("t",))


def test_gradients_analytic():
    expr = compile_expression("x1*sin(x2) + x2**3 + cos(x1)", variables=("x1", "x2"))
    x = jnp.array([0.7, -1.3])
    want = [np.sin(-1.3) - np.sin(0.7), 0.7 * np.cos(-1.3) + 3 * 1.3**2]
    np.testing.assert_allclose(jax.grad(expr)(x), want, rtol=1e-12)
    tau = compile_expression("(0.6 - 0.1*i)*sin(t)", variables=("t",), parameters=("i",))
    np.testing.assert_allclose(jax.grad(tau)(jnp.array([2.0]), jnp.array([3.0])), [0.3 * np.cos(2)])
    np.testing.assert_allclose(
        jax.grad(tau, argnums=1)(jnp.array([2.0]), jnp.array([3.0])), [-0.1 * np.sin(2)]
    )
    # An exact integer power has a finite derivative at zero and for negative bases.
    cube = compile_expression("x1**3", variables=("x1",))
    assert float(jax.grad(cube)(jnp.array([0.0]))[0]) == 0.0
    assert float(jax.grad(cube)(jnp.array([-2.0]))[0]) == 12.0


@pytest.mark.parametrize("text, variables, parameters, function", _CASES)
def test_gradients_finite_differences(text, variables, parameters, function):
    if not variables:
        return
    expr = compile_expression(text, variables=variables, parameters=parameters)
    x = jnp.linspace(0.4, 1.9, len(variables))
    p = jnp.linspace(1.0, 2.0, len(parameters))
    grad = jax.grad(expr)(x, p)
    h = 1e-6
    for k in range(len(variables)):
        dx = jnp.zeros(len(variables)).at[k].set(h)
        fd = (expr(x + dx, p) - expr(x - dx, p)) / (2 * h)
        np.testing.assert_allclose(grad[k], fd, rtol=1e-6, atol=1e-7)


def test_vmap_over_agents_and_jit():
    tau = compile_expression("(0.6 - 0.1*i)*sin(t)", variables=("t",), parameters=("i",))
    agents = jnp.arange(1.0, 5.0)[:, None]
    got = jax.vmap(tau, in_axes=(None, 0))(jnp.array([1.5]), agents)
    np.testing.assert_allclose(got, (0.6 - 0.1 * np.arange(1, 5)) * np.sin(1.5), rtol=1e-14)
    times = jnp.linspace(0.0, 3.0, 7)[:, None]
    grid = jax.vmap(jax.vmap(tau, in_axes=(0, None)), in_axes=(None, 0))(times, agents)
    assert grid.shape == (4, 7)
    np.testing.assert_allclose(jax.jit(tau)(jnp.array([1.5]), agents[2]), got[2], rtol=1e-14)

    @jax.jit
    def apply(expr, t, p):  # an Expression is a pytree without leaves
        return expr(t, p)

    np.testing.assert_allclose(apply(tau, jnp.array([1.5]), agents[2]), got[2], rtol=1e-14)


def test_numpy_broadcasts_over_leading_axes():
    """`Expression.numpy` over (agents, probes) grids equals the JAX evaluation point by point,
    and refuses a last axis of the wrong length."""
    expr = compile_expression(
        "min(x1, 2)*sin(t) + i**2 - x1**3/e + atan2(x1, i) + max(t, x1, i)",
        variables=("t", "x1"),
        parameters=("i",),
    )
    rng = np.random.default_rng(0)
    values, params = rng.normal(size=(1, 7, 2)), rng.normal(size=(4, 1, 1))
    got = expr.numpy(values, params)
    assert got.shape == (4, 7)
    want = [[float(expr(values[0, q], params[a, 0])) for q in range(7)] for a in range(4)]
    np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-14)
    constant = compile_expression("2*pi", variables=(), parameters=("i",))
    np.testing.assert_array_equal(constant.numpy(None, params[:, 0]), np.full(4, 2 * math.pi))
    with pytest.raises(ExpressionError, match=r"params have shape \(4, 1, 1\), expected"):
        compile_expression("i*j", variables=(), parameters=("i", "j")).numpy(None, params)


def test_numpy_integer_powers_are_the_compiled_ones():
    """`x**n` by the same products as `jax.lax.integer_pow`: a check in NumPy of a regressor
    that is 0 in the compiled field finds 0 (with `np.power`, 9 of these 21 probes did not)."""
    expr = compile_expression("x1**3 - x1**2*x1 + x1**-3 - 1/(x1**2*x1)", variables=("x1",))
    probes = np.random.default_rng(0).normal(scale=2.0, size=(21, 1))
    np.testing.assert_array_equal(expr.numpy(probes), np.zeros(21))
    jaxed = np.array([float(expr(p)) for p in probes])
    np.testing.assert_array_equal(jaxed, np.zeros(21))
    cube = compile_expression("x1**7", variables=("x1",))
    np.testing.assert_array_equal(cube.numpy(probes), [float(cube(p)) for p in probes])
    assert float(compile_expression("x1**0", variables=("x1",)).numpy(2.5)) == 1.0


def test_equality_hashing_and_cache():
    a = compile_expression("x1 + W", variables=("x1",), parameters=("W",))
    assert compile_expression("x1 + W", variables=["x1"], parameters=["W"]) is a
    _expr._compile.cache_clear()
    b = compile_expression("x1 + W", variables=("x1",), parameters=("W",))
    assert a is not b and a == b and hash(a) == hash(b)
    assert len({a, b}) == 1
    assert a != compile_expression("x1+W", variables=("x1",), parameters=("W",))
    assert a != compile_expression("x1 + W", variables=("x1", "x2"), parameters=("W",))
    c1 = compile_expression("k*t", variables=("t",), constants={"k": 1.0})
    c2 = compile_expression("k*t", variables=("t",), constants={"k": 2.0})
    assert c1 != c2 and c1 == compile_expression("k*t", variables=("t",), constants={"k": 1})
    assert a.text == "x1 + W" and a.names_used == frozenset({"x1", "W"})
    assert isinstance(a, Expression) and "x1 + W" in repr(a)


def test_call_shape_errors():
    expr = compile_expression("x1 + x2 + W", variables=("x1", "x2"), parameters=("W",))
    with pytest.raises(ExpressionError, match=r"values have shape \(3,\), expected \(2,\)"):
        expr(jnp.zeros(3), jnp.zeros(1))
    with pytest.raises(ExpressionError, match="params missing"):
        expr(jnp.zeros(2))
    with pytest.raises(ExpressionError, match="params have shape"):
        expr(jnp.zeros(2), jnp.zeros((1, 1)))


# --------------------------------------------------------------------------------------------
# Refusals.

_REFUSED = [
    ("__import__('os').system('x')", "attribute access"),
    ("__import__('os')", "dunder name '__import__'"),
    ("__builtins__", "dunder name"),
    ("().__class__", "attribute access"),
    ("x1.real", "attribute access"),
    ("x1[0]", "subscript"),
    ("open('f')", "unknown function 'open'"),
    ("eval('1')", "unknown function 'eval'"),
    ("x1(2)", "'x1' is not a function"),
    ("(lambda: 1)()", "lambda"),
    ("lambda: 1", "lambda"),
    ("[i for i in x]", "list comprehension"),
    ("{i for i in x}", "set comprehension"),
    ("{i: i for i in x}", "dict comprehension"),
    ("sum(i for i in x)", "unknown function 'sum'"),
    ("max(x1, (i for i in x1))", "generator expression"),
    ('f"{x1}"', "f-string"),
    ("(y:=1)", "assignment expression"),
    ("sin(x=1)", "keyword argument 'x' in call of 'sin'"),
    ("sin(**x1)", "keyword argument"),
    ("sin(*x1)", "starred expression"),
    ("1 if x1 else 2", "conditional expression"),
    ("x1 < 2", "comparison"),
    ("x1 == x2", "comparison"),
    ("x1 and x2", "boolean operator 'and'"),
    ("x1 or x2", "boolean operator 'or'"),
    ("not x1", "operator 'not'"),
    ("~x1", "operator '~'"),
    ("x1 ^ 2", "operator '^' is not allowed"),
    ("x1 & 2", "operator '&'"),
    ("x1 | 2", "operator '|'"),
    ("x1 << 2", "operator '<<'"),
    ("x1 // 2", "operator '//'"),
    ("x1 % 2", "operator '%'"),
    ("x1 @ x2", "operator '@'"),
    ("1j", "complex literal"),
    ("2 + 3j", "complex literal"),
    ("'a'", "string literal"),
    ("b'a'", "bytes literal"),
    ("True", "boolean literal"),
    ("None", "None literal"),
    ("...", "Ellipsis literal"),
    ("(x1, x2)", "tuple"),
    ("[x1]", "list"),
    ("{x1}", "set"),
    ("{x1: 1}", "dict"),
    ("await x1", "await"),
    ("(yield x1)", "yield"),
    ("x1[1:2]", "subscript"),
    ("sin", "function 'sin' used without a call"),
    ("sin()", "sin() takes 1 argument(s), got 0"),
    ("sin(x1, x2)", "sin() takes 1 argument(s), got 2"),
    ("max(x1)", "max() takes 2 or more argument(s), got 1"),
    ("arctan2(x1)", "arctan2() takes 2 argument(s)"),
    ("sin(x1)(2)", "call of 'sin(x1)'"),
    ("2(3)", "call of '2'"),
    ("y + x1", "unknown name 'y'"),
    ("1e999", "literal '1e999' is not finite"),
    ("1" + "0" * 400, "is not finite"),
    ("", "empty expression"),
    ("   \n\t ", "empty expression"),
    ("x1 +", "syntax error"),
    ("x1; import os", "syntax error"),
    ("import os", "syntax error"),
    ("x1 = 2", "syntax error"),
    ("x1\x00", "null byte"),
    ("x1 + \ud800", "invalid character"),
    ("x" * 5000, "5000 characters long"),
    ("(" * 100_000 + "x1" + ")" * 100_000, "200002 characters long"),
    ("x1+" * 10_000 + "x1", "characters long"),
    ("(" * 1000 + "x1" + ")" * 1000, "too many nested parentheses"),
    ("-" * 3000 + "x1", "nested too deeply"),
    ("-" * 150 + "x1", "nests deeper than 100 levels"),
    ("max(" + ", ".join(["x1"] * 600) + ")", "more than 500 syntax nodes"),
    ("+".join(["x1"] * 400), "nests deeper than 100 levels"),
    ("x1" + "()" * 1500, "call of"),
]


@pytest.mark.parametrize("text, construct", _REFUSED)
def test_refused(text, construct):
    with pytest.raises(ExpressionError) as info:
        compile_all(text)
    message = str(info.value)
    assert construct in message
    assert "\n" not in message and len(message) < 600
    assert isinstance(info.value, ScenarioError) and isinstance(info.value, ValueError)


def test_message_format():
    with pytest.raises(ExpressionError) as info:
        compile_expression(
            "x1 + y", variables=("x1", "x2", "t"), parameters=("i", "W"), where="agents[2].phi[1]"
        )
    assert str(info.value) == (
        "agents[2].phi[1]: unknown name 'y' in 'x1 + y' (column 5); "
        "allowed names: x1, x2, t, i, W, pi, e"
    )
    assert info.value.column == 5 and info.value.where == "agents[2].phi[1]"
    with pytest.raises(ExpressionError, match=r"'\^' is not allowed.*\(column 3\); use \*\*"):
        compile_all("x1 ^ 2")
    with pytest.raises(ExpressionError, match=r"\(column 9\)"):
        compile_all(" (x1 +\n  y)")
    with pytest.raises(ExpressionError, match=r"'é' .*\(column 5\)"):
        compile_all("x1 + é + x2")
    # The parser would NFKC-normalise a full-width x to x: the raw text is refused first, with
    # the code point named. Offsets count characters.
    with pytest.raises(
        ExpressionError, match=r"non-ASCII character 'ｘ' \(U\+FF58\).*\(column 0\)"
    ):
        compile_all("\uff581 + 1")
    with pytest.raises(ExpressionError, match=r"\(U\+FF11\) in 'x2 \+ x１' \(column 6\)"):
        compile_all("x2 + x\uff11")
    with pytest.raises(ExpressionError, match=r"'xxxx[x.]*' \(column"):
        compile_all("x" * 200 + " + (")


@pytest.mark.parametrize(
    "kwargs, problem",
    [
        (dict(variables="t"), "variables must be a sequence of names"),
        (dict(variables=("t",), parameters="i"), "parameters must be a sequence"),
        (dict(variables=("t", "t")), "'t' is given twice"),
        (dict(variables=("t",), parameters=("t",)), "'t' is given twice"),
        (dict(variables=("t",), constants={"t": 1.0}), "'t' is given twice"),
        (dict(variables=("sin",)), "'sin' is reserved"),
        (dict(variables=("t",), constants={"pi": 3.0}), "'pi' is reserved"),
        (dict(variables=("__x",)), "reserved"),
        (dict(variables=("1t",)), "not a valid identifier"),
        (dict(variables=("lambda",)), "not a valid identifier"),
        (dict(variables=(1,)), "not a valid identifier"),
        (dict(variables=("t",), constants={"a": float("nan")}), "'a' must be finite"),
        (dict(variables=("t",), constants={"a": "1"}), "'a' must be a number"),
        (dict(variables=("t",), constants={"a": True}), "'a' must be a number"),
        (dict(variables=("t",), constants={"a": 10**400}), "'a' must be finite"),
        (dict(variables=("t",), constants=[("a", 1.0)]), "constants must map"),
    ],
)
def test_bad_names(kwargs, problem):
    with pytest.raises(ExpressionError, match=problem) as info:
        compile_expression("t", where="scenario.toml: agents[0].tau", **kwargs)
    assert str(info.value).startswith("scenario.toml: agents[0].tau: ")


# --------------------------------------------------------------------------------------------
# Property-based tests.

_fired: list[str] = []


@contextlib.contextmanager
def nothing_runs():
    """Makes every way of running text fail loudly; `ast.parse` may only build a tree."""

    def forbidden(name):
        def fail(*args, **kwargs):
            _fired.append(name)
            raise AssertionError(f"{name} was called")

        return fail

    real_compile = builtins.compile

    def only_ast(source, filename, mode, flags=0, *args, **kwargs):
        if not flags & ast.PyCF_ONLY_AST:
            _fired.append("compile")
            raise AssertionError("compile to bytecode was called")
        return real_compile(source, filename, mode, flags, *args, **kwargs)

    real_import = builtins.__import__

    def only_unicodedata(name, *args, **kwargs):
        # The parser itself imports `unicodedata` to normalise non-ASCII identifiers.
        if name != "unicodedata":
            return forbidden("__import__")(name, *args, **kwargs)
        return real_import(name, *args, **kwargs)

    names = ("eval", "exec", "open", "breakpoint", "input")
    saved = {name: getattr(builtins, name) for name in (*names, "compile", "__import__")}
    replacements = {name: forbidden(name) for name in (*names, "mascot_sentinel")}
    # Set directly: a patching utility could itself import while `__import__` is replaced.
    vars(builtins).update(replacements, compile=only_ast, __import__=only_unicodedata)
    try:
        yield
    finally:
        vars(builtins).update(saved)
        del builtins.mascot_sentinel


_TOKENS = [
    *("x1", "x2", "t", "i", "W", "k", "pi", "e", "y", "nan", "inf"),
    *("0", "1", "2", "3", "0.5", "2.5", "1e-3", "1e3", "1e999", "1j", "'a'", "True", "None"),
    *("+", "-", "*", "/", "**", "(", ")", "(", ")", ",", " ", "\n", "^", "%", "//", "<", "=="),
    *("sin(", "cos(", "exp(", "log(", "sqrt(", "abs(", "tanh(", "atan(", "sign(", "min(", "max("),
    *("arctan2(", "log10(", "arcsin(", ".", "[", "]", ":", "=", ":=", "lambda", "if", "else"),
    *("and", "not", "for", "in", "__import__(", "open(", "eval(", "mascot_sentinel(", "x=", "*"),
    *("__class__", "f'{x1}'", "{", "}", "@", "~", "\x00"),
]


def _leaf():
    literal = st.one_of(
        st.integers(0, 12), _floats(0, 10), st.sampled_from([1e-3, 0.5, 2.5, 1e3, 0.1])
    )
    names = st.sampled_from([*VARIABLES, *PARAMETERS, "k", "pi", "e"])
    names = names.map(lambda n: ast.Name(n, ast.Load()))
    return st.one_of(names, names, literal.map(ast.Constant))


_LEAF = _leaf()


@st.composite
def trees(draw):
    """Random allowed trees of 1 to about 32 nodes (sizes spread evenly, unlike `st.recursive`)."""

    def build(budget):
        if budget <= 1:
            return draw(_LEAF)
        kind = draw(st.sampled_from(["binary", "binary", "call", "unary"]))
        if kind == "unary":
            return ast.UnaryOp(draw(st.sampled_from([ast.USub, ast.UAdd]))(), build(budget - 1))
        if kind == "binary":
            op = draw(st.sampled_from([ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow]))
            left = draw(st.integers(1, max(budget - 2, 1)))
            right = build(max(budget - 1 - left, 1))
            if op is ast.Pow and draw(st.integers(0, 3)):  # mostly small literal exponents
                power = draw(st.integers(0, 4))
                negative = draw(st.booleans())
                right = (
                    ast.UnaryOp(ast.USub(), ast.Constant(power))
                    if negative
                    else ast.Constant(power)
                )
            return ast.BinOp(build(left), op(), right)
        name = draw(st.sampled_from(sorted(_expr.FUNCTIONS)))
        arity = _expr.FUNCTIONS[name][1]
        count = draw(st.integers(2, 3)) if arity < 0 else arity
        args = [build(max((budget - 1) // count, 1)) for _ in range(count)]
        # Keep most values inside the domains of the functions that have one, so that they are
        # finite and the comparison has something to compare.
        wrap = {"arcsin": "tanh", "asin": "tanh", "arccos": "tanh", "acos": "tanh"}
        wrap |= {"sqrt": "abs", "log": "abs", "log10": "abs"}
        if name in wrap and draw(st.integers(0, 3)):
            args = [ast.Call(ast.Name(wrap[name], ast.Load()), args, [])]
        return ast.Call(ast.Name(name, ast.Load()), args, [])

    return build(draw(st.integers(1, 32)))


def render(tree):
    return ast.unparse(ast.fix_missing_locations(ast.Expression(tree)))


@st.composite
def near_valid_texts(draw):
    """A valid expression with a few tokens inserted, deleted or replaced."""
    text = render(draw(trees()))
    for _ in range(draw(st.integers(0, 3))):
        at = draw(st.integers(0, len(text)))
        cut = draw(st.integers(0, 3))
        text = text[:at] + draw(st.sampled_from(["", *_TOKENS])) + text[at + cut :]
    return text


@SETTINGS
@given(
    st.text(max_size=60)
    | st.lists(st.sampled_from(_TOKENS), max_size=25).map("".join)
    | near_valid_texts()
)
def test_arbitrary_text_compiles_correctly_or_is_refused(text):
    with nothing_runs():
        try:
            expr = compile_all(text)
        except ExpressionError:
            expr = None
    assert not _fired
    if expr is None:
        return
    with np.errstate(all="ignore"):
        tree = ast.parse(text.lstrip(), mode="eval")
    envs = [dict(x1=0.3, x2=-1.7, t=2.0, i=3.0, W=-0.4), dict(x1=-2.2, x2=0.9, t=0.1, i=1.0, W=1.5)]
    check_against_reference(expr, tree, envs)


def test_sentinel_is_never_called():
    for text in ("mascot_sentinel()", "mascot_sentinel", "(mascot_sentinel)()", "open('f')"):
        with nothing_runs(), pytest.raises(ExpressionError):
            compile_all(text)
    assert not _fired


_CONSTANT_ENV = {**CONSTANTS, "pi": np.pi, "e": np.e}


def has_nonfinite_constant_part(tree):
    """Whether a subtree of `tree` that uses no variable or parameter has a non-finite value
    in the reference interpreter."""
    for node in ast.walk(tree):
        names = {
            n.id for n in ast.walk(node) if isinstance(n, ast.Name) and n.id not in _NP_FUNCTIONS
        }
        if isinstance(node, ast.expr) and not names - set(_CONSTANT_ENV):
            if isinstance(node, ast.Name) and node.id in _NP_FUNCTIONS:
                continue
            with np.errstate(all="ignore"):
                if not np.isfinite(reference(node, _CONSTANT_ENV)):
                    return True
    return False


@SETTINGS
@given(trees(), envs_strategy)
def test_generated_trees_match_numpy(tree, envs):
    text = render(tree)
    try:
        expr = compile_all(text)
    except ExpressionError as err:
        # Refused exactly when a part without variables is not finite (e.g. sinh(1000.0)).
        assert "a part without variables evaluates to" in str(err), err
        assert has_nonfinite_constant_part(tree), text
        return
    assert not has_nonfinite_constant_part(tree), text
    check_against_reference(expr, tree, envs)
    # The text round-trips to the same tree, so the reference saw what the compiler saw.
    assert ast.dump(ast.parse(text, mode="eval").body) == ast.dump(tree)
