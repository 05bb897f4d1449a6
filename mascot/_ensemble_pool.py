"""Scheduling an ensemble's members onto working batches.

Each worker (a thread) advances one batch of `slots` members in rounds of steps
(`_solver._loop.advance_members`, vectorised over the batch). Between rounds, a member that
has finished leaves its slot and a waiting member takes it, so a batch stays full while members
wait: the vectorised loop costs as much for a finished member as for a running one, and the
members' step counts differ widely. Where
fewer members run and wait than a quarter of a batch, the batch goes on at a quarter of its
size (each size compiles the loop once more).

With `AutoSwitch`, a batch takes steps of one kind at a time (`kind="explicit"` or
`"implicit"`): under `vmap` both branches of a switch would be computed at every step. A
member whose loop switches kind leaves its batch and waits for a batch of the other kind, and
a worker changes the kind of its batch as members wait (`Pool.choose`); its members
then wait for another worker of their kind. The members start with explicit steps.

XLA runs a compiled call with the interpreter lock released, so the workers run at once where
the CPU client has a thread for each (`PJRT_NPROC`)."""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._ensemble_batch import Batch, host, join
from ._ensemble_batch import take as take_rows
from ._solver._base import DONE
from ._solver._driver import FIRST_ROUND_STEPS, next_round
from ._solver._loop import KINDS, advance_members
from ._solver._state import unfinished

# A batch of fewer members is not made smaller; a smaller one has a quarter of the size
# (64 -> 16; each size compiles the loop once more).
COMPACT_MIN = 32
# How often the progress display is updated while the workers run, in seconds.
PROGRESS_SECONDS = 0.25
# A worker's rounds last from ROUND_SECONDS to twice that (`next_round`).
ROUND_SECONDS = 0.25


@eqx.filter_jit
def _advance_all(closed, solver, groups, state, t_end, step_limit, kind):
    """Advance every member towards `t_end` until its step count reaches `step_limit` (one
    per member), with steps of `kind`; members that stopped stay where they are."""
    return advance_members(closed, solver, groups, state, t_end, step_limit, kind)


class Pool:
    """The members waiting to start, those waiting for a slot of a kind (`(members, state,
    groups)` parts, one row per member), the states of those that have finished, and
    everyone's progress; shared by the workers (every method holds the lock)."""

    def __init__(self, state, groups, t0: float, t1: float, kinds: tuple):
        # every member's initial state and parameters
        self.state, self.groups = host(state), host(groups)
        self.size = int(jax.tree.leaves(state)[0].shape[0])
        self.t0, self.t1, self.kinds = t0, t1, kinds
        self.lock = threading.RLock()
        self.arrived = threading.Condition(self.lock)
        self.fresh = 0  # the first member not yet started
        self.waiting: dict = {kind: deque() for kind in kinds}
        self.finished: list[tuple[np.ndarray, object]] = []
        self.t = np.full(self.size, t0)
        self.done = np.zeros(self.size, bool)
        self.stop = threading.Event()
        self.compiled = {kind: threading.Event() for kind in kinds}
        self.compiling = {kind: threading.Lock() for kind in kinds}

    def filler(self, slots: int):
        """A batch of `slots` copies of member 1, marked as not running (empty slots)."""
        idx = np.zeros(slots, int)
        batch = take_rows(self.state, idx)
        batch.status[:] = DONE
        return batch, take_rows(self.groups, idx)

    def take(self, kind, k: int) -> list:
        """Up to `k` members for slots of `kind`, as `(members, state, groups)` parts:
        those waiting for such a slot, then, for the kind the members start with, new ones."""
        with self.lock:
            queue, items, n = self.waiting[kind], [], 0
            while queue and n < k:
                members, state, groups = queue.popleft()
                if n + members.size > k:  # split: the rest waits on
                    rest = np.arange(k - n, members.size)
                    queue.appendleft(
                        (members[rest], take_rows(state, rest), take_rows(groups, rest))
                    )
                    head = np.arange(k - n)
                    members, state, groups = (
                        members[head],
                        take_rows(state, head),
                        take_rows(groups, head),
                    )
                items.append((members, state, groups))
                n += members.size
            if kind == self.kinds[0] and n < k:
                idx = np.arange(self.fresh, min(self.fresh + k - n, self.size))
                self.fresh += idx.size
                if idx.size:
                    items.append((idx, take_rows(self.state, idx), take_rows(self.groups, idx)))
            return items

    def give(self, kind, item: tuple, *, first: bool = False) -> None:
        with self.lock:
            if first:
                self.waiting[kind].appendleft(item)
            else:
                self.waiting[kind].append(item)
            self.arrived.notify_all()

    def choose(self, kind, running: int, slots: int):
        """The kind of steps a worker of `slots` with `running` members of `kind` takes
        next: the implicit kind once a batch's worth of members waits for it (the members
        further on first), the explicit kind again once the worker's implicit members and
        those waiting for them would fill less than half a batch while a batch's worth waits
        for explicit steps, and whichever has members waiting when the worker has none."""
        other = KINDS[int(kind == "explicit")]
        here, there = self.queued(kind), self.queued(other)
        if running == 0 and here == 0 and there > 0:
            return other
        if there >= slots and (other == "implicit" or running + here < slots // 2):
            return other
        return kind

    def queued(self, kind) -> int:
        """The members waiting for a slot of `kind` (new ones included)."""
        with self.lock:
            n = sum(m.size for m, _, _ in self.waiting[kind])
            return n + (self.size - self.fresh if kind == self.kinds[0] else 0)

    def finish(self, members: np.ndarray, states) -> None:
        with self.lock:
            self.finished.append((members, states))
            self.done[members] = True
            self.arrived.notify_all()

    def idle(self) -> None:
        """Wait a little for members to arrive."""
        with self.lock:
            self.arrived.wait(0.05)

    def all_done(self) -> bool:
        with self.lock:
            return bool(self.done.all())

    def report(self, members: np.ndarray, t: np.ndarray) -> None:
        with self.lock:
            self.t[members] = t

    def fraction(self) -> float:
        """The members' mean fraction of `[t0, t1]` done (a member that stopped counts as
        done)."""
        with self.lock:
            span = max(self.t1 - self.t0, 1e-300)
            part = np.where(self.done, 1.0, np.clip((self.t - self.t0) / span, 0.0, 1.0))
            return float(part.mean())

    def final_state(self):
        """Every member's final state, in member order."""
        members = np.concatenate([m for m, _ in self.finished])
        if members.size != self.size or np.unique(members).size != self.size:
            raise RuntimeError("an ensemble member was lost or finished twice")  # a bug here
        return jax.tree.map(lambda a: a[np.argsort(members)], join([s for _, s in self.finished]))


def _sizes(slots: int) -> list[int]:
    """The batch sizes a worker of `slots` uses, largest first."""
    sizes = [slots]
    while sizes[-1] >= COMPACT_MIN:
        sizes.append(sizes[-1] // 4)
    return sizes


def work(base, solver, pool: Pool, t_end, slots: int, compiles) -> None:
    """One worker: a batch of `slots` members, refilled from `pool` until every member has
    finished (see the module docstring). `compiles`: the kind of steps whose loop this
    worker compiles first (by a call in which no member runs), or None; a worker waits for the
    compilation of a kind before its first round of that kind."""
    kind = pool.kinds[0]
    batch = Batch(*pool.filler(slots))

    def advance(b: Batch, limit, kind):
        if pool.compiled[kind].is_set():
            return _advance_all(base, solver, b.groups, b.state, t_end, limit, kind)
        with pool.compiling[kind]:  # one worker compiles a kind, the others wait for it
            out = _advance_all(base, solver, b.groups, b.state, t_end, limit, kind)
            pool.compiled[kind].set()
            return out

    if compiles in pool.kinds:
        advance(batch, batch.state.steps, compiles)
    sizes = _sizes(slots)
    per_round = FIRST_ROUND_STEPS
    while not pool.stop.is_set():
        live = batch.members >= 0
        running = np.asarray(unfinished(batch.state, t_end)) & live
        ended = np.flatnonzero(live & ~running)
        if ended.size:
            pool.finish(*batch.remove(ended)[:2])
        if kind is not None:
            stiff = np.asarray(batch.state.stiff)
            wrong = np.flatnonzero(running & (stiff != (kind == "implicit")))
            if wrong.size:
                pool.give(KINDS[int(kind == "explicit")], batch.remove(wrong))
            n_run = int((batch.members >= 0).sum())
            new_kind = pool.choose(kind, n_run, slots)
            if new_kind != kind:  # its members wait for another worker of their kind
                if n_run:
                    pool.give(kind, batch.remove(np.flatnonzero(batch.members >= 0)), first=True)
                kind, per_round = new_kind, FIRST_ROUND_STEPS
        # the smallest size that holds the running and the waiting members
        n_run = int((batch.members >= 0).sum())
        want = min(s for s in sizes if s >= min(n_run + pool.queued(kind), slots))
        if want != batch.slots and n_run <= want:
            per_round = max(per_round * batch.slots // want, FIRST_ROUND_STEPS)
            batch = batch.resized(*pool.filler(want))
        free = int((batch.members < 0).sum())
        if free:
            batch.insert(pool.take(kind, free))
        if not (batch.members >= 0).any():
            if pool.all_done():
                return
            pool.idle()
            continue
        started = time.perf_counter()
        batch.state = host(advance(batch, batch.state.steps + per_round, kind))
        t_now = np.asarray(batch.state.t)
        live = batch.members >= 0
        pool.report(batch.members[live], t_now[live])
        per_round = next_round(per_round, time.perf_counter() - started, ROUND_SECONDS)


def run_pool(
    base,
    solver,
    pool: Pool,
    *,
    slots: int,
    workers: int,
    progress: Callable[[float, float], None] | None,
) -> None:
    """Advance every member of `pool` to its end on `workers` threads of `slots` members
    each (worker `i` compiles the loop of kind `i` first, so that the kinds compile at
    once). A worker's error stops the others and is raised here, as is an interrupt."""
    t_end = jnp.asarray(pool.t1)
    t0, t1 = pool.t0, pool.t1
    errors: list[BaseException] = []

    def run(compiles):
        try:
            work(base, solver, pool, t_end, slots, compiles)
        except BaseException as err:  # handed to the caller's thread
            errors.append(err)
            pool.stop.set()
        finally:
            with pool.lock:
                pool.arrived.notify_all()

    threads = [
        threading.Thread(
            target=run,
            args=(pool.kinds[i] if i < len(pool.kinds) else None,),
            name=f"mascot-ensemble-{i + 1}",
            daemon=True,
        )
        for i in range(workers)
    ]

    def report() -> None:
        if progress is not None:
            progress(t0 + pool.fraction() * (t1 - t0), t1)

    report()  # t0: nothing has run yet
    try:
        for th in threads:
            th.start()
        while any(th.is_alive() for th in threads):
            report()
            for th in threads:
                th.join(PROGRESS_SECONDS / len(threads))
    except BaseException:
        pool.stop.set()
        for th in threads:
            th.join()
        raise
    if errors:
        raise errors[0]
    report()


__all__ = ["Pool", "run_pool"]
