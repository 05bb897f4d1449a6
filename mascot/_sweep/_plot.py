"""Figures of a sweep: heat maps over every pair of grid axes (success rate, median final
spread, median peak `|u|`), a metric against a single axis with member quantile bands, and
the best points by a metric."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["sweep_figures", "best_points"]

HEAT = (
    ("complete", "success rate"),
    ("final_spread", "median final spread"),
    ("peak_abs_u_max", "median peak |u|"),
    ("practical_bound", "median practical bound"),
)


def _reduce(ds, name: str, keep: tuple[str, ...]):
    """`name` reduced over every dimension but `keep`: the mean of `complete` (success
    rate), the median of a metric over the runs that completed."""
    a = ds[name]
    other = [d for d in a.dims if d not in keep]
    if name == "complete":
        return a.astype(float).mean(other) if other else a.astype(float)
    a = a.where(ds["complete"] == 1)
    return a.median(other, skipna=True) if other else a


def _file_name(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text)


def sweep_figures(ds, out: str | Path) -> list[Path]:
    """Write the figures of the sweep dataset `ds` into `out` (PNG); returns their paths.
    Grid sweeps only (a space-filling design has no grid to draw)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    axes = [d for d in ds["complete"].dims if d not in ("member", "point")]
    written: list[Path] = []
    if "point" in ds.dims:
        return written
    heat = [(name, title) for name, title in HEAT if name in ds]
    for a, b in itertools.combinations(axes, 2):
        fig, panels = plt.subplots(1, len(heat), figsize=(4.6 * len(heat), 3.8), squeeze=False)
        for ax, (name, title) in zip(panels[0], heat, strict=True):
            grid = _reduce(ds, name, (a, b)).transpose(b, a)
            values = grid.values.astype(float)
            scale = name != "complete" and np.nanmin(values, initial=np.inf) > 0
            shown = np.log10(values) if scale else values
            limits = {"vmin": 0.0, "vmax": 1.0} if name == "complete" else {}
            im = ax.imshow(shown, origin="lower", aspect="auto", cmap="viridis", **limits)
            ax.set_xticks(
                range(ds.sizes[a]), [f"{v:.3g}" if _num(v) else str(v) for v in ds[a].values]
            )
            ax.set_yticks(
                range(ds.sizes[b]), [f"{v:.3g}" if _num(v) else str(v) for v in ds[b].values]
            )
            ax.set_xlabel(a)
            ax.set_ylabel(b)
            ax.set_title(f"log10 {title}" if scale else title)
            for (i, j), v in np.ndenumerate(values):
                if math.isfinite(v):
                    ax.text(j, i, f"{v:.2g}", ha="center", va="center", color="w", fontsize=8)
            fig.colorbar(im, ax=ax)
        fig.tight_layout()
        path = out / f"map_{_file_name(a)}__{_file_name(b)}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    if len(axes) == 1 and "member" in ds.dims:
        (a,) = axes
        names = [n for n in ("final_spread", "peak_abs_u_max", "settling_time") if n in ds]
        if names:
            fig, panels = plt.subplots(
                1, len(names), figsize=(4.6 * len(names), 3.6), squeeze=False
            )
            x = ds[a].values
            for ax, name in zip(panels[0], names, strict=True):
                v = ds[name].where(ds["complete"] == 1).transpose(a, "member").values
                q = np.full((len(x), 5), np.nan)
                for k, row in enumerate(v):
                    ok = row[np.isfinite(row)]
                    if ok.size:
                        q[k] = np.quantile(ok, (0.05, 0.25, 0.5, 0.75, 0.95))
                ax.fill_between(x, q[:, 0], q[:, 4], alpha=0.2, label="5-95 %")
                ax.fill_between(x, q[:, 1], q[:, 3], alpha=0.4, label="25-75 %")
                ax.plot(x, q[:, 2], "o-", label="median")
                ax.set_xlabel(a)
                ax.set_title(name)
                ax.legend(fontsize=8)
            fig.tight_layout()
            path = out / f"metrics_{_file_name(a)}.png"
            fig.savefig(path, dpi=110)
            plt.close(fig)
            written.append(path)
    return written


def _num(v) -> bool:
    return isinstance(v, int | float | np.floating | np.integer)


def best_points(ds, metric: str, count: int = 3) -> list[dict[str, Any]]:
    """The `count` points with the smallest median of `metric` over their completed runs
    (points whose runs all diverged are left out), each with its axis values, that median
    and its success rate."""
    from .._errors import MascotError

    if metric not in ds:
        names = [n for n in ds.data_vars if n != "complete"]
        raise MascotError(f"--best {metric}: not a kept metric; one of {', '.join(names)}")
    point_dims = [d for d in ds["complete"].dims if d != "member"]
    med = _reduce(ds, metric, tuple(point_dims))
    rate = _reduce(ds, "complete", tuple(point_dims))
    flat = med.stack(_p=point_dims) if len(point_dims) > 1 else med.rename({point_dims[0]: "_p"})
    frate = rate.stack(_p=point_dims) if len(point_dims) > 1 else rate.rename({point_dims[0]: "_p"})
    values = flat.values
    order = [
        k
        for k in np.argsort(np.where(np.isfinite(values), values, np.inf))
        if np.isfinite(values[k])
    ]
    out = []
    for k in order[:count]:
        if "point" in ds.dims:
            where = {
                a: float(ds[a].values[k])
                for a in ds.coords
                if ds[a].dims == ("point",) and a != "point"
            }
        elif len(point_dims) > 1:
            where = dict(zip(point_dims, [_plain(v) for v in flat["_p"].values[k]], strict=True))
        else:
            where = {point_dims[0]: _plain(flat["_p"].values[k])}
        out.append(
            {"values": where, metric: float(values[k]), "success_rate": float(frate.values[k])}
        )
    return out


def _plain(v):
    return v.item() if hasattr(v, "item") else v
