"""Figures of a simulation result. Every function takes results and returns a new
`matplotlib.figure.Figure` drawn on the non-interactive Agg canvas; pyplot is never used, so
nothing is shown, nothing global is touched and a figure is freed once unreferenced.
"""

from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # matplotlib, xarray and networkx load when a figure is drawn
    import xarray as xr
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

from ._errors import MascotError

__all__ = [
    "plot_controls",
    "plot_ensemble_spread",
    "plot_nussbaum",
    "plot_spread",
    "plot_states",
    "plot_states_grid",
]

_LEGEND_MAX_AGENTS = 10  # above this, per-agent legends are dropped and lines thinned
_SYMLOG_DECADES = 3.0
_TIME_LABEL = "$t$ (s)"


def _figure(nrows: int = 1, ncols: int = 1, *, width: float = 7.0, height: float = 3.6):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True)
    return fig, axes


def _require(ds: xr.Dataset, *names: str) -> None:
    import xarray as xr

    if not isinstance(ds, xr.Dataset):
        raise MascotError(f"ds must be an xarray.Dataset, got {type(ds).__name__}.")
    missing = [name for name in names if name not in ds.variables]
    if missing:
        raise MascotError(
            f"ds lacks the variable(s) {missing}; a simulation result has x, xi, z, alpha, k, "
            "nussbaum, zeta, theta_hat, u and spread."
        )


def _title(ds: xr.Dataset, what: str) -> str:
    name = ds.attrs.get("name")
    title = f"{name}: {what}" if name else what
    if int(ds.attrs.get("complete", 1)) == 0:
        title += " (incomplete run)"
    return title


def _line_width(n: int) -> float:
    return 1.4 if n <= _LEGEND_MAX_AGENTS else 0.6


def _mark_divergence(ax: Axes, ds: xr.Dataset) -> None:
    t = ds.attrs.get("diverged_at_time")
    if t is not None and np.isfinite(t):
        ax.axvline(float(t), color="0.3", linestyle=":", linewidth=1.0, label="diverged")


def _agent_lines(ax: Axes, ds: xr.Dataset, values: xr.DataArray) -> None:
    """One line per agent of `values` (dims time, agent) against time."""
    t = ds["time"].values
    data = values.transpose("time", "agent").values
    agents = values["agent"].values
    for column, agent in enumerate(agents):
        ax.plot(t, data[:, column], linewidth=_line_width(len(agents)), label=f"agent {agent}")
    _mark_divergence(ax, ds)
    ax.grid(True, alpha=0.3)


def _agent_legend(fig: Figure, ax: Axes, n: int) -> None:
    if n <= _LEGEND_MAX_AGENTS:
        handles, labels = ax.get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside right upper", fontsize="small", frameon=False)


def _check_step(ds: xr.Dataset, step: int) -> None:
    steps = [int(s) for s in ds["step"].values]
    if isinstance(step, bool) or not isinstance(step, int | np.integer) or step not in steps:
        raise MascotError(f"step must be one of the dataset's steps {steps}, got {step!r}.")


def plot_states(ds: xr.Dataset, step: int = 1) -> Figure:
    """`x_{i,step}` of every agent against time, one line per agent.

    **Arguments:**

    - `ds`: a simulation Dataset ([`mascot.SimulationResult`][]`.to_xarray()`).
    - `step`: the step `l` of the state `x_{i,l}` to draw, in `1..m`.

    **Returns:** a new `Figure`.
    """
    _require(ds, "x")
    _check_step(ds, step)
    fig, axes = _figure()
    ax = axes[0, 0]
    _agent_lines(ax, ds, ds["x"].sel(step=step))
    ax.set_xlabel(_TIME_LABEL)
    ax.set_ylabel(f"$x_{{i,{step}}}$")
    ax.set_title(_title(ds, f"state $x_{{i,{step}}}$ of every agent"))
    _agent_legend(fig, ax, ds.sizes["agent"])
    return fig


def plot_states_grid(ds: xr.Dataset) -> Figure:
    """One panel per step `l`, showing `x_{i,l}` of every agent (the paper's state figures).

    **Arguments:**

    - `ds`: a simulation Dataset.

    **Returns:** a new `Figure`.
    """
    _require(ds, "x")
    steps = [int(s) for s in ds["step"].values]
    fig, axes = _figure(len(steps), 1, height=1.2 + 2.4 * len(steps))
    for ax, step in zip(axes[:, 0], steps, strict=True):
        _agent_lines(ax, ds, ds["x"].sel(step=step))
        ax.set_ylabel(f"$x_{{i,{step}}}$")
    axes[-1, 0].set_xlabel(_TIME_LABEL)
    fig.suptitle(_title(ds, "states of every agent"))
    _agent_legend(fig, axes[0, 0], ds.sizes["agent"])
    return fig


def plot_spread(ds: xr.Dataset) -> Figure:
    """The output spread `max_ij |y_i - y_j|` against time, on a log axis, with the settling
    band `ds.attrs["settling_band"]` when present.

    **Arguments:**

    - `ds`: a simulation Dataset.

    **Returns:** a new `Figure`.
    """
    _require(ds, "spread")
    fig, axes = _figure()
    ax = axes[0, 0]
    spread = ds["spread"].values.astype(float)
    # A log axis cannot show exact zeros; they are left out rather than clipped.
    ax.plot(ds["time"].values, np.where(spread > 0, spread, np.nan), label="spread")
    ax.set_yscale("log")
    band = ds.attrs.get("settling_band")
    if band is not None and np.isfinite(band) and band > 0:
        ax.axhline(
            float(band),
            color="tab:red",
            linestyle="--",
            linewidth=1.0,
            label=f"settling band {float(band):.3g}",
        )
    _mark_divergence(ax, ds)
    ax.grid(True, which="both", alpha=0.3)
    ax.set_xlabel(_TIME_LABEL)
    ax.set_ylabel(r"$\max_{i,j} |y_i - y_j|$")
    ax.set_title(_title(ds, "consensus spread of the outputs"))
    if len(ax.get_lines()) > 1:
        ax.legend(fontsize="small")
    return fig


def _symlog_scale(values: np.ndarray) -> dict[str, float] | None:
    """`linthresh` and `linscale` of a symlog axis when the nonzero finite |values| span more
    than ~3 decades (peak over the 10th percentile), else None."""
    magnitude = np.abs(values[np.isfinite(values)])
    magnitude = magnitude[magnitude > 0]
    if magnitude.size == 0:
        return None
    top, low = float(magnitude.max()), float(np.percentile(magnitude, 10))
    if math.log10(top / low) <= _SYMLOG_DECADES:
        return None
    # A power of ten keeps the tick labels round; the linear band gets room in proportion to
    # the decades shown, so that the ticks at 0 and +-linthresh do not collide.
    threshold = 10.0 ** math.floor(math.log10(max(low, top * 1e-9)))
    return {"linthresh": threshold, "linscale": max(1.0, math.log10(top / threshold) / 5)}


def plot_controls(ds: xr.Dataset) -> Figure:
    """The control `u_i` of every agent against time; a symlog axis when the values span more
    than three decades.

    **Arguments:**

    - `ds`: a simulation Dataset.

    **Returns:** a new `Figure`.
    """
    _require(ds, "u")
    fig, axes = _figure()
    ax = axes[0, 0]
    _agent_lines(ax, ds, ds["u"])
    symlog = _symlog_scale(ds["u"].values)
    if symlog is not None:
        ax.set_yscale("symlog", **symlog)
    ax.set_xlabel(_TIME_LABEL)
    ax.set_ylabel("$u_i$")
    ax.set_title(_title(ds, "control input of every agent"))
    _agent_legend(fig, ax, ds.sizes["agent"])
    return fig


def plot_nussbaum(ds: xr.Dataset) -> Figure:
    """The Nussbaum gain `k_{i,l}` and `N(k_{i,l})` for every step that has one: one row per
    step, `k` on the left and `N(k)` on the right.

    **Arguments:**

    - `ds`: a simulation Dataset.

    **Returns:** a new `Figure`.
    """
    _require(ds, "k", "nussbaum")
    steps = [int(s) for s in ds["step"].values if np.isfinite(ds["k"].sel(step=s).values).any()]
    if not steps:
        fig, axes = _figure()
        axes[0, 0].set_axis_off()
        axes[0, 0].text(0.5, 0.5, "no step has a Nussbaum gain", ha="center", va="center")
        fig.suptitle(_title(ds, "Nussbaum gains"))
        return fig
    fig, axes = _figure(len(steps), 2, width=9.0, height=1.2 + 2.4 * len(steps))
    for row, step in enumerate(steps):
        _agent_lines(axes[row, 0], ds, ds["k"].sel(step=step))
        _agent_lines(axes[row, 1], ds, ds["nussbaum"].sel(step=step))
        axes[row, 0].set_ylabel(f"$k_{{i,{step}}}$")
        axes[row, 1].set_ylabel(f"$N(k_{{i,{step}}})$")
    for ax in axes[-1]:
        ax.set_xlabel(_TIME_LABEL)
    fig.suptitle(_title(ds, "Nussbaum gains $k$ and $N(k) = k^2 \\cos k$"))
    _agent_legend(fig, axes[0, 0], ds.sizes["agent"])
    return fig


def plot_ensemble_spread(ds: xr.Dataset) -> Figure:
    """The spread of every member of an ensemble on a log axis, with the median and the 5-95 %
    band over the members.

    **Arguments:**

    - `ds`: an ensemble Dataset ([`mascot.EnsembleResult`][]`.to_xarray()`, with a `member`
        dimension).

    **Returns:** a new `Figure`.
    """
    _require(ds, "spread")
    if "member" not in ds["spread"].dims:
        raise MascotError("plot_ensemble_spread needs an ensemble Dataset (a 'member' dimension)")
    fig, axes = _figure()
    ax = axes[0, 0]
    t = ds["time"].values
    spread = ds["spread"].values.astype(float)
    spread = np.where(spread > 0, spread, np.nan)
    for row in spread[:200]:  # enough lines to show the family, not a solid block
        ax.plot(t, row, color="0.6", linewidth=0.4, alpha=0.5)
    with warnings.catch_warnings():  # times that no member reached are all-NaN columns
        warnings.simplefilter("ignore", RuntimeWarning)
        lo, med, hi = np.nanquantile(spread, [0.05, 0.5, 0.95], axis=0)
    ax.fill_between(t, lo, hi, color="tab:blue", alpha=0.25, label="5-95 % of members")
    ax.plot(t, med, color="tab:blue", linewidth=1.6, label="median")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_xlabel(_TIME_LABEL)
    ax.set_ylabel(r"$\max_{i,j} |y_i - y_j|$")
    ax.set_title(f"consensus spread of {ds.sizes['member']} members")
    ax.legend(fontsize="small")
    return fig
