"""The collected results of a sweep: the `xarray.Dataset` (`sweep.nc`) and the summary
(`sweep.json`)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np

from ._spec import SweepSpec

__all__ = ["assemble", "summary", "coordinate"]


def coordinate(values: list[Any]) -> np.ndarray:
    """An axis's values as a coordinate: numbers as they are, anything else (a list, a
    table, a string) as its JSON text."""
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float)
    return np.asarray([v if isinstance(v, str) else json.dumps(v) for v in values], dtype=str)


def _runs(spec: SweepSpec) -> int:
    return spec.members or 1


def assemble(spec: SweepSpec, results: Mapping[int, Mapping[str, Any]]):
    """The dataset of `results` (`{point: entry}`, entries as the tasks return them)."""
    import xarray as xr

    P, B = len(spec.points), _runs(spec)
    complete = np.zeros((P, B), dtype=np.int8)
    values = {name: np.full((P, B), np.nan) for name in spec.metrics}
    for p, entry in results.items():
        if entry.get("failed") is not None:
            continue
        complete[p] = np.asarray(entry["complete"], dtype=np.int8)
        for name in spec.metrics:
            column = entry.get(name, [None] * B)
            values[name][p] = [np.nan if v is None else v for v in column]
    dims: tuple[str, ...]
    coords: dict[str, Any] = {}
    if spec.grid:
        dims = tuple(spec.axes)
        shape = spec.shape
        for key, vals in spec.axes.items():
            coords[key] = (key, coordinate(vals))
    else:
        dims = ("point",)
        shape = (P,)
        coords["point"] = ("point", np.arange(P))
        for key, vals in spec.axes.items():
            coords[key] = ("point", coordinate(vals))
    if spec.members is not None:
        dims = dims + ("member",)
        shape = shape + (B,)
        coords["member"] = ("member", np.arange(1, B + 1))
    else:
        shape = shape + (1,)

    def arrange(a: np.ndarray) -> np.ndarray:
        a = a.reshape(shape)
        return a if spec.members is not None else a[..., 0]

    data = {"complete": (dims, arrange(complete))}
    for name, a in values.items():
        data[name] = (dims, arrange(a))
    ds = xr.Dataset(data, coords=coords)
    ds["complete"].attrs["description"] = "1 where the run reached t1 (0: diverged or not run)"
    ds.attrs.update(
        {
            "sweep": spec.text,
            "scenario": spec.base_text,
            "name": spec.name,
            "members": spec.members or 0,
            "seed": spec.seed,
        }
    )
    return ds


def summary(spec: SweepSpec, results: Mapping[int, Mapping[str, Any]], wall: float) -> dict:
    """The content of `sweep.json`: the axes, the counts, and the failed points with their
    reasons."""
    from .._version import __version__

    B = _runs(spec)
    failed, diverged, runs_complete = [], 0, 0
    for p in range(len(spec.points)):
        entry = results.get(p)
        if entry is None:
            failed.append({"point": p, "values": spec.points[p], "reason": "not run"})
            continue
        if entry.get("failed") is not None:
            failed.append({"point": p, "values": spec.points[p], "reason": entry["failed"]})
            continue
        ok = sum(bool(c) for c in entry["complete"])
        runs_complete += ok
        if ok < B:
            diverged += 1
    return {
        "name": spec.name,
        "sweep_file": spec.source,
        "kind": "grid" if spec.grid else "latin_hypercube",
        "axes": {k: v if spec.grid else {"samples": len(v)} for k, v in spec.axes.items()},
        "points": len(spec.points),
        "members": spec.members,
        "runs": len(spec.points) * B,
        "runs_complete": runs_complete,
        "points_with_incomplete_runs": diverged,
        "points_failed": len(failed),
        "failed": failed,
        "metrics": list(spec.metrics),
        "structures": len(spec.groups),
        "member_draws": "member b of point p draws from numpy.random.default_rng([seed, p, b])",
        "wall_time_s": wall,
        "mascot_version": __version__,
    }
