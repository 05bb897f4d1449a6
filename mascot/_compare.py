"""Runs side by side: the table of their key metrics and the figures that overlay them.

[`mascot.compare`][] loads each run (a folder written by `mascot run` or `mascot reproduce`,
or a result in memory) and returns a [`mascot.Comparison`][]: one label per run, its dataset,
its `metrics.json` and the row of compared metrics. With `out`, it writes a comparison folder
atomically, the way [`mascot.write_results`][] writes a run's folder (a temporary folder beside
the destination, renamed into place once complete; the marker file `.mascot-output`, so that
`force` may replace it later):

- `comparison.json`: the table, one entry per run with its label, folder and compared metrics;
- `comparison.md`: the same table in Markdown;
- `outputs.png`, `spread.png`, `inputs.png`: the figures of `mascot._plot_compare`.

A compared metric is read with its key path (`messages.lost`); a key that a run's
`metrics.json` lacks (a folder written by an older version) or that does not apply to the run
is `null` in the JSON and `–` in the tables.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._errors import MascotError
from ._keypath import escape

if TYPE_CHECKING:  # xarray and matplotlib load when runs are compared
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = ["COMPARED", "Comparison", "compare", "format_value", "write_comparison"]

COMPARISON_JSON = "comparison.json"
COMPARISON_MD = "comparison.md"
NOT_APPLICABLE = "–"  # an en dash: a metric that is missing or does not apply

# (key path in metrics.json, column heading) in table order
COMPARED: tuple[tuple[str, str], ...] = (
    ("complete", "complete"),
    ("final_spread", "final spread"),
    ("practical_bound", "practical bound"),
    ("settling_time", "settling time [s]"),
    ("peak_abs_u_max", "peak |u|"),
    ("control_energy_total", "control energy"),
    ("saturation_time_max", "saturation time [s]"),
    ("time_within_limit_max", "within limit from [s]"),
    ("messages.values_per_agent_per_second", "values/agent/s"),
    ("messages.lost", "messages lost"),
    ("controller", "controller"),
    ("solver.wall_time_s", "solver wall time [s]"),
)
_KEYS = tuple(key for key, _ in COMPARED)


def lookup(metrics: Mapping[str, Any], key: str) -> Any:
    """The value of the key path `key` (`"messages.lost"`) in `metrics`; `None` where a part
    of the path is missing or is not a table."""
    value: Any = metrics
    for part in key.split("."):
        if not isinstance(value, Mapping):
            return None
        value = value.get(part)
    return value


def format_value(key: str, value: Any) -> str:
    """One compared metric as table text: 3 significant digits for a real number, an integer
    in full, `yes`/`no` for a flag, `never` for a settling time that is `null`, `–` for any
    other `null`."""
    if value is None:
        return "never" if key == "settling_time" else NOT_APPLICABLE
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.3g}" if math.isfinite(value) else str(value)
    if isinstance(value, str):
        return escape(value)
    return escape(json.dumps(value))


@dataclasses.dataclass(frozen=True, eq=False)
class Comparison:
    """Runs side by side, as [`mascot.compare`][] builds them. Every field holds one entry per
    run, in the order the runs were given.
    """

    labels: tuple[str, ...]
    """The runs' labels: the scenario's name (the dataset attribute `name`), made unique by
    `" (2)"`, `" (3)"`, ... where runs share one; or the labels given."""
    folders: tuple[str | None, ...]
    """The absolute path of each run's folder; `None` for a run given in memory."""
    datasets: tuple[xr.Dataset, ...] = dataclasses.field(repr=False)
    """Each run's dataset (the content of its `trajectory.nc`)."""
    metrics: tuple[dict[str, Any], ...] = dataclasses.field(repr=False)
    """Each run's metrics (the content of its `metrics.json`)."""
    rows: tuple[dict[str, Any], ...] = dataclasses.field(repr=False)
    """Each run's compared metrics, `{key path: value}` in the order of `COMPARED` (`None`
    where a key is missing or does not apply)."""

    def to_dict(self) -> dict[str, Any]:
        """The content of `comparison.json`: `metrics` (the compared key paths) and `runs`,
        one entry per run with its `label`, `folder`, scenario `name` and `metrics`
        (`{key path: value}`)."""
        from ._version import __version__

        return {
            "mascot_version": __version__,
            "metrics": list(_KEYS),
            "runs": [
                {
                    "label": label,
                    "folder": folder,
                    "name": _name(ds, metrics),
                    "metrics": dict(row),
                }
                for label, folder, ds, metrics, row in zip(
                    self.labels, self.folders, self.datasets, self.metrics, self.rows, strict=True
                )
            ],
        }

    def table(self) -> list[list[str]]:
        """The table as text: a heading row (`run` and the metrics' headings), then one row
        per run, every number formatted as in `format_value`."""
        head = ["run", *(heading for _, heading in COMPARED)]
        body = [
            [escape(label), *(format_value(key, row.get(key)) for key in _KEYS)]
            for label, row in zip(self.labels, self.rows, strict=True)
        ]
        return [head, *body]

    def markdown(self) -> str:
        """The text of `comparison.md`: the table (one row per run), the runs' folders and
        the figures."""

        def cell(text: str) -> str:
            return text.replace("\\", "\\\\").replace("|", "\\|")

        head, *body = self.table()
        align = [":---"] + [
            "---:" if key not in ("complete", "controller") else ":---:" for key in _KEYS
        ]
        lines = [
            f"# Comparison of {len(self.labels)} runs",
            "",
            "| " + " | ".join(cell(h) for h in head) + " |",
            "| " + " | ".join(align) + " |",
            *("| " + " | ".join(cell(c) for c in row) + " |" for row in body),
            "",
            f"`{NOT_APPLICABLE}`: not in the run's metrics.json, or does not apply to the run; "
            "settling time `never`: the spread does not stay within the settling band.",
            "",
            "## Runs",
            "",
        ]
        for label, folder in zip(self.labels, self.folders, strict=True):
            where = "in memory" if folder is None else f"`{escape(folder)}`"
            lines.append(f"- {cell(escape(label))}: {where}")
        lines += ["", "## Figures", ""]
        for name, what in _FIGURES:
            lines.append(f"![{what}]({name}.png)")
            lines.append("")
        return "\n".join(lines)

    def text(self) -> str:
        """The table as the terminal shows it: one line per metric, one column per run,
        aligned."""
        head, *body = self.table()
        rows = [["", *(row[0] for row in body)]]  # the runs' labels above their columns
        rows += [[head[k], *(row[k] for row in body)] for k in range(1, len(head))]
        widths = [max(len(r[k]) for r in rows) for k in range(len(rows[0]))]
        lines = []
        for r in rows:
            cells = [r[0].ljust(widths[0])]
            cells += [c.rjust(w) for c, w in zip(r[1:], widths[1:], strict=True)]
            lines.append("  ".join(cells).rstrip())
        return "\n".join(lines) + "\n"

    def figures(self) -> dict[str, Figure]:
        """The comparison's figures keyed by file stem (see
        `mascot._plot_compare.comparison_figures`)."""
        from ._plot_compare import comparison_figures

        return comparison_figures(self)


_FIGURES = (
    ("outputs", "the outputs y_i of every run"),
    ("spread", "the output spread of every run"),
    ("inputs", "the inputs u_i of every run"),
)


def _name(ds: xr.Dataset, metrics: Mapping[str, Any]) -> str | None:
    name = ds.attrs.get("name", metrics.get("name"))
    return str(name) if name is not None else None


def _unique(names: list[str]) -> list[str]:
    """`names` with each repeat made unique: `a`, `a (2)`, `a (3)`."""
    out: list[str] = []
    taken = set(names)
    seen: set[str] = set()
    for name in names:
        if name not in seen:
            seen.add(name)
            out.append(name)
            continue
        k = 2
        while f"{name} ({k})" in taken or f"{name} ({k})" in seen:
            k += 1
        seen.add(f"{name} ({k})")
        out.append(f"{name} ({k})")
    return out


def _is_path(run: Any) -> bool:
    return isinstance(run, str | os.PathLike)


def _check_folder(folder: Path, given: str) -> None:
    """Fail unless `folder` is a run's output folder (`trajectory.nc` and `metrics.json`)."""
    from ._io import METRICS, TRAJECTORY

    if not folder.exists():
        raise MascotError(f"{given}: no such folder; give the folders of runs to compare")
    if not folder.is_dir():
        raise MascotError(f"{given}: is not a folder; give the folders of runs to compare")
    missing = [f for f in (TRAJECTORY, METRICS) if not (folder / f).is_file()]
    if not missing:
        return
    what = "a folder written by mascot run or mascot reproduce"
    if (folder / COMPARISON_JSON).is_file():
        kind = " (it is a comparison's folder)"
    elif (folder / "sweep.json").is_file():
        kind = " (it is a sweep's folder)"
    else:
        kind = ""
    raise MascotError(
        f"{given}: is not a mascot run folder{kind}: missing {' and '.join(missing)}; give {what}"
    )


def _load_folder(folder: Path, given: str) -> tuple[xr.Dataset, dict[str, Any]]:
    """The dataset and metrics of a run's folder, as [`mascot.read_results`][] loads them;
    a file that cannot be read is named in a `MascotError`."""
    import xarray as xr

    from ._io import METRICS, TRAJECTORY

    def failed(name: str, err: Exception) -> MascotError:
        text = str(err).strip()
        detail = text.splitlines()[0] if text else type(err).__name__
        return MascotError(f"{given}: cannot read {name}: {detail}")

    try:
        metrics = json.loads((folder / METRICS).read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:  # UnicodeDecodeError and JSONDecodeError included
        raise failed(METRICS, err) from None
    try:
        ds = xr.load_dataset(folder / TRAJECTORY, engine="netcdf4", decode_timedelta=False)
    except (OSError, ValueError, KeyError, RuntimeError) as err:
        raise failed(TRAJECTORY, err) from None
    if not isinstance(metrics, dict):
        raise MascotError(f"{given}: metrics.json is not a table of metrics")
    _check_single(ds, metrics, given)
    return ds, metrics


def _check_single(ds: xr.Dataset, metrics: Mapping[str, Any], given: str) -> None:
    if "member" in ds.dims or "members" in metrics:
        raise MascotError(
            f"{given}: is an ensemble's folder; compare takes single runs (mascot run, "
            "mascot reproduce)"
        )
    if "time" not in ds.dims or not any(v in ds for v in ("y", "x")):
        raise MascotError(f"{given}: the dataset has no outputs over time (y or x)")


def _from_memory(run: Any, k: int) -> tuple[xr.Dataset, dict[str, Any]]:
    """A run given as a `SimulationResult` or a `(dataset, metrics)` pair."""
    import xarray as xr

    from ._io import _metrics_text
    from ._result import SimulationResult

    where = f"runs[{k}]"
    if isinstance(run, SimulationResult):
        from ._metrics import metrics as run_metrics

        ds = run.to_xarray()
        summary = json.loads(_metrics_text(run_metrics(run, dataset=ds), run.complete))
    elif isinstance(run, tuple) and len(run) == 2 and isinstance(run[0], xr.Dataset):
        from ._metrics import Metrics

        ds, given = run
        if isinstance(given, Metrics):
            given = given.to_dict()
        if not isinstance(given, Mapping):
            raise MascotError(
                f"{where}[1] must be the run's metrics (a mapping or mascot.Metrics), got "
                f"{type(given).__name__}"
            )
        complete = given.get("complete", bool(int(ds.attrs.get("complete", 1))))
        summary = json.loads(_metrics_text(given, bool(complete)))
    else:
        raise MascotError(
            f"{where} must be a run folder (a path), a mascot.SimulationResult or a pair "
            f"(dataset, metrics) as mascot.read_results returns, got {type(run).__name__}"
        )
    _check_single(ds, summary, where)
    return ds, summary


def _check_labels(labels: Sequence[str] | None, count: int, option: str) -> list[str] | None:
    if labels is None:
        return None
    if isinstance(labels, str) or not isinstance(labels, Sequence):
        raise MascotError(f"{option} must be a list of {count} labels, got {labels!r}")
    labels = list(labels)
    if len(labels) != count:
        raise MascotError(
            f"{option}: {len(labels)} label(s) given for {count} runs; give one label per run "
            "or none"
        )
    for k, label in enumerate(labels):
        if not isinstance(label, str) or not label.strip():
            raise MascotError(f"{option}[{k}] must be a non-empty text, got {label!r}")
    repeated = sorted({label for label in labels if labels.count(label) > 1})
    if repeated:
        raise MascotError(f"{option}: the label {repeated[0]!r} is given twice; labels are unique")
    return labels


def compare(
    runs: Sequence[Any],
    *,
    out: str | os.PathLike[str] | None = None,
    labels: Sequence[str] | None = None,
    force: bool = False,
    dpi: int = 120,
) -> Comparison:
    """Put runs side by side: their key metrics in one table and, with `out`, a folder with
    that table (JSON and Markdown) and figures overlaying their outputs, spreads and inputs.

    **Arguments:**

    - `runs`: two or more runs, each a folder written by `mascot run` or `mascot reproduce`
        (with `trajectory.nc` and `metrics.json`), a [`mascot.SimulationResult`][] or a pair
        `(dataset, metrics)` as [`mascot.read_results`][] returns it. A folder may be given
        once.
    - `out`: the folder to write (`comparison.json`, `comparison.md`, `outputs.png`,
        `spread.png`, `inputs.png`), atomically; `None`: write nothing. It may not be one of
        the runs' folders nor contain one, and follows the rules of
        [`mascot.write_results`][] (a new or empty folder, or with `force` a folder mascot
        wrote).
    - `labels`: one unique label per run; by default the scenario's name, made unique
        (`"example2 (2)"`).
    - `force`: replace a non-empty `out` that mascot wrote.
    - `dpi`: the resolution of the figures.

    **Returns:** a [`mascot.Comparison`][]. Raises [`mascot.MascotError`][] for fewer than two
    runs, a folder given twice or that is not a run's folder, labels that do not match the
    runs, or an `out` that cannot be written; nothing is written then.
    """
    return _compare(runs, out=out, labels=labels, force=force, dpi=dpi)


def _compare(
    runs: Sequence[Any],
    *,
    out: str | os.PathLike[str] | None,
    labels: Sequence[str] | None,
    force: bool,
    dpi: int = 120,
    option: str = "force=True",
    labels_option: str = "labels",
    given: Sequence[str] | None = None,
) -> Comparison:
    """`compare`, with the names its error messages use for the switches (`--force`,
    `--label`) and for the runs (`given`: as the user wrote them)."""
    if _is_path(runs) or not isinstance(runs, Sequence):
        raise MascotError(
            f"runs must be a list of two or more runs (folders or results), got "
            f"{type(runs).__name__}"
        )
    runs = list(runs)
    if len(runs) < 2:
        raise MascotError(
            f"compare needs at least two runs, got {len(runs)}; give two or more run folders"
        )
    names = [str(r) if _is_path(r) else f"runs[{k}]" for k, r in enumerate(runs)]
    names = list(given) if given is not None else names
    chosen = _check_labels(labels, len(runs), labels_option)
    folders: list[Path | None] = []
    for k, run in enumerate(runs):
        folder = Path(run).expanduser().resolve() if _is_path(run) else None
        if folder is not None and folder in folders:
            first = names[folders.index(folder)]
            same = "" if first == names[k] else f" (as {first} and as {names[k]})"
            raise MascotError(f"{names[k]}: the folder is given twice{same}; give each run once")
        folders.append(folder)
    target = None
    if out is not None:
        target = _check_out(out, folders, force, option)
    for folder, name in zip(folders, names, strict=True):
        if folder is not None:
            _check_folder(folder, name)
    loaded = [
        _load_folder(folder, name) if folder is not None else _from_memory(run, k)
        for k, (run, folder, name) in enumerate(zip(runs, folders, names, strict=True))
    ]
    if chosen is None:
        defaults = []
        for k, ((ds, metrics), folder) in enumerate(zip(loaded, folders, strict=True)):
            name = _name(ds, metrics) or (folder.name if folder is not None else f"run {k + 1}")
            defaults.append(name)
        chosen = _unique(defaults)
    comparison = Comparison(
        labels=tuple(chosen),
        folders=tuple(None if f is None else str(f) for f in folders),
        datasets=tuple(ds for ds, _ in loaded),
        metrics=tuple(m for _, m in loaded),
        rows=tuple({key: lookup(m, key) for key in _KEYS} for _, m in loaded),
    )
    if target is not None:
        write_comparison(comparison, target, force=force, dpi=dpi, option=option)
    return comparison


def _check_out(
    out: str | os.PathLike[str], folders: list[Path | None], force: bool, option: str
) -> Path:
    from ._io import OutputDirError, check_output_dir

    if not isinstance(out, str | os.PathLike):
        raise OutputDirError(f"out must be a path (str or os.PathLike), got {out!r}.")
    real = Path(out).expanduser().resolve()
    if real in folders:
        raise OutputDirError(
            f"out={os.fspath(out)!r} is one of the runs compared; choose another folder for "
            "the comparison"
        )
    inputs = [f for f in folders if f is not None]
    return check_output_dir(out, force=force, option=option, inputs=inputs)


def write_comparison(
    comparison: Comparison,
    out: str | os.PathLike[str],
    *,
    force: bool = False,
    dpi: int = 120,
    option: str = "force=True",
) -> Path:
    """Write the folder of `comparison` atomically: `comparison.json`, `comparison.md`, the
    figures (PNG) and the marker file `.mascot-output`, into a temporary folder beside `out`
    that is renamed into place once complete.

    **Arguments:**

    - `comparison`: a [`mascot.Comparison`][].
    - `out`: the folder to create; a non-empty folder is refused unless `force`, and then
        replaced only if mascot wrote it.
    - `force`: replace a non-empty `out` that mascot wrote.
    - `dpi`: the resolution of the figures.
    - `option`: how error messages name the switch `force`.

    **Returns:** the absolute path of `out`. On any failure `out` is as it was and no
    temporary folder remains.
    """
    from ._io import check_output_dir, write_folder

    if not isinstance(comparison, Comparison):
        raise MascotError(f"comparison must be a Comparison, got {type(comparison).__name__}")
    inputs = [f for f in comparison.folders if f is not None]
    path = check_output_dir(out, force=force, option=option, inputs=inputs)
    table = json.dumps(comparison.to_dict(), indent=2, allow_nan=False) + "\n"
    markdown = comparison.markdown()
    figures = comparison.figures()

    def fill(tmp: Path) -> None:
        (tmp / COMPARISON_JSON).write_text(table, encoding="utf-8")
        (tmp / COMPARISON_MD).write_text(markdown, encoding="utf-8")
        for name, fig in figures.items():
            fig.savefig(tmp / f"{name}.png", dpi=dpi)

    return write_folder(path, fill, force=force, what="comparison")
