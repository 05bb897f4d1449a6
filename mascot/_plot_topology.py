"""The figure of the communication graph: every agent, every edge `j -> i` (agent `i` hears
agent `j`) with its weight, the root marked."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # matplotlib and networkx load when a figure is drawn
    from matplotlib.figure import Figure

from ._errors import MascotError
from ._plot import _figure

__all__ = ["plot_topology", "topology_layout"]

_CIRCULAR_MAX_AGENTS = 30
_DRAW_MAX_AGENTS = 200


def _check_graph(n: int, edges: Sequence[tuple[int, int, float]], roots: Sequence[int]) -> None:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise MascotError(f"n must be a positive int (number of agents), got {n!r}.")
    for edge in edges:
        if len(edge) != 3:
            raise MascotError(f"edges entries must be (j, i, w), got {edge!r}.")
        j, i, w = edge
        if not (1 <= j <= n and 1 <= i <= n) or j == i:
            raise MascotError(f"edge {edge!r}: j and i must be distinct agents in 1..{n}.")
        if not np.isfinite(w):
            raise MascotError(f"edge {edge!r}: weight must be finite, got {w!r}.")
    for root in roots:
        if not 1 <= root <= n:
            raise MascotError(f"roots entry {root!r} is not an agent in 1..{n}.")


def topology_layout(n: int, edges: Sequence[tuple[int, int, float]]) -> np.ndarray:
    """Deterministic node positions: a circle (agent 1 on top, clockwise) for `n <= 30`, else a
    seeded spring layout.

    **Arguments:**

    - `n`: the number of agents.
    - `edges`: `(j, i, w)` per edge, agents numbered `1..n`.

    **Returns:** the positions, shape `(n, 2)`, row `i - 1` for agent `i`.
    """
    _check_graph(n, edges, ())
    if n <= _CIRCULAR_MAX_AGENTS:
        angle = np.pi / 2 - 2 * np.pi * np.arange(n) / n
        return np.stack([np.cos(angle), np.sin(angle)], axis=1)
    import networkx as nx

    graph = nx.Graph()
    graph.add_nodes_from(range(1, n + 1))
    graph.add_edges_from((j, i) for j, i, _ in edges)
    layout = nx.spring_layout(graph, seed=0)
    return np.array([layout[a] for a in range(1, n + 1)], dtype=float)


def plot_topology(
    n: int,
    edges: Sequence[tuple[int, int, float]],
    roots: Sequence[int] = (),
    title: str | None = None,
) -> Figure:
    """The directed communication graph: an arrow `j -> i` for each `(j, i, w)`, meaning agent
    `i` hears agent `j`. Roots (agents that hear nobody) are highlighted; weights are shown
    when they are not all equal. For more than 200 agents only a text summary is drawn.

    **Arguments:**

    - `n`: the number of agents.
    - `edges`: `(j, i, w)` per edge, agents numbered `1..n` (as [`mascot.Topology`][]`.edges()`
        gives them).
    - `roots`: the agents to highlight as roots.
    - `title`: the figure's title; by default "communication graph".

    **Returns:** a new `Figure`.
    """
    from matplotlib.patches import FancyArrowPatch

    edges = [tuple(e) for e in edges]
    roots = sorted({int(r) for r in roots})
    _check_graph(n, edges, roots)
    fig, axes = _figure(width=5.5, height=5.5)
    ax = axes[0, 0]
    ax.set_axis_off()
    ax.set_title(title or "communication graph")
    caption = "arrow j → i: agent i hears agent j"
    if n > _DRAW_MAX_AGENTS:
        summary = f"{n} agents, {len(edges)} edges\nroots: {roots or 'none'}\n(too many to draw)"
        ax.text(0.5, 0.5, summary, ha="center", va="center", transform=ax.transAxes)
        fig.supxlabel(caption, fontsize="small")
        return fig
    pos = topology_layout(n, edges)
    size = 500.0 if n <= _CIRCULAR_MAX_AGENTS else 60.0
    is_root = np.isin(np.arange(1, n + 1), roots)
    # Node collections first, so that their gid names them for readers of the figure.
    ax.scatter(*pos[~is_root].T, s=size, color="tab:blue", zorder=2, label="agent", gid="nodes")
    if is_root.any():
        ax.scatter(
            *pos[is_root].T,
            s=size * 1.3,
            color="tab:orange",
            edgecolor="black",
            zorder=2,
            label="root (hears nobody)",
            gid="roots",
        )
    weights = {float(w) for _, _, w in edges}
    show_weights = len(weights) > 1 and len(edges) <= 60
    radius = math.sqrt(size) / 2 + 2  # points: arrows stop at the node's rim
    for j, i, w in edges:
        arrow = FancyArrowPatch(
            pos[j - 1],
            pos[i - 1],
            arrowstyle="-|>",
            mutation_scale=14,
            connectionstyle="arc3,rad=0.12",
            shrinkA=radius,
            shrinkB=radius,
            color="0.25",
            linewidth=1.0,
            zorder=1,
        )
        ax.add_patch(arrow)
        if show_weights:
            middle = (pos[j - 1] + pos[i - 1]) / 2
            ax.text(*middle, f"{float(w):g}", fontsize="x-small", color="0.25")
    if n <= _CIRCULAR_MAX_AGENTS:
        for agent in range(1, n + 1):
            ax.text(
                *pos[agent - 1],
                str(agent),
                ha="center",
                va="center",
                color="white",
                fontsize="small",
                fontweight="bold",
                zorder=3,
            )
    ax.set_aspect("equal")
    ax.margins(0.15)
    if is_root.any():
        ax.legend(
            loc="lower center",
            bbox_to_anchor=(0.5, -0.08),
            ncols=2,
            fontsize="small",
            frameon=False,
            markerscale=0.5,
        )
    fig.supxlabel(caption, fontsize="small")
    return fig
