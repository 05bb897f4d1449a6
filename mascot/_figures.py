"""The standard set of figures of a run, as `mascot run` and `mascot reproduce` write them."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # matplotlib and xarray load when a figure is drawn
    import xarray as xr
    from matplotlib.figure import Figure

from ._errors import MascotError
from ._plot import (
    _base_title,
    _require,
    plot_controls,
    plot_nussbaum,
    plot_spread,
    plot_states,
    plot_states_grid,
)
from ._plot_topology import plot_topology

__all__ = ["figures_for"]


def figures_for(
    ds: xr.Dataset,
    *,
    n: int,
    edges: Sequence[tuple[int, int, float]],
    roots: Sequence[int] = (),
) -> dict[str, Figure]:
    """The standard figure set of a run.

    **Arguments:**

    - `ds`: a simulation Dataset.
    - `n`, `edges`, `roots`: the communication graph, as in [`mascot.plot_topology`][].

    **Returns:** the figures keyed by file stem: `states`, `x1`, `x2` (when `m >= 2`),
    `spread`, `controls`, `nussbaum` and `topology`. Titles, labels and units come from the
    dataset (its `name`, `title` and `scenario` attributes and its variables' `units`).
    """
    _require(ds, "x", "u", "spread", "k", "nussbaum")
    if ds.sizes["agent"] != n:
        raise MascotError(f"n={n!r} does not match the dataset's {ds.sizes['agent']} agents.")
    figures = {"states": plot_states_grid(ds), "x1": plot_states(ds, step=1)}
    if ds.sizes["step"] >= 2:
        figures["x2"] = plot_states(ds, step=2)
    figures["spread"] = plot_spread(ds)
    figures["controls"] = plot_controls(ds)
    figures["nussbaum"] = plot_nussbaum(ds)
    name = _base_title(ds)
    figures["topology"] = plot_topology(
        n, edges, roots, title=f"{name}: communication graph" if name else None
    )
    return figures
