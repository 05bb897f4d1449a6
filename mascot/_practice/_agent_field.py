"""One agent's closed loop under practical conditions: what its controller sees (sampled,
received), what it commands and what its actuator applies.

An agent's state is its ideal closed-loop state `w` (`StateLayout`) followed by the held
values of `HeldColumns`: the sampled state `x_i(t_k)` and the sampled input `s_i(t_k)` and
command `u_i(t_k)` of a sampled controller, the input `s_i` received over a channel, and the
servo's position. Held values have zero derivative; the events change them (`_events`).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array

from .._design._backstepping import ControlSignals, control
from .._design._layout import StateLayout


class Flags(eqx.Module):
    """What a practical loop adds to the ideal one (static: each combination is one compiled
    program, whatever its numbers)."""

    sampled: bool = eqx.field(static=True)
    euler: bool = eqx.field(static=True)
    received: bool = eqx.field(static=True)  # the input s_i comes over a channel
    actuated: bool = eqx.field(static=True)
    servo: bool = eqx.field(static=True)
    measurement_noise: bool = eqx.field(static=True, default=False)
    quantised: bool = eqx.field(static=True, default=False)
    lossy: bool = eqx.field(static=True, default=False)
    channel_noise: bool = eqx.field(static=True, default=False)
    anti_windup: bool = eqx.field(static=True, default=False)

    @classmethod
    def of(cls, control, channel, actuator) -> Flags:
        """The flags of a run with these options (each None when absent)."""
        return cls(
            sampled=control is not None,
            euler=control is not None and control.discretisation == "euler",
            received=channel is not None,
            actuated=actuator is not None,
            servo=actuator is not None and actuator.servo,
            measurement_noise=control is not None and control.noise > 0,
            quantised=channel is not None and channel.quantum > 0,
            lossy=channel is not None and channel.loss > 0,
            channel_noise=channel is not None and channel.noise > 0,
            anti_windup=actuator is not None and actuator.anti_windup,
        )

    @property
    def held_input(self) -> bool:
        """Whether the controller's input `s_i` is a held value (sampled or received)."""
        return self.sampled or self.received


class Numbers(eqx.Module):
    """The numbers of the options, as traced values (0 or inf where an option is absent)."""

    period: Array  # the controller's sampling period
    measurement_noise: Array
    channel_period: Array
    loss: Array
    quantum: Array
    channel_noise: Array
    limit: Array
    rate: Array
    time_constant: Array

    @classmethod
    def of(cls, control, channel, actuator) -> Numbers:
        def num(obj, name, default):
            return jnp.asarray(float(getattr(obj, name)) if obj is not None else default)

        tc = None if actuator is None else actuator.time_constant
        return cls(
            period=num(control, "period", 0.0),
            measurement_noise=num(control, "noise", 0.0),
            channel_period=num(channel, "period", 0.0),
            loss=num(channel, "loss", 0.0),
            quantum=num(channel, "quantum", 0.0),
            channel_noise=num(channel, "noise", 0.0),
            limit=num(actuator, "limit", math.inf),
            rate=num(actuator, "rate", math.inf),
            time_constant=jnp.asarray(1.0 if tc is None else float(tc)),
        )


class HeldColumns(eqx.Module):
    """Where the held values of one agent sit after its ideal state `w` (`layout.size`
    entries): `x_held` (m, sampled), `s_held` (sampled or received), `u_held` (sampled),
    `servo` (the servo's position)."""

    layout: StateLayout = eqx.field(static=True)
    flags: Flags = eqx.field(static=True)

    @property
    def base(self) -> int:
        return self.layout.size

    @property
    def x_held(self) -> slice:
        return slice(self.base, self.base + (self.layout.m if self.flags.sampled else 0))

    @property
    def s_held(self) -> int | None:
        return self.x_held.stop if self.flags.held_input else None

    @property
    def u_held(self) -> int | None:
        if not self.flags.sampled:
            return None
        return self.x_held.stop + 1

    @property
    def held(self) -> int:
        """The number of held values other than the servo's position."""
        return self.x_held.stop - self.base + int(self.flags.held_input) + int(self.flags.sampled)

    @property
    def servo(self) -> int | None:
        return self.base + self.held if self.flags.servo else None

    @property
    def size(self) -> int:
        return self.base + self.held + int(self.flags.servo)

    def names(self) -> list[str]:
        """The names of the held values, in order."""
        m = self.layout.m
        out = [f"x_{l}(t_k)" for l in range(1, m + 1)] if self.flags.sampled else []
        out += ["s(t_k)" if self.flags.sampled else "s_received"] if self.flags.held_input else []
        out += ["u(t_k)"] if self.flags.sampled else []
        return out + (["servo u"] if self.flags.servo else [])


def actuate(flags: Flags, num: Numbers, u_c, position):
    """`(u, position')`: the applied input for the command `u_c` and the servo's rate
    (None without a servo)."""
    if not flags.actuated:
        return u_c, None
    if flags.servo:
        target = jnp.clip(u_c, -num.limit, num.limit)
        rate = jnp.clip((target - position) / num.time_constant, -num.rate, num.rate)
        return jnp.clip(position, -num.limit, num.limit), rate
    return jnp.clip(u_c, -num.limit, num.limit), None


def laws(sig: ControlSignals):
    """The controller's own states' derivatives, in layout order after `x`."""
    return jnp.concatenate([sig.xi_dot, sig.k_dot, sig.zeta_dot, *sig.theta_hat_dot])


def hold_adaptation(own, layout, adapt):
    """The controller's own derivatives `own` (layout order after `x`) with the adaptive
    laws (`k`, `zeta`, `theta_hat`) stopped where `adapt` is False; the reference
    generator `xi` goes on."""
    return own.at[layout.m :].multiply(adapt.astype(own.dtype))


def seen(design, layout, flags, agent, const, w, t, s) -> ControlSignals:
    """The controller's signals as it computes them between events: with the sampled state
    and input held (sampled), the received input (channel) or the live input `s`."""
    cols = HeldColumns(layout, flags)
    base = w[: cols.base]
    if flags.sampled:
        base = base.at[layout.x].set(w[cols.x_held])
    s_used = w[cols.s_held] if flags.held_input else s
    return control(design, layout, agent.regressor, const, base, t, s_used)


def commanded(design, layout, flags, agent, const, w, t, s):
    """`(sig, u_c)`: the controller's signals (None where a sampled controller's states take
    Euler steps, constant between samples) and its command."""
    cols = HeldColumns(layout, flags)
    if flags.sampled and flags.euler:
        return None, w[cols.u_held]
    sig = seen(design, layout, flags, agent, const, w, t, s)
    return sig, (w[cols.u_held] if flags.sampled else sig.u)


def practical_rhs(design, flags: Flags, layout, agent_num, const, w, t, s):
    """One agent's `(w', u)`: the plant driven by the applied input, the controller's laws
    (zero for Euler steps), zero for the held values, the servo's rate. `agent_num` is
    `(agent, Numbers)`."""
    agent, num = agent_num
    cols = HeldColumns(layout, flags)
    sig, u_c = commanded(design, layout, flags, agent, const, w, t, s)
    position = w[cols.servo] if flags.servo else None
    u, rate = actuate(flags, num, u_c, position)
    xdot = agent.dynamics(w[layout.x], u, t)
    own = jnp.zeros(cols.base - layout.m, w.dtype) if sig is None else laws(sig)
    if flags.anti_windup and sig is not None:
        own = hold_adaptation(own, layout, jnp.abs(u_c) <= num.limit)
    parts = [xdot, own, jnp.zeros(cols.held, w.dtype)]
    if rate is not None:
        parts.append(jnp.reshape(rate, (1,)))
    return jnp.concatenate(parts), u


__all__ = [
    "Flags",
    "HeldColumns",
    "Numbers",
    "actuate",
    "commanded",
    "laws",
    "practical_rhs",
    "seen",
]
