"""The loop over the coarse steps of a `Multirate` run, on the host: each coarse step is a
compiled call for the whole network, and the part of the network that it leaves above the
tolerance (a different set of agents every step) a second compiled call, padded to one of a
few sizes so that each size compiles once."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import MascotError
from ._base import DONE, MAX_STEPS, NON_FINITE, RUNNING, STEP_COLLAPSE
from ._field import AbstractField
from ._multirate_steps import coarse_rosenbrock, coarse_step, evaluate_field, fine_part, peaks
from ._refresh import starting_step

# part sizes (a part is padded up to the next one, and each size compiles once): powers of 4
# from MIN_PART up to QUADRUPLE_MAX, then powers of 2. Small parts cost about the same whatever
# their size; from a few hundred agents a part's cost grows with its padded size.
MIN_PART, QUADRUPLE_MAX = 16, 256
EDGE_BLOCK = 4  # edge slots of a large part per agent (mean in-degree 2 in the benchmark)
PROGRESS_SECONDS = 0.25
# Every so many accepted coarse steps one is taken with the other kind (explicit or
# Rosenbrock); the run goes on with the kind that lets the longer step per unit of cost, a
# Rosenbrock step counting COST_ROSENBROCK explicit ones (per agent: 8 stages, the Jacobian
# blocks and their inverses, against 12 field evaluations). The interval starts at
# PROBE_EVERY steps, doubles after each probe that loses, up to PROBE_MAX, and starts again
# after a switch: a probe costs several steps of the winning kind.
PROBE_EVERY, PROBE_MAX, COST_ROSENBROCK = 16, 256, 2.5


def probe_interval(every: int, won: bool) -> int:
    """The number of accepted coarse steps until the next probe, after a probe that `won`
    (the run switched kind) or lost, when the last interval was `every`."""
    return PROBE_EVERY if won else min(2 * every, PROBE_MAX)


def part_size(k: int, n: int) -> int:
    """The padded size of a part of `k` agents in a network of `n`."""
    size = MIN_PART
    while size < k:
        size *= 4 if size < QUADRUPLE_MAX else 2
    return min(size, n)


@dataclasses.dataclass
class MultirateState:
    """What a `Multirate` run hands to `SimulationResult.from_loop`: the fields of a
    `LoopState` that it reads (one group), and the counts of its parts."""

    t: float
    h: float
    ts: np.ndarray
    saved: tuple[np.ndarray, ...]
    saved_upto: int
    steps: int
    rejected: int
    rhs_evals: int
    jac_evals: int
    explicit_steps: int
    switches: int
    peak_u: tuple[np.ndarray, ...]
    peak_x: tuple[np.ndarray, ...]
    worst: int
    status: int
    part_steps: int = 0
    energy: tuple[np.ndarray, ...] | None = None  # not accumulated over the parts' steps
    events: tuple = ()
    agent_steps: int = 0
    parts: int = 0
    largest_part: int = 0


class _Graph:
    """Who hears whom, on the host: the edges `(senders, receivers, weights)` of `n` agents
    (`AbstractField.edges`), the in-edges of each agent and the agents that hear it."""

    def __init__(self, n: int, senders, receivers, weights):
        self.n = n
        snd = np.asarray(senders, np.int64)
        rcv = np.asarray(receivers, np.int64)
        self.senders, self.receivers = snd, rcv
        self.weights = np.asarray(weights, float)
        order = np.argsort(snd, kind="stable")
        self.out_ptr = np.searchsorted(snd[order], np.arange(self.n + 1))
        self.out_receivers = rcv[order]

    def hearers(self, agents: np.ndarray) -> np.ndarray:
        """The agents that hear any of `agents`."""
        if agents.size == 0:
            return agents
        lo, hi = self.out_ptr[agents], self.out_ptr[agents + 1]
        return np.concatenate([self.out_receivers[a:b] for a, b in zip(lo, hi, strict=True)])

    def links(self, idx: np.ndarray, real: int, dense: bool):
        """How the agents `idx` hear each other (their `real` first slots; the padding slots,
        copies of `idx[0]`, copy its row and are heard by no one): with `dense`
        (`AbstractField.dense_links`) the matrix `a_{idx[k], idx[l]}`, else the edges
        `(senders, receivers, weights)` in slot positions, padded with edges of weight 0 to a
        multiple of `EDGE_BLOCK` times the part size."""
        pos = np.full(self.n, -1, np.int64)
        pos[idx[:real]] = np.arange(real)
        ps, pr = pos[self.senders], pos[self.receivers]
        keep = (ps >= 0) & (pr >= 0)
        ps, pr, w = ps[keep], pr[keep], self.weights[keep]
        size = idx.size
        if dense:
            out = np.zeros((size, size))
            np.add.at(out, (pr, ps), w)
            out[real:] = out[0]
            return out
        first = pr == 0  # the padding slots hear what slot 0 hears
        pad_slots = np.arange(real, size)
        ps = np.concatenate([ps, np.tile(ps[first], pad_slots.size)])
        pr = np.concatenate([pr, np.repeat(pad_slots, int(first.sum()))])
        w = np.concatenate([w, np.tile(w[first], pad_slots.size)])
        cap = EDGE_BLOCK * size
        while cap < ps.size:
            cap *= 2
        fill = cap - ps.size
        zeros = np.zeros(fill, np.int64)
        return (
            np.concatenate([ps, zeros]),
            np.concatenate([pr, zeros]),
            np.concatenate([w, np.zeros(fill)]),
        )


def run_multirate(
    closed: AbstractField,
    solver,
    t0: float,
    t1: float,
    grid: np.ndarray,
    y0: np.ndarray,
    progress: Callable[[float, float], None] | None = None,
) -> MultirateState:
    """Integrate `closed` (one group; `y0` its `(n, W)` initial state) from `t0` to `t1` with
    `solver` (a `Multirate`), saving the state at the times `grid` (every coarse step that
    would pass one ends there)."""
    if len(closed.layouts) != 1:
        raise MascotError(
            "solver Multirate needs agents that share one structure (the same regressor "
            f"functions and dimensions); this network has {len(closed.layouts)} kinds of agent"
        )
    n, width = y0.shape
    layout = closed.layouts[0]
    graph = _Graph(closed.n, *closed.edges())
    unroll = solver.fine.pair.unrolled(closed.layouts)
    tab = solver.tableau
    alphas = (
        1.0 / 8.0 if tab.e_low is not None else tab.alpha,
        1.0 / (solver.implicit.tableau.embedded_order + 1),
    )
    costs = (1.0, COST_ROSENBROCK)
    kind, since_probe, rate = 0, 0, 0.0  # 0 explicit, 1 Rosenbrock; rate: step per cost
    every = PROBE_EVERY  # accepted steps between probes
    fraction, capacity = solver.shares(n)
    cap = max(MIN_PART, math.ceil(capacity * n))
    # the step size lets `fraction` of the agents through: it is set by the error of the
    # agent at this rank from the smallest (0-based)
    rank = n - 1 - min(max(1, math.floor(fraction * n)), n - 1)

    t = float(t0)
    y = jnp.asarray(y0)
    f, u = evaluate_field(closed, jnp.asarray(t), (y,))
    peak_u, peak_x = peaks(closed, jnp.zeros(n), jnp.zeros((n, layout.m)), (y,), u)
    saved: list = []
    k_out = 0
    if grid[0] <= t:
        saved.append(y)
        k_out = 1
    h_part = np.full(n, np.nan)
    stiff = np.zeros(n, bool)
    st = MultirateState(
        t=t, h=0.0, ts=grid, saved=(), saved_upto=0, steps=0, rejected=0, rhs_evals=1,
        jac_evals=0, explicit_steps=0, switches=0, peak_u=(), peak_x=(), worst=-1,
        status=RUNNING,
    )  # fmt: skip
    big_h = float(starting_step(solver, (y,), f, t, t1))  # the first coarse step
    shown = time.perf_counter()
    while t < t1 and st.status == RUNNING:
        t_next = grid[k_out] if k_out < grid.size else t1
        h = big_h
        hits = t + h >= t_next - 1e-12 * max(1.0, abs(t_next))
        if hits:
            h = t_next - t
        probe = since_probe >= every
        now = 1 - kind if probe else kind
        if now:
            y1, e, f1, u1 = coarse_rosenbrock(closed, solver, jnp.asarray(t), (y,), jnp.asarray(h))
            st.rhs_evals += solver.implicit.tableau.stages + 1
            st.jac_evals += 1
        else:
            y1, e, f1, u1 = coarse_step(
                closed, solver, jnp.asarray(t), (y,), f, jnp.asarray(h), unroll
            )
            st.rhs_evals += tab.stages
            st.explicit_steps += 1
        e = np.asarray(e)
        st.steps += 1
        q = float(np.partition(e, rank)[rank])
        factor = 0.9 * max(q, 1e-10) ** (-alphas[now]) if np.isfinite(q) else 0.2
        factor = min(max(factor, 0.2), 5.0)
        part = np.flatnonzero(~(e <= 1.0))
        if solver.halo and part.size:
            part = np.union1d(part, graph.hearers(part))
        lost = False  # a probe of the other kind that does not win leaves the step size
        if probe:  # the kind that lets the longer step per cost goes on
            since_probe = 0
            # a probe that would send more than the capacity loses
            won = part.size <= cap and factor / costs[now] > rate
            every = probe_interval(every, won)
            if part.size > cap:
                st.rejected += 1
                continue
            if won:
                kind, st.switches = now, st.switches + 1
            else:
                lost = True
        else:
            rate = factor / costs[now]
        if part.size > cap:
            st.rejected += 1
            big_h = h * min(factor, 0.9)
            if big_h < 1e-13 * max(1.0, abs(t)):
                st.status = STEP_COLLAPSE
                st.worst = int(np.argmax(np.where(np.isfinite(e), e, np.inf))) * width
            continue
        if part.size:
            size = part_size(part.size, n)
            idx = np.concatenate([part, np.full(size - part.size, part[0])])
            links = graph.links(idx, part.size, closed.dense_links(size))
            links = jax.tree.map(jnp.asarray, links)
            hp = h_part[part]
            start = float(np.nanmin(hp)) if np.any(np.isfinite(hp)) else h / 4
            y_new, f_new, u_new, pst, peak_u, peak_x = fine_part(
                closed, solver, jnp.asarray(idx), links, jnp.asarray(t),
                jnp.asarray(h), y, f, y1[0], f1, jnp.asarray(min(start, h)),
                jnp.asarray(bool(np.any(stiff[part]))), peak_u, peak_x,
            )  # fmt: skip
            got = jax.device_get(
                (pst.status, pst.steps, pst.h, pst.stiff, pst.rhs_evals, pst.jac_evals,
                 pst.switches, pst.worst)
            )  # fmt: skip
            status, p_steps, p_h, p_stiff, p_rhs, p_jac, p_switches, worst = got
            st.parts += 1
            st.largest_part = max(st.largest_part, int(part.size))
            st.part_steps += int(p_steps)
            st.agent_steps += int(p_steps) * int(part.size)
            st.rhs_evals += int(p_rhs) + 1  # and the field of the merged state
            st.jac_evals += int(p_jac)
            st.switches += int(p_switches)
            if int(status) != RUNNING:
                st.status = int(status)
                worst = int(worst)
                st.worst = int(idx[worst // width]) * width + worst % width if worst >= 0 else -1
                break
            h_part[part], stiff[part] = float(p_h), bool(p_stiff)
        else:
            y_new, f_new, u_new = y1[0], f1, u1
        st.agent_steps += n
        t = t_next if hits else t + h
        y, f = y_new, f_new
        peak_u, peak_x = peaks(closed, peak_u, peak_x, (y,), u_new)
        if hits and k_out < grid.size:
            saved.append(y)
            k_out += 1
        if not lost:
            big_h = max(big_h, h * factor) if hits else h * factor
        since_probe += 1
        if st.steps >= solver.max_steps and t < t1:
            st.status = MAX_STEPS
        if progress is not None and time.perf_counter() - shown >= PROGRESS_SECONDS:
            progress(t, t1)
            shown = time.perf_counter()
    if not np.all(np.isfinite(np.asarray(y))) and st.status == RUNNING:
        st.status = NON_FINITE
    buffer = np.full((grid.size, n, width), np.nan)
    if saved:
        buffer[: len(saved)] = np.asarray(jnp.stack(saved))
    st.t, st.h = t, big_h
    st.saved, st.saved_upto = (buffer,), len(saved)
    st.peak_u, st.peak_x = (np.asarray(peak_u),), (np.asarray(peak_x),)
    if st.status == RUNNING:
        st.status = DONE
    if progress is not None:
        progress(t, t1)
    return st


__all__ = ["run_multirate", "MultirateState", "part_size", "probe_interval"]
