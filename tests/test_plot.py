"""Tests of the figures (mascot._plot, _plot_topology, _figures): each function returns a
Figure with the expected content."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch

from mascot._errors import MascotError
from mascot._figures import figures_for
from mascot._plot import (
    plot_controls,
    plot_nussbaum,
    plot_spread,
    plot_states,
    plot_states_grid,
)
from mascot._plot_topology import plot_topology, topology_layout

S1 = [(1, 2, 1.0), (2, 1, 1.0), (2, 3, 1.0), (3, 4, 1.0), (4, 5, 1.0), (1, 5, 1.0)]


def make_dataset(n: int = 5, m: int = 2, samples: int = 51, u_scale: float = 1.0):
    """A small dataset with the schema of a simulation result (k absent at step 1)."""
    time = np.linspace(0.0, 5.0, samples)
    agents = np.arange(1, n + 1)
    decay = np.exp(-time)[:, None, None]
    x = decay * np.linspace(-1, 1, n)[None, :, None] * np.ones((1, 1, m))
    k = np.cumsum(np.ones((samples, n, m)), axis=0) * 0.01
    k[:, :, 0] = np.nan
    u = np.sin(time)[:, None] * agents[None, :] * u_scale
    data = {"x": x, "xi": x, "z": x, "alpha": x, "zeta": x, "k": k, "nussbaum": k**2 * np.cos(k)}
    variables = {name: (("time", "agent", "step"), v) for name, v in data.items()}
    variables["u"] = (("time", "agent"), u)
    variables["spread"] = (("time",), x[:, :, 0].max(axis=1) - x[:, :, 0].min(axis=1))
    coords = {"time": time, "agent": agents, "step": np.arange(1, m + 1)}
    return xr.Dataset(variables, coords=coords, attrs={"name": "S1", "complete": 1})


def lines(ax):
    return [line for line in ax.get_lines() if line.get_label() != "diverged"]


@pytest.mark.parametrize("n", [3, 12])
def test_plot_states(n):
    fig = plot_states(make_dataset(n=n), step=2)
    assert isinstance(fig, Figure)
    (ax,) = fig.axes
    assert len(lines(ax)) == n
    assert ax.get_ylabel() == "$x_{i,2}$"
    assert "S1" in ax.get_title()
    if n <= 10:
        (legend,) = fig.legends
        assert [t.get_text() for t in legend.get_texts()] == [f"agent {i}" for i in range(1, 4)]
    else:
        assert not fig.legends  # too many agents for a legend: thin lines instead
        assert all(line.get_linewidth() < 1 for line in lines(ax))
    with pytest.raises(MascotError, match="step"):
        plot_states(make_dataset(), step=3)


def test_plot_states_grid():
    fig = plot_states_grid(make_dataset(n=4, m=3))
    assert len(fig.axes) == 3
    assert all(len(lines(ax)) == 4 for ax in fig.axes)


def test_plot_spread_log_and_band():
    ds = make_dataset()
    fig = plot_spread(ds)
    assert fig.axes[0].get_yscale() == "log"
    assert len(fig.axes[0].get_lines()) == 1
    ds.attrs.update(settling_band=0.05, diverged_at_time=4.0)
    ax = plot_spread(ds).axes[0]
    assert len(ax.get_lines()) == 3
    assert 0.05 in [line.get_ydata()[0] for line in ax.get_lines()]


def test_plot_controls_linear_with_steady_state_panel():
    ax = plot_controls(make_dataset()).axes[0]
    assert len(lines(ax)) == 5 and ax.get_yscale() == "linear"
    ds = make_dataset()
    ds["u"][0, 0] = 1e6  # a spike does not change the scale
    top, steady = plot_controls(ds).axes
    assert top.get_yscale() == "linear" and steady.get_yscale() == "linear"
    # the second panel: the last third of the horizon, on its own scale
    t = ds["time"].values
    assert steady.get_xlim() == pytest.approx((t[t >= 5.0 * 2 / 3][0], 5.0))
    assert all(line.get_xdata()[0] >= 5.0 * 2 / 3 for line in lines(steady))
    assert steady.get_ylim()[1] < 10  # the spike at t = 0 is not in it


def test_plot_controls_marks_the_peak_over_every_step():
    ds = make_dataset()
    ds["peak_abs_u"] = (("agent",), np.array([1.0, 2.0, 3.0, 4.0, 50.0]))
    ax = plot_controls(ds).axes[0]
    (text,) = [t for t in ax.texts if t.get_gid() == "peak_abs_u"]
    assert "50 (agent 5, between output times, off this scale)" in text.get_text()
    assert not [line for line in ax.get_lines() if line.get_label() == "peak over every step"]
    ds["peak_abs_u"] = (("agent",), np.array([1.0, 2.0, 3.0, 4.0, 6.0]))  # within reach: drawn
    ax = plot_controls(ds).axes[0]
    dashed = sorted(line.get_ydata()[0] for line in ax.get_lines() if line.get_linestyle() == "--")
    assert dashed == [-6.0, 6.0]


def test_states_mark_root_gamma_and_peaks():
    ds = make_dataset()
    ds.attrs["root"] = 1
    ds["gamma_root"] = ((), np.array(0.25))
    ds["peak_abs_x"] = (("agent", "step"), np.array([[1.5, 0.1]] + [[0.5, 0.1]] * 4))
    ax = plot_states(ds, step=1).axes[0]
    (root,) = [line for line in ax.get_lines() if line.get_gid() == "root"]
    assert root.get_label() == "agent 1 (root)"
    others = [line for line in ax.get_lines() if line.get_label().startswith("agent ")]
    assert all(root.get_linewidth() > line.get_linewidth() for line in others if line is not root)
    (gamma,) = [line for line in ax.get_lines() if line.get_gid() == "gamma_root"]
    assert gamma.get_ydata()[0] == 0.25 and "γ = 0.25" in gamma.get_label()
    (peak,) = [t for t in ax.texts if t.get_gid() == "peak_abs_x_1"]
    assert "1.5 (agent 1, between output times)" in peak.get_text()
    dashed = sorted(line.get_ydata()[0] for line in ax.get_lines() if line.get_linestyle() == "--")
    assert dashed == [-1.5, 1.5]
    ax2 = plot_states(ds, step=2).axes[0]  # gamma only at step 1
    assert not [line for line in ax2.get_lines() if line.get_gid() == "gamma_root"]
    grid = plot_states_grid(ds)
    assert [t.get_gid() for ax in grid.axes for t in ax.texts] == ["peak_abs_x_1", "peak_abs_x_2"]


def test_paper_titles_and_units():
    ds = make_dataset()
    ds.attrs["name"] = "example1_s2"
    ax = plot_states(ds, step=1).axes[0]
    assert ax.get_title() == r"Example 1, S2: course $\vartheta_i$"
    assert ax.get_ylabel() == r"course $\vartheta_i$ (rad)"
    assert plot_states(ds, step=2).axes[0].get_ylabel() == r"yaw rate $\dot\vartheta_i$ (rad/s)"
    assert plot_controls(ds).axes[0].get_ylabel() == r"rudder angle $\psi_i$ (rad)"
    ds.attrs["name"] = "example2"
    ax = plot_states(ds, step=2).axes[0]
    assert ax.get_title() == "Example 2: state $x_{i,2}$ of every agent"
    assert ax.get_ylabel() == "$x_{i,2}$"
    # the units a dataset's variables carry win
    ds["u"].attrs["units"] = "N m"
    assert plot_controls(ds).axes[0].get_ylabel() == "$u_i$ (N m)"
    # a scenario file of Norrbin vessels
    ds.attrs["name"] = "my_ships"
    ds.attrs["scenario"] = 'name = "my_ships"\n[agents]\nkind = "norrbin_vessel"\n'
    ax = plot_states(ds, step=1).axes[0]
    assert ax.get_title() == r"my_ships: course $\vartheta_i$"
    figs = figures_for(ds, n=5, edges=S1)
    assert figs["topology"].axes[0].get_title() == "my_ships: communication graph"


def test_plot_nussbaum_skips_known_gain_steps():
    fig = plot_nussbaum(make_dataset(m=3))
    assert len(fig.axes) == 4  # steps 2 and 3, k and N(k)
    assert fig.axes[0].get_ylabel() == "$k_{i,2}$"
    ds = make_dataset(m=1)
    assert len(plot_nussbaum(ds).axes) == 1


def test_plot_topology():
    fig = plot_topology(5, S1, roots=(), title="S1 graph")
    (ax,) = fig.axes
    arrows = [p for p in ax.patches if isinstance(p, FancyArrowPatch)]
    assert len(arrows) == len(S1)
    (nodes,) = ax.collections
    assert len(nodes.get_offsets()) == 5
    labels = sorted(t.get_text() for t in ax.texts)
    assert labels == ["1", "2", "3", "4", "5"]
    assert "i hears" in fig.get_supxlabel()
    assert ax.get_title() == "S1 graph"


def test_plot_topology_root_and_weights():
    edges = [(1, 2, 1.0), (2, 3, 2.5), (3, 4, 1.0), (4, 5, 1.0), (1, 5, 1.0)]
    ax = plot_topology(5, edges, roots=[1]).axes[0]
    gids = {c.get_gid(): len(c.get_offsets()) for c in ax.collections}
    assert gids == {"nodes": 4, "roots": 1}
    assert "2.5" in [t.get_text() for t in ax.texts]


def test_topology_layout_deterministic():
    pos = topology_layout(5, S1)
    assert pos.shape == (5, 2)
    np.testing.assert_allclose(pos[0], [0.0, 1.0], atol=1e-12)  # agent 1 on top
    big = [(i, i + 1, 1.0) for i in range(1, 40)]
    np.testing.assert_array_equal(topology_layout(40, big), topology_layout(40, big))
    fig = plot_topology(40, big, roots=[1])
    assert sum(len(c.get_offsets()) for c in fig.axes[0].collections) == 40


def test_plot_topology_large_is_summary():
    ax = plot_topology(201, [(1, 2, 1.0)]).axes[0]
    assert not ax.patches and not ax.collections
    assert "201 agents" in ax.texts[0].get_text()


@pytest.mark.parametrize(
    "edges", [[(0, 1, 1.0)], [(1, 6, 1.0)], [(2, 2, 1.0)], [(1, 2)], [(1, 2, float("nan"))]]
)
def test_plot_topology_bad_edges(edges):
    with pytest.raises(MascotError, match="edge"):
        plot_topology(5, edges)


def test_figures_for(tmp_path):
    ds = make_dataset()
    ds.attrs["diverged_at_time"] = 3.0
    figs = figures_for(ds, n=5, edges=S1, roots=())
    assert list(figs) == ["states", "x1", "x2", "spread", "controls", "nussbaum", "topology"]
    assert all(isinstance(f, Figure) for f in figs.values())
    assert "x2" not in figures_for(make_dataset(m=1), n=5, edges=S1)
    for name, fig in figs.items():  # drawn on the Agg canvas, no pyplot needed
        fig.savefig(tmp_path / f"{name}.png")
    assert len(list(tmp_path.glob("*.png"))) == 7
    with pytest.raises(MascotError, match="n=4"):
        figures_for(ds, n=4, edges=S1)


def test_no_pyplot_figures_created():
    import sys

    figures_for(make_dataset(), n=5, edges=S1)
    pyplot = sys.modules.get("matplotlib.pyplot")
    assert pyplot is None or pyplot.get_fignums() == []
