"""The `[output]` table of a scenario file: the output times (`dt`, `points` or `times`;
default 20 per second of `t1`, at least 101), within a bound on the memory the results take.
"""

from __future__ import annotations

import math

import numpy as np

from .._errors import MascotError
from .._practice._agent_field import Flags, HeldColumns
from .._simulate import output_grid
from ._context import _Ctx, _number, _table, _unknown, _vector

MAX_OUTPUT_POINTS = 1_000_000
# What the output grid may hold: the solver keeps every state at every output time, and the
# results hold about as much again.
MAX_OUTPUT_BYTES = 2 * 1024**3


def ode_states(m: int, dims: np.ndarray, design, control=None, channel=None, actuator=None) -> int:
    """The number of ODE states of a network of order `m` with `dim(theta_i)` `dims` under
    `design` and the practical options given: the sum over the agents of their
    `StateLayout.size` and their held values."""
    p, count = np.unique(dims, return_counts=True)
    flags = Flags.of(control, channel, actuator)
    sizes = [HeldColumns(design.layout(m, int(q)), flags).size for q in p]
    return int(np.dot(sizes, count))


def read_output(
    ctx: _Ctx,
    data,
    t1: float,
    states: int,
    n: int,
    m: int,
    *,
    max_points: int = MAX_OUTPUT_POINTS,
    max_bytes: float = MAX_OUTPUT_BYTES,
) -> tuple[np.ndarray, dict]:
    """The output grid on `[0, t1]` and the `[output]` table that gives it again, within
    `max_points` output times and `max_bytes` of memory (`[limits]` may raise both)."""
    o = _table(ctx, data, "output", "")
    _unknown(ctx, o, ("dt", "points", "times"), "output")
    if len(o) > 1:
        ctx.fail("output", f"give one of dt, points or times, got {', '.join(sorted(o))}")
    # Per output time: every ODE state (solver), about 10 signals per agent and step (results).
    per_time = 8 * (states + 10 * n * m)

    def check_size(key: str, count: float) -> None:
        if count > max_points or count * per_time > max_bytes:
            size = count * per_time / 1024**3
            ctx.fail(
                f"output.{key}" if key else "output (default: 20 output times per second of t1)",
                f"gives {count:.4g} output times x {states} states, about {size:.3g} GiB; at "
                f"most {max_points} times and {max_bytes / 1024**3:g} GiB: choose "
                "a larger dt or fewer points (or raise [limits] max_output_times, "
                "max_output_gib)",
            )

    if "dt" in o:
        dt = _number(ctx, o["dt"], "output.dt", positive=True)
        check_size("dt", t1 / dt + 1)
        grid = np.arange(0.0, t1 + 0.5 * dt, dt)
        grid[-1] = min(grid[-1], t1)
        if grid[-1] < t1:
            grid = np.append(grid, t1)
        return grid, {"dt": dt}
    if "points" in o:
        pts = _number(ctx, o["points"], "output.points", integer=True, minimum=2)
        check_size("points", pts)
        return np.linspace(0.0, t1, pts), {"points": pts}
    if "times" in o:
        times = _vector(ctx, o["times"], "output.times")
        check_size("times", len(times))
        try:
            return output_grid(0.0, t1, times), {"times": times}
        except MascotError as err:
            ctx.fail("output.times", str(err))
    default = 20 * t1 + 1  # inf for a t1 near the float64 limit, refused by the size check
    check_size("", max(101, round(default) if math.isfinite(default) else default))
    grid = output_grid(0.0, t1, None)
    return grid, {"points": int(grid.size)}
