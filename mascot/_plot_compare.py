"""Figures of a [`mascot.Comparison`][]: the runs' outputs, spreads and inputs side by side.

Every function takes a `Comparison` and returns a new `matplotlib.figure.Figure` on the Agg
canvas, as the figures of `mascot._plot` do. Runs are labelled by their labels (the scenario's
name); within a run, agent `i` keeps the same colour in every panel, the root's line (case C2)
is thicker.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ._plot import (
    _LEGEND_MAX_AGENTS,
    _TIME_LABEL,
    _figure,
    _input_label,
    _line_width,
    _mark_divergence,
    _root,
    _state_label,
    steady_window,
)

if TYPE_CHECKING:  # matplotlib and xarray load when a figure is drawn
    import xarray as xr
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ._compare import Comparison

__all__ = [
    "comparison_figures",
    "plot_compare_inputs",
    "plot_compare_outputs",
    "plot_compare_spread",
]

_PANEL_HEIGHT = 2.3
_PRACTICAL_FRACTION = 0.1  # practical_bound: the largest spread over the last 10 % of the run


_RUN_STYLES = ("-", "--", "-.", (0, (5, 1, 1, 1, 1, 1)))  # with the colour, one per run


def _colour(k: int) -> str:
    return f"C{k % 10}"


def _panel_title(ds: xr.Dataset, label: str) -> str:
    incomplete = int(ds.attrs.get("complete", 1)) == 0
    return f"{label} (incomplete run)" if incomplete else label


def _outputs(ds: xr.Dataset) -> xr.DataArray:
    return ds["y"] if "y" in ds else ds["x"].sel(step=1)


def _output_label(ds: xr.Dataset) -> str:
    """The axis label of the outputs: the physical name where known, else `$y_i$`."""
    if "x" not in ds:
        return "$y_i$"
    name, label = _state_label(ds, 1)
    return label.replace(name, "$y_i$") if name.startswith("$") else label


def _agent_lines(ax: Axes, ds: xr.Dataset, values: xr.DataArray, **style) -> None:
    """One line per agent, agent `k` in colour `C{k}`; the root's (case C2) thicker."""
    t = ds["time"].values
    data = values.transpose("time", "agent").values
    agents = values["agent"].values
    root = _root(ds)
    width = style.pop("linewidth", _line_width(len(agents)))
    with_labels = style.pop("labels", True)
    for column, agent in enumerate(agents):
        is_root = agent == root
        label = None
        if with_labels:
            label = f"agent {agent} (root)" if is_root else f"agent {agent}"
        ax.plot(
            t,
            data[:, column],
            color=_colour(column),
            linewidth=width * (2.0 if is_root else 1.0),
            label=label,
            **style,
        )


def _empty(ax: Axes, ds: xr.Dataset) -> bool:
    if ds.sizes.get("time", 0) == 0:
        ax.text(
            0.5, 0.5, "no output time reached", ha="center", va="center", transform=ax.transAxes
        )
        return True
    return False


def _legend(fig: Figure, comparison: Comparison, extra: list | None = None) -> None:
    """The agents' colours (from the run with the most agents, up to 10) and `extra`
    handles, outside on the right."""
    from matplotlib.lines import Line2D

    n = max(ds.sizes.get("agent", 0) for ds in comparison.datasets)
    handles = []
    if n <= _LEGEND_MAX_AGENTS:
        handles = [Line2D([], [], color=_colour(k), label=f"agent {k + 1}") for k in range(n)]
    handles += extra or []
    if handles:
        fig.legend(handles=handles, loc="outside right upper", fontsize="small", frameon=False)


def plot_compare_outputs(comparison: Comparison) -> Figure:
    """The outputs `y_i` of every run, one panel per run on a common time axis, with the
    root's `gamma` (case C2) as a dash-dotted line.

    **Arguments:**

    - `comparison`: a [`mascot.Comparison`][].

    **Returns:** a new `Figure`.
    """
    from matplotlib.lines import Line2D

    runs = len(comparison.labels)
    fig, axes = _figure(runs, 1, height=1.0 + _PANEL_HEIGHT * runs)
    has_gamma = False
    for ax, ds, label in zip(axes[:, 0], comparison.datasets, comparison.labels, strict=True):
        ax.set_title(_panel_title(ds, label), fontsize="medium", loc="left")
        ax.grid(True, alpha=0.3)
        ax.set_ylabel(_output_label(ds))
        if _empty(ax, ds):
            continue
        _agent_lines(ax, ds, _outputs(ds))
        if "gamma_root" in ds:
            has_gamma = True
            gamma = float(ds["gamma_root"].values)
            ax.axhline(gamma, color="black", linestyle="-.", linewidth=1.0)
            ax.annotate(
                f"γ = {gamma:.4g}",
                (1.0, gamma),
                xycoords=("axes fraction", "data"),
                xytext=(-4, 3),
                textcoords="offset points",
                ha="right",
                va="bottom",
                fontsize="small",
            )
        _mark_divergence(ax, ds)
    axes[-1, 0].set_xlabel(_TIME_LABEL)
    fig.suptitle("outputs $y_i$ of every run")
    extra = []
    if has_gamma:
        extra.append(Line2D([], [], color="black", linestyle="-.", label="root's γ"))
    _legend(fig, comparison, extra)
    return fig


def plot_compare_spread(comparison: Comparison) -> Figure:
    """The output spread `max_ij |y_i - y_j|` of every run in one panel on a log axis, one
    colour per run; dotted, each run's settling band; a thick segment over the last 10 % of
    the horizon, its `practical_bound`.

    **Arguments:**

    - `comparison`: a [`mascot.Comparison`][].

    **Returns:** a new `Figure`.
    """
    from matplotlib.lines import Line2D

    fig, axes = _figure(width=7.5, height=4.0)
    ax = axes[0, 0]
    bands = bounds = False
    for k, (ds, label, row) in enumerate(
        zip(comparison.datasets, comparison.labels, comparison.rows, strict=True)
    ):
        colour = _colour(k)
        if "spread" not in ds or ds.sizes.get("time", 0) == 0:
            ax.plot([], [], color=colour, label=f"{label} (no spread)")
            continue
        t = ds["time"].values
        spread = ds["spread"].values.astype(float)
        # a log axis cannot show exact zeros: they are left out rather than clipped
        ax.plot(
            t,
            np.where(spread > 0, spread, np.nan),
            color=colour,
            linewidth=1.5,
            linestyle=_RUN_STYLES[k % len(_RUN_STYLES)],
            label=_panel_title(ds, label),
        )
        band = ds.attrs.get("settling_band")
        if band is not None and np.isfinite(band) and band > 0:
            bands = True
            ax.axhline(float(band), color=colour, linestyle=":", linewidth=1.0)
        bound = row.get("practical_bound")
        if isinstance(bound, int | float) and bound > 0 and t.size > 1:
            bounds = True
            start = t[-1] - _PRACTICAL_FRACTION * (t[-1] - t[0])
            ax.plot(
                [start, t[-1]],
                [bound, bound],
                color=colour,
                linewidth=4.0,
                alpha=0.45,
                solid_capstyle="butt",
            )
        _mark_divergence(ax, ds)
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_xlabel(_TIME_LABEL)
    ax.set_ylabel(r"$\max_{i,j} |y_i - y_j|$")
    ax.set_title("consensus spread of the outputs")
    handles, _ = ax.get_legend_handles_labels()
    if bands:
        handles.append(Line2D([], [], color="0.3", linestyle=":", label="settling band"))
    if bounds:
        handles.append(
            Line2D(
                [], [], color="0.3", linewidth=4.0, alpha=0.45, label="practical bound (last 10 %)"
            )
        )
    fig.legend(handles=handles, loc="outside right upper", fontsize="small", frameon=False)
    return fig


def _limit(ds: xr.Dataset) -> float | None:
    value = ds.attrs.get("actuator_limit")
    try:
        limit = float(value)
    except (TypeError, ValueError):
        return None
    return limit if np.isfinite(limit) and limit > 0 else None


def _shown_limit(ds: xr.Dataset, steady: bool) -> float | None:
    """The actuator's limit where a panel draws it: always on the whole horizon; on the last
    third only where the applied input comes within half of it."""
    limit = _limit(ds)
    if limit is None or not steady:
        return limit
    applied = np.abs(ds["u"].values[np.isfinite(ds["u"].values)])
    return limit if applied.size and applied.max() >= 0.5 * limit else None


def _input_panel(ax: Axes, ds: xr.Dataset, steady: bool = False) -> None:
    """`u_i` solid and, where the dataset has it, the commanded `u_c` dashed, each agent in
    its colour; the actuator's limit dotted."""
    if "u_c" in ds:
        _agent_lines(ax, ds, ds["u_c"], linestyle="--", linewidth=0.9, alpha=0.8, labels=False)
    _agent_lines(ax, ds, ds["u"])
    limit = _shown_limit(ds, steady)
    if limit is not None:
        for sign in (1, -1):
            ax.axhline(sign * limit, color="0.3", linestyle=":", linewidth=1.0)
    _mark_divergence(ax, ds)
    ax.grid(True, alpha=0.3)


_NOTE_BOX = {"boxstyle": "round", "facecolor": "white", "edgecolor": "0.7", "alpha": 0.85}


def _peak_note(ds: xr.Dataset) -> str | None:
    """The peak `|u_i|` over every solver step (which the output grid may miss)."""
    if "peak_abs_u" not in ds or not np.isfinite(ds["peak_abs_u"].values).any():
        return None
    peaks = ds["peak_abs_u"]
    k = int(np.nanargmax(peaks.values))
    agent = int(peaks["agent"].values[k])
    return f"peak |u| over every solver step: {float(peaks.values[k]):.3g} (agent {agent})"


def _scale_to_applied(ax: Axes, ds: xr.Dataset, steady: bool = False) -> str | None:
    """Limit the y axis to the applied input (and the actuator's limit), so that a commanded
    input far beyond it leaves the scale instead of flattening `u`.

    **Returns:** a note saying how far the command goes where it leaves the scale, else
    `None`."""
    if "u_c" not in ds:
        return None
    applied = ds["u"].values[np.isfinite(ds["u"].values)]
    command = ds["u_c"].values[np.isfinite(ds["u_c"].values)]
    if applied.size == 0 or command.size == 0:
        return None
    limit = _shown_limit(ds, steady) or 0.0
    low, high = min(float(applied.min()), -limit), max(float(applied.max()), limit)
    if high <= low:
        return None
    pad = 0.12 * (high - low)
    low, high = low - pad, high + pad
    if command.min() >= low and command.max() <= high:
        return None
    ax.set_ylim(low, high)
    return f"commanded beyond this scale: peak |u_c| {float(np.abs(command).max()):.3g}"


def _note(ax: Axes, lines: list[str | None]) -> None:
    text = "\n".join(line for line in lines if line)
    if text:
        ax.text(
            0.01,
            0.03,
            text,
            transform=ax.transAxes,
            ha="left",
            va="bottom",
            fontsize="x-small",
            color="0.2",
            bbox=_NOTE_BOX,
            zorder=5,
        )


def plot_compare_inputs(comparison: Comparison) -> Figure:
    """The applied inputs `u_i` of every run, one row per run: the whole horizon on the left
    (with the peak `|u_i|` over every solver step written), the last third on its own scale
    on the right. Where a run has the commanded input `u_c` (a run with sampled control, a
    channel or an actuator) it is drawn dashed in the agent's colour, and the actuator's
    limit, where the dataset records it (`actuator_limit`), dotted.

    **Arguments:**

    - `comparison`: a [`mascot.Comparison`][].

    **Returns:** a new `Figure`.
    """
    from matplotlib.lines import Line2D

    runs = len(comparison.labels)
    fig, axes = _figure(runs, 2, width=10.0, height=1.0 + _PANEL_HEIGHT * runs, sharex=False)
    commanded = limited = False
    for row, (ds, label) in enumerate(zip(comparison.datasets, comparison.labels, strict=True)):
        left, right = axes[row]
        left.set_title(_panel_title(ds, label), fontsize="medium", loc="left")
        right.set_title("the last third of the horizon", fontsize="small", loc="left")
        left.set_ylabel(_input_label(ds)[1] if "u" in ds else "$u_i$")
        if "u" not in ds:
            left.text(
                0.5,
                0.5,
                "no input u in the dataset",
                ha="center",
                va="center",
                transform=left.transAxes,
            )
            continue
        if _empty(left, ds):
            continue
        commanded |= "u_c" in ds
        limited |= _limit(ds) is not None
        _input_panel(left, ds)
        _note(left, [_peak_note(ds), _scale_to_applied(left, ds)])
        t = ds["time"].values
        window = steady_window(t)
        late = ds.isel(time=np.flatnonzero(window))
        _input_panel(right, late, steady=True)
        _note(right, [_scale_to_applied(right, late, steady=True)])
        if window.any() and t[window][0] < t[-1]:
            right.set_xlim(float(t[window][0]), float(t[-1]))
    spans = [
        (float(ds["time"][0]), float(ds["time"][-1]))
        for ds in comparison.datasets
        if ds.sizes.get("time", 0) > 1
    ]
    if spans:  # one time axis for every run's whole horizon
        for ax in axes[:, 0]:
            ax.set_xlim(min(a for a, _ in spans), max(b for _, b in spans))
    for ax in axes[-1]:
        ax.set_xlabel(_TIME_LABEL)
    what = ": applied $u_i$ solid, commanded $u_{c,i}$ dashed" if commanded else ""
    fig.suptitle(f"inputs of every run{what}")
    extra = []
    if commanded:
        extra.append(Line2D([], [], color="0.3", label="applied $u_i$"))
        extra.append(Line2D([], [], color="0.3", linestyle="--", label="commanded $u_{c,i}$"))
    if limited:
        extra.append(Line2D([], [], color="0.3", linestyle=":", label="actuator limit"))
    _legend(fig, comparison, extra)
    return fig


def comparison_figures(comparison: Comparison) -> dict[str, Figure]:
    """Every figure of a comparison, keyed by the file stem it is saved under.

    **Arguments:**

    - `comparison`: a [`mascot.Comparison`][].

    **Returns:** `{"outputs": ..., "spread": ..., "inputs": ...}`.
    """
    return {
        "outputs": plot_compare_outputs(comparison),
        "spread": plot_compare_spread(comparison),
        "inputs": plot_compare_inputs(comparison),
    }
