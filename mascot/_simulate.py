"""Integrate a network's closed loop from given initial values: `simulate`."""

from __future__ import annotations

import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike

from ._errors import DivergenceError, MascotError
from ._network import ClosedLoop, Network
from ._practice._field import PracticalLoop
from ._practice._options import Actuator, Channel, SampledControl
from ._result import SimulationResult, signals_on_grid
from ._runtime._compile import Background
from ._solver._base import DONE, RUNNING, STATUS_TEXT, AbstractSolver
from ._solver._switch import AutoSwitch


def _matrix(name: str, value, shape: tuple[int, int]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise MascotError(f"{name} must be an array of numbers of shape {shape}") from None
    if arr.ndim == 1 and shape[1] == 1 and arr.size == shape[0]:
        arr = arr[:, None]
    if arr.shape != shape:
        raise MascotError(f"{name} must have shape {shape} (agents, steps), got {arr.shape}")
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        i, l = bad[0]
        raise MascotError(
            f"{name}[{i}, {l}] (agent {i + 1}, step {l + 1}) = {arr[i, l]} is not finite"
        )
    return arr


def output_grid(t0: float, t1: float, ts: ArrayLike | None) -> np.ndarray:
    """The output times: `ts` validated, or a default grid of 20 points per second."""
    if not (np.isfinite(t0) and np.isfinite(t1)) or not t1 > t0:
        raise MascotError(f"t1 must be a finite time after t0 = {t0}, got t1 = {t1}")
    if ts is None:
        return np.linspace(t0, t1, max(101, int(round(20 * (t1 - t0))) + 1))
    grid = np.asarray(ts, dtype=float).reshape(-1)
    if grid.size == 0:
        raise MascotError("ts is empty; give at least one output time")
    if not np.all(np.isfinite(grid)):
        raise MascotError("ts holds non-finite times")
    if np.any(np.diff(grid) <= 0):
        k = int(np.flatnonzero(np.diff(grid) <= 0)[0])
        raise MascotError(
            f"ts must be strictly increasing: ts[{k}] = {grid[k]}, ts[{k + 1}] = {grid[k + 1]}"
        )
    if grid[0] < t0 or grid[-1] > t1:
        raise MascotError(f"ts must lie in [t0, t1] = [{t0}, {t1}], got [{grid[0]}, {grid[-1]}]")
    return grid


def checked_solver(solver: AbstractSolver | None, *, ensemble: bool = False) -> AbstractSolver:
    """The solver to use (default [`mascot.AutoSwitch`][]); `ensemble=True` refuses a solver
    that does not support ensembles ([`mascot.Multirate`][])."""
    solver = AutoSwitch() if solver is None else solver
    valid = "an AutoSwitch, a RosenbrockW" + ("" if ensemble else " or a Multirate")
    if not isinstance(solver, AbstractSolver):
        raise MascotError(f"solver must be {valid}, got {type(solver).__name__}")
    if ensemble and not solver.supports_ensembles:
        raise MascotError(
            f"solver {type(solver).__name__} is for single large networks; an ensemble's "
            f"members take single-rate steps: give {valid}"
        )
    return solver


_warmed: set = set()


def warm_signals(closed: ClosedLoop, n_times: int, y: tuple) -> Background | None:
    """Compile the controller signals of `SimulationResult.to_xarray` for a run with
    `n_times` output times and states shaped like `y`, by a call on zeros on a thread (while
    the run goes on; `simulate` joins it before it returns). Its errors are dropped: the real
    call repeats the work and reports them. None when this structure and these shapes were
    warmed before in the process."""
    leaves, structure = jax.tree.flatten(closed)
    key = (
        structure,
        tuple((np.shape(a), str(getattr(a, "dtype", type(a).__name__))) for a in leaves),
        n_times,
        tuple((a.shape, a.dtype) for a in y),
    )
    if key in _warmed:
        return None
    _warmed.add(key)
    ts = jnp.zeros(n_times)
    states = tuple(jnp.zeros((n_times,) + a.shape, a.dtype) for a in y)
    warmup = Background(
        "mascot-compile-signals", signals_on_grid, closed, ts, states, reraise=False
    )
    warmup.start()
    return warmup


def initial_values(
    network: Network,
    x0: ArrayLike,
    *,
    xi0: ArrayLike | None = None,
    k0: ArrayLike | None = None,
    zeta0: ArrayLike | None = None,
    theta_hat0: ArrayLike | None = None,
    closed: ClosedLoop | None = None,
) -> tuple[np.ndarray, np.ndarray, ClosedLoop, tuple[np.ndarray, ...]]:
    """The closed-loop initial state per group, the `gamma_i` and the agent-ordered `xi0`.

    `x0` and `xi0` are `(n, m)`; `xi0` defaults to `x0` (`z_1(0) = 0`), and a root
    agent's `xi` is always `[gamma, 0, ..., 0]`. `k0`, `zeta0` (`(n, m)`) and
    `theta_hat0` (`(n, m, q)`, padded) default to zero. `closed` reuses an existing closed
    loop of the same network (its structure only: the caller sets its `gamma`)."""
    n, m = network.n, network.m
    x0 = _matrix("x0", x0, (n, m))
    xi0 = x0.copy() if xi0 is None else _matrix("xi0", xi0, (n, m))
    gam = network.gammas(x0[:, 0])
    root = network.topology.in_degree == 0
    xi0[root] = 0.0
    xi0[root, 0] = gam[root]
    k0 = np.zeros((n, m)) if k0 is None else _matrix("k0", k0, (n, m))
    zeta0 = np.zeros((n, m)) if zeta0 is None else _matrix("zeta0", zeta0, (n, m))
    closed = ClosedLoop(network, gam) if closed is None else closed
    states = []
    for g in closed.groups:
        lay, idx = g.layout, g.idx
        w = np.zeros((idx.size, lay.size))
        w[:, lay.x], w[:, lay.xi] = x0[idx], xi0[idx]
        w[:, lay.k] = k0[idx][:, [l - 1 for l in lay.k_steps]]
        w[:, lay.zeta] = zeta0[idx]
        if theta_hat0 is not None:
            th = np.asarray(theta_hat0, dtype=float)
            if th.ndim != 3 or th.shape[:2] != (n, m) or not np.all(np.isfinite(th)):
                raise MascotError(
                    f"theta_hat0 must be a finite array of shape ({n}, {m}, q), got {th.shape}"
                )
            for l in lay.unknown_steps:
                q = lay.theta_dim(l)
                if th.shape[2] < q:
                    raise MascotError(
                        f"theta_hat0 needs {q} entries for step {l}, got {th.shape[2]}"
                    )
                w[:, lay.theta(l)] = th[idx, l - 1, :q]
        states.append(w)
    return gam, xi0, closed, tuple(states)


def check_seed(seed) -> int:
    """`seed` if it is an integer in `[0, 2**63)`, else a `MascotError`."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed < 2**63:
        raise MascotError(f"seed must be an integer in [0, 2**63), got {seed!r}")
    return int(seed)


def practical_loop(network, closed, solver, *, control, channel, actuator, t0, seed):
    """`(field, options)`: the closed loop under the practical conditions given (a
    `PracticalLoop`; `closed` itself without any) and their tables (`to_dict`, by name)."""
    given = {"control": control, "channel": channel, "actuator": actuator}
    if all(value is None for value in given.values()):
        return closed, {}
    field = PracticalLoop(network, closed, **given, t0=t0, seed=check_seed(seed))
    if not solver.supports_events:
        raise MascotError(
            f"solver {type(solver).__name__} does not run control, channel or actuator "
            "options; give an AutoSwitch or a RosenbrockW"
        )
    return field, {name: value.to_dict() for name, value in given.items() if value is not None}


def simulate(
    network: Network,
    t1: float,
    x0: ArrayLike,
    *,
    xi0: ArrayLike | None = None,
    k0: ArrayLike | None = None,
    zeta0: ArrayLike | None = None,
    theta_hat0: ArrayLike | None = None,
    t0: float = 0.0,
    ts: ArrayLike | None = None,
    solver: AbstractSolver | None = None,
    control: SampledControl | None = None,
    channel: Channel | None = None,
    actuator: Actuator | None = None,
    seed: int = 0,
    progress: Callable[[float, float], None] | None = None,
    throw: bool = True,
) -> SimulationResult:
    """Simulate the closed loop of `network` on `[t0, t1]`.

    **Arguments:**

    - `network`: the [`mascot.Network`][].
    - `t1`: the end of the run.
    - `x0`: the initial plant states, `(n, m)`.
    - `xi0`, `k0`, `zeta0`, `theta_hat0`: the controller's initial states (see
      `initial_values`).
    - `t0`: the start of the run.
    - `ts`: the output times (default: 20 per second).
    - `solver`: an [`mascot.AbstractSolver`][] (default [`mascot.AutoSwitch`][]).
    - `control`: a [`mascot.SampledControl`][] for a digital controller (default: the
      continuous controller of the paper).
    - `channel`: a [`mascot.Channel`][] between the agents (default: every agent hears its
      neighbours' outputs continuously, exactly and at once).
    - `actuator`: an [`mascot.Actuator`][] between each controller and its plant (default:
      the plant gets the commanded input).
    - `seed`: the seed of the channel's and the measurements' random draws.
    - `progress`: called as `progress(t, t1)` as the run advances.
    - `throw`: raise [`mascot.DivergenceError`][] (carrying the partial result as `.result`)
      when the run fails; else the result says so in `complete` and `message`.

    **Returns:** a [`mascot.SimulationResult`][]. Peaks of `|u|` and `|x|` are taken over
    every accepted step, not only the output grid; with `control` or `channel` no step
    crosses a sampling instant or an arrival.
    """
    solver = checked_solver(solver)
    t0, t1 = float(t0), float(t1)
    grid = output_grid(t0, t1, ts)
    gam, xi0_used, closed, y0 = initial_values(
        network, x0, xi0=xi0, k0=k0, zeta0=zeta0, theta_hat0=theta_hat0
    )
    closed, options = practical_loop(
        network,
        closed,
        solver,
        control=control,
        channel=channel,
        actuator=actuator,
        t0=t0,
        seed=seed,
    )
    if options:
        y0 = closed.initial_state(y0)
    start = time.perf_counter()
    # transfers, not JAX operations: each of those compiles a small program in a new process
    y0 = tuple(np.asarray(a, float) for a in y0)
    warmups = []

    def compiled() -> None:
        # the loops are compiled: the dataset's signals compile on a free core as it runs
        warmups.append(warm_signals(closed, grid.size, y0))

    state, stats = solver.integrate(closed, t0, t1, grid, y0, progress=progress, compiled=compiled)
    for warmup in warmups:  # work of this call: nothing is left running after it returns
        if warmup is not None:
            warmup.join()
    return _result(
        network, closed, state, stats, gam, x0, xi0_used, start, solver, throw, options, t0
    )


def _result(
    network, closed, state, stats, gam, x0, xi0_used, start, solver, throw, options=None, t0=0.0
) -> SimulationResult:
    wall = time.perf_counter() - start
    status = int(state.status)
    if status == RUNNING:
        status = DONE
    result = SimulationResult.from_loop(
        network=network,
        closed=closed,
        state=state,
        status=status,
        gammas=gam,
        x0=np.asarray(x0, float),
        xi0=xi0_used,
        wall_time=wall,
        solver=solver,
        options=options or {},
        t0=t0,
    )
    result.stats.update(stats)
    if status != DONE and throw:
        err = DivergenceError(result.message)
        err.result = result
        raise err
    return result


__all__ = ["simulate", "initial_values", "output_grid", "STATUS_TEXT"]
