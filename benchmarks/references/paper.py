"""The paper's three closed-loop cases, built from the paper's numbers alone.

- `example1_s1`, `example1_s2`: five Norrbin vessels with Example 1's known-first-gain design
  (`c = 4`, `mu = 0.2`, `rho = 2`) on topology S1 / S2;
- `example2`: five agents of Example 2 with the general design (`c = 5`, `mu = 0.5`, `rho = 1`)
  on S1;

all with `lambda = (1, 2)`, `epsilon(t) = exp(-0.05 t)` and `gamma_i = lambda_1 / d_i`. The state
is `benchmarks.references.network`'s layout: per agent `[x1, x2, xi1, xi2, k, theta_hat_2 (2),
zeta1, zeta2]` (Example 1, `W = 9`) or `[x1, x2, xi1, xi2, k1, k2, theta_hat_1 (1),
theta_hat_2 (2), zeta1, zeta2]` (Example 2, `W = 11`). In S2 agent 1 is the root: its `xi` stays
at `[gamma_1, 0]`.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from . import agents, network

N_AGENTS = 5

CASES = ("example1_s1", "example1_s2", "example2")
"""The names of the three cases."""

EDGES_S1 = ((1, 2), (2, 1), (2, 3), (3, 4), (4, 5), (1, 5))
"""Topology S1 (also Example 2's): `(j, i)` means that agent `i` hears agent `j`."""

EDGES_S2 = ((1, 2), (2, 3), (3, 4), (4, 5), (1, 5))
"""Topology S2: agent 1 hears nobody (the root)."""

X0_EXAMPLE1 = np.array(
    [[np.pi / 2, 0.0], [-np.pi / 4, 0.0], [-np.pi / 3, 0.0], [np.pi / 5, 0.0], [-np.pi / 2, 0.0]]
)
X0_EXAMPLE2 = np.array(
    [
        [np.pi, -np.pi / 2],
        [-np.pi / 5, -np.pi / 3],
        [-np.pi, np.pi / 4],
        [-np.pi / 2, np.pi / 5],
        [np.pi / 6, np.pi / 6],
    ]
)

DESIGNS = {
    "example1": {"c": (4.0, 4.0), "mu": (0.2, 0.2), "rho": (2.0, 2.0)},
    "example2": {"c": (5.0, 5.0), "mu": (0.5, 0.5), "rho": (1.0, 1.0)},
}
"""The design constants of each example, per step."""


def adjacency(edges) -> np.ndarray:
    """Adjacency matrix `A` (0-based) with `A[i-1, j-1] = 1` for each edge `(j, i)`."""
    a = np.zeros((N_AGENTS, N_AGENTS))
    for j, i in edges:
        a[i - 1, j - 1] = 1.0
    return a


def _check_case(case: str) -> str:
    if case not in CASES:
        raise ValueError(f"unknown case {case!r}; expected one of {CASES}")
    return case


def case_adjacency(case: str) -> np.ndarray:
    """Adjacency matrix of `case` (S2 for `example1_s2`, S1 otherwise)."""
    return adjacency(EDGES_S2 if _check_case(case) == "example1_s2" else EDGES_S1)


@functools.cache
def case_problem(case: str) -> network.Problem:
    """The `network.Problem` of `case`, every reference and adaptive state starting at zero."""
    ex1 = _check_case(case) != "example2"
    kind = "norrbin_vessel" if ex1 else "example2"
    g, th, amp, freq, ph = agents.paper_agents(kind, N_AGENTS)
    A = case_adjacency(case)
    d = A.sum(axis=1)
    lam = np.array([1.0, 2.0])
    design = DESIGNS["example1" if ex1 else "example2"]
    x0 = X0_EXAMPLE1 if ex1 else X0_EXAMPLE2
    return network.Problem(
        name=case,
        kind=kind,
        n=N_AGENTS,
        m=2,
        p=th.shape[1],
        known=1 if ex1 else 0,
        known_gain=1.0,
        A=A,
        gains=g,
        theta=th,
        tau_amp=amp,
        tau_freq=freq,
        tau_phase=ph,
        **{key: np.array(val) for key, val in design.items()},
        lam=np.tile(lam, (N_AGENTS, 1)),
        gamma=np.where(d > 0, lam[0] / np.where(d > 0, d, 1.0), 0.0),
        nonroot=(d > 0).astype(float),
        eps_rate=0.05,
        eps_scale=1.0,
        t1=0.0,
        x0=x0.copy(),
        xi0=np.zeros_like(x0),
    )


def block_size(case: str) -> int:
    """State entries per agent of `case`."""
    return case_problem(case).W


@functools.cache
def _field(case: str):
    return network.make_field(case_problem(case))


def rhs(case: str, t: float, y) -> np.ndarray:
    """The closed-loop right-hand side `y' = F(t, y)` of `case`."""
    return _field(case)(float(t), np.asarray(y, dtype=float))[0]


def outputs(case: str, t: float, y) -> dict:
    """Controller signals at `(t, y)`: `u` (5,), `alpha1` (5,), `z` (5, 2), `s` (5,)."""
    y = np.asarray(y, dtype=float)
    sig = _field(case)(float(t), y)[1]
    x1 = y[0 : N_AGENTS * block_size(case) : block_size(case)]
    return {
        "u": sig["u"][:, 0],
        "alpha1": sig["alpha1"][:, 0],
        "z": np.stack([z[:, 0] for z in sig["z"]], axis=1),
        "s": case_adjacency(case) @ x1,
    }


def jac_sparsity(case: str) -> np.ndarray:
    """Structural Jacobian sparsity of `rhs` (for implicit solvers)."""
    return network.jac_sparsity(case_problem(case))


def initial_state(case: str, xi1_0=None, gamma1: float | None = None) -> np.ndarray:
    """Initial flat state of `case`.

    **Arguments:**

    - `case`: one of `CASES`.
    - `xi1_0`: Example 1's `xi_{i,1}(0)`, 5 values (required for S1 and S2; in S2 also 4, for
      agents 2..5, since agent 1's is `gamma1`). Example 2 takes none: its `xi(0) = x(0)`.
    - `gamma1`: the root's reference in S2 (required there, refused elsewhere).

    **Returns:** the state with the paper's `x(0)`, `xi_{i,2}(0) = 0` in Example 1, and every
    adaptive state zero.
    """
    P = case_problem(case)
    if case == "example2":
        if xi1_0 is not None or gamma1 is not None:
            raise ValueError("example2 takes no random initial values")
        return dataclasses.replace(P, xi0=P.x0.copy()).y0()
    if xi1_0 is None:
        raise ValueError(f"{case} needs xi1_0")
    xi1_0 = np.atleast_1d(np.asarray(xi1_0, dtype=float))
    if case == "example1_s2":
        if gamma1 is None:
            raise ValueError("example1_s2 needs gamma1")
        if xi1_0.shape == (N_AGENTS - 1,):
            xi1_0 = np.concatenate(([gamma1], xi1_0))
        xi1_0 = xi1_0.copy()
        xi1_0[0] = gamma1
    elif gamma1 is not None:
        raise ValueError("gamma1 is only used in example1_s2")
    if xi1_0.shape != (N_AGENTS,):
        raise ValueError("xi1_0 must hold one value per agent")
    xi0 = np.zeros((N_AGENTS, 2))
    xi0[:, 0] = xi1_0
    return dataclasses.replace(P, xi0=xi0).y0()


def solve(
    case: str,
    t_eval,
    xi1_0=None,
    gamma1: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    method: str = "LSODA",
    return_solution: bool = False,
):
    """Integrate the closed loop of `case` from `t = 0` with SciPy and sample it at `t_eval`.

    **Arguments:**

    - `case`, `xi1_0`, `gamma1`: as `initial_state`.
    - `t_eval`: the sample times (the last is the horizon).
    - `rtol`, `atol`, `method`: `scipy.integrate.solve_ivp`'s; `BDF` and `Radau` get the
      structural Jacobian sparsity. `LSODA` by default: the early transient holds fast unstable
      phases (the Nussbaum gain sweeps through the wrong sign, `|g N(k)|` in the thousands),
      which an implicit BDF integrates inaccurately at a given `rtol`.
    - `return_solution`: also return the whole state and SciPy's result.

    **Returns:** `x` of shape `(len(t_eval), 5, 2)` (the plant states), or with
    `return_solution=True` `(x, y, sol)`: `y` of shape `(len(t_eval), 5 W)` and SciPy's result
    with dense output (`sol.sol(t)` evaluates the trajectory anywhere on the interval).
    """
    from scipy.integrate import solve_ivp

    t_eval = np.asarray(t_eval, dtype=float)
    y0 = initial_state(case, xi1_0=xi1_0, gamma1=gamma1)
    kwargs = {"jac_sparsity": jac_sparsity(case)} if method in ("BDF", "Radau") else {}
    sol = solve_ivp(
        lambda t, y: rhs(case, t, y),
        (0.0, float(t_eval[-1])),
        y0,
        method=method,
        t_eval=t_eval,
        rtol=rtol,
        atol=atol,
        dense_output=True,
        **kwargs,
    )
    if not sol.success:
        raise RuntimeError(f"reference integration of {case} failed: {sol.message}")
    b = block_size(case)
    y = sol.y.T
    x = y.reshape(len(t_eval), N_AGENTS, b)[:, :, 0:2].copy()
    if return_solution:
        return x, y, sol
    return x
