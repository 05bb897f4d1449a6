"""Batched ensembles: one compiled call integrates ``B`` copies of a network that differ in their
initial values (and in the root's ``gamma`` that follows from them) or in their agents'
parameters, each member with its own adaptive step size (one loop over the batch, the members
vectorised inside each iteration: ``_solver._loop.advance_members``)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike

from ._ensemble_result import EnsembleResult
from ._errors import MascotError
from ._network import ClosedLoop, Network, _stack
from ._result import SimulationResult
from ._simulate import FIRST_ROUND_STEPS, checked_solver, initial_values, next_round, output_grid
from ._solver._base import DONE, RUNNING, AbstractSolver
from ._solver._loop import advance_members, unfinished
from ._solver._state import initial_state

# Batches of fewer members are not made smaller when members finish.
COMPACT_MIN = 32


@eqx.filter_jit
def _advance_all(closed, solver, groups, state, t_end, step_limit):
    """Advance every member towards ``t_end`` until its step count reaches ``step_limit`` (one
    per member); members that stopped stay where they are."""
    return advance_members(closed, solver, groups, state, t_end, step_limit)


def _rounds(base: ClosedLoop, solver, groups, state, t1: float, progress):
    """Advance all members to ``t1`` in rounds of steps (see :func:`simulate_ensemble`).

    Once at most half of the batch is still running, the running members are moved into a
    smaller batch (a power of two, topped up with finished members, which stay put): the
    vectorised loop costs about the same for a finished member as for a running one. Each new
    batch size compiles the loop once more."""
    t_end = jnp.asarray(t1)
    everyone = np.arange(jax.tree.leaves(state)[0].shape[0])
    active = everyone  # the members in the working batch
    work_state, work_groups = state, groups
    per_round = FIRST_ROUND_STEPS
    while True:
        running = np.asarray(unfinished(work_state, t_end))
        if progress is not None:
            t_now = np.asarray(work_state.t)
            progress(float(t_now[running].min()) if running.any() else t1, t1)
        if not running.any():
            break
        size = active.size
        if size >= COMPACT_MIN and running.sum() <= size // 2:
            state = _put(state, active, work_state)
            keep = active[running]
            done = np.setdiff1d(everyone, keep)
            new_size = max(1 << int(np.ceil(np.log2(keep.size))), 1)
            active = np.concatenate([keep, done[: new_size - keep.size]])
            work_state = _take(state, active)
            work_groups = _take(groups, active)
        started = time.perf_counter()
        limit = work_state.steps + per_round
        work_state = _advance_all(base, solver, work_groups, work_state, t_end, limit)
        jax.block_until_ready(work_state.t)
        per_round = next_round(per_round, time.perf_counter() - started)
    return _put(state, active, work_state)


def _take(tree, idx: np.ndarray):
    return jax.tree.map(lambda a: a[idx] if eqx.is_array(a) else a, tree)


def _put(tree, idx: np.ndarray, part):
    """``tree`` with the members ``idx`` replaced by ``part`` (members repeated in ``idx`` carry
    identical values)."""
    return jax.tree.map(lambda a, p: a.at[idx].set(p), tree, part)


def _networks(network: Network | Sequence[Network], members: int | None) -> list[Network]:
    if isinstance(network, Network):
        if members is None:
            raise MascotError("members must be given when one network is simulated B times")
        return [network] * members
    nets = list(network)
    if not nets or not all(isinstance(n, Network) for n in nets):
        raise MascotError("network must be a Network or a non-empty sequence of Networks")
    base = nets[0]
    for b, net in enumerate(nets[1:], start=2):
        same = (
            net.n == base.n
            and net.m == base.m
            and np.array_equal(net.topology.adjacency, base.topology.adjacency)
            and net.design == base.design
        )
        if not same:
            raise MascotError(
                f"network[{b - 1}] (member {b}) differs from member 1 in its graph, order or "
                "design; ensemble members may differ only in initial values and agent parameters"
            )
    if members is not None and members != len(nets):
        raise MascotError(f"members = {members} but {len(nets)} networks were given")
    return nets


def _batch(name: str, value, members: int, shape: tuple[int, ...]) -> list | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    if arr.shape == shape:
        return [arr] * members
    if arr.shape != (members,) + shape:
        raise MascotError(
            f"{name} must have shape {(members,) + shape} (members, agents, steps) or {shape}, "
            f"got {arr.shape}"
        )
    return list(arr)


def simulate_ensemble(
    network: Network | Sequence[Network],
    t1: float,
    x0: ArrayLike,
    *,
    members: int | None = None,
    xi0: ArrayLike | None = None,
    t0: float = 0.0,
    ts: ArrayLike | None = None,
    solver: AbstractSolver | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> EnsembleResult:
    """Simulate ``B`` members in one compiled, vectorised call.

    ``x0`` is ``(B, n, m)`` (or ``(n, m)`` shared by all members); ``xi0`` likewise (default
    ``x0``). ``network`` is one :class:`Network` (then ``members`` may be omitted, ``B`` comes
    from ``x0``) or ``B`` networks that share graph, order and design and differ in their
    agents' parameters. Every member has its own step size and its own success flag; a member
    that diverges stops while the others go on. ``progress(t, t1)`` reports the slowest member.

    The members advance in rounds of a number of steps each, not of simulated time: rounds
    that ended at common times would make every member wait for the slowest one over each
    piece (up to twice as many iterations of the vectorised loop, measured). The progress
    display is updated after each round.

    ``solver`` (default :class:`RosenbrockW`): an :class:`AutoSwitch` is replaced by its
    ``stiff`` solver, since under ``vmap`` both branches of the switch would be computed at
    every step.
    """
    jax.config.update("jax_enable_x64", True)
    # under vmap both branches of a switching solver would run at every step
    solver = checked_solver(solver).implicit
    x0_arr = np.asarray(x0, dtype=float)
    if members is None and isinstance(network, Network):
        if x0_arr.ndim != 3:
            raise MascotError(f"x0 must have shape (members, n, m), got {x0_arr.shape}")
        members = x0_arr.shape[0]
    nets = _networks(network, members)
    B, n, m = len(nets), nets[0].n, nets[0].m
    x0s = _batch("x0", x0_arr, B, (n, m))
    xi0s = _batch("xi0", xi0, B, (n, m)) or [None] * B
    t0, t1 = float(t0), float(t1)
    grid = output_grid(t0, t1, ts)

    closed_by_net: dict[int, ClosedLoop] = {}
    groups, states, gammas, xi0_used = [], [], [], []
    for b, (net, x, xi) in enumerate(zip(nets, x0s, xi0s, strict=True)):
        try:
            # one closed loop per distinct network, built the first time it is met
            gam, xi_b, closed, y0 = initial_values(
                net, x, xi0=xi, closed=closed_by_net.get(id(net))
            )
        except MascotError as err:
            raise MascotError(f"member {b + 1}: {err}") from None
        closed_by_net[id(net)] = closed
        const_gamma = [jnp.asarray(gam[g.idx]) for g in closed.groups]
        groups.append(
            eqx.tree_at(
                lambda gs: tuple(g.const.gamma for g in gs), closed.groups, tuple(const_gamma)
            )
        )
        states.append(tuple(jnp.asarray(a) for a in y0))
        gammas.append(gam)
        xi0_used.append(xi_b)
    base = closed_by_net[id(nets[0])]
    batched_groups = _stack(groups)
    start = time.perf_counter()
    one = [initial_state(base.layouts, t0, y, jnp.asarray(grid)) for y in states]
    state = _stack(one)
    state = _rounds(base, solver, batched_groups, state, t1, progress)
    wall = time.perf_counter() - start
    results = []
    for b in range(B):
        st = jax.tree.map(lambda a, b=b: a[b], state)
        status = int(st.status)
        closed_b = eqx.tree_at(
            lambda c: c.groups, base, jax.tree.map(lambda a, b=b: a[b], batched_groups)
        )
        results.append(
            SimulationResult.from_loop(
                network=nets[b],
                closed=closed_b,
                state=st,
                status=DONE if status == RUNNING else status,
                gammas=gammas[b],
                x0=x0s[b],
                xi0=xi0_used[b],
                wall_time=wall,
                solver=solver,
            )
        )
    return EnsembleResult(members=tuple(results), wall_time=wall)


__all__ = ["simulate_ensemble", "EnsembleResult"]
