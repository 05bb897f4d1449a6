"""The metrics of a run under practical conditions: control energy, saturation, the practical
consensus bound and the messages of the channel."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

# The practical consensus bound is the largest spread over this last fraction of the horizon.
LAST_FRACTION = 0.1


def practical_bound(ts: np.ndarray, spread: np.ndarray) -> float | None:
    """The largest spread over the last `LAST_FRACTION` of the output times reached (with
    noise or a lossy channel there is practical consensus only: the spread stays within a
    bound rather than going to 0)."""
    if ts.size == 0:
        return None
    start = ts[0] + (1.0 - LAST_FRACTION) * (ts[-1] - ts[0])
    return float(np.max(spread[ts >= start]))


def saturation(ts: np.ndarray, u_c: np.ndarray, limit: float) -> tuple[list, list]:
    """Per agent, the time with `|u_c| > limit` (trapezoidal on the output grid) and the time
    after which `|u_c| <= limit` to the end (None where it ends above the limit)."""
    over = np.abs(u_c) > limit  # (T, n); NaN counts as within
    dt = np.diff(ts)
    time_over = (0.5 * (over[1:] + over[:-1]) * dt[:, None]).sum(axis=0)
    within = []
    for i in range(u_c.shape[1]):
        above = np.flatnonzero(over[:, i])
        if above.size == 0:
            within.append(float(ts[0]))
        elif above[-1] == ts.size - 1:
            within.append(None)
        else:
            within.append(float(ts[above[-1] + 1]))
    return time_over.tolist(), within


def message_counts(result) -> dict[str, Any] | None:
    """The channel's messages, per sending agent and in all: sent (a message is one value over
    one edge), lost, delivered and still in flight at the end, and the values each agent sends
    per second. None for a run without a channel."""
    ev = result.events
    if ev is None or "channel" not in result.options:
        return None
    topo = result.network.topology
    n = topo.n
    senders = np.asarray(topo.senders, int)
    out_degree = np.bincount(senders, minlength=n)
    sent = int(ev.send) * out_degree
    lost = np.bincount(senders, weights=np.asarray(ev.lost), minlength=n).astype(int)
    got = np.bincount(senders, weights=np.asarray(ev.delivered), minlength=n).astype(int)
    span = result.t_final - result.t0
    rate = sent / span if span > 0 else np.full(n, math.nan)
    return {
        "sent": int(sent.sum()),
        "lost": int(lost.sum()),
        "delivered": int(got.sum()),
        "in_flight": int(sent.sum() - lost.sum() - got.sum()),
        "sent_per_agent": sent.tolist(),
        "lost_per_agent": lost.tolist(),
        "delivered_per_agent": got.tolist(),
        "values_per_second_per_agent": rate.tolist(),
        "values_per_agent_per_second": float(np.mean(rate)),
    }


def practice_metrics(result, ds) -> dict[str, Any]:
    """The practical metrics of a run (fields of `mascot.Metrics`)."""
    ts = result.ts
    energy = None if result.energy is None else np.asarray(result.energy, float)
    limit = result.options.get("actuator", {}).get("limit")
    sat = within = None
    if limit is not None and ts.size and "u_c" in ds:
        sat, within = saturation(ts, ds["u_c"].values, float(limit))
    return {
        "controller": result.network.design.controller,
        "control_energy": None if energy is None else energy.tolist(),
        "control_energy_total": None if energy is None else float(energy.sum()),
        "saturation_time": sat,
        "saturation_time_max": None if sat is None else float(max(sat)),
        "time_within_limit": within,
        "time_within_limit_max": (
            None if within is None or any(w is None for w in within) else float(max(within))
        ),
        "practical_bound": practical_bound(ts, result.spread),
        "messages": message_counts(result),
    }


__all__ = ["message_counts", "practical_bound", "practice_metrics", "saturation"]
