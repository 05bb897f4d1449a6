"""Agent models written as expressions: the regressors ``phi_{i,l}``, the disturbances
``tau_{i,l}(t)`` and the smoothing schedule ``epsilon(t)`` of the paper (eqs. (1) and (3)) given
as text, compiled by the allow-list compiler of :mod:`mascot._scenario._expr`.

A model entry of a scenario file (see ``docs/scenario.md``) reads

    parameters = { W = "0.4 - 0.05*i", M = "20 + 0.5*i", T = "(-1)**i + 0.02*i" }
    phi = [[0, 0], ["x2", "x2**3"]]          # one list of p expressions per step l
    gains = [1, "M/T"]                        # g_{i,1..m}
    theta = ["-1/T", "-W/T"]                  # theta_i, p entries
    tau = [0, "0.2*i*cos(t)/T"]               # tau_{i,1..m}(t)

``i`` is the agent's 1-based index. Parameters are evaluated once per agent, in the order given
(each may use ``i``, the constants and the parameters before it); gains and theta are evaluated
once per agent too. ``phi_l`` is an expression in ``x1..xl`` (strict-feedback form), ``tau_l`` in
``t``; both may use ``i``, the parameters and the constants.

The compiled expressions are *static* fields and the per-agent parameter values an *array*
field, so agents built from one entry share one structure and the closed loop vectorises them
as one group, however many there are.
"""

from __future__ import annotations

import dataclasses
import keyword
import math
import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NoReturn

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._agent import AbstractDisturbance, AbstractRegressor, Agent
from .._epsilon import AbstractEpsilon
from .._errors import DesignError, ModelError, ScenarioError
from ._expr import BUILTIN_CONSTANTS, FUNCTIONS, Expression, compile_expression

__all__ = [
    "ExpressionRegressor",
    "ExpressionDisturbance",
    "ExpressionEpsilon",
    "ResolvedModels",
    "resolve_models",
    "expression_agent",
    "MODEL_KEYS",
]

MODEL_KEYS = ("phi", "gains", "theta", "tau", "parameters", "constants")
_STATE = re.compile(r"x([0-9]+)\Z")
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_RESERVED = ("i", "t")


def state_names(l: int) -> tuple[str, ...]:
    """``("x1", ..., "xl")``."""
    return tuple(f"x{q}" for q in range(1, l + 1))


def _fail_model(path: str, message: str) -> NoReturn:
    raise ModelError(f"{path}: {message}")


Fail = Callable[[str, str], NoReturn]


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _text_or_number(value: Any, path: str, fail: Fail, what: str = "expression") -> str | float:
    """An expression string or a finite number (a TOML number without quotes)."""
    if isinstance(value, str):
        return value
    if _is_number(value):
        if not math.isfinite(value):
            fail(path, f"must be finite, got {value!r}")
        return float(value)
    fail(path, f"must be an {what} string or a number, got {type(value).__name__} {value!r}")


def check_name(name: Any, path: str, fail: Fail, *, what: str) -> str:
    """A user-chosen name of a parameter or a constant: an identifier that is not reserved."""
    if not isinstance(name, str) or not _IDENT.match(name) or keyword.iskeyword(name):
        fail(path, f"{what} name {name!r} is not a valid name (letters, digits, _)")
    reserved = (
        name in _RESERVED
        or _STATE.match(name)
        or name in FUNCTIONS
        or name in BUILTIN_CONSTANTS
        or name.startswith("__")
    )
    if reserved:
        fail(
            path,
            f"{what} name {name!r} is reserved (i, t, x1, x2, ..., pi, e and the function "
            "names); choose another name",
        )
    return name


# -- the modules -----------------------------------------------------------------------------


def _compiled(steps: Any) -> bool:
    """Whether ``steps`` (a list of lists) holds compiled expressions only."""
    return (
        isinstance(steps, Sequence)
        and len(steps) > 0
        and all(
            isinstance(step, Sequence)
            and not isinstance(step, str)
            and len(step) > 0
            and all(isinstance(e, Expression) for e in step)
            for step in steps
        )
    )


def _parameter_vector(parameters: Mapping[str, float] | None, owner: str):
    parameters = {} if parameters is None else dict(parameters)
    names = tuple(parameters)
    try:
        values = np.asarray([float(parameters[k]) for k in names], dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelError(
            f"{owner}: parameters must map names to numbers, got {parameters!r}"
        ) from None
    bad = [k for k, v in zip(names, values, strict=True) if not math.isfinite(v)]
    if bad:
        raise ModelError(f"{owner}: parameter {bad[0]} = {parameters[bad[0]]!r} is not finite")
    return names, values


class ExpressionRegressor(AbstractRegressor):
    """Regressors ``phi_{i,l}(x_1..x_l)`` given as expressions (paper eq. (1)).

    **Arguments:**

    - ``phi``: one entry per step ``l = 1..m``: a list of ``p`` expressions (strings or numbers)
      in ``x1..xl``, or a single expression when ``p = 1``. ``phi_l`` may not use ``x_{l+1}``
      and beyond (strict-feedback form) nor ``t``.
    - ``parameters``: this agent's named values (typically ``i`` and model parameters), usable
      by name; they are held as an array, so agents that differ only in them are vectorised
      together.
    - ``constants``: named numbers baked into the compiled expressions.
    - ``where``: the key path put in front of error messages.
    """

    phi: tuple[tuple[Expression, ...], ...] = eqx.field(static=True)
    names: tuple[str, ...] = eqx.field(static=True)
    values: Float[Array, " q"]

    def __init__(
        self,
        phi: Sequence[Sequence[str | float] | str | float],
        *,
        parameters: Mapping[str, float] | None = None,
        constants: Mapping[str, float] | None = None,
        where: str = "phi",
    ):
        names, values = _parameter_vector(parameters, "ExpressionRegressor")
        if _compiled(phi):
            self.phi = tuple(tuple(step) for step in phi)
        else:
            self.phi = compile_regressors(phi, names, constants or {}, where, _fail_model)
        self.names = names
        self.values = jnp.asarray(values)

    @property
    def order(self) -> int:
        return len(self.phi)

    @property
    def dim(self) -> int:
        return len(self.phi[0])

    def __call__(self, l, x):
        return jnp.stack([e(x, self.values) for e in self.phi[l - 1]])


class ExpressionDisturbance(AbstractDisturbance):
    """Disturbances ``tau_{i,l}(t)``, one expression in ``t`` per step (paper eq. (1)), with
    per-agent ``parameters`` (an array) and ``constants`` as in :class:`ExpressionRegressor`."""

    tau: tuple[Expression, ...] = eqx.field(static=True)
    names: tuple[str, ...] = eqx.field(static=True)
    values: Float[Array, " q"]

    def __init__(
        self,
        tau: Sequence[str | float],
        *,
        parameters: Mapping[str, float] | None = None,
        constants: Mapping[str, float] | None = None,
        where: str = "tau",
    ):
        names, values = _parameter_vector(parameters, "ExpressionDisturbance")
        if _compiled([tau]):
            self.tau = tuple(tau)
        else:
            self.tau = compile_disturbances(tau, None, names, constants or {}, where, _fail_model)
        self.names = names
        self.values = jnp.asarray(values)

    def __call__(self, t):
        t = jnp.asarray(t)
        return jnp.stack([e(t, self.values) for e in self.tau])


class ExpressionEpsilon(AbstractEpsilon):
    """A smoothing schedule ``epsilon(t)`` given as an expression in ``t`` (paper, after
    eq. (3): positive, smooth, with a finite integral over ``[0, inf)``), e.g.
    ``"exp(-0.05*t)"`` or ``"1/(1 + 0.1*t)**2"``.

    Construction checks that ``epsilon`` is finite and positive on ``[0, horizon]`` (an
    exponential underflows to 0 late enough, and ``tanh(z / 0)`` is undefined);
    :meth:`integral` is computed numerically."""

    expression: Expression = eqx.field(static=True)

    def __init__(
        self,
        expression: str | float,
        *,
        constants: Mapping[str, float] | None = None,
        horizon: float = 100.0,
        where: str = "epsilon",
    ):
        try:
            expr = compile_expression(
                expression, variables=("t",), constants=constants or {}, where=where
            )
        except ScenarioError as err:
            raise DesignError(str(err)) from None
        probe = np.concatenate([[0.0], np.linspace(0.0, float(horizon), 201)[1:]])
        values = expr.numpy(probe[:, None])
        bad = np.flatnonzero(~(np.isfinite(values) & (values > 0)))
        if bad.size:
            k = int(bad[0])
            raise DesignError(
                f"{where}: {expr.text!r} is {float(values[k])!r} at t = {probe[k]:.4g}; "
                "epsilon(t) must be positive and finite for all t >= 0 (paper, after eq. (3))"
            )
        self.expression = expr

    def __call__(self, t):
        return self.expression(jnp.asarray(t))

    def integral(self) -> float:
        """``int_0^inf epsilon(t) dt`` by the trapezoidal rule on a logarithmic grid up to
        ``t = 1e6``; ``inf`` when the tail ``t epsilon(t)`` there has not decayed below
        ``1e-3`` of the integral (the integral then looks divergent)."""
        t = np.concatenate([[0.0], np.geomspace(1e-6, 1e6, 20001)])
        values = self.expression.numpy(t[:, None])
        if not np.all(np.isfinite(values)):
            return math.inf
        total = float(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(t)))
        tail = float(t[-1] * values[-1])
        return total if tail <= 1e-3 * max(total, 1e-300) else math.inf

    def to_dict(self) -> dict:
        return {"kind": "expression", "expression": self.expression.text}


# -- compiling -------------------------------------------------------------------------------


def _steps(value: Any, path: str, fail: Fail) -> list[list[str | float]]:
    if not isinstance(value, list) or not value:
        fail(
            path,
            "must be a non-empty list with one entry per step l = 1..m, each a list of p "
            f'expressions in x1..xl, e.g. [["cos(x1)"], ["x1*sin(x2)"]]; got {value!r}',
        )
    steps = []
    for l, entry in enumerate(value):
        items = entry if isinstance(entry, list) else [entry]
        if not items:
            fail(f"{path}[{l}]", "is empty; give p >= 1 expressions")
        steps.append([_text_or_number(v, f"{path}[{l}][{k}]", fail) for k, v in enumerate(items)])
    p = len(steps[0])
    for l, items in enumerate(steps):
        if len(items) != p:
            fail(
                f"{path}[{l}]",
                f"has {len(items)} entries but {path}[0] has {p}; every phi_l returns "
                "p = dim(theta) values",
            )
    return steps


def compile_regressors(
    phi: Any, names: tuple[str, ...], constants: Mapping[str, float], where: str, fail: Fail
) -> tuple[tuple[Expression, ...], ...]:
    """Compiles ``phi`` (see :class:`ExpressionRegressor`), checking the strict-feedback form."""
    steps = _steps(list(phi) if isinstance(phi, tuple) else phi, where, fail)
    m = len(steps)
    wide = (*state_names(m), "t")
    out = []
    for l, items in enumerate(steps, start=1):
        row = []
        for k, text in enumerate(items):
            path = f"{where}[{l - 1}][{k}]"
            exact = state_names(l)
            try:
                expr = compile_expression(
                    text, variables=wide, parameters=names, constants=constants, where=path
                )
            except ScenarioError:
                # Report the error with the names phi_l may really use.
                compile_expression(
                    text, variables=exact, parameters=names, constants=constants, where=path
                )
                raise
            used = expr.names_used
            if "t" in used:
                fail(
                    path,
                    f"{text!r} uses t, but a regressor phi_{l} is a function of the state only "
                    "(eq. (1)); put time-varying terms into tau",
                )
            late = sorted((int(mt.group(1)) for v in used if (mt := _STATE.match(v))), reverse=True)
            if late and late[0] > l:
                fail(
                    path,
                    f"{text!r} uses x{late[0]}, but phi_{l} may depend on x1..x{l} only "
                    "(strict-feedback form, eq. (1))",
                )
            row.append(
                compile_expression(
                    text,
                    variables=exact,
                    parameters=names,
                    constants=constants,
                    where=path,
                )
            )
        out.append(tuple(row))
    return tuple(out)


def compile_disturbances(
    tau: Any,
    m: int | None,
    names: tuple[str, ...],
    constants: Mapping[str, float],
    where: str,
    fail: Fail,
) -> tuple[Expression, ...]:
    """Compiles ``tau``: one expression in ``t`` per step."""
    if isinstance(tau, tuple):
        tau = list(tau)
    if not isinstance(tau, list) or not tau:
        fail(where, f"must be a list of m expressions in t (one per step), got {tau!r}")
    if m is not None and len(tau) != m:
        fail(where, f"has {len(tau)} entries; give m = {m} (one per step, 0 for none)")
    out = []
    for l, value in enumerate(tau):
        path = f"{where}[{l}]"
        text = _text_or_number(value, path, fail)
        out.append(
            compile_expression(
                text, variables=("t",), parameters=names, constants=constants, where=path
            )
        )
    return tuple(out)


# -- evaluating per agent --------------------------------------------------------------------


def _evaluate(
    text: str | float,
    names: tuple[str, ...],
    constants: Mapping[str, float],
    P: np.ndarray,
    where: str,
) -> np.ndarray:
    """``text`` evaluated for every row of ``P`` (one row of parameter values per agent)."""
    if not isinstance(text, str):
        return np.full(P.shape[0], float(text))
    expr = compile_expression(
        text, variables=(), parameters=names, constants=constants, where=where
    )
    return expr.numpy(None, np.asarray(P, dtype=np.float64))


def _finite_column(values: np.ndarray, indices: np.ndarray, text, path: str, fail: Fail):
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        k = int(bad[0])
        fail(
            path,
            f"{text!r} evaluates to {float(values[k])!r} for agent {int(indices[k])}; it must be a "
            "finite number for every agent",
        )


def evaluate_constants(
    table: Any, path: str, outer: Mapping[str, float], fail: Fail
) -> dict[str, float]:
    """A ``constants`` table: names mapped to numbers or expressions of earlier constants."""
    if not isinstance(table, dict):
        fail(path, f"must be a table of name = number, got {type(table).__name__} {table!r}")
    out = dict(outer)
    for name, value in table.items():
        where = f"{path}.{name}"
        check_name(name, where, fail, what="constant")
        text = _text_or_number(value, where, fail)
        if isinstance(text, str):
            expr = compile_expression(text, variables=(), constants=out, where=where)
            number = float(expr())
            if not math.isfinite(number):
                fail(where, f"{text!r} evaluates to {number!r}; a constant must be finite")
        else:
            number = text
        out[name] = number
    return out


@dataclasses.dataclass(frozen=True)
class ResolvedModels:
    """The agents ``indices`` (1-based) that share one model entry, with every per-agent
    value evaluated: ``values[k]`` holds agent ``indices[k]``'s parameters ``names`` (``i``
    first), ``gains[k]`` its ``g_{i,1..m}`` and ``theta[k]`` its ``theta_i``."""

    where: str
    paths: Mapping[str, str]
    indices: np.ndarray
    phi: tuple[tuple[Expression, ...], ...]
    tau: tuple[Expression, ...]
    names: tuple[str, ...]
    values: np.ndarray
    constants: Mapping[str, float]
    gains: np.ndarray
    theta: np.ndarray
    gain_texts: tuple[str | float, ...]

    @property
    def order(self) -> int:
        return len(self.phi)

    @property
    def dim(self) -> int:
        return len(self.phi[0])

    def zero_gains(self) -> list[tuple[int, int, str]]:
        """``(agent, step, message)`` for every gain ``g_{i,l} = 0`` (Assumption 1 fails)."""
        out = []
        for k, l in np.argwhere(self.gains == 0):
            agent, text = int(self.indices[k]), self.gain_texts[l]
            shown = f" = {text!r}" if isinstance(text, str) else ""
            out.append(
                (
                    agent,
                    int(l) + 1,
                    f"{self.paths['gains']}[{l}]: g_{l + 1}{shown} is 0 for agent {agent}; "
                    "every high-frequency gain g_{i,l} must be nonzero (Assumption 1)",
                )
            )
        return out

    def agents(self) -> list[Agent]:
        """One :class:`Agent` per index (raises ModelError on a zero gain)."""
        if self.indices.size == 0:
            return []
        values = dict(zip(self.names, self.values[0].tolist(), strict=True))
        regressor = ExpressionRegressor(self.phi, parameters=values)
        disturbance = ExpressionDisturbance(self.tau, parameters=values)
        first = Agent(regressor, self.gains[0], self.theta[0], disturbance)
        # The others share the first agent's structure; only their arrays differ, and those
        # were validated above, so they are assembled directly (Agent() traces the model,
        # which costs milliseconds per agent).
        leaves, treedef = jax.tree_util.tree_flatten(first)
        role = {
            id(first.regressor.values): "values",
            id(first.disturbance.values): "values",
            id(first.gains): "gains",
            id(first.theta): "theta",
        }
        roles = [role[id(leaf)] for leaf in leaves]
        rows = {"values": self.values, "gains": self.gains, "theta": self.theta}
        for array in rows.values():
            array.setflags(write=False)
        # Read-only NumPy rows: creating thousands of small device arrays one by one is slow,
        # and the closed loop stacks each group's arrays into one device array anyway.
        return [
            jax.tree_util.tree_unflatten(treedef, [rows[r][k] for r in roles])
            for k in range(self.indices.size)
        ]


def resolve_models(
    entry: Mapping[str, Any],
    indices: Sequence[int],
    *,
    where: str,
    constants: Mapping[str, float] | None = None,
    paths: Mapping[str, str] | None = None,
    fail: Fail = _fail_model,
) -> ResolvedModels:
    """Validates one custom model entry (keys :data:`MODEL_KEYS`) and evaluates it for the
    agents ``indices`` (1-based), vectorised over them.

    ``paths`` maps a key (``"gains"``, ``"parameters.W"``, ...) to the key path that error
    messages name (default ``f"{where}.{key}"``); ``fail(path, message)`` raises."""
    paths = dict(paths or {})

    def path_of(key: str) -> str:
        return paths.get(key, f"{where}.{key}")

    for key in entry:
        if key not in MODEL_KEYS:
            fail(path_of(key), f"unknown key; allowed in a model: {', '.join(MODEL_KEYS)}, kind")
    idx = np.asarray(list(indices), dtype=np.int64)
    k = idx.size
    consts = dict(constants or {})
    if "constants" in entry:
        consts = evaluate_constants(entry["constants"], path_of("constants"), consts, fail)
    for key in ("phi", "gains", "theta"):
        if key not in entry:
            hint = {
                "phi": 'one list of p regressor expressions per step, e.g. [["cos(x1)"], '
                '["x1*sin(x2)"]]',
                "gains": "one high-frequency gain g_l per step (numbers or expressions in i)",
                "theta": "the p entries of theta_i (numbers or expressions in i)",
            }[key]
            fail(path_of(key), f"missing (required for a custom model): {hint}")
    params = entry.get("parameters", {})
    if not isinstance(params, dict):
        fail(path_of("parameters"), f"must be a table of name = expression, got {params!r}")
    names: tuple[str, ...] = ("i",)
    P = np.zeros((k, 1 + len(params)))
    P[:, 0] = idx
    for j, (name, value) in enumerate(params.items(), start=1):
        p_path = paths.get(f"parameters.{name}", f"{path_of('parameters')}.{name}")
        check_name(name, p_path, fail, what="parameter")
        if name in consts:
            fail(p_path, f"{name!r} is also a constant; give it one meaning")
        text = _text_or_number(value, p_path, fail)
        column = _evaluate(text, names, consts, P[:, :j], p_path)
        _finite_column(column, idx, text, p_path, fail)
        P[:, j] = column
        names = (*names, name)
    phi = compile_regressors(entry["phi"], names, consts, path_of("phi"), fail)
    m, p = len(phi), len(phi[0])

    def vector(key: str, length: int, what: str) -> tuple[list, np.ndarray]:
        value = entry[key]
        if not isinstance(value, list):
            value = [value] if length == 1 else value
        if not isinstance(value, list) or len(value) != length:
            got = f"{len(value)} entries" if isinstance(value, list) else repr(value)
            fail(path_of(key), f"must be a list of {length} entries ({what}), got {got}")
        texts, columns = [], []
        for q, v in enumerate(value):
            v_path = f"{path_of(key)}[{q}]"
            text = _text_or_number(v, v_path, fail)
            column = _evaluate(text, names, consts, P, v_path)
            _finite_column(column, idx, text, v_path, fail)
            texts.append(text)
            columns.append(column)
        return texts, np.stack(columns, axis=1)

    gain_texts, gains = vector("gains", m, f"one gain per step, m = {m}")
    _, theta = vector("theta", p, f"p = {p}, the length of every phi_l")
    tau = compile_disturbances(entry.get("tau", [0] * m), m, names, consts, path_of("tau"), fail)
    all_paths = {key: path_of(key) for key in MODEL_KEYS}
    return ResolvedModels(
        where=where,
        paths=all_paths,
        indices=idx,
        phi=phi,
        tau=tau,
        names=names,
        values=P,
        constants=consts,
        gains=gains,
        theta=theta,
        gain_texts=tuple(gain_texts),
    )


def expression_agent(
    i: int,
    *,
    phi: Sequence[Sequence[str | float] | str | float],
    gains: Sequence[str | float],
    theta: Sequence[str | float] | str | float,
    tau: Sequence[str | float] | None = None,
    parameters: Mapping[str, str | float] | None = None,
    constants: Mapping[str, float] | None = None,
) -> Agent:
    """Agent ``i`` (1-based) of a model written as expressions, exactly as in a scenario file's
    ``[agents]`` table (see the module docstring), e.g. Example 2 of the paper:

        expression_agent(3, phi=["cos(x1)", "x1*sin(x2)"],
                         gains=["1.1 - 0.1*i", "(-1)**i*(0.5 + 0.1*i)"], theta=["1 - 0.1*i"],
                         tau=["(0.6 - 0.1*i)*sin(t)", "0.1*i*cos(t)"])
    """
    if isinstance(i, bool) or not isinstance(i, int) or i < 1:
        raise ModelError(f"expression_agent: the agent index i must be an int >= 1, got {i!r}")
    entry: dict[str, Any] = {"phi": _lists(phi), "gains": _lists(gains)}
    entry["theta"] = _lists(theta)
    if tau is not None:
        entry["tau"] = _lists(tau)
    if parameters:
        entry["parameters"] = dict(parameters)
    if constants:
        entry["constants"] = dict(constants)
    resolved = resolve_models(entry, [i], where="expression_agent")
    return resolved.agents()[0]


def _lists(value):
    if isinstance(value, tuple | list):
        return [_lists(v) for v in value]
    return value
