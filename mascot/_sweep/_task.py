"""The work of one task, run in a worker process: the points of one structure, each with its
members, simulated as one batched ensemble; the kept metrics of every run."""

from __future__ import annotations

import math
from typing import Any


def member_rng(seed: int, point: int, member: int):
    """The random stream of member `member` (1-based) of point `point` (0-based) of a sweep
    with seed `seed`."""
    import numpy as np

    return np.random.default_rng([seed, point, member])


def draw_members(document: dict[str, Any], scenario, *, seed: int, point: int, members: int):
    """`(x0s, xi0s)`, each `(members, n, m)`: member `b` of point `point` draws every random
    initial value of `document` (`initial.x0`, `initial.xi0`) from
    `member_rng(seed, point, b)`, as `mascot.scenario_members` draws an ensemble's members."""
    from .._scenario._members import draw_initial_values

    rngs = [member_rng(seed, point, b + 1) for b in range(members)]
    return draw_initial_values(document, scenario, rngs, source=f"point {point}")


def member_seed(seed: int, point: int, member: int) -> int:
    """The seed of the random draws during the run of member `member` (1-based) of point
    `point` (its channel and measurement noise)."""
    import numpy as np

    return int(np.random.default_rng([seed, point, member, 1]).integers(2**63))


def _value(x) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def run_task(
    points: list[int],
    documents: list[dict[str, Any]],
    *,
    members: int | None,
    seed: int,
    metrics: tuple[str, ...],
    source: str,
) -> dict[str, Any]:
    """Simulate `points` (of one structure; `documents[k]` is point `points[k]`'s scenario
    document) and return `{"points": [...]}`: per point its runs' `complete` flags and kept
    metrics (lists over members), their messages, and `failed`, the reason a point could not
    run at all (else `None`). A run that diverges is a result, not a failure."""
    import os

    os.environ.setdefault("PJRT_NPROC", "1")
    import numpy as np

    import mascot
    from mascot._runtime._cache import enable_compilation_cache

    enable_compilation_cache()
    out: list[dict[str, Any]] = []
    runs = []  # (slot in out, network, x0, xi0)
    scenarios = []
    for p, doc in zip(points, documents, strict=True):
        entry: dict[str, Any] = {"point": p, "failed": None}
        out.append(entry)
        try:
            scenario = mascot.scenario_from_dict(doc, source=f"{source}: point {p}")
            if members is None:
                x0s, xi0s = (
                    scenario.x0[None],
                    (None if scenario.xi0 is None else np.asarray(scenario.xi0)[None]),
                )
                if xi0s is None:
                    xi0s = x0s
            else:
                x0s, xi0s = draw_members(doc, scenario, seed=seed, point=p, members=members)
        except Exception as err:  # a point that cannot be built is reported, not raised
            entry["failed"] = f"{type(err).__name__}: {err}"
            continue
        scenarios.append(scenario)
        for b, (x0, xi0) in enumerate(zip(x0s, xi0s, strict=True)):
            # the random draws of the channel and the measurements: the point's scenario's
            # own seed for a point without members (as `mascot run` of it), else one per member
            draws = (scenario.seed or 0) if members is None else member_seed(seed, p, b + 1)
            runs.append((len(out) - 1, scenario, x0, xi0, draws))
    if runs:
        first = runs[0][1]
        # the points of a task differ at most in their initial values: one network, one
        # batched ensemble over every run of every point
        same = all(r[1].t1 == first.t1 and np.array_equal(r[1].ts, first.ts) for r in runs)
        batches = [runs] if same else [[r] for r in runs]
        for batch in batches:
            _run_batch(batch, out, metrics)
    return {"points": out}


def _run_batch(batch, out, metrics) -> None:
    import numpy as np

    import mascot

    first = batch[0][1]
    try:
        result = mascot.simulate_ensemble(
            [r[1].network for r in batch] if _distinct(batch) else first.network,
            first.t1,
            np.stack([r[2] for r in batch]),
            members=len(batch),
            xi0=np.stack([r[3] for r in batch]),
            ts=first.ts,
            solver=first.solver,
            **first.conditions,
            seed=[r[4] for r in batch],
        )
    except Exception as err:
        for slot in {r[0] for r in batch}:
            out[slot]["failed"] = f"{type(err).__name__}: {err}"
        return
    for (slot, *_), run in zip(batch, result.members, strict=True):
        entry = out[slot]
        entry.setdefault("complete", []).append(bool(run.complete))
        entry.setdefault("message", []).append(run.message if not run.complete else "")
        try:
            values = mascot.metrics(run).to_dict()
        except Exception as err:
            values = {}
            entry["message"][-1] = entry["message"][-1] or f"metrics: {err}"
        for name in metrics:
            entry.setdefault(name, []).append(_value(values.get(name)))


def _distinct(batch) -> bool:
    """Whether the runs' networks differ in their agents' parameters (one network serves
    them all otherwise)."""
    first = batch[0][1].network
    return (
        any(r[1].network is not first for r in batch)
        and len({id(r[1]) for r in batch}) > 1
        and not _equal_networks(batch)
    )


def _equal_networks(batch) -> bool:
    import equinox as eqx
    import jax
    import numpy as np

    ref = jax.tree.leaves(eqx.filter(batch[0][1].network, eqx.is_array))
    for r in batch[1:]:
        leaves = jax.tree.leaves(eqx.filter(r[1].network, eqx.is_array))
        if len(leaves) != len(ref) or not all(
            np.array_equal(a, b) for a, b in zip(ref, leaves, strict=True)
        ):
            return False
    return True
