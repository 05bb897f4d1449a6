"""The `[limits]` table of a scenario file: bounds on the work a file may ask for, each of which
the file may raise.

- `max_order`: the largest order `m` of an agent. The controller's compiled program grows
  quickly with `m` (its compilation roughly like `m!`), so a deep agent ties up a machine for
  minutes before the first step.
- `max_work`: the largest estimated work, ODE states times the steps expected
  (`expected_steps`: `STEPS_PER_SECOND` per simulated second of `t1`, at most
  `solver.max_steps`), in state-steps.
- `max_output_times`, `max_output_gib`: the largest output grid (see `[output]`).
- `max_events`: the most sampling instants of `[control]` and sending instants of
  `[channel]` (`t1 / period` each): the integrator stops at every one.
"""

from __future__ import annotations

import dataclasses
import math

from ._context import _Ctx, _number, _table, _unknown

MAX_ORDER = 4
# The paper's cases take 170 (Example 2) to 670 (Example 1, the third-order network) steps per
# simulated second at the default tolerances; 10^4 Example-2 agents with Multirate about 1,000.
STEPS_PER_SECOND = 1000
# About ten hours of integration at the cost per state-step of large networks on a 2-core
# machine (benchmarks/README.md: 10^4 agents, 1.4e9 state-steps in about 500 s).
MAX_WORK = 10**11
MAX_OUTPUT_TIMES = 1_000_000
MAX_OUTPUT_GIB = 2.0
# Each instant stops and restarts the integrator (a few steps at least): 10^7 of them is hours.
MAX_EVENTS = 10**7


@dataclasses.dataclass(frozen=True)
class Limits:
    """The limits of a scenario file (the defaults where the file gives none)."""

    max_order: int = MAX_ORDER
    max_work: float = MAX_WORK
    max_output_times: int = MAX_OUTPUT_TIMES
    max_output_gib: float = MAX_OUTPUT_GIB
    max_events: float = MAX_EVENTS


def read_limits(ctx: _Ctx, data) -> Limits:
    """The `[limits]` table."""
    table = _table(ctx, data, "limits", "")
    keys = tuple(field.name for field in dataclasses.fields(Limits))
    _unknown(ctx, table, keys, "limits")
    given = {}
    for key in keys:
        if key in table:
            integer = key in ("max_order", "max_output_times")
            minimum = None if key == "max_output_gib" else 1
            given[key] = _number(
                ctx, table[key], f"limits.{key}", integer=integer, positive=True, minimum=minimum
            )
    return Limits(**given)


def check_order(ctx: _Ctx, m: int, limits: Limits, path: str) -> None:
    """Fails when the order `m` exceeds `limits.max_order`."""
    if m > limits.max_order:
        ctx.fail(
            path,
            f"order m = {m} exceeds the limit of {limits.max_order}: compiling the controller "
            "grows roughly like m! (minutes beyond the limit); raise it with [limits] "
            f"max_order = {m} if you mean it",
        )


def expected_steps(t1: float, max_steps: int) -> int:
    """The steps a run to `t1` is expected to take: `STEPS_PER_SECOND` per simulated second,
    at most `max_steps`."""
    return int(min(max_steps, math.ceil(STEPS_PER_SECOND * t1)))


def check_work(
    ctx: _Ctx, states: int, t1: float, max_steps: int, limits: Limits, *, members: int = 1
) -> None:
    """Fails when the ODE states times the steps expected (`expected_steps`), times the
    `members` of an ensemble, exceed `limits.max_work`."""
    steps = expected_steps(t1, max_steps)
    work = states * steps * members
    runs = f" x {members} members" if members > 1 else ""
    if work > limits.max_work:
        ctx.fail(
            "limits.max_work",
            f"the run would take about {work:.3g} state-steps ({states} ODE states x {steps} "
            f"steps expected, {STEPS_PER_SECOND} per simulated second up to solver.max_steps"
            f"{runs}), "
            f"more than the limit of {limits.max_work:.3g}; shorten t1, use fewer agents, or "
            "raise [limits] max_work",
        )
