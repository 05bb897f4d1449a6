"""What the ideal loop of the paper leaves out, as options of a run: a sampled-data controller
(`SampledControl`), a communication channel between the agents (`Channel`) and an actuator
between each controller and its plant (`Actuator`). Each validates itself, reads the table of a
scenario file (`from_dict`, with key-path errors) and writes it back (`to_dict`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import equinox as eqx

from .._errors import MascotError
from .._keypath import check_keys, check_kind, check_number, fail_with, join

__all__ = ["Actuator", "Channel", "SampledControl"]

Discretisation = Literal["hold", "euler"]
DISCRETISATIONS = ("hold", "euler")

_fail = fail_with(MascotError)


def _positive(value, path: str, fail) -> float:
    return float(check_number(value, path, fail, positive=True))


def _nonnegative(value, path: str, fail) -> float:
    return float(check_number(value, path, fail, minimum=0.0))


class SampledControl(eqx.Module):
    """A digital controller: at every sampling instant `t_k = t0 + k period` agent `i` samples
    its own state `x_i(t_k)` (plus Gaussian measurement noise of standard deviation `noise`),
    reads the values it last received from its neighbours, computes `u_i(t_k)` by eqs.
    (3)-(11) and holds it until `t_{k+1}` (zero-order hold).

    **Arguments:**

    - `period`: the sampling period `h > 0`, in seconds.
    - `discretisation`: how the controller's own states (`xi`, `k`, `zeta`, `theta_hat`) move
      between samples. `"hold"` (default): they follow their update laws continuously, with
      the sampled measurements held. `"euler"`: they take one forward-Euler step of length
      `period` per sample and are constant in between, as an embedded implementation would.
    - `noise`: the standard deviation of the measurement noise on each component of `x_i`.
    """

    period: float = eqx.field(static=True)
    discretisation: Discretisation = eqx.field(static=True, default="hold")
    noise: float = eqx.field(static=True, default=0.0)

    def __check_init__(self):
        _positive(self.period, "period", _fail)
        check_kind(self.discretisation, "discretisation", _fail, DISCRETISATIONS)
        _nonnegative(self.noise, "noise", _fail)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: str = "control") -> SampledControl:
        """The `[control]` table: `period` (required), `discretisation`, `noise`."""
        check_keys(data, ("period", "discretisation", "noise"), path, _fail)
        if "period" not in data:
            _fail(join(path, "period"), "missing: give the sampling period in seconds")
        period = _positive(data["period"], join(path, "period"), _fail)
        disc = check_kind(
            data.get("discretisation", "hold"),
            join(path, "discretisation"),
            _fail,
            DISCRETISATIONS,
        )
        noise = _nonnegative(data.get("noise", 0.0), join(path, "noise"), _fail)
        return cls(period, disc, noise)

    def to_dict(self) -> dict[str, Any]:
        return {"period": self.period, "discretisation": self.discretisation, "noise": self.noise}


class Channel(eqx.Module):
    """What agent `i` hears of agent `j`: every `period` seconds each agent sends its output
    `y_j`, rounded to a multiple of `quantum`, to each agent that hears it; the message on edge
    `j -> i` is lost with probability `loss`, else arrives `delay` seconds later with Gaussian
    noise of standard deviation `noise` added. A receiver holds the last value that arrived
    (before the first arrival, the sender's initial output). Every draw comes from the run's
    seed.

    **Arguments:**

    - `period`: the sending period, in seconds.
    - `delay`: the delay of every edge, in seconds (default 0).
    - `edge_delays`: `(j, i, delay)` for edges with a delay of their own (1-based agents,
      `j -> i` an edge of the graph).
    - `loss`: the probability that a message is lost, in `[0, 1)`.
    - `quantum`: the quantisation step of the values sent (0: none).
    - `noise`: the standard deviation of the noise added to each received value.
    """

    period: float = eqx.field(static=True)
    delay: float = eqx.field(static=True, default=0.0)
    edge_delays: tuple[tuple[int, int, float], ...] = eqx.field(static=True, default=())
    loss: float = eqx.field(static=True, default=0.0)
    quantum: float = eqx.field(static=True, default=0.0)
    noise: float = eqx.field(static=True, default=0.0)

    def __init__(
        self,
        period: float | None = None,
        *,
        delay: float = 0.0,
        edge_delays: Sequence[Sequence[float]] = (),
        loss: float = 0.0,
        quantum: float = 0.0,
        noise: float = 0.0,
    ):
        if period is None:
            _fail(
                "period",
                "missing: delays, losses, noise and quantisation are properties of messages, "
                "and messages are sent every period seconds; give the sending period",
            )
        self.period = _positive(period, "period", _fail)
        self.delay = _nonnegative(delay, "delay", _fail)
        edges = []
        for k, item in enumerate(edge_delays):
            path = f"edge_delays[{k}]"
            if not isinstance(item, Sequence) or isinstance(item, str) or len(item) != 3:
                _fail(path, f"must be [j, i, delay] (agent i hears agent j), got {item!r}")
            j = check_number(item[0], join(path, "[0]"), _fail, integer=True, minimum=1)
            i = check_number(item[1], join(path, "[1]"), _fail, integer=True, minimum=1)
            edges.append((int(j), int(i), _nonnegative(item[2], f"{path}[2]", _fail)))
        seen: dict[tuple[int, int], int] = {}
        for k, (j, i, _) in enumerate(edges):
            if (j, i) in seen:
                _fail(
                    f"edge_delays[{k}]",
                    f"edge {j} -> {i} given twice (also edge_delays[{seen[j, i]}])",
                )
            seen[j, i] = k
        self.edge_delays = tuple(edges)
        self.loss = _nonnegative(loss, "loss", _fail)
        if not self.loss < 1.0:
            _fail(
                "loss",
                "must be in [0, 1): a channel that loses every message carries nothing, "
                f"got {loss!r}",
            )
        self.quantum = _nonnegative(quantum, "quantum", _fail)
        self.noise = _nonnegative(noise, "noise", _fail)

    @property
    def max_delay(self) -> float:
        return max([self.delay, *(d for _, _, d in self.edge_delays)])

    def delays(self, senders, receivers) -> list[float]:
        """The delay of each edge `senders[e] -> receivers[e]` (0-based); a `MascotError` for
        an entry of `edge_delays` that is not an edge."""
        index = {
            (int(j) + 1, int(i) + 1): e
            for e, (j, i) in enumerate(zip(senders, receivers, strict=True))
        }
        out = [self.delay] * len(index)
        for k, (j, i, d) in enumerate(self.edge_delays):
            if (j, i) not in index:
                _fail(
                    f"edge_delays[{k}]",
                    f"{j} -> {i} is not an edge of the graph (agent {i} does not hear agent {j})",
                )
            out[index[j, i]] = d
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: str = "channel") -> Channel:
        """The `[channel]` table: `period`, `delay`, `edge_delays`, `loss`, `quantum`,
        `noise`. A delay, loss, noise or quantum without a `period` is refused: each is a
        property of messages, and messages are sent every `period` seconds."""
        keys = ("period", "delay", "edge_delays", "loss", "quantum", "noise")
        check_keys(data, keys, path, _fail)
        if "period" not in data:
            given = [k for k in keys[1:] if k in data]
            what = given[0] if given else "a channel"
            _fail(
                join(path, "period"),
                f"missing: {what} needs messages, and messages are sent every period seconds; "
                "give the sending period (e.g. period = 0.01)",
            )
        edges = data.get("edge_delays", [])
        if not isinstance(edges, list):
            _fail(join(path, "edge_delays"), f"must be a list of [j, i, delay], got {edges!r}")
        try:
            return cls(
                data["period"],
                delay=data.get("delay", 0.0),
                edge_delays=edges,
                loss=data.get("loss", 0.0),
                quantum=data.get("quantum", 0.0),
                noise=data.get("noise", 0.0),
            )
        except MascotError as err:
            _fail(join(path, getattr(err, "key_path", "")), getattr(err, "problem", str(err)))

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"period": self.period, "delay": self.delay}
        if self.edge_delays:
            out["edge_delays"] = [list(e) for e in self.edge_delays]
        out.update({"loss": self.loss, "quantum": self.quantum, "noise": self.noise})
        return out


class Actuator(eqx.Module):
    """The actuator between each controller and its plant: the commanded input `u_c` becomes
    the applied input `u`, with `|u| <= limit` and, for a servo, `|du/dt| <= rate`. Without
    `time_constant`, `u = clip(u_c, -limit, limit)`. With it, a first-order servo (the rudder
    servo of Fossen's handbook): `u' = clip((clip(u_c, -limit, limit) - u) / T, -rate, rate)`,
    `u(t0) = 0`. The controller is not told, unless `anti_windup`: then its adaptive laws
    (`k`, `zeta`, `theta_hat`; not the reference generator) stop while `|u_c| > limit`
    (conditional integration).

    **Arguments:**

    - `limit`: the magnitude limit (`inf`: none).
    - `rate`: the rate limit of the servo (`inf`: none); needs `time_constant`.
    - `time_constant`: the servo's time constant `T` (None: no servo).
    - `anti_windup`: stop the adaptation while the command exceeds `limit` (needs `limit`).
    """

    limit: float = eqx.field(static=True, default=math.inf)
    rate: float = eqx.field(static=True, default=math.inf)
    time_constant: float | None = eqx.field(static=True, default=None)
    anti_windup: bool = eqx.field(static=True, default=False)

    def __check_init__(self):
        if self.limit != math.inf:
            _positive(self.limit, "limit", _fail)
        if self.rate != math.inf:
            _positive(self.rate, "rate", _fail)
            if self.time_constant is None:
                _fail(
                    "rate",
                    "needs time_constant: the rate limit acts on a servo, u' = clip((u_c - u)/T, "
                    "-rate, rate); give the servo's time constant T in seconds",
                )
        if self.time_constant is not None:
            _positive(self.time_constant, "time_constant", _fail)
        if not isinstance(self.anti_windup, bool):
            _fail("anti_windup", f"must be true or false, got {self.anti_windup!r}")
        if self.anti_windup and self.limit == math.inf:
            _fail(
                "anti_windup",
                "needs limit: the adaptation stops while |u_c| > limit; give the limit",
            )

    @property
    def servo(self) -> bool:
        """Whether the actuator has a state of its own (a servo)."""
        return self.time_constant is not None

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: str = "actuator") -> Actuator:
        """The `[actuator]` table: `limit`, `rate`, `time_constant` (at least one) and
        `anti_windup`."""
        keys = ("limit", "rate", "time_constant")
        check_keys(data, (*keys, "anti_windup"), path, _fail)
        if not any(k in data for k in keys):
            _fail(path, "is empty: give limit, rate (with time_constant) or time_constant")
        vals: dict[str, Any] = {
            k: _positive(data[k], join(path, k), _fail) for k in keys if k in data
        }
        if "anti_windup" in data:
            flag = data["anti_windup"]
            if not isinstance(flag, bool):
                _fail(join(path, "anti_windup"), f"must be true or false, got {flag!r}")
            if flag and "limit" not in vals:
                _fail(
                    join(path, "anti_windup"),
                    "needs limit: the adaptation stops while |u_c| > limit; give the limit",
                )
            vals["anti_windup"] = flag
        if "rate" in vals and "time_constant" not in vals:
            _fail(
                join(path, "rate"),
                "needs time_constant: the rate limit acts on a servo, u' = clip((u_c - u)/T, "
                "-rate, rate); give the servo's time constant T in seconds",
            )
        return cls(**vals)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self.limit != math.inf:
            out["limit"] = self.limit
        if self.rate != math.inf:
            out["rate"] = self.rate
        if self.time_constant is not None:
            out["time_constant"] = self.time_constant
        if self.anti_windup:
            out["anti_windup"] = True
        return out
