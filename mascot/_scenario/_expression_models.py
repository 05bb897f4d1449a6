"""Regressors, disturbances and smoothing schedules written as expressions: the `phi_{i,l}`,
`tau_{i,l}(t)` and `epsilon(t)` of the paper (eqs. (1) and (3)) given as text, compiled by the
allow-list compiler of `mascot._scenario._expr`.

The compiled expressions are *static* fields and the per-agent parameter values an *array*
field, so agents built from one model entry share one structure and the closed loop vectorises
them as one group, however many there are.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._agent import AbstractDisturbance, AbstractRegressor
from .._epsilon import AbstractEpsilon
from .._errors import DesignError, ModelError, ScenarioError
from ._expr import Expression, compile_expression
from ._model_text import compile_disturbances, compile_regressors, fail_model


def _compiled(steps: Any) -> bool:
    """Whether `steps` (a list of lists) holds compiled expressions only."""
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
    """Regressors `phi_{i,l}(x_1..x_l)` given as expressions (paper eq. (1)).

    **Arguments:**

    - `phi`: one entry per step `l = 1..m`: a list of `p` expressions (strings or numbers)
      in `x1..xl`, or a single expression when `p = 1`. `phi_l` may not use `x_{l+1}`
      and beyond (strict-feedback form) nor `t`.
    - `parameters`: this agent's named values (typically `i` and model parameters), usable
      by name; they are held as an array, so agents that differ only in them are vectorised
      together.
    - `constants`: named numbers baked into the compiled expressions.
    - `where`: the key path put in front of error messages.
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
            self.phi = compile_regressors(phi, names, constants or {}, where, fail_model)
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
    """Disturbances `tau_{i,l}(t)`, one expression in `t` per step (paper eq. (1)), with
    per-agent `parameters` (an array) and `constants` as in [`mascot.ExpressionRegressor`][]."""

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
            self.tau = compile_disturbances(tau, None, names, constants or {}, where, fail_model)
        self.names = names
        self.values = jnp.asarray(values)

    def __call__(self, t):
        t = jnp.asarray(t)
        return jnp.stack([e(t, self.values) for e in self.tau])


class ExpressionEpsilon(AbstractEpsilon):
    """A smoothing schedule `epsilon(t)` given as an expression in `t` (paper, after
    eq. (5): positive, smooth, with a finite integral over `[0, inf)`), e.g.
    `"exp(-0.05*t)"` or `"1/(1 + 0.1*t)**2"`.

    Construction checks that `epsilon` is finite and positive on `[0, horizon]` (an
    exponential underflows to 0 late enough, and `tanh(z / 0)` is undefined);
    `integral` is computed numerically."""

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
                "epsilon(t) must be positive and finite for all t >= 0 (paper, after eq. (5))"
            )
        self.expression = expr

    def __call__(self, t):
        return self.expression(jnp.asarray(t))

    def integral(self) -> float:
        """`int_0^inf epsilon(t) dt` by the trapezoidal rule on a logarithmic grid up to
        `t = 1e6`; `inf` when the tail `t epsilon(t)` there has not decayed below
        `1e-3` of the integral (the integral then looks divergent)."""
        t = np.concatenate([[0.0], np.geomspace(1e-6, 1e6, 20001)])
        values = self.expression.numpy(t[:, None])
        if not np.all(np.isfinite(values)):
            return math.inf
        total = float(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(t)))
        tail = float(t[-1] * values[-1])
        return total if tail <= 1e-3 * max(total, 1e-300) else math.inf

    def to_dict(self) -> dict:
        return {"kind": "expression", "expression": self.expression.text}
