"""Figures of a simulation result. Every function takes results and returns a new
`matplotlib.figure.Figure` drawn on the non-interactive Agg canvas; pyplot is never used, so
nothing is shown, nothing global is touched and a figure is freed once unreferenced.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # matplotlib, xarray and networkx load when a figure is drawn
    import xarray as xr
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

from ._cf import paper_title, physics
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
_STEADY_FRACTION = 1 / 3
_TIME_LABEL = "$t$ (s)"


def _figure(
    nrows: int = 1,
    ncols: int = 1,
    *,
    width: float = 7.0,
    height: float = 3.6,
    sharex: bool = True,
    height_ratios: list[float] | None = None,
):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(
        nrows,
        ncols,
        squeeze=False,
        sharex=sharex,
        gridspec_kw=None if height_ratios is None else {"height_ratios": height_ratios},
    )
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


def _base_title(ds: xr.Dataset) -> str | None:
    """The run's name for titles: the paper's ("Example 1, S2") or the scenario's."""
    name = ds.attrs.get("name")
    return paper_title(name) or name or None


def _title(ds: xr.Dataset, what: str) -> str:
    base = _base_title(ds)
    title = f"{base}: {what}" if base else what
    if int(ds.attrs.get("complete", 1)) == 0:
        title += " (incomplete run)"
    return title


def _physics(ds: xr.Dataset) -> dict | None:
    """State labels and units: those the dataset's `x` and `u` carry, else those known from
    its `name` and `scenario` attributes."""
    x = ds["x"].attrs if "x" in ds else {}
    if "step_units" in x or "step_labels" in x:
        n_steps = ds.sizes.get("step", 0)
        units = list(np.atleast_1d(x.get("step_units", [x.get("units")] * n_steps)))
        labels = list(np.atleast_1d(x.get("step_labels", [None] * n_steps)))
        u = ds["u"].attrs if "u" in ds else {}
        return {
            "step_labels": labels,
            "step_units": units,
            "input_label": u.get("label"),
            "input_units": u.get("units"),
        }
    phys = physics(ds.attrs.get("name"), ds.attrs.get("scenario"))
    if phys is not None and ds.sizes.get("step") != len(phys["step_units"]):
        return None
    return phys


# plain-text symbols of the dataset's labels, as mathtext in the figures
_MATHTEXT = (("ϑ'_i", r"$\dot\vartheta_i$"), ("ϑ_i", r"$\vartheta_i$"), ("ψ_i", r"$\psi_i$"))


def _display(label: str) -> str:
    for plain, tex in _MATHTEXT:
        label = label.replace(plain, tex)
    return label


def _with_units(label: str, units: str | None) -> str:
    return f"{label} ({units})" if units else label


def _state_label(ds: xr.Dataset, step: int) -> tuple[str, str]:
    """`(name, axis label)` of the state `x_{i,step}`: the physical name and units where known,
    else `$x_{i,l}$` (with the units of `x` where it has one)."""
    phys = _physics(ds)
    if phys is not None and phys["step_labels"][step - 1]:
        name = _display(phys["step_labels"][step - 1])
        return name, _with_units(name, phys["step_units"][step - 1])
    name = f"$x_{{i,{step}}}$"
    return name, _with_units(name, ds["x"].attrs.get("units"))


def _input_label(ds: xr.Dataset) -> tuple[str, str]:
    phys = _physics(ds)
    name = _display((phys or {}).get("input_label") or "$u_i$")
    units = ds["u"].attrs.get("units") or (phys or {}).get("input_units")
    return name, _with_units(name, units)


def _line_width(n: int) -> float:
    return 1.4 if n <= _LEGEND_MAX_AGENTS else 0.6


def _mark_divergence(ax: Axes, ds: xr.Dataset) -> None:
    t = ds.attrs.get("diverged_at_time")
    if t is not None and np.isfinite(t):
        ax.axvline(float(t), color="0.3", linestyle=":", linewidth=1.0, label="diverged")


def _root(ds: xr.Dataset) -> int | None:
    root = ds.attrs.get("root")
    return None if root is None else int(root)


def _agent_lines(ax: Axes, ds: xr.Dataset, values: xr.DataArray) -> None:
    """One line per agent of `values` (dims time, agent) against time; the root's line (case
    C2) thicker and labelled."""
    t = ds["time"].values
    data = values.transpose("time", "agent").values
    agents = values["agent"].values
    root = _root(ds)
    width = _line_width(len(agents))
    for column, agent in enumerate(agents):
        if agent == root:
            ax.plot(
                t,
                data[:, column],
                linewidth=2.4 * width,
                label=f"agent {agent} (root)",
                gid="root",
                zorder=3,
            )
        else:
            ax.plot(t, data[:, column], linewidth=width, label=f"agent {agent}")
    _mark_divergence(ax, ds)
    ax.grid(True, alpha=0.3)


def _agent_legend(fig: Figure, ax: Axes, n: int) -> None:
    handles, labels = ax.get_legend_handles_labels()
    if n > _LEGEND_MAX_AGENTS:  # no per-agent entries, only the root, gamma and peaks
        keep = [k for k, lab in enumerate(labels) if not lab.startswith("agent ") or "root" in lab]
        handles, labels = [handles[k] for k in keep], [labels[k] for k in keep]
    if handles:
        fig.legend(handles, labels, loc="outside right upper", fontsize="small", frameon=False)


# a peak beyond this multiple of the largest value on the grid is written, not drawn
_PEAK_DRAW_RATIO = 4.0


def _grid_max(values: np.ndarray) -> float:
    finite = np.abs(values[np.isfinite(values)])
    return float(finite.max()) if finite.size else 0.0


def _mark_peak(ax: Axes, values: np.ndarray, peak: float, agent: int, what: str, gid: str):
    """Annotate the peak `|.|` over every solver step: a text with its value and agent, and
    dashed lines at +-peak when it lies within reach of the plotted range."""
    if not np.isfinite(peak):
        return
    shown = _grid_max(values)
    missed = peak > shown * (1 + 1e-3)
    drawn = peak <= _PEAK_DRAW_RATIO * shown
    if drawn:
        for sign in (1, -1):
            ax.axhline(
                sign * peak,
                color="0.35",
                linestyle="--",
                linewidth=0.9,
                label="peak over every step" if sign > 0 else None,
            )
    # headroom above the lines for the annotation
    low, high = ax.get_ylim()
    ax.set_ylim(low, high + 0.2 * (high - low))
    if missed:
        where = "between output times" + ("" if drawn else ", off this scale")
    else:
        where = "on the output grid"
    ax.text(
        0.99,
        0.97,
        f"peak {what} over every step: {peak:.4g} (agent {agent}, {where})",
        transform=ax.transAxes,
        ha="right",
        va="top",
        fontsize="small",
        bbox={"boxstyle": "round", "facecolor": "white", "edgecolor": "0.7", "alpha": 0.9},
        gid=gid,
        zorder=5,
    )


def _state_panel(ax: Axes, ds: xr.Dataset, step: int) -> None:
    """`x_{i,step}` of every agent, the root's gamma (step 1, case C2) and the peak over every
    step."""
    values = ds["x"].sel(step=step)
    _agent_lines(ax, ds, values)
    if step == 1 and "gamma_root" in ds:
        gamma = float(ds["gamma_root"].values)
        ax.axhline(
            gamma,
            color="black",
            linestyle="-.",
            linewidth=1.0,
            label=f"root's γ = {gamma:.4g}",
            gid="gamma_root",
        )
    if "peak_abs_x" in ds:
        peaks = ds["peak_abs_x"].sel(step=step)
        k = int(np.nanargmax(peaks.values)) if np.isfinite(peaks.values).any() else 0
        name = f"$|x_{{i,{step}}}|$"
        _mark_peak(
            ax,
            values.values,
            float(peaks.values[k]),
            int(peaks["agent"].values[k]),
            name,
            f"peak_abs_x_{step}",
        )
    ax.set_ylabel(_state_label(ds, step)[1])


def _check_step(ds: xr.Dataset, step: int) -> None:
    steps = [int(s) for s in ds["step"].values]
    if isinstance(step, bool) or not isinstance(step, int | np.integer) or step not in steps:
        raise MascotError(f"step must be one of the dataset's steps {steps}, got {step!r}.")


def plot_states(ds: xr.Dataset, step: int = 1) -> Figure:
    """`x_{i,step}` of every agent against time, one line per agent; the root's line (case C2)
    thicker, the root's `gamma` as a horizontal line at step 1, and the peak `|x_{i,step}|`
    over every solver step (`peak_abs_x`) annotated, with dashed lines at +-peak.

    **Arguments:**

    - `ds`: a simulation Dataset ([`mascot.SimulationResult`][]`.to_xarray()`).
    - `step`: the step `l` of the state `x_{i,l}` to draw, in `1..m`.

    **Returns:** a new `Figure`.
    """
    _require(ds, "x")
    _check_step(ds, step)
    fig, axes = _figure()
    ax = axes[0, 0]
    _state_panel(ax, ds, step)
    ax.set_xlabel(_TIME_LABEL)
    name = _state_label(ds, step)[0]
    physical = not name.startswith("$")
    ax.set_title(_title(ds, name if physical else f"state {name} of every agent"))
    _agent_legend(fig, ax, ds.sizes["agent"])
    return fig


def plot_states_grid(ds: xr.Dataset) -> Figure:
    """One panel per step `l`, showing `x_{i,l}` of every agent (the paper's state figures),
    marked as in [`mascot.plot_states`][].

    **Arguments:**

    - `ds`: a simulation Dataset.

    **Returns:** a new `Figure`.
    """
    _require(ds, "x")
    steps = [int(s) for s in ds["step"].values]
    fig, axes = _figure(len(steps), 1, height=1.2 + 2.4 * len(steps))
    for ax, step in zip(axes[:, 0], steps, strict=True):
        _state_panel(ax, ds, step)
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
    ax.set_ylabel(_with_units(r"$\max_{i,j} |y_i - y_j|$", ds["spread"].attrs.get("units")))
    ax.set_title(_title(ds, "consensus spread of the outputs"))
    if len(ax.get_lines()) > 1:
        ax.legend(fontsize="small")
    return fig


def steady_window(t: np.ndarray, fraction: float = _STEADY_FRACTION) -> np.ndarray:
    """The output times of the last `fraction` of the horizon (a boolean mask of `t`)."""
    if t.size == 0:
        return np.zeros(0, dtype=bool)
    start = t[0] + (1 - fraction) * (t[-1] - t[0])
    return t >= start


def plot_controls(ds: xr.Dataset) -> Figure:
    """The control `u_i` of every agent against time on a linear axis, with the peak `|u_i|`
    over every solver step (`peak_abs_u`) annotated, and a second panel with the last third of
    the horizon on its own scale (the steady state). A run with an actuator or a sampled
    controller also shows the commanded input `u_c`, dashed.

    **Arguments:**

    - `ds`: a simulation Dataset.

    **Returns:** a new `Figure`.
    """
    _require(ds, "u")
    fig, axes = _figure(2, 1, height=5.6, sharex=False, height_ratios=[1.4, 1.0])
    top, bottom = axes[0, 0], axes[1, 0]
    _agent_lines(top, ds, ds["u"])
    name, label = _input_label(ds)
    if "peak_abs_u" in ds:
        peaks = ds["peak_abs_u"]
        k = int(np.nanargmax(peaks.values)) if np.isfinite(peaks.values).any() else 0
        _mark_peak(
            top,
            ds["u"].values,
            float(peaks.values[k]),
            int(peaks["agent"].values[k]),
            "$|u_i|$",
            "peak_abs_u",
        )
    _commanded(top, ds)
    top.set_ylabel(label)
    top.set_xlabel(_TIME_LABEL)
    top.set_title(_title(ds, name if not name.startswith("$") else "control input of every agent"))
    t = ds["time"].values
    window = steady_window(t)
    late = ds.isel(time=np.flatnonzero(window))
    _agent_lines(bottom, late, late["u"])
    _commanded(bottom, late)
    if window.any() and t[window][0] < t[-1]:  # a window of one time has no width
        bottom.set_xlim(float(t[window][0]), float(t[-1]))
    bottom.set_ylabel(label)
    bottom.set_xlabel(_TIME_LABEL)
    bottom.set_title("steady state: the last third of the horizon", fontsize="medium")
    _agent_legend(fig, top, ds.sizes["agent"])
    return fig


def _commanded(ax: Axes, part: xr.Dataset) -> None:
    """The commanded input `u_c` (a run with an actuator or a sampled controller) dashed in
    each agent's colour, on the scale of the applied input: a command beyond it is written,
    not drawn."""
    if "u_c" not in part:
        return
    (low, high), span = ax.get_ylim(), ax.get_xlim()
    lines = [line for line in ax.get_lines() if line.get_label().startswith("agent ")]
    data = part["u_c"].transpose("time", "agent").values
    t = part["time"].values
    for column, line in enumerate(lines[: data.shape[1]]):
        style = {"color": line.get_color(), "linewidth": 0.8 * line.get_linewidth()}
        ax.plot(t, data[:, column], linestyle="--", label="_commanded", **style)
    ax.plot([], [], linestyle="--", color="0.4", label="commanded $u_{c,i}$ (dashed)")
    ax.set_ylim(low, high)
    ax.set_xlim(*span)
    peak = _grid_max(data)
    if peak > max(abs(low), abs(high)) * (1 + 1e-3):
        box = {"boxstyle": "round", "fc": "white", "ec": "0.7", "alpha": 0.9}
        text = f"commanded beyond this scale: max $|u_{{c,i}}|$ {peak:.3g}"
        ax.text(0.01, 0.03, text, transform=ax.transAxes, fontsize="x-small", bbox=box)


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
