"""Nussbaum gain functions (the paper, Section II-B).

A Nussbaum function `N` satisfies `limsup_{k->inf} (1/k) int_0^k N(s) ds = +inf` and
`liminf_{k->inf} (1/k) int_0^k N(s) ds = -inf`. The controller multiplies each step's bracket
term by `N(k_l)` (eqs. (5) and (10)) so that the sign of the unknown gain `g_{i,l}` is found
on line.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float


class AbstractNussbaum(eqx.Module):
    """A Nussbaum gain function `N(k)`. Subclasses implement `__call__`."""

    @abc.abstractmethod
    def __call__(self, k: Float[ArrayLike, " ..."]) -> Float[Array, " ..."]:
        """Evaluate `N(k)` elementwise."""

    def to_dict(self) -> dict:
        return {"kind": _KINDS_BY_CLASS[type(self)], **_fields(self)}


def _fields(module: eqx.Module) -> dict:
    return {name: float(getattr(module, name)) for name in module.__dataclass_fields__}


class SquaredCosine(AbstractNussbaum):
    """`N(k) = k^2 cos(k)`: the paper's choice (Section II-B)."""

    def __call__(self, k):
        k = jnp.asarray(k)
        return k**2 * jnp.cos(k)


class SquaredSine(AbstractNussbaum):
    """`N(k) = k^2 sin(k)`."""

    def __call__(self, k):
        k = jnp.asarray(k)
        return k**2 * jnp.sin(k)


class ExponentialCosine(AbstractNussbaum):
    """`N(k) = exp(k^2 / scale) cos(pi k / 2)`: Nussbaum's original construction (1983).

    It grows much faster than `k^2 cos k`; `scale` slows the growth (`scale = 1` is the
    classical function). Large `k` overflows float64 near `|k| > 26 sqrt(scale)`.
    """

    scale: float = 1.0

    def __check_init__(self):
        if not (self.scale > 0 and jnp.isfinite(self.scale)):
            from ._errors import DesignError

            raise DesignError(
                f"ExponentialCosine: scale must be a positive finite number, got {self.scale!r}"
            )

    def __call__(self, k):
        k = jnp.asarray(k)
        return jnp.exp(k**2 / self.scale) * jnp.cos(jnp.pi * k / 2)


NUSSBAUM_KINDS: dict[str, type[AbstractNussbaum]] = {
    "squared_cosine": SquaredCosine,
    "squared_sine": SquaredSine,
    "exponential_cosine": ExponentialCosine,
}
_KINDS_BY_CLASS = {cls: name for name, cls in NUSSBAUM_KINDS.items()}
