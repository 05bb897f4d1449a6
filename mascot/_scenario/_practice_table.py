"""The `[control]`, `[channel]` and `[actuator]` tables of a scenario file: what the ideal loop
of the paper leaves out (docs/scenario.md).

- `[control]`: a sampled-data controller ([`mascot.SampledControl`][]): every `period`
  seconds each agent samples its state, computes its input and holds it (zero-order hold).
- `[channel]`: the communication between the agents ([`mascot.Channel`][]): messages sent
  every `period` seconds, quantised, lost, delayed and noisy; `edge_delays` name edges of the
  graph.
- `[actuator]`: magnitude and rate limits between each controller and its plant
  ([`mascot.Actuator`][]).

Each table is read by its option class's `from_dict`, whose errors (a key path and a problem)
become the file's one-line error. Checked here too: a period longer than `t1` (the controller
would sample, or an agent send, only once), more sampling or sending instants than
`[limits] max_events`, and a solver that cannot stop its steps at those instants
(`solver.method = "multirate"`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from .._errors import MascotError
from .._graph import Topology
from .._keypath import key_path_of
from .._practice._options import Actuator, Channel, SampledControl
from .._solver._base import AbstractSolver
from ._context import _Ctx, _table
from ._limits_table import Limits

__all__ = ["PRACTICE_TABLES", "Practice", "practice_lines", "read_practice"]

# The tables, in the order they are read, reported and written back.
PRACTICE_TABLES = ("control", "channel", "actuator")


@dataclasses.dataclass(frozen=True)
class Practice:
    """The options of the `[control]`, `[channel]` and `[actuator]` tables (None where the
    file has no such table)."""

    control: SampledControl | None = None
    channel: Channel | None = None
    actuator: Actuator | None = None

    @property
    def given(self) -> tuple[str, ...]:
        """The names of the tables present, in `PRACTICE_TABLES` order."""
        return tuple(name for name in PRACTICE_TABLES if getattr(self, name) is not None)

    def tables(self) -> dict[str, dict[str, Any]]:
        """`{table: option.to_dict()}` for each table present: what the resolved scenario
        holds."""
        return {name: getattr(self, name).to_dict() for name in self.given}


def _option(ctx: _Ctx, data, name: str, cls):
    """`cls.from_dict` of the table `name`, or None when the file has none."""
    if name not in data:
        return None
    table = _table(ctx, data, name, "")
    try:
        return cls.from_dict(table, path=name)
    except MascotError as err:
        ctx.fail(*key_path_of(err, ""))


def _periodic(ctx: _Ctx, path: str, period: float, t1: float, limits: Limits, what: str) -> None:
    """The bounds of a period on `[0, t1]`: at most `t1`, and at most `limits.max_events`
    instants (`t1 / period`). `what` is `(instants, the consequence of one instant)`."""
    instants, once = what
    if period > t1:
        ctx.fail(
            path,
            f"is {period:g} s, longer than the run (t1 = {t1:g} s): {once}; give a period "
            "shorter than t1",
        )
    events = t1 / period
    if not events <= limits.max_events:
        ctx.fail(
            path,
            f"{period:g} s over t1 = {t1:g} s gives {events:.3g} {instants}, more than the "
            f"limit of {limits.max_events:.3g}; lengthen the period, shorten t1, or raise "
            "[limits] max_events",
        )


def read_practice(
    ctx: _Ctx, data, t1: float, topology: Topology, limits: Limits, solver: AbstractSolver
) -> Practice:
    """The `[control]`, `[channel]` and `[actuator]` tables of the document `data`.

    **Arguments:**

    - `ctx`: the reader's context (the file name of the errors).
    - `data`: the document.
    - `t1`: the horizon; a run covers `[0, t1]`.
    - `topology`: the graph, against which `channel.edge_delays` is checked.
    - `limits`: the file's `[limits]` (`max_events`).
    - `solver`: the file's solver, which must run these options (`supports_events`).

    **Returns:** the `Practice`; a one-line ScenarioError for a bad table.
    """
    control = _option(ctx, data, "control", SampledControl)
    if control is not None:
        _periodic(
            ctx,
            "control.period",
            control.period,
            t1,
            limits,
            (
                "sampling instants",
                "the controller would sample once, at t = 0, and hold that input to the end",
            ),
        )
    channel = _option(ctx, data, "channel", Channel)
    if channel is not None:
        _periodic(
            ctx,
            "channel.period",
            channel.period,
            t1,
            limits,
            (
                "sending instants",
                "each agent would send once, at t = 0, and its neighbours would hold that "
                "value to the end",
            ),
        )
        try:
            channel.delays(topology.senders, topology.receivers)
        except MascotError as err:
            ctx.fail(*key_path_of(err, "channel"))
    actuator = _option(ctx, data, "actuator", Actuator)
    practice = Practice(control, channel, actuator)
    if practice.given and not solver.supports_events:
        method = solver.to_dict().get("method", type(solver).__name__)
        tables = ", ".join(f"[{name}]" for name in practice.given)
        ctx.fail(
            "solver.method",
            f"is {method!r}, which runs the ideal loop only, not {tables}; use "
            'method = "auto" or "rosenbrock"',
        )
    return practice


_EDGES = 3  # edge delays listed one by one in the report


def _num(x: float) -> str:
    return f"{x:.6g}"


def _control_text(control: SampledControl) -> str:
    states = {
        "hold": "controller states integrated continuously from the held samples (hold)",
        "euler": "controller states take one forward-Euler step per sample and are constant "
        "in between (euler)",
    }[control.discretisation]
    noise = (
        f"; measurement noise of standard deviation {_num(control.noise)} on each state"
        if control.noise > 0
        else ""
    )
    return f"sampled every {_num(control.period)} s (zero-order hold), {states}{noise}"


def _channel_text(channel: Channel, t1: float, topology: Topology) -> str:
    edges = topology.num_edges
    sends = math.floor(t1 / channel.period + 1e-9) + 1  # t = 0, period, ... up to t1
    parts = [
        f"each agent sends its output every {_num(channel.period)} s over {edges} "
        f"edge{'s' if edges != 1 else ''} (about {edges * sends} messages in all)"
    ]
    if channel.quantum > 0:
        parts.append(f"rounded to multiples of {_num(channel.quantum)}")
    if channel.loss > 0:
        parts.append(f"each message lost with probability {_num(channel.loss)}")
    own = channel.edge_delays
    delay = f"delayed {_num(channel.delay)} s" if channel.delay > 0 else "no delay"
    if own:
        listed = ", ".join(f"{j} -> {i}: {_num(d)} s" for j, i, d in own[:_EDGES])
        more = f", ... ({len(own)} edges with a delay of their own)" if len(own) > _EDGES else ""
        delay += f" (edge{'s' if len(own) > 1 else ''} {listed}{more})"
    parts.append(delay)
    if channel.noise > 0:
        parts.append(f"receiver noise of standard deviation {_num(channel.noise)}")
    parts.append("a receiver holds the last value that arrived")
    return "; ".join(parts)


def _actuator_text(actuator: Actuator) -> str:
    limit = actuator.limit != math.inf
    target = f"clip(u_c, -{_num(actuator.limit)}, {_num(actuator.limit)})" if limit else "u_c"
    windup = (
        "anti-windup: the adaptation stops while |u_c| > limit"
        if actuator.anti_windup
        else "no anti-windup"
    )
    if not actuator.servo:
        return f"u = {target} ({windup})"
    T = _num(actuator.time_constant)  # type: ignore[arg-type]
    rate = actuator.rate
    slope = f"({target} - u)/{T}"
    if rate != math.inf:
        slope = f"clip({slope}, -{_num(rate)}, {_num(rate)})"
    return f"servo u' = {slope}, u(0) = 0 ({windup})"


def practice_lines(practice: Practice, t1: float, topology: Topology) -> list[tuple[str, str]]:
    """`(label, text)` for `mascot check`: one line per table present, saying what it does."""
    out = []
    if practice.control is not None:
        out.append(("control", _control_text(practice.control)))
    if practice.channel is not None:
        out.append(("channel", _channel_text(practice.channel, t1, topology)))
    if practice.actuator is not None:
        out.append(("actuator", _actuator_text(practice.actuator)))
    return out
