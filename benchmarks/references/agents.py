"""The agents of the paper's two examples and of the third-order example, written out.

Every function takes the array module `xp` (`math`-like: `SCALAR` for Python floats,
`numpy`, or `jax.numpy`), so one formula serves a single agent at one instant and a whole
network at many states at once.

Agent `i` (1-based) of each kind:

- `norrbin_vessel` (Example 1): Norrbin's steering model
  `T psi'' + psi' + W psi'^3 = M u + 0.2 i cos t` with `W = 0.4 - 0.05 i`, `M = 20 + 0.5 i`,
  `T = (-1)^i + 0.02 i`, written as `x_1' = x_2`,
  `x_2' = (M/T) u + theta^T [x_2, x_2^3] + 0.2 i cos(t) / T`, `theta = [-1/T, -W/T]`.
- `example2` (Example 2): `x_1' = g_1 x_2 + theta cos x_1 + (0.6 - 0.1 i) sin t`,
  `x_2' = g_2 u + theta x_1 sin x_2 + 0.1 i cos t` with `g_1 = 1.1 - 0.1 i`,
  `g_2 = (-1)^i (0.5 + 0.1 i)`, `theta = 1 - 0.1 i`.
- `third_order`: `phi = [cos x_1], [x_1 sin x_2], [x_2 cos x_3]`, gains
  `(1.1 - 0.1 i, 1 + 0.05 i, (-1)^i (0.5 + 0.1 i))`, `theta = 1 - 0.1 i`, disturbances
  `0.2 sin t`, `0.1 cos t`, `0.05 i sin t`.
"""

from __future__ import annotations

import math
import types

import numpy as np

KINDS = ("norrbin_vessel", "example2", "third_order")

SCALAR = types.SimpleNamespace(
    cos=math.cos,
    sin=math.sin,
    tanh=math.tanh,
    exp=math.exp,
    sqrt=math.sqrt,
    where=lambda cond, a, b: a if cond else b,
)
"""The array module of one agent at one instant: `math`'s functions and a scalar `where`."""


def nussbaum(xp, k):
    """`N(k) = k^2 cos k` and its derivative `N'(k) = 2 k cos k - k^2 sin k`."""
    return k * k * xp.cos(k), 2.0 * k * xp.cos(k) - k * k * xp.sin(k)


def norrbin_constants(i: int) -> tuple[float, float, float]:
    """`(W, M, T)` of vessel `i` (1-based) of Example 1."""
    return 0.4 - 0.05 * i, 20 + 0.5 * i, (-1.0) ** i + 0.02 * i


def agent(kind: str, i: int) -> tuple[list, list, list, list]:
    """Gains, `theta`, and the disturbances' amplitudes and phases of agent `i` (1-based).

    **Arguments:**

    - `kind`: one of `KINDS`.
    - `i`: the agent's 1-based index.

    **Returns:** `(gains, theta, amp, phase)`: `gains`, `amp` and `phase` hold one entry per
    step `l`, whose disturbance is `amp_l sin(t + phase_l)`; `theta` holds `p` entries.
    """
    sgn = (-1.0) ** i
    half = math.pi / 2
    if kind == "norrbin_vessel":
        W, M, T = norrbin_constants(i)
        return [1.0, M / T], [-1.0 / T, -W / T], [0.0, 0.2 * i / T], [0.0, half]
    if kind == "example2":
        gains = [1.1 - 0.1 * i, sgn * (0.5 + 0.1 * i)]
        return gains, [1.0 - 0.1 * i], [0.6 - 0.1 * i, 0.1 * i], [0.0, half]
    if kind == "third_order":
        gains = [1.1 - 0.1 * i, 1.0 + 0.05 * i, sgn * (0.5 + 0.1 * i)]
        return gains, [1.0 - 0.1 * i], [0.2, 0.1, 0.05 * i], [0.0, half, 0.0]
    raise ValueError(f"unknown agent kind {kind!r}")


def paper_agents(kind: str, n: int):
    """The numbers of agents `1..n` of `kind`, one row per agent.

    **Returns:** `(gains, theta, amp, freq, phase)`, arrays of shapes `(n, m)`, `(n, p)` and
    `(n, m)` (every frequency is 1).
    """
    rows = [agent(kind, i) for i in range(1, n + 1)]
    g, th, amp, ph = (np.array([row[q] for row in rows]) for q in range(4))
    return g, th, amp, np.ones_like(amp), ph


def regressors(xp, kind: str, x):
    """`phi_1 .. phi_m` of `kind` at `x` (a list of `m` states).

    **Returns:** `(phis, dphi1)`: `phis[l-1]` is the list of the `p` entries of `phi_l`, and
    `dphi1` the list of `d phi_1 / d x_1`.
    """
    if kind == "norrbin_vessel":
        zero = 0.0 * x[1]
        return [[zero, zero], [x[1], x[1] ** 3]], [zero, zero]
    if kind == "example2":
        return [[xp.cos(x[0])], [x[0] * xp.sin(x[1])]], [-xp.sin(x[0])]
    if kind == "third_order":
        return [[xp.cos(x[0])], [x[0] * xp.sin(x[1])], [x[1] * xp.cos(x[2])]], [-xp.sin(x[0])]
    raise ValueError(f"unknown agent kind {kind!r}")


def sympy_regressors(kind: str, xs) -> list:
    """`phi_1 .. phi_m` of `kind` as SymPy expressions in the symbols `xs`."""
    import sympy as sp

    if kind == "example2":
        return [[sp.cos(xs[0])], [xs[0] * sp.sin(xs[1])]]
    if kind == "third_order":
        return [[sp.cos(xs[0])], [xs[0] * sp.sin(xs[1])], [xs[1] * sp.cos(xs[2])]]
    raise ValueError(f"no SymPy regressors for {kind!r}")


def plant(xp, t, x, u, phis, gains, theta, amp, freq, phase) -> list:
    """The strict-feedback plant `x_l' = g_l x_{l+1} + theta^T phi_l + tau_l(t)`, eq. (1).

    **Arguments:**

    - `xp`: the array module.
    - `t`, `x`, `u`: time, the list of the `m` states, the input (`x_{m+1} = u`).
    - `phis`: the regressors, as `regressors` returns them.
    - `gains`, `amp`, `freq`, `phase`: one entry per step; `tau_l = amp_l sin(freq_l t + phase_l)`.
    - `theta`: the `p` entries of `theta`.

    **Returns:** the list of the `m` derivatives.
    """
    m = len(x)
    out = []
    for l in range(m):
        drive = x[l + 1] if l + 1 < m else u
        thphi = sum(theta[j] * phis[l][j] for j in range(len(theta)))
        tau = amp[l] * xp.sin(freq[l] * t + phase[l])
        out.append(gains[l] * drive + thphi + tau)
    return out
