"""The compiled integration loop of both solvers: :class:`RosenbrockW` alone, or
:class:`AutoSwitch`, which takes explicit Runge-Kutta steps (``_explicit``) while the closed
loop is not stiff and switches in both directions.

Each iteration of the loop refreshes the current point (``_refresh``: field, Jacobian blocks,
peaks, output times), then takes one step attempt of the current kind; acceptance and the
next step size are ``_control``'s.

An :class:`AutoSwitch` run can also be compiled as two loops, one of each kind of step
(``kind="explicit"`` or ``"implicit"``), each ending where the run switches to the other
kind: two smaller programs, which XLA compiles on two threads at once (``simulate`` does), and
the explicit one holds neither the Jacobian nor the Rosenbrock stages."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from . import _explicit, _rosenbrock
from ._base import RUNNING, AbstractSolver
from ._control import control, error_norm, explicit_norm, moved, step_size
from ._linalg import batched_matvec
from ._refresh import evaluate, fill_members, refresh
from ._state import LoopState, unfinished, where

# power iterations per accepted implicit step for the switch back to the explicit method
POWER_ITERATIONS = 2


def dominant_eigenvalue(problem, st: LoopState):
    """``|lambda|`` of the full Jacobian (the blocks plus the coupling ``f_s a_ij``) by power
    iterations that go on from the last step's vector, and the new vector."""
    v, rho = st.probe, jnp.zeros((), st.t.dtype)
    for _ in range(POWER_ITERATIONS):
        sv = problem.neighbour_sums(v)
        jv = tuple(
            batched_matvec(j, a) + fs * b[:, None]
            for j, a, fs, b in zip(st.jac, v, st.f_s, sv, strict=True)
        )
        norm_v = jnp.sqrt(sum(jnp.sum(a**2) for a in v))
        norm_jv = jnp.sqrt(sum(jnp.sum(a**2) for a in jv))
        rho = norm_jv / norm_v
        ok = (norm_jv > 0) & jnp.isfinite(norm_jv)
        v = tuple(jnp.where(ok, a / norm_jv, b) for a, b in zip(jv, v, strict=True))
    return rho, v


KINDS = ("explicit", "implicit")


def explicit_unrolled(solver: AbstractSolver, layouts) -> bool:
    """Whether the explicit stages of an :class:`AutoSwitch` run are unrolled: its
    ``unroll``, by default up to order m = 2 (see ``_explicit.attempt``). Unrolled, the
    explicit loop is the larger program of the two (Example 2 compiles it in 3.0 s and the
    implicit one in 2.8 s); rolled, the smaller (the third-order network: 2.6 s and 7.8 s)."""
    if solver.implicit is not solver and solver.unroll is not None:
        return solver.unroll
    return max(lay.m for lay in layouts) <= 2


def stepper(problem, solver: AbstractSolver, t_end, kind: str | None = None):
    """One step attempt from a refreshed state: the Rosenbrock step, or for an
    :class:`AutoSwitch` the step of the current kind and the switch between them (with
    ``kind``, only steps of that kind); a state that is not running or has reached ``t_end``
    is returned as it is."""
    switching = solver.implicit is not solver
    sw, solver = solver, solver.implicit
    coupling = _rosenbrock.coupling_mode(solver, problem.n)
    adjacency = problem.adjacency() if coupling == "exact" else None
    unroll_explicit = explicit_unrolled(sw, problem.layouts)
    rk = sw.tableau if switching else None
    tab = solver.tableau

    def implicit_step(st: LoopState) -> LoopState:
        h, last = step_size(st, t_end)
        y_new, err = _rosenbrock.attempt(problem, solver, st, h, coupling, adjacency)
        enorm = error_norm(solver, err, st.y, y_new)
        accept, h_next, steps, status, worst = control(
            solver, st, h, last, enorm, err, y_new, 1.0 / (tab.embedded_order + 1)
        )
        new = moved(st, accept, h, y_new, h_next, steps, status, worst, tab.stages - 1)
        if not switching:
            return new
        # Back to the explicit method once h |lambda| (power iterations on the blocks and the
        # coupling) stays small.
        rho, probe = dominant_eigenvalue(problem, st)
        calm = jnp.where(h * rho < sw.nonstiff_threshold, st.stiff_count + 1, 0)
        count = jnp.where(accept, calm, st.stiff_count)
        switch = accept & (count >= sw.nonstiff_after)
        return eqx.tree_at(
            lambda q: (q.stiff, q.stiff_count, q.calm_count, q.switches, q.probe),
            new,
            (
                ~switch,
                jnp.where(switch, 0, count),
                jnp.zeros_like(st.calm_count),
                st.switches + switch,
                probe,
            ),
        )

    def explicit_step(st: LoopState) -> LoopState:
        h, last = step_size(st, t_end)
        # End the step at the next output time inside it: the output is then the step's own
        # solution, not a cubic interpolant over a long high-order step (Example 2: 2.7e-6
        # instead of 1.3e-9 from the reference with DOP853).
        inside = (st.t_out > st.t) & (st.t_out < st.t + h)
        t_new = jnp.where(inside, st.t_out, st.t + h)
        h, last = jnp.where(inside, st.t_out - st.t, h), last | inside
        y_new, err, err_low, f_new, u_new, h_lambda = _explicit.attempt(
            rk, problem, st.t, st.y, st.f, h, unroll=unroll_explicit
        )
        enorm = explicit_norm(solver, err, err_low, st.y, y_new) / sw.explicit_tolerance
        accept, h_next, steps, status, worst = control(
            solver, st, h, last, enorm, err, y_new, rk.alpha, rk.beta
        )
        new = moved(st, accept, h, y_new, h_next, steps, status, worst, rk.stages, t_new)
        # Hairer's stiffness test on accepted steps
        above = h_lambda > sw.threshold
        calm = jnp.where(above, 0, st.calm_count + 1)
        count = jnp.where(
            above, st.stiff_count + 1, jnp.where(calm >= sw.nonstiff_reset, 0, st.stiff_count)
        )
        count = jnp.where(accept, count, st.stiff_count)
        calm = jnp.where(accept, calm, st.calm_count)
        switch = accept & (count >= sw.stiff_after)
        return eqx.tree_at(
            lambda q: (
                q.f,
                q.u,
                q.f_known,
                q.stiff,
                q.stiff_count,
                q.calm_count,
                q.switches,
                q.jac_age,
                q.explicit_steps,
                q.err_prev,
                q.rejected_last,
            ),
            new,
            (
                where(accept, f_new, st.f),
                where(accept, u_new, st.u),
                accept & ~switch,
                switch,
                jnp.where(switch, 0, count),
                jnp.where(switch, 0, calm),
                st.switches + switch,
                jnp.where(switch, 10**9, st.jac_age),
                st.explicit_steps + 1,
                jnp.where(accept, jnp.maximum(enorm, 1e-4), st.err_prev),
                ~accept,
            ),
        )

    def step(st: LoopState) -> LoopState:
        go = (st.status == RUNNING) & (st.t < t_end)
        if not switching:
            return where(go, implicit_step(st), st)
        # A branch that leaves the state as it is instead of a select of every leaf (which
        # took 10 of the 24 us of an explicit step), and the output buffer kept out of the
        # branches.
        core = eqx.tree_at(lambda q: q.saved, st, ())
        if kind is None:
            branch = jnp.where(go, jnp.where(st.stiff, 0, 1), 2)
            new = jax.lax.switch(branch, (implicit_step, explicit_step, lambda q: q), core)
        else:
            one = implicit_step if kind == "implicit" else explicit_step
            new = jax.lax.cond(go, one, lambda q: q, core)
        return eqx.tree_at(lambda q: q.saved, new, st.saved)

    return step


def _kind(solver: AbstractSolver, kind: str | None) -> str | None:
    """``kind`` checked; None for a solver with one kind of step only."""
    if kind not in (None, *KINDS):
        raise ValueError(f"kind must be None, 'explicit' or 'implicit', got {kind!r}")
    return None if solver.implicit is solver else kind


def advance(
    problem,
    solver: AbstractSolver,
    state: LoopState,
    t_end,
    step_limit=None,
    kind: str | None = None,
) -> LoopState:
    """Integrate from ``state.t`` to ``t_end`` (or until a failure), filling the output buffer;
    with ``step_limit``, stop as well once ``state.steps`` reaches it (the next call goes on).
    For an :class:`AutoSwitch`, ``kind`` (``"explicit"`` or ``"implicit"``) takes steps of that
    kind only and stops as well where the run switches (``state.stiff`` says which kind goes
    on); the explicit loop evaluates the field alone, and the implicit one the Jacobian blocks
    at its first point. ``None`` takes both kinds in one loop.

    ``problem`` (a :class:`ClosedLoop`) provides ``rhs(t, y)``,
    ``linearise(t, y, method) -> (f, u, jac, f_t, f_s)``, ``layouts``, ``scatter``, ``index``,
    ``neighbour_sum`` and ``adjacency``;
    ``y`` is a tuple of ``(n_g, W_g)`` arrays and ``jac`` the matching ``(n_g, W_g, W_g)`` blocks.
    ``solver`` is a :class:`RosenbrockW` or an :class:`AutoSwitch` around one.
    """
    kind = _kind(solver, kind)
    step = stepper(problem, solver, t_end, kind)
    implicit = solver.implicit

    def cond(st: LoopState):
        going = unfinished(st, t_end)
        if kind is not None:
            going = going & (st.stiff == (kind == "implicit"))
        return going if step_limit is None else going & (st.steps < step_limit)

    def body(st: LoopState):
        return step(refresh(problem, implicit, st, t_end, jacobian=kind != "explicit"))

    return jax.lax.while_loop(cond, body, state)


def advance_members(
    problem,
    solver: AbstractSolver,
    groups,
    state: LoopState,
    t_end,
    step_limit,
    kind: str | None = None,
):
    """:func:`advance` for a batch of members that differ in their agents' parameters
    (``groups``, the batched ``problem.groups``) and initial values: every leaf of ``state``
    and ``groups`` has a leading member axis, ``step_limit`` holds one limit per member.

    One loop over the batch, each member with its own step size, vectorised inside the
    iteration (``jax.vmap`` of the refresh and the step) rather than around a loop per member:
    a vectorised ``while_loop`` would select every member's whole state, the output buffer
    included, at every iteration. Here a member that is done keeps its state by a select of
    the small part, and the outputs are written by :func:`fill_members`. ``kind`` as for
    :func:`advance`: a member stops where its loop switches to the other kind."""
    kind = _kind(solver, kind)
    implicit = solver.implicit

    def member(g):
        return eqx.tree_at(lambda c: c.groups, problem, g)

    def one_refresh(g, st):
        return evaluate(member(g), implicit, st, t_end, jacobian=kind != "explicit")

    def one_step(g, st):
        return stepper(member(g), solver, t_end, kind)(st)

    def going(st: LoopState):
        go = unfinished(st, t_end) & (st.steps < step_limit)
        return go if kind is None else go & (st.stiff == (kind == "implicit"))

    def body(st: LoopState):
        go = going(st)
        first = st.h < 0
        old = eqx.tree_at(lambda q: q.saved, st, ())
        core = jax.vmap(one_refresh)(groups, old)
        filled = fill_members(eqx.tree_at(lambda q: q.saved, core, st.saved), first, go)
        core = eqx.tree_at(
            lambda q: (q.saved_upto, q.t_out), core, (filled.saved_upto, filled.t_out)
        )
        new = jax.vmap(one_step)(groups, core)
        new = jax.tree.map(lambda a, b: jnp.where(_members(go, a), a, b), new, old)
        return eqx.tree_at(lambda q: q.saved, new, filled.saved)

    return jax.lax.while_loop(lambda st: jnp.any(going(st)), body, state)


def _members(go, leaf):
    """``go`` (one flag per member) shaped to broadcast against ``leaf``."""
    return go.reshape(go.shape + (1,) * (leaf.ndim - 1))
