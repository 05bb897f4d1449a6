"""`mascot check`: what a scenario describes and which of the paper's assumptions hold,
without simulating.

The report says what the `[control]`, `[channel]` and `[actuator]` tables will do, one line
each, and names each condition by the paper's own label: Assumption 1 (nonzero high-frequency
gains, bounded disturbances), the spanning-tree condition of Theorem 1, the root condition on
`lambda` of eq. (2) and the conditions on `epsilon` stated after eq. (5).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._epsilon import ExponentialDecay, RationalDecay
from .._errors import MascotError
from .._reference import format_roots, polynomial_text
from ._assumptions import ASSUMPTION_1, EPSILON, LAMBDA_ROOTS, THEOREM_1, Finding
from ._load import resolve_scenario
from ._models import ResolvedModels
from ._practice_table import Practice, practice_lines
from ._resolved import ResolvedScenario
from ._toml import read_document

__all__ = ["CheckReport", "check_scenario", "check_document"]

_LIST = 12
_GAMMAS = 50  # gamma_i listed one by one up to this many agents
_GAIN_ROWS = 50  # agents in the table of gains
NO_EFFECT = "no effect"


def _agents(items, limit: int = _LIST) -> str:
    items = [int(a) for a in items]
    head = ", ".join(str(a) for a in items[:limit])
    return head if len(items) <= limit else f"{head}, ... ({len(items)} in all)"


def _num(x: float) -> str:
    return f"{x:.6g}"


@dataclasses.dataclass(frozen=True)
class CheckReport:
    """The outcome of [`mascot.check_scenario`][]: the report `lines`, the `failures` (each an
    assumption of the paper that does not hold) and `warnings`. `exit_code` is 0 when all
    assumptions hold, 1 otherwise."""

    resolved: ResolvedScenario
    lines: tuple[str, ...]
    failures: tuple[Finding, ...]
    warnings: tuple[Finding, ...]

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def exit_code(self) -> int:
        return 0 if self.ok else 1

    @property
    def text(self) -> str:
        return "\n".join(self.lines) + "\n"


def check_scenario(path: str | Path) -> CheckReport:
    """Validate the scenario file `path` and report on it (raises ScenarioError if the file is
    invalid; failing assumptions are reported, not raised)."""
    data, _ = read_document(path)
    return check_document(data, source=str(path))


def check_document(data: Mapping[str, Any], *, source: str = "<scenario>") -> CheckReport:
    """[`mascot.check_scenario`][] for a parsed document."""
    r = resolve_scenario(data, source=source)
    failures = list(r.failures)
    lines = [f"mascot check: {source}"]

    def row(label: str, text: str) -> None:
        lines.append(f"  {label:<12} {text}")

    row("scenario", r.name + (f": {r.description}" if r.description else ""))
    dims = sorted(set(int(p) for p in r.dims))
    dim_text = str(dims[0]) if len(dims) == 1 else f"{dims[0]}..{dims[-1]} (varies by agent)"
    row("agents", f"n = {r.n}, order m = {r.m}, dim(theta) = {dim_text}")
    row("models", _models_text(r))
    _graph_lines(r, row)
    _lambda_lines(r, row)
    row("gamma_i", _gamma_text(r))
    states = r.ode_states()
    row("ODE states", f"{states}" + (f" ({states // r.n} per agent)" if len(dims) == 1 else ""))
    row(
        "simulation",
        f"t1 = {_num(r.t1)} s, {r.ts.size} output times, {r.solver.label}, "
        f"rtol = {r.solver.rtol:g}, atol = {r.solver.atol:g}, max_steps = {r.solver.max_steps}",
    )
    practice = Practice(r.control, r.channel, r.actuator)
    for label, text in practice_lines(practice, r.t1, r.topology):
        row(label, text)
    _gain_lines(r, lines)
    warnings = list(r.warnings) + _no_effect(r)
    lines.append("assumptions")
    by_label: dict[str, list[Finding]] = {}
    for f in failures:
        by_label.setdefault(f.label, []).append(f)
    holds = {
        ASSUMPTION_1: _assumption_1_text(r),
        THEOREM_1: "the graph has a directed spanning tree",
        LAMBDA_ROOTS: "every root of the lambda polynomial is negative real",
        EPSILON: _epsilon_text(r),
    }
    for label, text in holds.items():
        found = by_label.get(label, [])
        if not found:
            lines.append(f"  [ok]   {label}: {text}")
        for f in found:
            lines.append(f"  [FAIL] {label}: {f.path}: {f.message}")
    for w in warnings:
        lines.append(f"  [warn] {w.label}: {w.path}: {w.message}")
    if failures:
        names = sorted({f.label for f in failures}, key=list(holds).index)
        lines.append(f"result: {len(failures)} failed: {'; '.join(names)}")
    else:
        noted = f" ({len(warnings)} warning{'s' if len(warnings) > 1 else ''})" if warnings else ""
        lines.append(f"result: all assumptions hold{noted}")
    return CheckReport(r, tuple(lines), tuple(failures), tuple(warnings))


def _gains(r: ResolvedScenario) -> np.ndarray:
    """`g_{i,l}`, shape `(n, m)`, in agent order."""
    g = np.full((r.n, r.m), np.nan)
    for item in r.models:
        if isinstance(item, ResolvedModels):
            g[np.asarray(item.indices) - 1] = np.asarray(item.gains, dtype=float)
        else:
            index, agent = item
            g[index - 1] = np.asarray(agent.gains, dtype=float)
    return g


def _sign(x: float) -> str:
    return "+" if x > 0 else ("-" if x < 0 else "0")


def _gain_lines(r: ResolvedScenario, lines: list[str]) -> None:
    """The table of the high-frequency gains `g_{i,l}` with their signs (Assumption 1 lets
    each sign be unknown to the controller; the Nussbaum gains of eq. (6) find it)."""
    g = _gains(r)
    lines.append("gains g_{i,l} (sign) per agent and step")
    cells = [[f"{_num(v)} ({_sign(v)})" for v in row] for row in g[:_GAIN_ROWS]]
    width = max([len(c) for row in cells for c in row] + [8])
    head = "".join(f"  {f'g_{l + 1}':<{width}}" for l in range(r.m))
    lines.append(f"  {'agent':>6}{head}".rstrip())
    for i, row in enumerate(cells, start=1):
        lines.append((f"  {i:>6}" + "".join(f"  {c:<{width}}" for c in row)).rstrip())
    if r.n > _GAIN_ROWS:
        lines.append(f"  ... {r.n - _GAIN_ROWS} more agents ({r.n} in all)")
    counts = []
    for l in range(r.m):
        col = g[:, l]
        counts.append(f"g_{l + 1}: {int(np.sum(col > 0))} +, {int(np.sum(col < 0))} -")
    lines.append(f"  {'signs':>6}  " + "; ".join(counts))


def _no_effect(r: ResolvedScenario) -> list[Finding]:
    """Keys that are valid but change nothing: `design.root_gamma` on a graph without a
    single root."""
    if r.root_gamma is None or len(r.topology.roots) == 1:
        return []
    roots = r.topology.roots
    why = (
        "the graph has no root (case C1): every agent hears a neighbour, so no agent holds "
        "xi_1 = gamma"
        if not roots
        else f"the graph has {len(roots)} roots, so none holds xi_1 = gamma"
    )
    return [
        Finding(
            NO_EFFECT,
            "design.root_gamma",
            f"root_gamma = {_num(r.root_gamma)} has no effect: {why}; remove it, or give the "
            "graph one agent that hears nobody (case C2)",
        )
    ]


def _models_text(r: ResolvedScenario) -> str:
    keys = set()
    prebuilt = 0
    for item in r.models:
        if isinstance(item, ResolvedModels):
            keys.add((item.phi, item.tau, item.names))
        else:
            prebuilt += 1
    count = len(keys) + prebuilt
    word = "structure" if count == 1 else "structures"
    return f"{count} model {word} (agents sharing one are simulated together)"


def _graph_lines(r: ResolvedScenario, row) -> None:
    topo = r.topology
    w = topo.weights
    weights = "unit weights" if np.all(w == 1.0) else f"weights {_num(w.min())}..{_num(w.max())}"
    if w.size == 0:
        weights = "no edges"
    row("graph", f"{topo.n} agents, {topo.num_edges} edges, {weights}")
    roots = topo.roots
    if not roots:
        row("", "roots (hear nobody): none -> case C1")
    elif len(roots) == 1:
        row("", f"roots (hear nobody): agent {roots[0]} -> case C2")
    else:
        row("", f"roots (hear nobody): agents {_agents(roots)} -> neither C1 nor C2")
    if topo.has_spanning_tree:
        reach = topo.spanning_tree_roots
        row("", f"directed spanning tree: yes; agents that reach all others: {_agents(reach)}")
        return
    row("", "directed spanning tree: no")
    if roots:
        for root in roots[:5]:
            seen = set(topo.reachable_from(root))
            missing = [a for a in range(1, topo.n + 1) if a not in seen]
            row("", f"root {root} does not reach agents {_agents(missing)}")
        if len(roots) > 5:
            row("", f"... and {len(roots) - 5} more roots")
    else:
        best, best_seen = 1, set()
        for a in range(1, min(topo.n, 64) + 1):
            seen = set(topo.reachable_from(a))
            if len(seen) > len(best_seen):
                best, best_seen = a, seen
        missing = [a for a in range(1, topo.n + 1) if a not in best_seen]
        row("", f"no agent reaches all; agent {best} does not reach agents {_agents(missing)}")


def _lambda_lines(r: ResolvedScenario, row) -> None:
    distinct = []
    for lam in r.lam:
        if not any(np.array_equal(lam, d) for d in distinct):
            distinct.append(lam)
    for k, lam in enumerate(distinct[:3]):
        row("lambda" if k == 0 else "", f"{polynomial_text(lam)}: roots {format_roots(lam)}")
    if len(distinct) > 3:
        row("", f"... ({len(distinct)} distinct lambda rows)")


def _gamma_text(r: ResolvedScenario) -> str:
    g = r.gammas()
    shown = ", ".join(f"{i}: {_num(v)}" for i, v in enumerate(g[:_GAMMAS], start=1))
    if g.size > _GAMMAS:
        shown += f", ... ({g.size} agents; min {_num(g.min())}, max {_num(g.max())})"
    roots = r.topology.roots
    if len(roots) == 1:
        how = "root_gamma" if r.root_gamma is not None else "its initial output"
        shown += f"; root {roots[0]} holds xi_1 = gamma = {_num(g[roots[0] - 1])} ({how})"
    return shown


def _assumption_1_text(r: ResolvedScenario) -> str:
    total = r.n * r.m
    return (
        f"all {total} high-frequency gains g_{{i,l}} are nonzero; the disturbances are finite "
        "on [0, 10 t1]"
    )


def _epsilon_text(r: ResolvedScenario) -> str:
    eps = r.design.epsilon
    if isinstance(eps, ExponentialDecay):
        what = f"{_num(eps.scale)}*exp(-{_num(eps.rate)} t)"
    elif isinstance(eps, RationalDecay):
        what = f"{_num(eps.scale)}/(1 + {_num(eps.rate)} t)^2"
    else:
        what = getattr(getattr(eps, "expression", None), "text", type(eps).__name__)
    try:
        integral = eps.integral()
    except (MascotError, NotImplementedError):
        integral = math.nan
    return f"epsilon(t) = {what} is positive with integral {_num(integral)} over [0, inf)"
