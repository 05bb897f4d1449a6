"""Consensus metrics of a simulation: the paper's objectives (i) (every closed-loop signal stays
bounded) and (ii) (the outputs reach consensus), Theorem 1."""

from __future__ import annotations

import dataclasses
from typing import Any, Literal

import numpy as np

from ._errors import MascotError
from ._practice._metrics import practice_metrics
from ._result import SimulationResult

__all__ = ["Claim", "Metrics", "claims", "metrics", "settling_time"]


def settling_time(ts: np.ndarray, spread: np.ndarray, band: float) -> float | None:
    """The first time after which `spread` stays below `band` up to the end of the grid.

    **Arguments:**

    - `ts`: the output times, shape `(T,)`.
    - `spread`: the output spread at each time, shape `(T,)`.
    - `band`: the settling band.

    **Returns:** the settling time, or `None` when the spread never settles (or ends above the
    band).
    """
    above = np.flatnonzero(~(spread < band))
    if above.size == 0:
        return float(ts[0])
    last = int(above[-1])
    if last == ts.size - 1:
        return None
    return float(ts[last + 1])


@dataclasses.dataclass(frozen=True)
class Metrics:
    """Summary numbers of a run, as [`mascot.metrics`][] computes them.

    Agents are numbered `1..n`; per-agent lists are in agent order. A field that does not apply
    is `None`: the trajectory fields of a run that stopped before its first output time, the
    root fields in case C1, `diverged` of a run that completed. [`mascot.Metrics.to_dict`][]
    gives the content of `metrics.json`.
    """

    complete: bool
    """Whether the run reached `t1`."""
    message: str
    """Where the run ended and, when it stopped early, why."""
    t_final: float
    """The time the run reached."""
    case: Literal["C1", "C2"]
    """`"C1"` if every agent has a neighbour, `"C2"` if one agent (the root) has none."""
    gamma_i: list[float]
    """`gamma_i = lambda_{i,1} / d_i` of eq. (2) per agent; the root's constant at its index."""
    root: int | None
    """Case C2: the root agent."""
    gamma_root: float | None
    """Case C2: the root's constant `gamma`, the value every output converges to (objective
    (ii))."""
    solver: dict[str, Any]
    """The solver's statistics (steps, rejected steps, evaluations, wall time, tolerances)."""
    diverged: dict[str, Any] | None
    """Where a run that stopped early diverged: `time`, `agent`, `signal`."""
    initial_spread: float | None
    """`max_ij |y_i - y_j|` at the first output time."""
    final_spread: float | None
    """`max_ij |y_i - y_j|` at the last output time: objective (ii), consensus."""
    spread_reduction: float | None
    """`initial_spread / final_spread`; `None` when the final spread is zero."""
    settling_band: float | None
    """The band that `settling_time` refers to."""
    settling_time: float | None
    """The time after which the spread stays below `settling_band` (objective (ii)); `None`
    when it never settles."""
    peak_abs_u: list[float]
    """`max |u_i|` per agent over every accepted step and every output time: objective (i)."""
    peak_abs_u_max: float
    """The largest of `peak_abs_u`."""
    peak_abs_x: list[list[float]]
    """`max |x_{i,l}|` per agent and step over every accepted step and every output time:
    objective (i)."""
    peak_abs_x_max_per_step: list[float]
    """The largest of `peak_abs_x` over the agents, per step."""
    final_abs_z: list[list[float]] | None
    """`|z_{i,l}|` of the backstepping errors (eq. (3)) at the last output time, per agent
    and step."""
    final_distance_to_gamma_root: list[float] | None
    """Case C2: `|y_i(t_end) - gamma_root|` per agent at the last output time (objective
    (ii))."""
    all_finite: bool
    """Whether every saved state and every controller signal is finite: objective (i)."""
    controller: str = "nussbaum"
    """`"nussbaum"` (the paper's) or `"known_gains"` (the baseline given the true gains)."""
    control_energy: list[float] | None = None
    """`int u_i^2 dt` of the applied input per agent, over every accepted step (None for a
    `Multirate` run)."""
    control_energy_total: float | None = None
    """The sum of `control_energy`."""
    saturation_time: list[float] | None = None
    """With an actuator limit: the time with `|u_c| > limit` per agent, on the output grid."""
    saturation_time_max: float | None = None
    """The largest of `saturation_time`."""
    time_within_limit: list[float | None] | None = None
    """With an actuator limit: per agent, the time after which `|u_c| <= limit` to the end
    (None where it ends above the limit)."""
    time_within_limit_max: float | None = None
    """The largest of `time_within_limit` (None when some agent ends above the limit)."""
    practical_bound: float | None = None
    """The largest spread over the last 10 % of the horizon: the practical consensus bound."""
    messages: dict[str, Any] | None = None
    """With a channel: the messages (one value over one edge) sent, lost, delivered and in
    flight at the end, in all and per sending agent, and the values each agent sends per
    second (`values_per_agent_per_second`: their mean)."""

    def to_dict(self) -> dict[str, Any]:
        """The fields as a `dict` of JSON types, in field order: the content of
        `metrics.json`."""
        return dataclasses.asdict(self)


def metrics(
    result: SimulationResult,
    *,
    band: float | None = None,
    rel_band: float = 0.01,
    dataset=None,
) -> Metrics:
    """Summary numbers of a run: its spread, settling time, peaks and, in case C2, the distance
    of every output to the root's constant.

    **Arguments:**

    - `result`: a [`mascot.SimulationResult`][].
    - `band`: the settling band of `settling_time`; by default `rel_band` times the initial
        spread.
    - `rel_band`: the default band as a fraction of the initial spread, in `(0, 1)`; used
        when `band` is `None`.
    - `dataset`: `result.to_xarray()`, when the caller has it already (it is computed
        otherwise).

    **Returns:** a [`mascot.Metrics`][].
    """
    if not (0 < rel_band < 1):
        raise MascotError(f"rel_band must lie in (0, 1), got {rel_band!r}")
    ts, spread = result.ts, result.spread
    facts = _run_facts(result)
    if ts.size == 0:
        return _without_trajectory(result, facts)
    initial = float(spread[0])
    if band is not None and not (0 < float(band) < float("inf")):
        raise MascotError(f"band must be a positive finite number, got {band!r}")
    band = rel_band * initial if band is None else float(band)
    ds = result.to_xarray() if dataset is None else dataset
    finite = all(bool(np.all(np.isfinite(w))) for w in result.states) and all(
        bool(np.all(np.isfinite(ds[v].values))) for v in ("z", "alpha", "u")
    )
    # Peaks over every accepted step, and over the output grid (the interpolant between steps
    # may overshoot the step values slightly).
    peak_u = np.maximum(result.peak_u, np.nanmax(np.abs(ds["u"].values), axis=0))
    peak_x = np.maximum(result.peak_x, np.nanmax(np.abs(ds["x"].values), axis=0))
    gamma_root = facts["gamma_root"]
    return Metrics(
        **facts,
        initial_spread=initial,
        final_spread=float(spread[-1]),
        spread_reduction=initial / float(spread[-1]) if spread[-1] > 0 else None,
        settling_band=band,
        settling_time=settling_time(ts, spread, band),
        peak_abs_u=peak_u.tolist(),
        peak_abs_u_max=float(np.max(peak_u)),
        peak_abs_x=peak_x.tolist(),
        peak_abs_x_max_per_step=np.max(peak_x, axis=0).tolist(),
        final_abs_z=np.abs(ds["z"].values[-1]).tolist(),
        final_distance_to_gamma_root=(
            None if gamma_root is None else np.abs(result.y[-1] - gamma_root).tolist()
        ),
        all_finite=finite,
        **practice_metrics(result, ds),
    )


def _run_facts(result: SimulationResult) -> dict[str, Any]:
    """The fields every run reports, with or without a trajectory (and where it diverged)."""
    roots = result.network.topology.roots
    root = roots[0] if len(roots) == 1 else None
    return {
        "complete": result.complete,
        "message": result.message,
        "t_final": result.t_final,
        "case": result.network.topology.case,
        "gamma_i": result.gammas.tolist(),
        "root": root,
        "gamma_root": None if root is None else float(result.gammas[root - 1]),
        "solver": dict(result.stats),
        "diverged": dict(result.diverged) if result.diverged else None,
    }


def _without_trajectory(result: SimulationResult, facts: dict[str, Any]) -> Metrics:
    """The metrics of a run that failed before its first output time (for example a vector
    field that is not finite at `t0`): what the solver knows, every trajectory field `None`."""
    return Metrics(
        **facts,
        initial_spread=None,
        final_spread=None,
        spread_reduction=None,
        settling_band=None,
        settling_time=None,
        peak_abs_u=np.asarray(result.peak_u).tolist(),
        peak_abs_u_max=float(np.max(result.peak_u)),
        peak_abs_x=np.asarray(result.peak_x).tolist(),
        peak_abs_x_max_per_step=np.max(result.peak_x, axis=0).tolist(),
        final_abs_z=None,
        final_distance_to_gamma_root=None,
        all_finite=False,
        **practice_metrics(result, {}),
    )


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim of Theorem 1 checked against a run's metrics.

    `name` is `"consensus"`, `"boundedness"` or `"gamma"` (case C2 only); `statement` says
    the claim in words, `measured` the figures it was judged on, and `holds` whether the
    run shows it.
    """

    name: str
    statement: str
    measured: str
    holds: bool


def _g(x: float | None) -> str:
    return "-" if x is None else f"{x:.3g}"


def claims(summary: dict[str, Any]) -> list[Claim]:
    """The claims of Theorem 1 judged on one run's metrics (the content of `metrics.json`):
    consensus of the outputs (objective (ii): the spread ends inside the settling band and
    stays there), boundedness of every closed-loop signal (objective (i)) and, in case C2,
    convergence of every output to the root's `gamma`.

    **Arguments:**

    - `summary`: the metrics of one run, as [`mascot.Metrics.to_dict`][] gives them.

    **Returns:** a list of `Claim`, in that order.
    """
    band = summary.get("settling_band")
    final, initial = summary.get("final_spread"), summary.get("initial_spread")
    settled = summary.get("settling_time")
    if final is None:
        consensus = "no output time was reached"
    else:
        where = "never" if settled is None else f"at t = {settled:.3g} s"
        consensus = (
            f"final spread {_g(final)} (initial {_g(initial)}); enters the settling band "
            f"{_g(band)} and stays: {where}"
        )
    out = [
        Claim(
            "consensus",
            "the outputs reach consensus: max_ij |y_i - y_j| -> 0 (objective (ii))",
            consensus,
            final is not None and settled is not None,
        )
    ]
    finite = bool(summary.get("all_finite"))
    complete = bool(summary.get("complete"))
    peaks_x = summary.get("peak_abs_x_max_per_step") or []
    out.append(
        Claim(
            "boundedness",
            "every closed-loop signal stays bounded (objective (i))",
            f"run complete: {'yes' if complete else 'no'}; all signals finite: "
            f"{'yes' if finite else 'no'}; peak |u| = {_g(summary.get('peak_abs_u_max'))}; "
            "peak |x_l| per step = " + ", ".join(_g(v) for v in peaks_x),
            finite and complete,
        )
    )
    if summary.get("case") == "C2" and summary.get("gamma_root") is not None:
        gamma = summary["gamma_root"]
        dist = summary.get("final_distance_to_gamma_root")
        worst = None if not dist or any(d is None for d in dist) else max(dist)
        out.append(
            Claim(
                "gamma",
                f"every output converges to the root's gamma = {gamma:.6g} (case C2)",
                f"max_i |y_i(t_end) - gamma| = {_g(worst)} (settling band {_g(band)})",
                worst is not None and band is not None and worst < band,
            )
        )
    return out
