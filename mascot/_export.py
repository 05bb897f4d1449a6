"""Export a results folder to what MATLAB and spreadsheet users open: one `.mat` file, or CSV
tables.

`mat` writes `<stem>.mat` (MATLAB 5 format, `scipy.io.savemat`): every variable and coordinate
of `trajectory.nc` as an array named like the variable (dimensions in the order of
`dims.<name>`), and the structs `dims`, `units`, `long_name`, `attributes` and `metrics`.

`csv` writes one table per variable (and per `step` and `entry`, where a variable has those
dimensions) in wide form: a row per output time (per member and time in an ensemble), a
column per agent, with a header line. Variables without a time dimension have a row per agent.
`variables.csv` lists every table with its variable, long name, units and the slice it holds.

Each file is written to a temporary name beside its destination and moved into place
complete.
"""

from __future__ import annotations

import csv
import json
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._errors import MascotError
from ._io import write_file

if TYPE_CHECKING:  # xarray loads when a folder is exported
    import xarray as xr

__all__ = ["FORMATS", "export_results"]

FORMATS = ("csv", "mat")
EXPORT_DIR = "export"
INDEX = "variables.csv"
# dimensions that become rows (in this order) and the one that becomes columns
_ROW_DIMS = ("member", "time")
_MATLAB_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,62}")


def _matlab_name(name: str) -> str:
    """A MATLAB-valid variable or field name for `name`."""
    clean = re.sub(r"[^A-Za-z0-9_]", "_", str(name))
    if not clean or not clean[0].isalpha():
        clean = "v_" + clean
    return clean[:63]


def _mat_value(value: Any) -> Any:
    """`value` in a form `savemat` stores: `None` as an empty array, mappings as structs."""
    if value is None:
        return np.zeros((0, 0))
    if isinstance(value, bool | np.bool_):
        return int(value)
    if isinstance(value, Mapping):
        return {_matlab_name(k): _mat_value(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        if all(isinstance(v, str) for v in value):
            return np.array(value, dtype=object) if value else np.zeros((0, 0))
        try:
            array = np.array([np.nan if v is None else v for v in value], dtype=float)
        except (TypeError, ValueError):
            return np.array([_mat_value(v) for v in value], dtype=object)
        return array
    return value


def _attr_text(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def mat_content(ds: xr.Dataset, metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The dictionary `savemat` writes: every variable and coordinate of `ds`, and the
    structs `dims`, `units`, `long_name`, `attributes` and `metrics`."""
    content: dict[str, Any] = {}
    dims, units, names = {}, {}, {}
    for name in list(ds.coords) + list(ds.data_vars):
        key = _matlab_name(name)
        if key in content:
            raise MascotError(f"variables {name!r} and another both export as {key!r}")
        var = ds[name]
        content[key] = np.asarray(var.values)
        dims[key] = ",".join(var.dims)
        names[key] = str(var.attrs.get("long_name", ""))
        if "units" in var.attrs:
            units[key] = str(var.attrs["units"])
        elif "step_units" in var.attrs:
            units[key] = ",".join(str(u) for u in np.atleast_1d(var.attrs["step_units"]))
    reserved = {"dims", "units", "long_name", "attributes", "metrics"}
    clash = reserved & set(content)
    if clash:
        raise MascotError(f"the dataset has variables named {sorted(clash)}, reserved in .mat")
    content["dims"] = dims
    content["units"] = units
    content["long_name"] = names
    content["attributes"] = {
        _matlab_name(k): _mat_value(_attr_text(v)) for k, v in ds.attrs.items()
    }
    content["metrics"] = _mat_value(dict(metrics))
    return content


def _label(value: Any) -> str:
    """A coordinate value as text: floats in their shortest exact form."""
    value = value.item() if isinstance(value, np.generic) else value
    return repr(float(value)) if isinstance(value, float) else str(value)


def csv_tables(ds: xr.Dataset) -> list[tuple[str, dict[str, Any], list[str], list[list[Any]]]]:
    """The CSV tables of `ds`: `(file stem, index entry, header, rows)` per table."""
    tables = []
    for name, var in ds.data_vars.items():
        rows_dims = [d for d in _ROW_DIMS if d in var.dims]
        rest = [d for d in var.dims if d not in rows_dims]
        if "time" not in var.dims and rest:  # no time: a row per agent (or first dimension)
            rows_dims.append(rest.pop(0))
        column = "agent" if "agent" in rest else (rest[-1] if rest else None)
        split = [d for d in rest if d != column]
        order = rows_dims + split + ([column] if column else [])
        values = var.transpose(*order).values
        row_coords = [ds[d].values for d in rows_dims]
        split_coords = [ds[d].values for d in split]
        n_rows = int(np.prod([c.size for c in row_coords])) if row_coords else 1
        for where in np.ndindex(*[c.size for c in split_coords]):
            part = values[(slice(None),) * len(rows_dims) + where]
            part = part.reshape(n_rows, -1)
            selection = {
                d: _label(c[k]) for d, c, k in zip(split, split_coords, where, strict=True)
            }
            stem = name + "".join(f"_{d}{label}" for d, label in selection.items())
            header = list(rows_dims) + (
                [f"{column}_{_label(c)}" for c in ds[column].values] if column else [name]
            )
            grids = np.meshgrid(*row_coords, indexing="ij") if row_coords else []
            keys = [g.reshape(-1) for g in grids]
            rows = [
                [_label(key[r]) for key in keys] + [repr(float(v)) for v in part[r]]
                for r in range(n_rows)
            ]
            units = var.attrs.get("units")
            if units is None and "step" in selection and "step_units" in var.attrs:
                units = list(np.atleast_1d(var.attrs["step_units"]))[int(selection["step"]) - 1]
            entry = {
                "file": f"{stem}.csv",
                "variable": name,
                "long_name": var.attrs.get("long_name", ""),
                "units": "" if units is None else str(units),
                "rows": ",".join(rows_dims),
                "columns": column or "",
                "selection": json.dumps(selection) if selection else "",
            }
            tables.append((stem, entry, header, rows))
    return tables


def _write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    def write(handle):
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(rows)

    write_file(path, write, binary=False)


def export_results(
    folder: str | os.PathLike[str],
    fmt: str,
    *,
    out: str | os.PathLike[str] | None = None,
) -> list[Path]:
    """Export the results folder `folder` (written by [`mascot.write_results`][]).

    **Arguments:**

    - `folder`: the results folder.
    - `fmt`: `"mat"` (one MATLAB file with every variable, coordinate, attribute and metric)
        or `"csv"` (one wide table per variable, and the index `variables.csv`).
    - `out`: the folder to write into; by default `<folder>/export`. Files of the same name
        there are replaced.

    **Returns:** the paths written. Raises [`mascot.MascotError`][] when `folder` is not a
    results folder or `fmt` is not a format, before anything is written.
    """
    from ._io import METRICS, TRAJECTORY, read_results

    if fmt not in FORMATS:
        raise MascotError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    source = Path(folder).expanduser()
    if not all((source / f).is_file() for f in (TRAJECTORY, METRICS)):
        raise MascotError(
            f"{str(folder)!r} is not a results folder (it needs {TRAJECTORY} and {METRICS}); "
            "give a folder written by mascot run, reproduce or ensemble"
        )
    ds, metrics = read_results(source)
    target = source / EXPORT_DIR if out is None else Path(out)
    target = target.expanduser()
    if target.exists() and not target.is_dir():
        raise MascotError(f"{str(target)!r} exists and is not a folder")
    stem = source.resolve().name or "results"
    written: list[Path] = []
    if fmt == "mat":
        from scipy.io import savemat

        content = mat_content(ds, metrics)
        target.mkdir(parents=True, exist_ok=True)
        path = target / f"{_matlab_name(stem)}.mat"
        write_file(
            path,
            lambda handle: savemat(handle, content, long_field_names=True, do_compression=True),
            binary=True,
        )
        return [path]
    tables = csv_tables(ds)
    target.mkdir(parents=True, exist_ok=True)
    for name, _entry, header, rows in tables:
        path = target / f"{name}.csv"
        _write_csv(path, header, rows)
        written.append(path)
    index = [entry for _, entry, _, _ in tables]
    fields = list(index[0]) if index else ["file"]
    path = target / INDEX
    _write_csv(path, fields, [[e[f] for f in fields] for e in index])
    written.append(path)
    return written
