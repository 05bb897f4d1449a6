"""Smoothing schedules `epsilon_i(t)` of the robust terms (the paper, eq. (5)).

`epsilon` must be positive and smooth with a finite integral over `[0, inf)`. The robust
term `zeta tanh(eta z / epsilon)` gets steeper as `epsilon` shrinks, which is what makes the
closed loop stiff late in a run.
"""

from __future__ import annotations

import abc
import math

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._errors import DesignError


def _positive(owner: str, name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise DesignError(f"{owner}: {name} must be a positive finite number, got {value!r}")


class AbstractEpsilon(eqx.Module):
    """A schedule `epsilon(t) > 0` with `int_0^inf epsilon(t) dt < inf`."""

    @abc.abstractmethod
    def __call__(self, t: Float[ArrayLike, ""]) -> Float[Array, ""]:
        """Evaluate `epsilon(t)`."""

    @abc.abstractmethod
    def integral(self) -> float:
        """`int_0^inf epsilon(t) dt` (the paper's bound `bar epsilon_i`)."""

    def reciprocal(self, t: Float[ArrayLike, ""]) -> Float[Array, ""]:
        """`1 / epsilon(t)`, the slope of the robust term `tanh(eta z / epsilon)`.

        A schedule with a closed form overrides it: the compiled field then evaluates one
        transcendental function for `1/epsilon` and its time derivatives (the controller
        differentiates `alpha_l` in `t`) instead of separate ones for `epsilon`,
        `1/epsilon` and `1/epsilon^2`."""
        return 1.0 / self(t)

    def to_dict(self) -> dict:
        fields = {name: float(getattr(self, name)) for name in self.__dataclass_fields__}
        return {"kind": _KINDS_BY_CLASS[type(self)], **fields}


class ExponentialDecay(AbstractEpsilon):
    """`epsilon(t) = scale * exp(-rate t)`; the paper uses `exp(-0.05 t)`."""

    rate: float = 0.05
    scale: float = 1.0

    def __check_init__(self):
        _positive("ExponentialDecay", "rate", self.rate)
        _positive("ExponentialDecay", "scale", self.scale)

    def __call__(self, t):
        return self.scale * jnp.exp(-self.rate * jnp.asarray(t))

    def reciprocal(self, t):
        return jnp.exp(self.rate * jnp.asarray(t)) / self.scale

    def integral(self) -> float:
        return self.scale / self.rate


class RationalDecay(AbstractEpsilon):
    """`epsilon(t) = scale / (1 + rate t)^2`: decays like `t^-2`, much slower than an
    exponential, so the loop stiffens more gently."""

    rate: float = 0.1
    scale: float = 1.0

    def __check_init__(self):
        _positive("RationalDecay", "rate", self.rate)
        _positive("RationalDecay", "scale", self.scale)

    def __call__(self, t):
        return self.scale / (1.0 + self.rate * jnp.asarray(t)) ** 2

    def reciprocal(self, t):
        return (1.0 + self.rate * jnp.asarray(t)) ** 2 / self.scale

    def integral(self) -> float:
        return self.scale / self.rate


EPSILON_KINDS: dict[str, type[AbstractEpsilon]] = {
    "exponential": ExponentialDecay,
    "rational": RationalDecay,
}
_KINDS_BY_CLASS = {cls: name for name, cls in EPSILON_KINDS.items()}
