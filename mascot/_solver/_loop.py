"""The compiled integration loop: `advance` for one run, `advance_members` for a batch of
ensemble members.

Each iteration refreshes the current point (`_refresh`: field, Jacobian blocks, peaks, output
times) and takes one step attempt of the solver (`AbstractSolver.step`). A solver of two kinds
of step (`AutoSwitch`) can also be compiled as two loops, one of each kind, each ending where
the run switches to the other: two smaller programs, which XLA compiles on two threads at once,
and the explicit one holds neither the Jacobian nor the Rosenbrock stages.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ._base import RUNNING, AbstractSolver
from ._field import EVENT_TOLERANCE, coincide
from ._refresh import evaluate, fill, fill_members, refresh
from ._state import LoopState, unfinished

KINDS = ("explicit", "implicit")


def check_kind(solver: AbstractSolver, kind: str | None) -> str | None:
    """`kind` checked; None for a solver with one kind of step only."""
    if kind not in (None, *KINDS):
        raise ValueError(f"kind must be None, 'explicit' or 'implicit', got {kind!r}")
    return None if len(solver.kinds) == 1 else kind


def advance(
    problem,
    solver: AbstractSolver,
    state: LoopState,
    t_end,
    step_limit=None,
    kind: str | None = None,
) -> LoopState:
    """Integrate from `state.t` to `t_end` (or until a failure), filling the output buffer.

    **Arguments:**

    - `problem`: the closed loop, an `AbstractField`.
    - `solver`: a solver with a compiled loop (`RosenbrockW`, `AutoSwitch`).
    - `state`: the loop state to start from.
    - `t_end`: where to stop.
    - `step_limit`: stop as well once `state.steps` reaches it (the next call goes on).
    - `kind`: for a solver of two kinds, take steps of that kind only (`"explicit"` or
      `"implicit"`) and stop as well where the run switches (`state.stiff` says which kind
      goes on); the explicit loop evaluates the field alone, the implicit one the Jacobian
      blocks at its first point. None takes both kinds in one loop.

    **Returns:** the loop state where it stopped.
    """
    kind = check_kind(solver, kind)
    consts = solver.init(problem)
    implicit = solver.implicit

    def cond(st: LoopState):
        going = unfinished(st, t_end)
        if kind is not None:
            going = going & (st.stiff == (kind == "implicit"))
        return going if step_limit is None else going & (st.steps < step_limit)

    def body(st: LoopState):
        st = refresh(problem, implicit, st, t_end, jacobian=kind != "explicit")
        return solver.step(problem, consts, st, t_end, kind)

    def body_with_events(st: LoopState):
        st = fire(problem, implicit, st, t_end)
        field = problem.given(st.events)
        st = refresh(field, implicit, st, t_end, jacobian=kind != "explicit")
        return step_to_event(solver, field, consts, st, t_end, kind)

    return jax.lax.while_loop(cond, body_with_events if problem.has_events else body, state)


def fire(problem, implicit, st: LoopState, t_end) -> LoopState:
    """The events due at `st.t` (a step ended there, or the run starts there): the output
    times before `t` are filled and the controls' integral taken up to `t` with the discrete
    state before the events (the left limit), then `jump` changes the state and the discrete
    state, and the point is due again (the output at `t` and the steps after it see the
    state after the events)."""
    due = (st.status == RUNNING) & at_event(problem, st)

    def before(q: LoopState) -> LoopState:
        q = evaluate(problem.given(q.events), implicit, q, t_end, jacobian=False)
        return fill(q, False, strict=True)

    def go(q: LoopState) -> LoopState:
        return jumped(problem, jax.lax.cond(q.h < 0, lambda a: a, before, q))

    return jax.lax.cond(due, go, lambda q: q, st)


def at_event(problem, st: LoopState):
    """Whether `st.t` has reached the next event of `problem` (within `EVENT_TOLERANCE`)."""
    slack = EVENT_TOLERANCE * jnp.maximum(1.0, jnp.abs(st.t))
    return st.t >= problem.next_event(st.events) - slack


def jumped(problem, st: LoopState) -> LoopState:
    """The state after `problem.jump` at `st.t`, its point due again (the field, the
    controls and the Jacobian blocks evaluated anew)."""
    y, events = problem.jump(st.t, st.y, st.events)
    return eqx.tree_at(
        lambda a: (a.y, a.events, a.fresh, a.f_known, a.jac_age),
        st,
        (y, events, jnp.asarray(False), jnp.asarray(False), jnp.asarray(10**9, jnp.int64)),
    )


def step_to_event(solver, field, consts, st: LoopState, t_end, kind) -> LoopState:
    """One step attempt of `solver` towards `t_end` that does not cross the next event of
    `field`, and ends on it exactly when it reaches it (`landed`)."""
    t_stop = jnp.minimum(t_end, field.next_event(st.events))
    return landed(solver.step(field, consts, st, t_stop, kind), t_stop)


def landed(st: LoopState, t_stop) -> LoopState:
    """A step that ended within `EVENT_TOLERANCE` of `t_stop` ends at `t_stop` exactly."""
    return eqx.tree_at(lambda q: q.t, st, jnp.where(coincide(st.t, t_stop), t_stop, st.t))


compiled_advance = eqx.filter_jit(advance)


def advance_members(
    problem,
    solver: AbstractSolver,
    groups,
    state: LoopState,
    t_end,
    step_limit,
    kind: str | None = None,
):
    """`advance` for a batch of members that differ in their agents' parameters (`groups`,
    shaped like the field's own with a leading member axis) and initial values: every leaf of
    `state` has a leading member axis, `step_limit` holds one limit per member.

    One loop over the batch, each member with its own step size, vectorised inside the
    iteration (`jax.vmap` of the refresh and the step) rather than around a loop per member:
    a vectorised `while_loop` would select every member's whole state, the output buffer
    included, at every iteration. Here a member that is done keeps its state by a select of
    the small part, and the outputs are written by `fill_members`. `kind` as for `advance`: a
    member stops where its loop switches to the other kind."""
    kind = check_kind(solver, kind)
    implicit = solver.implicit
    events = problem.has_events

    def member(g, st):
        field = problem.with_groups(g)
        return field.given(st.events) if events else field

    def one_refresh(g, st):
        return evaluate(member(g, st), implicit, st, t_end, jacobian=kind != "explicit")

    def one_step(g, st):
        field = member(g, st)
        if not events:
            return solver.step(field, solver.init(field), st, t_end, kind)
        return step_to_event(solver, field, solver.init(field), st, t_end, kind)

    def going(st: LoopState):
        go = unfinished(st, t_end) & (st.steps < step_limit)
        return go if kind is None else go & (st.stiff == (kind == "implicit"))

    def one_left(g, st):  # `fire`'s left limit, for one member
        return evaluate(member(g, st), implicit, st, t_end, jacobian=False)

    def one_jump(g, st):
        return jumped(problem.with_groups(g), st)

    def fire_members(st: LoopState, go):
        """`fire` for the members `go` whose step ended at an event."""
        due = go & jax.vmap(lambda q: at_event(problem, q))(st)

        def fired(st: LoopState):
            later = due & (st.h >= 0)
            old = eqx.tree_at(lambda q: q.saved, st, ())
            left = _select(later, jax.vmap(one_left)(groups, old), old)
            filled = fill_members(
                eqx.tree_at(lambda q: q.saved, left, st.saved),
                jnp.zeros_like(later),
                later,
                strict=True,
            )
            left = eqx.tree_at(
                lambda q: (q.saved_upto, q.t_out), left, (filled.saved_upto, filled.t_out)
            )
            new = _select(due, jax.vmap(one_jump)(groups, left), left)
            return eqx.tree_at(lambda q: q.saved, new, filled.saved)

        return jax.lax.cond(jnp.any(due), fired, lambda q: q, st)

    def body(st: LoopState):
        go = going(st)
        if events:
            st = fire_members(st, go)
        first = st.h < 0
        old = eqx.tree_at(lambda q: q.saved, st, ())
        core = jax.vmap(one_refresh)(groups, old)
        filled = fill_members(eqx.tree_at(lambda q: q.saved, core, st.saved), first, go)
        core = eqx.tree_at(
            lambda q: (q.saved_upto, q.t_out), core, (filled.saved_upto, filled.t_out)
        )
        new = _select(go, jax.vmap(one_step)(groups, core), old)
        return eqx.tree_at(lambda q: q.saved, new, filled.saved)

    return jax.lax.while_loop(lambda st: jnp.any(going(st)), body, state)


def _members(go, leaf):
    """`go` (one flag per member) shaped to broadcast against `leaf`."""
    return go.reshape(go.shape + (1,) * (leaf.ndim - 1))


def _select(go, a, b):
    """`a` for the members `go`, `b` for the others (every leaf with a member axis)."""
    return jax.tree.map(lambda x, y: jnp.where(_members(go, x), x, y), a, b)


__all__ = ["KINDS", "advance", "advance_members", "check_kind", "compiled_advance"]
