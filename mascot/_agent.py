"""Agents in strict-feedback form (the paper, eq. (1)).

    x'_{i,l} = g_{i,l} x_{i,l+1} + theta_i^T phi_{i,l}(x_{i,1..l}) + tau_{i,l}(t),  l < m
    x'_{i,m} = g_{i,m} u_i       + theta_i^T phi_{i,m}(x_{i,1..m}) + tau_{i,m}(t)
    y_i = x_{i,1}

An [`mascot.Agent`][] bundles what the controller knows (its regressor,
[`mascot.AbstractRegressor`][]) with plant data it never sees (the gains `g`, the parameters
`theta` and the disturbance `tau`). The controller is only ever handed `agent.regressor`.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._errors import ModelError


class AbstractRegressor(eqx.Module):
    """The known regressors `phi_{i,l}: R^l -> R^p` of one agent, for `l = 1..order`."""

    @property
    @abc.abstractmethod
    def order(self) -> int:
        """The order `m` (number of steps)."""

    @property
    @abc.abstractmethod
    def dim(self) -> int:
        """`p = dim(theta_i)`."""

    @abc.abstractmethod
    def __call__(self, l: int, x: Float[Array, " l"]) -> Float[Array, " p"]:
        """`phi_{i,l}(x_{i,1..l})` for the 1-based step `l` (a Python int)."""


class FunctionRegressor(AbstractRegressor):
    """Regressors given as JAX-traceable callables, one per step.

    `functions[l-1](x)` receives `x_{1..l}` (shape `(l,)`) and returns shape `(p,)` (or a
    scalar when `p = 1`). Agents whose regressors are the *same* function objects are
    vectorised together.
    """

    functions: tuple[Callable[[Array], Array], ...] = eqx.field(static=True)
    p: int = eqx.field(static=True)

    def __init__(self, functions: Sequence[Callable[[Array], Array]], dim: int):
        functions = tuple(functions)
        if len(functions) == 0:
            raise ModelError("FunctionRegressor: functions is empty; give one callable per step")
        if not (isinstance(dim, int) and dim >= 1):
            raise ModelError(f"FunctionRegressor: dim must be an int >= 1, got {dim!r}")
        for l, fn in enumerate(functions, start=1):
            if not callable(fn):
                raise ModelError(f"FunctionRegressor: functions[{l - 1}] is not callable: {fn!r}")
            try:
                out = jax.eval_shape(fn, jax.ShapeDtypeStruct((l,), jnp.float64))
            except Exception as err:  # the user's function failed to trace
                raise ModelError(
                    f"FunctionRegressor: phi_{l} = functions[{l - 1}] failed on an input of "
                    f"shape ({l},): {type(err).__name__}: {err}"
                ) from None
            if out.shape not in ((dim,), () if dim == 1 else (dim,)):
                raise ModelError(
                    f"FunctionRegressor: phi_{l} returns shape {out.shape}, expected ({dim},)"
                )
        self.functions = functions
        self.p = dim

    @property
    def order(self) -> int:
        return len(self.functions)

    @property
    def dim(self) -> int:
        return self.p

    def __call__(self, l, x):
        return jnp.reshape(jnp.asarray(self.functions[l - 1](x), dtype=x.dtype), (self.p,))


class AbstractDisturbance(eqx.Module):
    """The unknown bounded disturbances `tau_{i,1..m}(t)` of one agent (Assumption 1)."""

    @abc.abstractmethod
    def __call__(self, t: Float[ArrayLike, ""]) -> Float[Array, " m"]:
        """All `m` disturbances at time `t`."""


class Sinusoid(AbstractDisturbance):
    """`tau_l(t) = amplitude_l sin(frequency_l t + phase_l)`."""

    amplitude: Float[Array, " m"]
    frequency: Float[Array, " m"]
    phase: Float[Array, " m"]

    def __init__(self, amplitude: ArrayLike, frequency: ArrayLike = 1.0, phase: ArrayLike = 0.0):
        amplitude = _finite_vector("Sinusoid", "amplitude", amplitude)
        shape = amplitude.shape
        self.amplitude = jnp.asarray(amplitude)
        self.frequency = jnp.asarray(np.broadcast_to(np.asarray(frequency, float), shape))
        self.phase = jnp.asarray(np.broadcast_to(np.asarray(phase, float), shape))

    def __call__(self, t):
        return self.amplitude * jnp.sin(self.frequency * t + self.phase)


class FunctionDisturbance(AbstractDisturbance):
    """Disturbances from a JAX-traceable callable `fn(t) -> (m,)`."""

    fn: Callable[[Array], Array] = eqx.field(static=True)

    def __call__(self, t):
        return jnp.asarray(self.fn(t))


def _finite_vector(owner: str, name: str, value: ArrayLike) -> np.ndarray:
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ModelError(f"{owner}: {name} must be a vector of numbers, got {value!r}") from None
    if arr.ndim != 1:
        raise ModelError(f"{owner}: {name} must be one-dimensional, got shape {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ModelError(
            f"{owner}: {name}[{bad[0]}] = {arr[bad[0]]} is not finite; all entries must be finite"
        )
    return arr


class Agent(eqx.Module):
    """One agent of eq. (1): `regressor` (known to the controller) and the plant data
    `gains` (`g_{i,1..m}`, nonzero, any sign), `theta` (`theta_i`) and `disturbance`."""

    regressor: AbstractRegressor
    gains: Float[Array, " m"]
    theta: Float[Array, " p"]
    disturbance: AbstractDisturbance

    def __init__(
        self,
        regressor: AbstractRegressor,
        gains: ArrayLike,
        theta: ArrayLike,
        disturbance: AbstractDisturbance | None = None,
    ):
        if not isinstance(regressor, AbstractRegressor):
            raise ModelError(
                f"Agent: regressor must be an AbstractRegressor (e.g. FunctionRegressor), "
                f"got {type(regressor).__name__}"
            )
        m, p = regressor.order, regressor.dim
        gains = _finite_vector("Agent", "gains", gains)
        theta = _finite_vector("Agent", "theta", theta)
        if gains.shape != (m,):
            raise ModelError(f"Agent: gains has {gains.size} entries, the regressor has order {m}")
        zero = np.flatnonzero(gains == 0)
        if zero.size:
            raise ModelError(
                f"Agent: gains[{zero[0]}] (g_{zero[0] + 1}) is 0; high-frequency gains must be "
                "nonzero (Assumption 1)"
            )
        if theta.shape != (p,):
            raise ModelError(f"Agent: theta has {theta.size} entries, the regressor has dim {p}")
        if disturbance is None:
            disturbance = Sinusoid(np.zeros(m))
        if not isinstance(disturbance, AbstractDisturbance):
            raise ModelError(
                f"Agent: disturbance must be an AbstractDisturbance, got {type(disturbance)}"
            )
        out = jax.eval_shape(disturbance, jax.ShapeDtypeStruct((), jnp.float64))
        if out.shape != (m,):
            raise ModelError(f"Agent: disturbance returns shape {out.shape}, expected ({m},)")
        self.regressor = regressor
        self.gains = jnp.asarray(gains)
        self.theta = jnp.asarray(theta)
        self.disturbance = disturbance

    @property
    def order(self) -> int:
        return self.regressor.order

    @property
    def dim(self) -> int:
        return self.regressor.dim

    def dynamics(self, x: Float[Array, " m"], u: Float[ArrayLike, ""], t) -> Float[Array, " m"]:
        """Eq. (1): `x'` of the plant for input `u` at time `t`."""
        m = self.order
        drive = jnp.concatenate([x[1:], jnp.reshape(u, (1,))])
        phis = jnp.stack([self.regressor(l, x[:l]) for l in range(1, m + 1)])
        # sums of products, not dots: XLA fuses them with the rest of the vector field
        return self.gains * drive + jnp.sum(phis * self.theta, axis=-1) + self.disturbance(t)


def check_same_order(agents: Sequence[Agent]) -> int:
    """The common order `m` of `agents`; a ModelError names the first agent that differs."""
    if len(agents) == 0:
        raise ModelError("agents is empty; a network needs at least one agent")
    for i, a in enumerate(agents, start=1):
        if not isinstance(a, Agent):
            raise ModelError(f"agents[{i - 1}] (agent {i}) is a {type(a).__name__}, not an Agent")
    m = agents[0].order
    for i, a in enumerate(agents, start=1):
        if a.order != m:
            raise ModelError(
                f"agent {i} has order {a.order} but agent 1 has order {m}; one network has one m"
            )
    return m


def structure_key(agent: Agent):
    """What agents of one group share: the tree structure and the leaves' shapes."""
    leaves, treedef = jax.tree_util.tree_flatten(agent)
    return treedef, tuple(jnp.shape(leaf) for leaf in leaves)


def stack(items):
    """The pytrees `items` stacked leaf by leaf (on the host unless a leaf is traced)."""

    def stack_leaves(*xs):
        if any(isinstance(x, jax.core.Tracer) for x in xs):
            return jnp.stack(xs)
        # One host-side stack: jnp.stack of thousands of small arrays is very slow.
        return jnp.asarray(np.stack([np.asarray(x) for x in xs]))

    return jax.tree.map(stack_leaves, *items)
