"""`PracticalLoop`: a network's closed loop with a sampled-data controller, a channel and an
actuator, as an `AbstractField` with events (`_solver._field`).

Between events the field is smooth: every held value is constant, and a controller whose
input is held (sampled or received) does not depend on its neighbours' states, so the
coupling `df_i/ds_i` of the solvers' Jacobian is zero. At an event `jump` sends, delivers
and samples (`_events`)."""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._errors import MascotError
from .._groups import group_field, group_linearise
from .._runtime._once import once
from .._solver._field import EVENT_TOLERANCE, AbstractField, AbstractWrappedField
from ._agent_field import (
    Flags,
    HeldColumns,
    Numbers,
    actuate,
    commanded,
    hold_adaptation,
    laws,
    practical_rhs,
    seen,
)
from ._events import MEASUREMENT_NOISE, Events, arrive, draws, initial_events, send
from ._options import Actuator, Channel, SampledControl


class PracticalLoop(AbstractWrappedField):
    """The closed loop of `inner` (a `ClosedLoop`) under `control`, `channel` and
    `actuator` (each None for the ideal part), from `t0`, with random draws from `seed`.
    Each agent's state is its ideal state followed by its held values (`HeldColumns`). The
    options' numbers are traced values (`Numbers`): runs that differ only in them share one
    compiled program."""

    inner: AbstractField
    flags: Flags = eqx.field(static=True)
    num: Numbers
    t0: float = eqx.field(static=True)
    slots: int = eqx.field(static=True)
    key: Array
    senders: Array
    receivers: Array
    weights: Array
    delays: Array
    events: Events | None

    def __init__(
        self, network, inner, *, control=None, channel=None, actuator=None, t0=0.0, seed=0
    ):
        for name, value, cls in (
            ("control", control, SampledControl),
            ("channel", channel, Channel),
            ("actuator", actuator, Actuator),
        ):
            if value is not None and not isinstance(value, cls):
                raise MascotError(
                    f"{name} must be a mascot.{cls.__name__} or None, got {type(value).__name__}"
                )
        self.inner = inner
        self.flags = Flags.of(control, channel, actuator)
        self.num = Numbers.of(control, channel, actuator)
        self.t0 = float(t0)
        topo = network.topology
        senders, receivers = np.asarray(topo.senders), np.asarray(topo.receivers)
        delays = channel.delays(senders, receivers) if channel is not None else [0.0] * senders.size
        self.slots = (
            int(math.floor(max(delays, default=0.0) / channel.period)) + 2 if channel else 1
        )
        self.key = jax.random.PRNGKey(int(seed))
        self.senders = jnp.asarray(senders, jnp.int64)
        self.receivers = jnp.asarray(receivers, jnp.int64)
        self.weights = jnp.asarray(np.asarray(topo.weights, float))
        self.delays = jnp.asarray(np.asarray(delays, float))
        self.events = None

    # -- the state -----------------------------------------------------------------------

    @property
    def groups(self):
        return self.inner.groups

    @property
    def design(self):
        return self.inner.design

    @property
    def commands(self) -> bool:
        return True

    def columns(self, k: int) -> HeldColumns:
        """The held values of group `k`."""
        return HeldColumns(self.inner.layouts[k], self.flags)

    def state_names(self) -> list[list[str]]:
        """Per group, the name of each entry of an agent's state."""
        return [lay.names() + self.columns(k).names() for k, lay in enumerate(self.inner.layouts)]

    def initial_state(self, y0: tuple) -> tuple[np.ndarray, ...]:
        """The ideal initial state per group with the held values appended: the sampled
        state `x(t0)`, the input the agent hears at `t0`, a command and a servo at 0."""
        if self.flags.received:  # the initial outputs, received
            s0 = self.inner.gather(self._heard0(y0))
        elif self.flags.sampled:  # the sample at t0 replaces them
            s0 = self.inner.neighbour_sums(tuple(jnp.asarray(a) for a in y0))
        out = []
        for k, w in enumerate(y0):
            cols, lay = self.columns(k), self.inner.layouts[k]
            ext = np.zeros((w.shape[0], cols.size))
            ext[:, : cols.base] = w
            if self.flags.sampled:
                ext[:, cols.x_held] = w[:, lay.x]
            if self.flags.held_input:
                ext[:, cols.s_held] = np.asarray(s0[k])
            out.append(ext)
        return tuple(out)

    def _heard0(self, y0) -> np.ndarray:
        return np.asarray(
            initial_events(self._outputs0(y0), self.senders, self.receivers, self.weights, 1).heard
        )

    def _outputs0(self, y0) -> np.ndarray:
        out = np.zeros(self.n)
        for g, w in zip(self.inner.groups, y0, strict=True):
            out[g.idx] = np.asarray(w)[:, 0]
        return out

    # -- events --------------------------------------------------------------------------

    @property
    def has_events(self) -> bool:
        return self.flags.sampled or self.flags.received

    def initial_events(self, t0, y0, key=None) -> Events:
        """The discrete state at `t0`; `key` (default: the key of the field's seed) is the
        run's random key."""
        key = self.key if key is None else key
        out = self._outputs0(y0)
        return initial_events(
            out, self.senders, self.receivers, self.weights, self.slots, np.asarray(key)
        )

    def given(self, events) -> PracticalLoop:
        return eqx.tree_at(lambda f: f.events, self, events, is_leaf=lambda x: x is None)

    def _arrivals(self, ev: Events):
        return self.t0 + self.delays + ev.arrive * self.num.channel_period

    def _sending(self, ev: Events):
        return self.t0 + ev.send * self.num.channel_period

    def _sampling(self, ev: Events):
        return self.t0 + ev.sample * self.num.period

    def next_event(self, ev: Events):
        times = []
        if self.flags.sampled:
            times.append(self._sampling(ev))
        if self.flags.received:
            times.append(self._sending(ev))
            if self.delays.shape[0]:
                times.append(jnp.min(self._arrivals(ev)))
        return functools.reduce(jnp.minimum, times)

    def jump(self, t, y, ev: Events):
        slack = EVENT_TOLERANCE * jnp.maximum(1.0, jnp.abs(t))
        if self.flags.received:
            due = self._sending(ev) <= t + slack
            ev = send(self.flags, self.num, ev, self.inner.outputs(y), due)
            arriving = (self._arrivals(ev) <= t + slack) & (ev.arrive < ev.send)
            ev = arrive(
                self.flags,
                self.num,
                ev,
                arriving,
                self.senders,
                self.receivers,
                self.weights,
                self.n,
            )
            if not self.flags.sampled:
                heard = self.inner.gather(ev.heard)
                y = tuple(
                    w.at[:, self.columns(k).s_held].set(h)
                    for k, (w, h) in enumerate(zip(y, heard, strict=True))
                )
        if self.flags.sampled:
            due = self._sampling(ev) <= t + slack
            sampled = self._sample(t, y, ev)
            y = tuple(jnp.where(due, a, b) for a, b in zip(sampled, y, strict=True))
            ev = eqx.tree_at(lambda e: e.sample, ev, ev.sample + due)
        return y, ev

    def _sample(self, t, y, ev: Events):
        """The state after a sampling instant: each controller measures, computes and holds
        `u(t_k)`; with Euler steps its states take one step of `period`."""
        num = self.num
        x = self.inner.scatter(
            [w[:, : lay.m] for w, lay in zip(y, self.inner.layouts, strict=True)]
        )
        if self.flags.measurement_noise:
            noise = draws(ev.key, MEASUREMENT_NOISE, ev.sample, x.shape, True)
            x = x + num.measurement_noise * noise
        s = ev.heard if self.flags.received else self.inner.neighbour_sum(self.inner.outputs(y))
        xs, ss = self.inner.gather(x), self.inner.gather(s)
        out = []
        for k, (g, w) in enumerate(zip(self.inner.groups, y, strict=True)):
            cols, lay = self.columns(k), g.layout
            w = w.at[:, cols.x_held].set(xs[k]).at[:, cols.s_held].set(ss[k])
            fn = functools.partial(seen, self.design, lay, self.flags)
            sig = jax.vmap(lambda a, c, w_, fn=fn: fn(a, c, w_, t, 0.0))(g.agents, g.const, w)
            w = w.at[:, cols.u_held].set(sig.u)
            if self.flags.euler:
                own = jax.vmap(laws)(sig)
                if self.flags.anti_windup:
                    adapt = jnp.abs(sig.u) <= num.limit
                    own = jax.vmap(lambda o, a, lay=lay: hold_adaptation(o, lay, a))(own, adapt)
                w = w.at[:, lay.m : cols.base].add(num.period * own)
            out.append(w)
        return tuple(out)

    # -- the field between events ----------------------------------------------------------

    def _rhs(self, lay, agent, const, w, t, s):
        fn = functools.partial(practical_rhs, self.design, self.flags, lay)
        return once(fn)((agent, self.num), const, w, t, s)

    def inputs(self, t, y):
        if self.flags.held_input:
            return tuple(w[:, self.columns(k).s_held] for k, w in enumerate(y))
        return self.inner.inputs(t, y)

    def field_given(self, t, y, s):
        out = [
            group_field(self.design, g, w, t, sg, rhs=self._rhs)
            for g, w, sg in zip(self.inner.groups, y, s, strict=True)
        ]
        return tuple(o[0] for o in out), tuple(o[1] for o in out)

    def linearise_given(self, t, y, s, method: str = "autodiff"):
        out = [
            group_linearise(self.design, g, w, t, sg, method, rhs=self._rhs)
            for g, w, sg in zip(self.inner.groups, y, s, strict=True)
        ]
        return tuple(tuple(o[k] for o in out) for k in range(5))

    def signals(self, t, y):
        """Every agent's `ControlSignals` (per group) as its controller computes them: from
        the held values of a sampled controller, from the received input over a channel."""
        s = self.inputs(t, y)
        out = []
        for g, w, sg in zip(self.inner.groups, y, s, strict=True):
            fn = functools.partial(seen, self.design, g.layout, self.flags)
            one = jax.vmap(lambda a, c, w_, s_, fn=fn: fn(a, c, w_, t, s_))
            out.append(one(g.agents, g.const, w, sg))
        return tuple(out)

    def actuation(self, t, y):
        """`(u_c, u)` per group: every agent's commanded and applied input."""
        s = self.inputs(t, y)
        u_c, u = [], []
        for k, (g, w, sg) in enumerate(zip(self.inner.groups, y, s, strict=True)):
            cols = self.columns(k)

            def one(a, c, w_, s_, lay=g.layout, cols=cols):
                _, cmd = commanded(self.design, lay, self.flags, a, c, w_, t, s_)
                pos = w_[cols.servo] if self.flags.servo else None
                return cmd, actuate(self.flags, self.num, cmd, pos)[0]

            a, b = jax.vmap(one)(g.agents, g.const, w, sg)
            u_c.append(a)
            u.append(b)
        return tuple(u_c), tuple(u)

    # -- the members of an ensemble ------------------------------------------------------------

    def with_groups(self, groups) -> PracticalLoop:
        return eqx.tree_at(lambda f: f.inner, self, self.inner.with_groups(groups))

    def subset(self, idx, links):
        raise MascotError("a run with control, channel or actuator options is not divided")


__all__ = ["PracticalLoop"]
