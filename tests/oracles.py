"""The oracles of the test suite: `benchmarks.references` for one agent at one instant.

Nothing here imports mascot. The functions take and return NumPy arrays and evaluate in Python
floats (`benchmarks.references.agents.SCALAR`):

- `closed_form_m2`, `known_gain_m2`: the controller of order 2 by hand;
- `sympy_controller`: the general design for any order, derived with SymPy;
- `plant_rhs_example1`, `plant_rhs_example2`: the two example plants;
- `reference_network_rhs`, `reference_solution` and their companions: the paper's three cases.

Nussbaum function `N(k) = k^2 cos k`, `epsilon(t) = exp(-0.05 t)`; a root agent's `xi' = 0`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

ROOT = str(Path(__file__).resolve().parents[1])
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from benchmarks.references import agents, m2, paper, symbolic  # noqa: E402

EPS_RATE = 0.05
"""Decay rate of the robustness width `epsilon(t) = exp(-EPS_RATE t)`."""

sympy_controller = symbolic.agent_controller
x_symbols = symbolic.x_symbols
N_AGENTS = paper.N_AGENTS
CASES = paper.CASES
X0_EXAMPLE1, X0_EXAMPLE2 = paper.X0_EXAMPLE1, paper.X0_EXAMPLE2
block_size = paper.block_size
case_adjacency = paper.case_adjacency
reference_network_rhs = paper.rhs
reference_network_outputs = paper.outputs
reference_jac_sparsity = paper.jac_sparsity
reference_initial_state = paper.initial_state
reference_solution = paper.solve


def _floats(a) -> list[float]:
    return [float(v) for v in np.atleast_1d(np.asarray(a, dtype=float))]


def _arrays(out: dict) -> dict:
    return {
        key: (np.array(val) if isinstance(val, list) else val)
        for key, val in out.items()
        if key not in ("theta_hat_dot", "dalpha1")
    }


def _constants(c, mu, rho, lam, gamma, is_root) -> m2.Constants:
    lam1, lam2 = _floats(lam)
    nonroot = 0.0 if is_root else 1.0
    c, mu = tuple(_floats(c)), tuple(_floats(mu))
    return m2.Constants(c, mu, tuple(rho), lam1, lam2, float(gamma), nonroot, 1.0, EPS_RATE)


def closed_form_m2(
    x, xi, k, theta_hat, zeta, t: float, s: float, c, mu, rho, lam, gamma: float, is_root: bool,
    phi1: Callable[[float], Sequence[float]],
    dphi1: Callable[[float], Sequence[float]],
    phi2: Callable[[float, float], Sequence[float]],
) -> dict:  # fmt: skip
    """The general design, eqs. (3)-(11), for one agent of order `m = 2`.

    **Arguments:**

    - `x`, `xi`, `k`, `zeta`: pairs (steps 1 and 2).
    - `theta_hat`: `(theta_hat_1, theta_hat_2)` of `p` and `1 + p` entries.
    - `t`, `s`: time and the neighbour output sum `s = sum_j a_ij x_{j,1}`.
    - `c`, `mu`, `rho`, `lam`: pairs of design constants, `lam = (lambda_1, lambda_2)`.
    - `gamma`: `lambda_1 / d_i`.
    - `is_root`: the root agent, whose `xi' = 0`.
    - `phi1`, `dphi1`, `phi2`: `phi_1(x1)`, its derivative, `phi_2(x1, x2)`, `p` entries each.

    **Returns:** the dict of `benchmarks.references.m2.general` as arrays: `z`, `alpha1`, `u`,
    `v`, `phibar2`, `eta2`, `varpi1`, `k_dot`, `theta_hat_dot` (a pair), `zeta_dot`, `xi_dot`
    and `dalpha1` (the partials of `alpha_1`: `x1, xi1, xi2, k1, theta_hat1, zeta1, t`).
    """
    x1, x2 = _floats(x)
    th1, th2 = _floats(theta_hat[0]), _floats(theta_hat[1])
    p1, dp1, p2 = _floats(phi1(x1)), _floats(dphi1(x1)), _floats(phi2(x1, x2))
    if not (len(th1) == len(p1) == len(dp1) == len(p2) and len(th2) == len(p1) + 1):
        raise ValueError("theta_hat and regressor lengths do not match (p, 1+p)")
    K = _constants(c, mu, _floats(rho), lam, gamma, is_root)
    out = m2.general(
        agents.SCALAR, K, float(t), [x1, x2], _floats(xi), _floats(zeta), _floats(k), [th1, th2],
        float(s), [p1, p2], dp1,
    )  # fmt: skip
    res = _arrays(out)
    res["theta_hat_dot"] = tuple(np.array(v) for v in out["theta_hat_dot"])
    res["dalpha1"] = dict(out["dalpha1"], theta_hat1=np.array(out["dalpha1"]["theta_hat1"]))
    return res


def known_gain_m2(
    x, xi, k: float, theta_hat, zeta, t: float, s: float, c, mu, rho: float, lam,
    gamma: float, is_root: bool, phi2: Callable[[float, float], Sequence[float]],
) -> dict:  # fmt: skip
    """Example 1's design (first gain known, `g_1 = 1`, `phi_1 = 0`) for one agent.

    **Arguments:** as `closed_form_m2`, with `k` the single Nussbaum argument, `theta_hat` of
    `p` entries, `rho` the adaptation gain of `theta_hat`, and `phi2(x1, x2)` alone.

    **Returns:** the dict of `benchmarks.references.m2.known` as arrays: `z`, `alpha1`,
    `alpha1_dot`, `v` (the bracket of `u`), `u`, `k_dot` (a float), `theta_hat_dot` (p),
    `zeta_dot`, `xi_dot`.
    """
    x1, x2 = _floats(x)
    th = _floats(theta_hat)
    p2 = _floats(phi2(x1, x2))
    if len(th) != len(p2):
        raise ValueError("theta_hat and phi2 lengths differ")
    K = _constants(c, mu, (float(rho), float(rho)), lam, gamma, is_root)
    out = m2.known(
        agents.SCALAR, K, float(t), [x1, x2], _floats(xi), _floats(zeta), [float(k)], [th],
        float(s), [[0.0] * len(p2), p2],
    )  # fmt: skip
    res = _arrays(out)
    res["k_dot"] = out["k_dot"][0]
    res["theta_hat_dot"] = np.array(out["theta_hat_dot"][0])
    return res


# -- the example plants (agent index i is 1-based) ----------------------------------------------


def example1_params(i: int) -> dict:
    """Norrbin vessel `i`: `W, M, T` and the derived `g2 = M/T`, `theta = [-1/T, -W/T]`."""
    W, M, T = agents.norrbin_constants(i)
    return {"W": W, "M": M, "T": T, "g2": M / T, "theta": np.array([-1.0 / T, -W / T])}


def example1_phi2(x1: float, x2: float) -> np.ndarray:
    """Example 1's regressor `phi_{i,2} = [x2, x2^3]`."""
    return np.array([x2, x2**3])


def example2_phi1(x1: float) -> np.ndarray:
    """Example 2's regressor `phi_{i,1} = [cos x1]`."""
    return np.array(agents.regressors(agents.SCALAR, "example2", [x1, 0.0])[0][0])


def example2_dphi1(x1: float) -> np.ndarray:
    """The derivative of `example2_phi1`: `[-sin x1]`."""
    return np.array(agents.regressors(agents.SCALAR, "example2", [x1, 0.0])[1])


def example2_phi2(x1: float, x2: float) -> np.ndarray:
    """Example 2's regressor `phi_{i,2} = [x1 sin x2]`."""
    return np.array(agents.regressors(agents.SCALAR, "example2", [x1, x2])[0][1])


def _plant(kind: str, i: int, x, u: float, t: float) -> np.ndarray:
    xs = _floats(x)
    gains, theta, amp, phase = agents.agent(kind, int(i))
    phis, _ = agents.regressors(agents.SCALAR, kind, xs)
    ones = [1.0] * len(xs)
    return np.array(
        agents.plant(agents.SCALAR, float(t), xs, float(u), phis, gains, theta, amp, ones, phase)
    )


def plant_rhs_example1(i: int, x, u: float, t: float) -> np.ndarray:
    """Vessel `i`, `T psi'' + psi' + W psi'^3 = M u + 0.2 i cos t`, as `x' = f(x, u, t)`.

    In the strict-feedback form `x1' = x2`, `x2' = g2 u + theta^T [x2, x2^3] + 0.2 i cos(t) / T`.
    """
    return _plant("norrbin_vessel", i, x, u, t)


def plant_rhs_example2(i: int, x, u: float, t: float) -> np.ndarray:
    """Example 2's agent `i`: a second-order strict-feedback plant with mismatched terms."""
    return _plant("example2", i, x, u, t)
