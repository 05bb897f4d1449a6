"""An adaptive Rosenbrock-W method over per-agent Jacobian blocks.

The closed loop is stiff (ALGORITHM.md section 7): its robust terms have slope
``zeta eta^2 / epsilon`` amplified by ``|N(k)|``. A W-method keeps its order with any
approximation of the Jacobian, so it can use the per-agent blocks ``df_i/dw_i`` (neighbour
outputs held fixed) and never forms the ``(nW) x (nW)`` matrix: each step factorises ``n`` small
``W x W`` blocks. The integration loop that takes these steps is ``_loop.advance``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .._errors import MascotError
from ._base import AbstractSolver, check_count, check_tol
from ._field import field
from ._linalg import batched_inverse, batched_matvec, combine
from ._state import LoopState
from ._tableau import RODAS5P, RosenbrockTableau

EXACT_COUPLING_MAX_AGENTS = 100
KRYLOV_RESTART, KRYLOV_CYCLES = 20, 2


class RosenbrockW(AbstractSolver):
    """Adaptive Rosenbrock method over per-agent Jacobian blocks.

    Default tableau RODAS5P (Steinebach 2023: 8 stages, order 5(4), stiffly accurate, L-stable);
    ``ROS34PW2`` (order 3(2)) is a true W-method that keeps its order with any Jacobian and
    allows ``jacobian_every > 1`` (reuse the blocks over several steps). The blocks ``df_i/dw_i``
    hold the neighbours' outputs fixed; ``jacobian`` picks ``"autodiff"`` (default: exact
    forward-mode blocks) or ``"finite_difference"`` (one-sided differences). Exact blocks
    matter: once ``1/epsilon`` has grown the fast modes reach ``-4e6`` (m = 3) and a
    finite-difference block is not accurate enough for a step of ``1e-2`` there (the third-order
    network then needs about 100x more steps). ``coupling="exact"`` adds the neighbour coupling to
    the linear solves (a capacitance system of size ``n``, factorised densely: the Jacobian is
    then exact); ``"krylov"`` solves the same capacitance system by GMRES with sparse products
    (``O(edges)`` per iteration, no ``n x n`` matrix; as exact as ``"exact"`` to about
    ``1e-12``, for large networks); ``"none"`` drops it (block-diagonal: many more steps, for
    experiments). ``"auto"`` takes ``"exact"`` up to ``EXACT_COUPLING_MAX_AGENTS`` agents and
    ``"krylov"`` above.

    The error norm is the largest per-agent RMS of ``err / (atol + rtol |y|)``: every agent is
    integrated to the tolerance, however many agents the network has.

    The default tolerances are tight on purpose: while a Nussbaum gain searches for the sign of
    an unknown gain the closed loop is briefly unstable and amplifies local errors about a
    thousandfold, so ``rtol = 1e-6`` leaves errors near ``1e-3`` in the paper's transients.
    With ``rtol = 3e-9, atol = 1e-10`` Example 2 agrees with a run at 100x tighter tolerances to
    better than ``1e-5`` in every state."""

    rtol: float = 3e-9
    atol: float = 1e-10
    max_steps: int = 1_000_000
    jacobian_every: int = 1
    jacobian: str = "autodiff"
    coupling: str = "auto"
    safety: float = 0.9
    min_factor: float = 0.2
    max_factor: float = 5.0
    tableau: RosenbrockTableau = eqx.field(static=True, default=RODAS5P)

    def __check_init__(self):
        check_tol("rtol", self.rtol)
        check_tol("atol", self.atol)
        check_count("max_steps", self.max_steps)
        if self.jacobian not in ("autodiff", "finite_difference"):
            raise MascotError(
                f"jacobian must be 'autodiff' or 'finite_difference', got {self.jacobian!r}"
            )
        if self.coupling not in ("auto", "exact", "krylov", "none"):
            raise MascotError(
                f"coupling must be 'auto', 'exact', 'krylov' or 'none', got {self.coupling!r}"
            )
        check_count("jacobian_every", self.jacobian_every)

    @property
    def implicit(self) -> RosenbrockW:
        return self

    @property
    def label(self) -> str:
        return f"RosenbrockW/{self.tableau.name}"


def coupling_mode(solver: RosenbrockW, n: int) -> str:
    """How the linear solves treat the neighbour coupling: ``"exact"``, ``"krylov"`` or
    ``"none"`` (``"auto"``: exact up to ``EXACT_COUPLING_MAX_AGENTS`` agents, Krylov above)."""
    if solver.coupling != "auto":
        return solver.coupling
    return "exact" if n <= EXACT_COUPLING_MAX_AGENTS else "krylov"


def attempt(problem, solver: RosenbrockW, st: LoopState, h, coupling: str, adjacency):
    """One Rosenbrock step of size ``h`` from ``(st.t, st.y)`` with the field, blocks and
    ``df/dt`` that :func:`refresh` evaluated there; ``coupling`` from :func:`coupling_mode`
    (``adjacency``: the dense matrix for ``"exact"``, else None). Returns ``(y_new, err)``."""
    tab = solver.tableau
    s = tab.stages
    eye = [jnp.eye(j.shape[-1], dtype=j.dtype) for j in st.jac]
    inverses = [batched_inverse(e / (h * tab.gamma) - j) for e, j in zip(eye, st.jac, strict=True)]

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

    # Stage 0 uses the field at (t, y) that refresh() evaluated; stages 1..s-1 run in a
    # rolled loop (traced and compiled once: unrolling them costs 2-3 s of compilation
    # for a few percent of run time).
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
