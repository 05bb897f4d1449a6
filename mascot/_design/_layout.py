"""The flat per-agent state vector of the closed loop and the names of its entries."""

from __future__ import annotations

import equinox as eqx


class StateLayout(eqx.Module):
    """Where each signal of one agent sits in its flat closed-loop state `w`.

    Order: `x (m), xi (m), k (m - r), zeta (m), theta_hat_{r+1}, ..., theta_hat_m` where `r` is
    the number of leading known-gain steps (no `k` and no `theta_hat` there) and
    `theta_hat_l` has `(l - 1 - r) + p` entries (it estimates
    `[-g_{r+1}, ..., -g_{l-1}, theta^T]^T`; docs/algorithm.md section 4). Without Nussbaum
    gains (`nussbaum=False`, the known-gain baseline) `k` is empty.
    """

    m: int = eqx.field(static=True)
    p: int = eqx.field(static=True)
    known: int = eqx.field(static=True, default=0)
    nussbaum: bool = eqx.field(static=True, default=True)

    def theta_dim(self, l: int) -> int:
        """Entries of `theta_hat_l` for an unknown-gain step `l > known`."""
        return (l - 1 - self.known) + self.p

    @property
    def unknown_steps(self) -> range:
        return range(self.known + 1, self.m + 1)

    @property
    def k_steps(self) -> range:
        """The steps `l` with a Nussbaum argument `k_l`, in the order of `k` (none for the
        known-gain baseline)."""
        return range(self.known + 1, self.m + 1) if self.nussbaum else range(0)

    @property
    def x(self) -> slice:
        return slice(0, self.m)

    @property
    def xi(self) -> slice:
        return slice(self.m, 2 * self.m)

    @property
    def k(self) -> slice:
        start = 2 * self.m
        return slice(start, start + len(self.k_steps))

    @property
    def zeta(self) -> slice:
        start = self.k.stop
        return slice(start, start + self.m)

    def theta(self, l: int) -> slice:
        start = self.zeta.stop
        for q in range(self.known + 1, l):
            start += self.theta_dim(q)
        return slice(start, start + self.theta_dim(l))

    @property
    def size(self) -> int:
        return self.theta(self.m).stop if self.m > self.known else self.zeta.stop

    @property
    def max_theta_dim(self) -> int:
        return self.theta_dim(self.m) if self.m > self.known else 0

    def names(self) -> list[str]:
        """A readable name for each entry: `x_1`, `xi_2`, `k_1`, `zeta_2`,
        `theta_hat_2[1]` (1-based)."""
        names = [f"x_{l}" for l in range(1, self.m + 1)]
        names += [f"xi_{l}" for l in range(1, self.m + 1)]
        names += [f"k_{l}" for l in self.k_steps]
        names += [f"zeta_{l}" for l in range(1, self.m + 1)]
        for l in self.unknown_steps:
            names += [f"theta_hat_{l}[{j}]" for j in range(1, self.theta_dim(l) + 1)]
        return names
