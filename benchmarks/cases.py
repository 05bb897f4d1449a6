"""The benchmark cases: which scenario, which horizon, and how each is built.

A case is built the same way in the harness, in every worker process and in the cold mascot
process, so that all methods integrate the same initial value problem."""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np


@dataclasses.dataclass(frozen=True)
class Case:
    key: str
    label: str
    scenario: str  # a paper case name, or "third_order"
    t1: float
    quick_t1: float

    def horizon(self, quick: bool) -> float:
        return self.quick_t1 if quick else self.t1


CASES = {
    c.key: c
    for c in (
        Case("ex1_s1", "Example 1 S1 (t1 = 30)", "example1_s1", 30.0, 1.0),
        Case("ex1_s2", "Example 1 S2 (t1 = 30)", "example1_s2", 30.0, 1.0),
        Case("ex2_30", "Example 2 (t1 = 30)", "example2", 30.0, 1.0),
        Case("ex2_100", "Example 2 (t1 = 100)", "example2", 100.0, 1.5),
        Case("third_20", "third order, 4 agents (t1 = 20)", "third_order", 20.0, 1.0),
    )
}

SEED = 0
GRID_DT = 0.05  # output grid spacing [s] (horizons of 5 s and more)


def scenario_source(case: Case, t1: float) -> str:
    """Python source that builds the scenario `sc` (used verbatim by the cold process)."""
    if case.scenario == "third_order":
        return f"sc = mascot.scenario_from_dict(mascot._cases.third_order_spec(t1={t1!r}))"
    return f"sc = mascot.paper_scenario({case.scenario!r}, t1={t1!r}, seed={SEED})"


def build_scenario(case: Case, t1: float):
    import mascot

    ns = {"mascot": mascot}
    exec(scenario_source(case, t1), ns)
    return ns["sc"]


def grid(t1: float) -> np.ndarray:
    """The common output grid: mascot's default `ts` (20 points per second, at least 101),
    so that `sc.simulate()` reports on it."""
    return np.linspace(0.0, t1, max(101, int(round(t1 / GRID_DT)) + 1))


def problem_hash(P) -> str:
    """A fingerprint of every number of a plain problem (for the on-disk reference cache)."""
    parts = {}
    for f in dataclasses.fields(P):
        v = getattr(P, f.name)
        parts[f.name] = np.asarray(v).tolist() if isinstance(v, np.ndarray) else v
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]


def max_error(x1: np.ndarray, ref: np.ndarray) -> float:
    """`max_{i, t} |x_{i,1}(t) - x_ref_{i,1}(t)|` for arrays of shape (n, T); inf when the
    run did not reach the end or produced non-finite values."""
    x1 = np.asarray(x1, float)
    if x1.shape != ref.shape or not np.all(np.isfinite(x1)):
        return float("inf")
    return float(np.max(np.abs(x1 - ref)))
