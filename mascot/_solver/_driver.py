"""The driver of a single-rate run: the compiled loop called in rounds of steps, and the loop
of the other kind of step compiled on a thread meanwhile (`_runtime._compile`).

A run advances in rounds of steps, not of simulated time: a round that ended at a fixed time
would cut a step short there, and in an ensemble make every member wait for the slowest one
over each piece. Rounds are scheduled by `next_round` here and in the ensembles' workers
(`_ensemble_pool`): the first takes `FIRST_ROUND_STEPS` steps, and the rounds are kept between
a target duration and twice that. Progress is reported after each.
"""

from __future__ import annotations

import time

import jax
import numpy as np

from .._runtime._compile import CompileAhead
from ._loop import KINDS, compiled_advance
from ._state import initial_state, unfinished_on_host

FIRST_ROUND_STEPS, MAX_ROUND_STEPS = 64, 1 << 16
ROUND_SECONDS = 1.0  # the target duration of a single run's rounds


def next_round(steps: int, seconds: float, target: float = ROUND_SECONDS) -> int:
    """The steps of the round after one of `steps` steps that took `seconds`: twice as many
    (up to `MAX_ROUND_STEPS`) below `target`, half as many (down to `FIRST_ROUND_STEPS`) above
    twice the target, else as many."""
    if seconds < target:
        return min(2 * steps, MAX_ROUND_STEPS)
    return max(steps // 2, FIRST_ROUND_STEPS) if seconds > 2 * target else steps


def compile_other_kind(problem, solver, state, t_end) -> CompileAhead | None:
    """For a solver of two kinds, a started `CompileAhead` of the loop of the kind of step
    that `state` does not start with (the loop with the longer compilation is traced
    first); None for a solver of one kind. Call its `go` once the first call of the run's own
    loop has returned."""
    if len(solver.kinds) == 1:
        return None
    kind = KINDS[1 - int(state.stiff)]
    lead = solver.longest_kind(problem.layouts) == kind
    ahead = CompileAhead(
        lambda: compiled_advance(problem, solver, state, t_end, state.steps, kind), kind, lead=lead
    )
    ahead.start()
    return ahead


def run_rounds(solver, problem, t0, t1, grid, y0, *, progress=None, compiled=None):
    """`AbstractSolver.integrate` for a solver with a compiled loop: the loop in rounds of
    steps, each kind of step in a loop of its own.

    **Returns:** `(state, {})`: the final `LoopState` and no statistics of its own.
    """
    events = problem.initial_events(t0, y0)
    state = initial_state(problem.layouts, t0, y0, grid, stiff=solver.starts_stiff, events=events)
    t_end, per_round = jax.device_put(np.asarray(t1, float)), FIRST_ROUND_STEPS
    other = compile_other_kind(problem, solver, state, t_end)
    try:
        warmed = False
        going, steps = True, 0  # t0 < t1: the first point is due
        while going:
            started = time.perf_counter()
            kind = None if len(solver.kinds) == 1 else KINDS[int(state.stiff)]
            if other is not None and kind == other.kind:
                other.join()
            limit = np.asarray(steps + per_round, np.int64)
            state = compiled_advance(problem, solver, state, t_end, limit, kind)
            if other is not None:
                other.go()  # the run's first loop is compiled: the other one traces now
                other.raise_error()  # its compilation failed: the run ends now
            if not warmed and (other is None or not other.is_alive()):
                if compiled is not None:
                    compiled()
                warmed = True
            going, steps = unfinished_on_host(state, t1), int(state.steps)
            per_round = next_round(per_round, time.perf_counter() - started)
            if progress is not None:
                progress(float(state.t), t1)
        if other is not None:
            other.join()
    except BaseException:
        if other is not None:
            other.cancel()  # not left waiting for a loop that never compiles
        raise
    return state, {}


__all__ = ["FIRST_ROUND_STEPS", "compile_other_kind", "next_round", "run_rounds"]
