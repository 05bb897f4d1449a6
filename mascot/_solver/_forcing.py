"""A part of a network integrated on its own: its neighbours outside the part enter as a
`Forcing`, a cubic in time added to each agent's input, and `Forced` is the part's field with
that forcing."""

from __future__ import annotations

import equinox as eqx
from jaxtyping import Array, Float

from ._field import AbstractField, AbstractWrappedField


class Forcing(eqx.Module):
    """An input added to each agent's `s_i`: the cubic `sum_k coef[i, k] theta^k` in
    `theta = (t - t0) / h` (the neighbours outside a part of the network, interpolated over a
    step `[t0, t0 + h]`), in agent order.

    **Arguments:**

    - `coef`: the coefficients of `1, theta, theta^2, theta^3`, shape `(n, 4)`.
    - `t0`, `h`: the start and the length of the step.
    """

    coef: Float[Array, "n 4"]
    t0: Float[Array, ""]
    h: Float[Array, ""]

    def value(self, t) -> Float[Array, " n"]:
        """The forcing at `t`."""
        th = (t - self.t0) / self.h
        c = self.coef
        return c[:, 0] + th * (c[:, 1] + th * (c[:, 2] + th * c[:, 3]))

    def rate(self, t) -> Float[Array, " n"]:
        """Its time derivative at `t`."""
        th = (t - self.t0) / self.h
        c = self.coef
        return (c[:, 1] + th * (2 * c[:, 2] + th * 3 * c[:, 3])) / self.h


class Forced(AbstractWrappedField):
    """`inner` with `forcing` added to every agent's input: `s_i` is the neighbour sum inside
    the part plus `forcing.value(t)`, and `df/dt` takes in `df/ds * forcing.rate(t)`.

    **Arguments:**

    - `inner`: the part's own closed loop (`AbstractField.subset`).
    - `forcing`: the input from the agents outside the part.
    """

    inner: AbstractField
    forcing: Forcing

    def inputs(self, t, y):
        extra = self.inner.gather(self.forcing.value(t))
        return tuple(s + e for s, e in zip(self.inner.inputs(t, y), extra, strict=True))

    def field_given(self, t, y, s):
        return self.inner.field_given(t, y, s)

    def linearise_given(self, t, y, s, method):
        """As the inner field's: `s` is given, so `df/dt` has no share of the forcing (see
        `linearise`)."""
        return self.inner.linearise_given(t, y, s, method)

    def linearise(self, t, y, method: str = "autodiff"):
        """`(f, u, jac, f_t, f_s)` with `f_t` the total derivative in `t`: `s_i` depends on
        `t` through the forcing."""
        s = self.inputs(t, y)
        rate = self.inner.gather(self.forcing.rate(t))
        f, u, jac, f_t, f_s = self.inner.linearise_given(t, y, s, method)
        f_t = tuple(a + b * r[:, None] for a, b, r in zip(f_t, f_s, rate, strict=True))
        return f, u, jac, f_t, f_s

    def with_groups(self, groups) -> Forced:
        return Forced(self.inner.with_groups(groups), self.forcing)

    def subset(self, idx, links):
        raise NotImplementedError("a part of a network is not divided further")


__all__ = ["Forced", "Forcing"]
