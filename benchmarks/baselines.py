"""The closed loop written the way a user without mascot would write it.

The right-hand sides are `benchmarks.references.network`'s: the agents written out from the
paper's formulas, the controller of order 2 by hand and higher orders derived with SymPy.
mascot is only read for a scenario's numbers (graph, design constants, initial values), what a
user would type in from the scenario's description.
"""

from __future__ import annotations

import numpy as np

from benchmarks.references.agents import KINDS, paper_agents
from benchmarks.references.network import (
    Problem,
    SympyController,
    jac_sparsity,
    jax_rhs,
    make_rhs,
    numpy_rhs,
    sympy_controller,
)

__all__ = [
    "KINDS",
    "SCENARIO_KINDS",
    "Problem",
    "SympyController",
    "jac_sparsity",
    "jax_rhs",
    "make_rhs",
    "numpy_rhs",
    "problem_from_scenario",
    "sympy_controller",
]

SCENARIO_KINDS = {
    "example1_s1": "norrbin_vessel",
    "example1_s2": "norrbin_vessel",
    "example2": "example2",
    "third_order": "third_order",
}
"""The agent kind of each benchmarked scenario."""


def problem_from_scenario(sc, kind: str | None = None) -> Problem:
    """The numbers of a mascot scenario, in the form the plain right-hand sides use.

    **Arguments:**

    - `sc`: a [`mascot.Scenario`][].
    - `kind`: the agents' kind (one of `KINDS`); by default it follows from the scenario's name.

    **Returns:** the `Problem`; a root's reference starts at `[gamma, 0, ...]`.
    """
    net = sc.network
    n, m = net.n, net.m
    kind = SCENARIO_KINDS[sc.name] if kind is None else kind
    g, th, amp, freq, ph = paper_agents(kind, n)
    design = net.design
    per = {
        k: np.broadcast_to(np.asarray(getattr(design, k), float), (m,)).copy()
        for k in ("c", "mu", "rho")
    }
    x0 = np.asarray(sc.x0, float)
    xi0 = x0.copy() if sc.xi0 is None else np.asarray(sc.xi0, float).copy()
    gam = np.asarray(net.gammas(x0[:, 0]), float)
    root = net.topology.in_degree == 0
    xi0[root] = 0.0
    xi0[root, 0] = gam[root]
    known = len(design.known_gains)
    return Problem(
        name=sc.name,
        kind=kind,
        n=n,
        m=m,
        p=th.shape[1],
        known=known,
        known_gain=design.known_gains[0] if known else 1.0,
        A=np.asarray(net.topology.adjacency, float),
        gains=g,
        theta=th,
        tau_amp=amp,
        tau_freq=freq,
        tau_phase=ph,
        c=per["c"],
        mu=per["mu"],
        rho=per["rho"],
        lam=np.asarray(net.reference.lambdas(n), float),
        gamma=gam,
        nonroot=(~root).astype(float),
        eps_rate=float(design.epsilon.rate),
        eps_scale=float(design.epsilon.scale),
        t1=float(sc.t1),
        x0=x0,
        xi0=xi0,
    )
