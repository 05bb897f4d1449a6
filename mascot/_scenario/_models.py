"""Model entries of a scenario file evaluated for their agents: the agents that share one
entry, with every per-agent value computed, and the agents they make.

A model entry of a scenario file (see `docs/scenario.md`) reads

    parameters = { W = "0.4 - 0.05*i", M = "20 + 0.5*i", T = "(-1)**i + 0.02*i" }
    phi = [[0, 0], ["x2", "x2**3"]]          # one list of p expressions per step l
    gains = [1, "M/T"]                        # g_{i,1..m}
    theta = ["-1/T", "-W/T"]                  # theta_i, p entries
    tau = [0, "0.2*i*cos(t)/T"]               # tau_{i,1..m}(t)

`i` is the agent's 1-based index. Parameters are evaluated once per agent, in the order given
(each may use `i`, the constants and the parameters before it); gains and theta are evaluated
once per agent too. `phi_l` is an expression in `x1..xl` (strict-feedback form), `tau_l` in
`t`; both may use `i`, the parameters and the constants.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import jax
import numpy as np

from .._agent import Agent
from .._errors import ModelError
from ._expr import Expression, compile_expression
from ._expression_models import ExpressionDisturbance, ExpressionRegressor
from ._model_text import (
    Fail,
    check_name,
    compile_disturbances,
    compile_regressors,
    fail_model,
    text_or_number,
)

MODEL_KEYS = ("phi", "gains", "theta", "tau", "parameters", "constants")


def _evaluate(
    text: str | float,
    names: tuple[str, ...],
    constants: Mapping[str, float],
    P: np.ndarray,
    where: str,
) -> np.ndarray:
    """`text` evaluated for every row of `P` (one row of parameter values per agent)."""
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
    """A `constants` table: names mapped to numbers or expressions of earlier constants."""
    if not isinstance(table, dict):
        fail(path, f"must be a table of name = number, got {type(table).__name__} {table!r}")
    out = dict(outer)
    for name, value in table.items():
        where = f"{path}.{name}"
        check_name(name, where, fail, what="constant")
        text = text_or_number(value, where, fail)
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
    """The agents `indices` (1-based) that share one model entry, with every per-agent
    value evaluated: `values[k]` holds agent `indices[k]`'s parameters `names` (`i`
    first), `gains[k]` its `g_{i,1..m}` and `theta[k]` its `theta_i`."""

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
        """`(agent, step, message)` for every gain `g_{i,l} = 0` (Assumption 1 fails)."""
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
        """One [`mascot.Agent`][] per index (raises ModelError on a zero gain)."""
        if self.indices.size == 0:
            return []
        values = dict(zip(self.names, self.values[0].tolist(), strict=True))
        regressor = ExpressionRegressor(self.phi, parameters=values)
        disturbance = ExpressionDisturbance(self.tau, parameters=values)
        first = Agent(regressor, self.gains[0], self.theta[0], disturbance)
        # The others share the first agent's structure; only their arrays differ, and those
        # were validated above, so they are assembled directly (Agent() traces the model).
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
    fail: Fail = fail_model,
) -> ResolvedModels:
    """Validates one custom model entry (keys `MODEL_KEYS`) and evaluates it for the
    agents `indices` (1-based), vectorised over them.

    `paths` maps a key (`"gains"`, `"parameters.W"`, ...) to the key path that error
    messages name (default `f"{where}.{key}"`); `fail(path, message)` raises."""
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
        text = text_or_number(value, p_path, fail)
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
            text = text_or_number(v, v_path, fail)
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
    """Agent `i` (1-based) of a model written as expressions, exactly as in a scenario file's
    `[agents]` table (see the module docstring), e.g. Example 2 of the paper:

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
