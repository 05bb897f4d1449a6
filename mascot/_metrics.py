"""Consensus metrics of a simulation (the paper's objectives (i) and (ii), Theorem 1)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._errors import MascotError
from ._result import SimulationResult


def settling_time(ts: np.ndarray, spread: np.ndarray, band: float) -> float | None:
    """The first time after which ``spread`` stays below ``band`` up to the end of the grid;
    ``None`` when it never settles (or ends above the band)."""
    above = np.flatnonzero(~(spread < band))
    if above.size == 0:
        return float(ts[0])
    last = int(above[-1])
    if last == ts.size - 1:
        return None
    return float(ts[last + 1])


def metrics(
    result: SimulationResult,
    *,
    band: float | None = None,
    rel_band: float = 0.01,
    dataset=None,
) -> dict[str, Any]:
    """Summary numbers of a run.

    - ``spread``: ``max_ij |y_i - y_j|`` initially and finally; ``settling_time``: the time after
      which the spread stays below ``band`` (default ``rel_band`` = 1% of the initial spread);
    - ``peak_abs_u`` (per agent), ``peak_abs_x`` (per agent and step): over every accepted step
      and every output time;
    - ``final_abs_z`` (per agent and step) and ``all_finite`` over every saved signal;
    - in case C2, ``final_distance_to_root_gamma``: ``|y_i(t1) - gamma_root|`` per agent.

    ``dataset`` (``result.to_xarray()``) may be passed to avoid computing it twice.
    """
    if not (0 < rel_band < 1):
        raise MascotError(f"rel_band must lie in (0, 1), got {rel_band!r}")
    ts, spread = result.ts, result.spread
    if ts.size == 0:
        return _without_trajectory(result)
    initial = float(spread[0])
    band = rel_band * initial if band is None else float(band)
    ds = result.to_xarray() if dataset is None else dataset
    finite = all(bool(np.all(np.isfinite(w))) for w in result.states) and all(
        bool(np.all(np.isfinite(ds[v].values))) for v in ("z", "alpha", "u")
    )
    # Peaks over every accepted step, and over the output grid (the interpolant between steps
    # may overshoot the step values slightly).
    peak_u = np.maximum(result.peak_u, np.nanmax(np.abs(ds["u"].values), axis=0))
    peak_x = np.maximum(result.peak_x, np.nanmax(np.abs(ds["x"].values), axis=0))
    out: dict[str, Any] = {
        **_run_facts(result),
        "spread_initial": initial,
        "spread_final": float(spread[-1]),
        "spread_reduction": initial / float(spread[-1]) if spread[-1] > 0 else None,
        "settling_band": band,
        "settling_time": settling_time(ts, spread, band),
        "peak_abs_u": peak_u.tolist(),
        "peak_abs_u_max": float(np.max(peak_u)),
        "peak_abs_x": peak_x.tolist(),
        "peak_abs_x_max_per_step": np.max(peak_x, axis=0).tolist(),
        "final_abs_z": np.abs(ds["z"].values[-1]).tolist(),
        "all_finite": finite,
    }
    roots = result.network.topology.roots
    if len(roots) == 1:
        root = roots[0]
        gamma = float(result.gammas[root - 1])
        out["root"] = root
        out["root_gamma"] = gamma
        out["final_distance_to_root_gamma"] = np.abs(result.y[-1] - gamma).tolist()
    return out


def _run_facts(result: SimulationResult) -> dict[str, Any]:
    """What every run reports, with or without a trajectory (and where it diverged)."""
    return {
        "complete": result.complete,
        "message": result.message,
        "t_final": result.t_final,
        "case": result.network.topology.case,
        "gamma": result.gammas.tolist(),
        "solver": dict(result.stats),
        **({"diverged": dict(result.diverged)} if result.diverged else {}),
    }


def _without_trajectory(result: SimulationResult) -> dict[str, Any]:
    """The metrics of a run that failed before its first output time (for example a vector
    field that is not finite at ``t0``): what the solver knows, every trajectory value ``None``."""
    return {
        **_run_facts(result),
        "spread_initial": None,
        "spread_final": None,
        "spread_reduction": None,
        "settling_band": None,
        "settling_time": None,
        "peak_abs_u": np.asarray(result.peak_u).tolist(),
        "peak_abs_u_max": float(np.max(result.peak_u)),
        "peak_abs_x": np.asarray(result.peak_x).tolist(),
        "peak_abs_x_max_per_step": np.max(result.peak_x, axis=0).tolist(),
        "final_abs_z": None,
        "all_finite": False,
    }
