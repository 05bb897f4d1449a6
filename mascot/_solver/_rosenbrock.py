"""An adaptive Rosenbrock-W method over per-agent Jacobian blocks: `RosenbrockW`.

The closed loop is stiff (docs/algorithm.md, section 7): its robust terms have slope
`zeta eta^2 / epsilon` amplified by `|N(k)|`. A W-method keeps its order with any
approximation of the Jacobian, so it can use the per-agent blocks `df_i/dw_i` (neighbour
outputs held fixed) and never forms the `(nW) x (nW)` matrix: each step factorises `n` small
`W x W` blocks, and the neighbour coupling enters through a capacitance system of size `n`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ._base import RUNNING, AbstractSolver, check_count, check_tol
from ._control import control, error_norm, moved, step_size
from ._driver import run_rounds
from ._field import field
from ._linalg import batched_inverse, batched_matvec, combine
from ._options import (
    EXACT_COUPLING_MAX_AGENTS,
    Coupling,
    JacobianMethod,
    check_choice,
)
from ._state import LoopState, where
from ._tableau import RODAS5P, RosenbrockTableau

KRYLOV_RESTART, KRYLOV_CYCLES = 20, 2


class RosenbrockW(AbstractSolver):
    """Adaptive Rosenbrock method over per-agent Jacobian blocks.

    **Arguments:**

    - `rtol`, `atol`: the tolerances of the error norm, the largest per-agent RMS of
      `err / (atol + rtol |y|)` (every agent is integrated to the tolerance).
    - `max_steps`: the run stops after this many steps.
    - `jacobian_every`: reuse the blocks over this many steps (above 1 for a true W-method
      such as `ROS34PW2` only).
    - `jacobian`: how the blocks `df_i/dw_i` are computed, a `JacobianMethod` (`_options`).
    - `coupling`: how the linear solves treat the neighbour coupling, a `Coupling`
      (`_options`).
    - `safety`, `min_factor`, `max_factor`: the step-size controller,
      `h_new = h clip(safety err^(-1/(q+1)), min_factor, max_factor)`.
    - `tableau`: the method, default RODAS5P (Steinebach 2023: 8 stages, order 5(4), stiffly
      accurate, L-stable); `ROS34PW2` (order 3(2)) is a true W-method.

    The default tolerances are tight: while a Nussbaum gain searches for the sign of an
    unknown gain the closed loop is briefly unstable and amplifies local errors.
    """

    rtol: float = 3e-9
    atol: float = 1e-10
    max_steps: int = 1_000_000
    jacobian_every: int = 1
    jacobian: JacobianMethod = "autodiff"
    coupling: Coupling = "auto"
    safety: float = 0.9
    min_factor: float = 0.2
    max_factor: float = 5.0
    tableau: RosenbrockTableau = eqx.field(static=True, default=RODAS5P)

    def __check_init__(self):
        check_tol("rtol", self.rtol)
        check_tol("atol", self.atol)
        check_count("max_steps", self.max_steps)
        check_choice("jacobian", self.jacobian, JacobianMethod)
        check_choice("coupling", self.coupling, Coupling)
        check_count("jacobian_every", self.jacobian_every)

    @property
    def implicit(self) -> RosenbrockW:
        return self

    @property
    def label(self) -> str:
        return f"RosenbrockW/{self.tableau.name}"

    @property
    def kinds(self) -> tuple[None]:
        return (None,)

    @property
    def starts_stiff(self) -> bool:
        return True

    def longest_kind(self, layouts) -> None:
        return None

    def coupling_for(self, n: int) -> str:
        """The coupling of the linear solves for `n` agents: `"exact"`, `"krylov"` or
        `"none"` (`"auto"`: exact up to `EXACT_COUPLING_MAX_AGENTS` agents, Krylov above)."""
        if self.coupling != "auto":
            return self.coupling
        return "exact" if n <= EXACT_COUPLING_MAX_AGENTS else "krylov"

    def init(self, field) -> tuple:
        """`(coupling, adjacency)`: `coupling_for(field.n)`, and the dense adjacency matrix
        for the exact coupling (else None)."""
        coupling = self.coupling_for(field.n)
        return coupling, field.adjacency() if coupling == "exact" else None

    def attempt(self, problem, consts, st, h):
        """One Rosenbrock step of size `h` from `(st.t, st.y)`, with the field, blocks and
        `df/dt` there (`st.f`, `st.jac`, `st.f_t`, `st.f_s`); `consts` from `init`.

        **Returns:** `(y_new, err)`, the solution and its local error estimate.
        """
        coupling, adjacency = consts
        tab = self.tableau
        s = tab.stages
        eye = [jnp.eye(j.shape[-1], dtype=j.dtype) for j in st.jac]
        inverses = [
            batched_inverse(e / (h * tab.gamma) - j) for e, j in zip(eye, st.jac, strict=True)
        ]

        def block_solve(rhs):
            return tuple(batched_matvec(mi, r) for mi, r in zip(inverses, rhs, strict=True))

        if coupling != "none":
            # (M_D - B A C) x = r with M_D the blocks, B = df/ds, C picks y = x_1: solve the
            # n x n capacitance system (I - diag(q) A) z = C M_D^-1 r for z = C x, densely
            # (LU) or by GMRES with sparse products (O(edges) per iteration).
            p_vec = block_solve(st.f_s)
            q = problem.scatter([pv[:, 0] for pv in p_vec])
            if coupling == "exact":
                cap = jnp.eye(q.shape[0], dtype=q.dtype) - q[:, None] * adjacency
                k_inv = batched_inverse(cap[None])[0]

                def capacitance_solve(b):
                    return k_inv @ b

            else:

                def capacitance_solve(b):
                    z, _ = jax.scipy.sparse.linalg.gmres(
                        lambda z: z - q * problem.neighbour_sum(z),
                        b,
                        x0=b,
                        tol=1e-13,
                        atol=0.0,
                        restart=KRYLOV_RESTART,
                        maxiter=KRYLOV_CYCLES,
                    )
                    return z

            def solve(rhs):
                v = block_solve(rhs)
                z = capacitance_solve(problem.scatter([a[:, 0] for a in v]))
                az = problem.gather(problem.neighbour_sum(z))
                return tuple(a + pv * azg[:, None] for a, pv, azg in zip(v, p_vec, az, strict=True))

        else:
            solve = block_solve

        a_mat, c_mat, d_vec, c_vec = (jnp.asarray(v) for v in (tab.a, tab.C, tab.d, tab.c))

        def stage_rhs(i, us, fi):
            return tuple(
                fa + combine(c_mat[i], u) / h + (h * d_vec[i]) * ft
                for fa, u, ft in zip(fi, us, st.f_t, strict=True)
            )

        # Stage 0 uses the field at (t, y) that the refresh evaluated; stages 1..s-1 run in a
        # rolled loop (traced and compiled once).
        zeros = tuple(jnp.zeros((s,) + a.shape, a.dtype) for a in st.y)
        u0 = solve(stage_rhs(0, zeros, st.f))
        us0 = tuple(b.at[0].set(v) for b, v in zip(zeros, u0, strict=True))

        def stage(i, us):
            yi = tuple(a + combine(a_mat[i], u) for a, u in zip(st.y, us, strict=True))
            fi = field(problem, st.t + c_vec[i] * h, yi)[0]
            ui = solve(stage_rhs(i, us, fi))
            return tuple(b.at[i].set(v) for b, v in zip(us, ui, strict=True))

        us = jax.lax.fori_loop(1, s, stage, us0)
        m_vec, me_vec = jnp.asarray(tab.m), jnp.asarray(tab.m_error)
        y_new = tuple(a + jnp.tensordot(m_vec, u, axes=1) for a, u in zip(st.y, us, strict=True))
        err = tuple(jnp.tensordot(me_vec, u, axes=1) for u in us)
        return y_new, err

    def take_step(self, problem, consts, st: LoopState, t_end):
        """A controlled step attempt: `attempt`, the error norm, acceptance and the next step
        size.

        **Returns:** `(new, accept, h)`: the loop state after the attempt, whether the step was
        accepted, and the step size tried.
        """
        tab = self.tableau
        h, last = step_size(st, t_end)
        y_new, err = self.attempt(problem, consts, st, h)
        enorm = error_norm(self, err, st.y, y_new)
        accept, h_next, steps, status, worst = control(
            self, st, h, last, enorm, err, y_new, 1.0 / (tab.embedded_order + 1)
        )
        new = moved(st, accept, h, y_new, h_next, steps, status, worst, tab.stages - 1)
        return new, accept, h

    def step(self, field, consts, st, t_end, kind=None):
        go = (st.status == RUNNING) & (st.t < t_end)
        return where(go, self.take_step(field, consts, st, t_end)[0], st)

    def integrate(self, field, t0, t1, grid, y0, *, progress=None, compiled=None):
        return run_rounds(self, field, t0, t1, grid, y0, progress=progress, compiled=compiled)

    def to_dict(self) -> dict:
        return {
            "method": "rosenbrock",
            "rtol": self.rtol,
            "atol": self.atol,
            "max_steps": self.max_steps,
            "jacobian": self.jacobian,
            "coupling": self.coupling,
        }


__all__ = ["RosenbrockW"]
