"""The discrete state of a practical loop and its events: the controller's sampling instants
`t0 + k h`, the channel's sending instants `t0 + k P` and each edge's arrivals
`t0 + d_e + k P`.

Events due at one instant are handled in the order send, arrive, sample: a message sent with
no delay is received at once, and a message that arrives at a sampling instant is read there.
Every random draw is a function of the run's key, the stream (loss, channel noise,
measurement noise), the edge and the message's index (or the sample's), so a run's draws do
not depend on how its steps fall.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

LOSS, CHANNEL_NOISE, MEASUREMENT_NOISE = 1, 2, 3


class Events(eqx.Module):
    """The discrete state of a practical loop.

    - `sample`: the index of the next sampling instant.
    - `send`: the index of the next message each agent sends.
    - `arrive`: per edge, the index of the next message to arrive.
    - `received`: per edge, the value the receiver holds.
    - `heard`: per agent, `sum_j a_ij` of its received values.
    - `sent`: per agent, the values of its last messages (a ring of `slots`).
    - `delivered`, `lost`: per edge, the messages delivered and lost so far.
    - `key`: the run's random key (each member of an ensemble has its own).
    """

    sample: Int[Array, ""]
    send: Int[Array, ""]
    arrive: Int[Array, " E"]
    received: Float[Array, " E"]
    heard: Float[Array, " n"]
    sent: Float[Array, "n B"]
    delivered: Int[Array, " E"]
    lost: Int[Array, " E"]
    key: Array


def initial_events(y0_out: np.ndarray, senders, receivers, weights, slots: int, key=None) -> Events:
    """The discrete state at the start: every receiver holds its neighbour's initial output;
    `key` is the run's random key (a NumPy array)."""
    y0_out = np.asarray(y0_out, float)
    received = y0_out[np.asarray(senders, int)]
    heard = np.zeros_like(y0_out)
    np.add.at(heard, np.asarray(receivers, int), np.asarray(weights, float) * received)
    e = received.shape[0]
    count = np.zeros(e, np.int64)
    return Events(
        sample=np.asarray(0, np.int64),
        send=np.asarray(0, np.int64),
        arrive=count,
        received=received,
        heard=heard,
        sent=np.zeros((y0_out.shape[0], slots)),
        delivered=count.copy(),
        lost=count.copy(),
        key=np.zeros(2, np.uint32) if key is None else np.asarray(key),
    )


def draws(key, stream: int, index, shape, normal: bool):
    """The draws of `stream` for the message or sample `index` (a scalar)."""
    k = jax.random.fold_in(jax.random.fold_in(key, stream), index)
    return jax.random.normal(k, shape) if normal else jax.random.uniform(k, shape)


def edge_draws(key, stream: int, index, normal: bool):
    """One draw per edge `e` for its message `index[e]`."""
    edges = jnp.arange(index.shape[0])

    def one(e, k):
        sub = jax.random.fold_in(jax.random.fold_in(jax.random.fold_in(key, stream), e), k)
        return jax.random.normal(sub, ()) if normal else jax.random.uniform(sub, ())

    return jax.vmap(one)(edges, index)


def send(flags, num, ev: Events, outputs, due) -> Events:
    """The agents send their outputs (quantised) if `due`."""
    value = jnp.round(outputs / num.quantum) * num.quantum if flags.quantised else outputs
    slot = ev.send % ev.sent.shape[1]
    sent = jnp.where(due, ev.sent.at[:, slot].set(value), ev.sent)
    return eqx.tree_at(lambda e: (e.sent, e.send), ev, (sent, ev.send + due))


def arrive(flags, num, ev: Events, arriving, senders, receivers, weights, n: int) -> Events:
    """The messages `arriving` (per edge) are lost or received, with noise."""
    index = ev.arrive
    if flags.lossy:
        lost = arriving & (edge_draws(ev.key, LOSS, index, normal=False) < num.loss)
    else:
        lost = jnp.zeros_like(arriving)
    got = arriving & ~lost
    value = ev.sent[senders, index % ev.sent.shape[1]]
    if flags.channel_noise:
        noise = edge_draws(ev.key, CHANNEL_NOISE, index, normal=True)
        value = value + num.channel_noise * noise
    received = jnp.where(got, value, ev.received)
    heard = jax.ops.segment_sum(weights * received, receivers, num_segments=n)
    return eqx.tree_at(
        lambda e: (e.received, e.heard, e.arrive, e.delivered, e.lost),
        ev,
        (received, heard, index + arriving, ev.delivered + got, ev.lost + lost),
    )


__all__ = ["Events", "arrive", "draws", "edge_draws", "initial_events", "send"]
