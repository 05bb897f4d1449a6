"""Batched ensembles: `B` copies of a network that differ in their initial values (and in
the root's `gamma` that follows from them) or in their agents' parameters, each member with
its own adaptive step size, integrated in vectorised batches (`_solver._loop.advance_members`)
that worker threads refill from the waiting members (`_ensemble_pool`)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import numpy as np
from jaxtyping import ArrayLike

from ._agent import stack
from ._ensemble_pool import Pool, run_pool
from ._ensemble_result import EnsembleResult
from ._errors import MascotError
from ._network import ClosedLoop, Network
from ._practice._options import Actuator, Channel, SampledControl
from ._result import SimulationResult
from ._runtime._xla import client_threads
from ._simulate import check_seed, checked_solver, initial_values, output_grid, practical_loop
from ._solver._base import DONE, RUNNING, AbstractSolver
from ._solver._state import host_initial_state

# members advanced together by one worker
BATCH = 64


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
    control: SampledControl | None = None,
    channel: Channel | None = None,
    actuator: Actuator | None = None,
    seed: int | Sequence[int] = 0,
    batch: int = BATCH,
    workers: int | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> EnsembleResult:
    """Simulate `B` members in vectorised batches, compiled once per batch size and kind.

    **Arguments:**

    - `network`: one [`mascot.Network`][] (then `members` may be omitted: `B` comes from
      `x0`), or `B` networks that share graph, order and design and differ in their agents'
      parameters.
    - `t1`: the end of the runs.
    - `x0`: the initial plant states, `(B, n, m)` (or `(n, m)` shared by all members).
    - `members`: `B`.
    - `xi0`: the reference generators' initial states, shaped like `x0` (default `x0`).
    - `t0`, `ts`: as for [`mascot.simulate`][].
    - `solver`: a solver that supports ensembles (default [`mascot.AutoSwitch`][]).
    - `control`, `channel`, `actuator`: the practical conditions of every member, as for
      [`mascot.simulate`][].
    - `seed`: the seed of the members' random draws (channel, measurement noise): one
      integer (member `b`, from 0, draws from the key of `seed` folded with `b`) or one
      integer per member (member `b` draws as `simulate(..., seed=seed[b])` would).
    - `batch`: the members a worker advances together, vectorised.
    - `workers`: the worker threads (default: as many as the CPU client runs calls on at
      once, `PJRT_NPROC`; mascot's default for a library process is 1 and the
      `mascot ensemble` command uses every core).
    - `progress`: called as `progress(t, t1)` with the members' mean fraction of `[t0, t1]`
      done as a time, a few times a second.

    **Returns:** an [`mascot.EnsembleResult`][].

    Every member has its own step size and its own success flag; a member that diverges stops
    while the others go on. Workers advance their batches in rounds of steps (not of simulated
    time, which would make every member wait for the slowest one over each piece); between
    rounds a member that has finished leaves the batch and a waiting member takes its place
    (`_ensemble_pool`). With `AutoSwitch` each batch takes steps of one kind, since under
    `vmap` both branches of the switch would be computed at every step; a member that
    switches waits for a batch of the other kind.
    """
    for name, value in (("batch", batch), ("workers", workers)):
        if (name == "batch" or value is not None) and (
            isinstance(value, bool) or not isinstance(value, int) or value < 1
        ):
            raise MascotError(f"{name} must be an integer >= 1, got {value!r}")
    solver = checked_solver(solver, ensemble=True)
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
        const_gamma = [np.asarray(gam[g.idx], float) for g in closed.groups]
        groups.append(
            eqx.tree_at(
                lambda gs: tuple(g.const.gamma for g in gs), closed.groups, tuple(const_gamma)
            )
        )
        states.append(tuple(np.asarray(a, float) for a in y0))
        gammas.append(gam)
        xi0_used.append(xi_b)
    base, options = practical_loop(
        nets[0],
        closed_by_net[id(nets[0])],
        solver,
        control=control,
        channel=channel,
        actuator=actuator,
        t0=t0,
        seed=0,
    )
    events = [()] * B
    if options:
        states = [base.initial_state(y) for y in states]
        events = [
            base.initial_events(t0, y, key=k)
            for y, k in zip(states, member_keys(seed, B), strict=True)
        ]
    batched_groups = stack(groups)
    start = time.perf_counter()
    stiff = solver.starts_stiff
    one = [
        host_initial_state(base.layouts, t0, y, grid, stiff=stiff, events=ev)
        for y, ev in zip(states, events, strict=True)
    ]
    state = jax.tree.map(lambda *rows: np.stack(rows), *one)
    workers = min(workers or client_threads(), B)
    # a switching solver: the members start with explicit steps
    kinds = solver.kinds
    slots = min(batch, math.ceil(B / workers))
    pool = Pool(state, batched_groups, t0, t1, kinds)
    run_pool(base, solver, pool, slots=slots, workers=workers, progress=progress)
    state = pool.final_state()
    wall = time.perf_counter() - start
    results = []
    for b in range(B):
        st = jax.tree.map(lambda a, b=b: a[b], state)
        status = int(st.status)
        closed_b = base.with_groups(jax.tree.map(lambda a, b=b: a[b], batched_groups))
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
                options=options,
                t0=t0,
            )
        )
    return EnsembleResult(members=tuple(results), wall_time=wall)


def member_keys(seed: int | Sequence[int], members: int) -> list[np.ndarray]:
    """The random key of each member: of `seed` folded with the member's index, or of the
    member's own seed."""
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
        key = jax.random.PRNGKey(check_seed(seed))
        return [np.asarray(jax.random.fold_in(key, b)) for b in range(members)]
    seeds = list(seed) if isinstance(seed, Sequence) else None
    if seeds is None or len(seeds) != members:
        raise MascotError(f"seed must be an integer or {members} integers (one per member)")
    return [np.asarray(jax.random.PRNGKey(check_seed(s))) for s in seeds]


__all__ = ["simulate_ensemble", "EnsembleResult"]
