"""Writing and reading a run's output folder.

An output folder holds `trajectory.nc` (the simulation Dataset, netCDF4), `metrics.json`
(strict JSON; `null` stands for a non-finite number), `scenario.toml` (the scenario text as
given), one `<name>.png` per figure and the marker file `.mascot-output`. It is written
atomically: everything goes into a temporary folder beside the destination
(`.<name>.tmp-<pid>-*`), which is moved into place only once complete, by one `rename` that
fails when the destination is a folder that is not empty (a concurrent run's results are never
replaced). With `force`, only a folder that holds the marker file is replaced. The folder and
its files get the permissions the umask gives. Leftovers of a killed run beside the
destination (`.<name>.tmp-<pid>-*`, `.<name>.old-<pid>-*`) are removed by the next write to the
same place once their process `<pid>` is gone.
"""

from __future__ import annotations

import errno
import json
import math
import os
import re
import secrets
import shutil
import tempfile
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # xarray and matplotlib load when results are written or read
    import xarray as xr
    from matplotlib.figure import Figure

    from ._metrics import Metrics

from ._errors import MascotError

__all__ = ["OutputDirError", "check_output_dir", "read_results", "write_file", "write_results"]

TRAJECTORY = "trajectory.nc"
METRICS = "metrics.json"
SCENARIO = "scenario.toml"
MARKER = ".mascot-output"  # in every output folder: --force replaces only such a folder
_COMPRESSION = {"zlib": True, "complevel": 4}
_FIGURE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
_LEFTOVER = re.compile(r"(?:tmp|old|probe)-(\d+)-[A-Za-z0-9_]+")


class OutputDirError(MascotError):
    """The output folder cannot be written (it exists and is not empty, or is not a folder)."""


def _target(out: str | os.PathLike[str]) -> Path:
    if not isinstance(out, str | os.PathLike):
        raise OutputDirError(f"out must be a path (str or os.PathLike), got {out!r}.")
    path = Path(out).expanduser()
    if str(path) in ("", "."):
        raise OutputDirError(f"out must name a folder to create, got {str(out)!r}.")
    # A symlink to a folder is followed: the real folder is the one replaced.
    return path.resolve() if path.is_symlink() else path.absolute()


def _writable(path: Path) -> None:
    """Fail unless a folder can be created beside `path` (in its nearest existing ancestor),
    by creating and removing one."""
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise OutputDirError(
            f"out={str(path)!r}: its parent {str(folder)!r} exists and is not a folder."
        )
    try:
        os.rmdir(tempfile.mkdtemp(prefix=f".{path.name}.probe-{os.getpid()}-", dir=folder))
    except OSError as err:
        raise OutputDirError(
            f"out={str(path)!r} cannot be written: creating a folder in {str(folder)!r} "
            f"failed ({err.strerror or err}); choose a folder you can write to."
        ) from None


def check_output_dir(
    out: str | os.PathLike[str],
    *,
    force: bool,
    option: str = "force=True",
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> Path:
    """Check that `out` can receive results, before any work is done.

    Valid: `out` does not exist, is an empty folder, or is a non-empty folder written by
    mascot (it holds the marker file `.mascot-output`) and `force` is true; it contains none
    of the `inputs`; and a folder can be created beside it (checked by creating and removing
    one).

    **Arguments:**

    - `out`: the output folder.
    - `force`: whether a non-empty folder written by mascot may be replaced.
    - `option`: how the error message names the switch that replaces a non-empty folder
        (`force=True` in Python, `--force` on the command line).
    - `inputs`: the files the run reads (a scenario file): `out` may not contain them.

    **Returns:** the absolute path of `out`. Raises `OutputDirError` when `out` cannot receive
    results.
    """
    path = _target(out)
    real = path.resolve()
    for given in inputs:
        source = Path(given).expanduser().resolve()
        if real == source or real in source.parents:
            raise OutputDirError(
                f"out={str(path)!r} contains the input {str(given)!r}; choose an output "
                "folder that does not hold the files the run reads."
            )
    if path.exists():
        if not path.is_dir():
            raise OutputDirError(
                f"out={str(path)!r} exists and is not a folder; give a folder path that does "
                "not exist yet, an empty folder, or remove the file."
            )
        if any(path.iterdir()):
            if not force:
                raise OutputDirError(
                    f"out={str(path)!r} is a folder that is not empty; choose a new or empty "
                    f"folder, or pass {option} to replace its content."
                )
            if not (path / MARKER).is_file():
                raise OutputDirError(
                    f"out={str(path)!r} is not empty and was not written by mascot (it has no "
                    f"{MARKER} file), so {option} does not replace it; choose a new or empty "
                    "folder."
                )
    _writable(path)
    return path


def _attr_value(value: Any) -> Any:
    """One attribute value in a form netCDF4 stores; `None` means "drop it"."""
    if value is None:
        return None
    if isinstance(value, bool | np.bool_):
        return int(value)
    if isinstance(value, str | bytes | int | float | np.number):
        return value.item() if isinstance(value, np.generic) else value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, Mapping):
        return json.dumps(_jsonable(value, "attrs", []), allow_nan=False)
    if isinstance(value, list | tuple | np.ndarray):
        array = np.asarray(value)
        if array.dtype == bool:
            return array.astype(np.int8)
        if array.dtype.kind in "iuf" and array.ndim == 1:
            return array
        if array.dtype.kind == "U" and array.ndim == 1:
            return [str(s) for s in array]
        return json.dumps(_jsonable(value, "attrs", []), allow_nan=False)
    return str(value)


def _netcdf_attrs(attrs: Mapping[str, Any]) -> dict[str, Any]:
    safe = {}
    for key, value in attrs.items():
        converted = _attr_value(value)
        if converted is not None:
            safe[str(key)] = converted
    return safe


def _jsonable(value: Any, where: str, replaced: list[str]) -> Any:
    """Convert `value` to strict JSON types; non-finite floats become None (noted in
    `replaced` by their key path)."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        if math.isfinite(value):
            return float(value)
        replaced.append(where)
        return None
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v, f"{where}.{k}", replaced) for k, v in value.items()}
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return _jsonable(value.item(), where, replaced)
    if isinstance(value, list | tuple | np.ndarray):
        return [_jsonable(v, f"{where}[{i}]", replaced) for i, v in enumerate(value)]
    raise MascotError(
        f"metrics[{where!r}] has type {type(value).__name__} ({value!r}); valid metric values "
        "are numbers, strings, booleans, None, sequences, arrays and mappings of these."
    )


def _metrics_text(metrics: Mapping[str, Any] | Metrics, complete: bool) -> str:
    from ._metrics import Metrics

    if isinstance(metrics, Metrics):
        metrics = metrics.to_dict()
    if not isinstance(metrics, Mapping):
        raise MascotError(f"metrics must be a mapping, got {type(metrics).__name__}.")
    replaced: list[str] = []
    content = {str(k): _jsonable(v, str(k), replaced) for k, v in metrics.items()}
    content["complete"] = complete
    # JSON has no NaN or infinity: each such number is written as null and its key path listed.
    content["non_finite_replaced"] = replaced
    return json.dumps(content, indent=2, allow_nan=False) + "\n"


def _write_dataset(dataset: xr.Dataset, path: Path, complete: bool) -> None:
    ds = dataset.copy(deep=False).drop_encoding()
    ds.attrs = _netcdf_attrs({**dataset.attrs, "complete": int(complete)})
    for name in ds.variables:
        ds[name].attrs = _netcdf_attrs(ds[name].attrs)
    encoding = {
        name: dict(_COMPRESSION) for name, v in ds.data_vars.items() if v.dtype.kind in "biuf"
    }
    ds.to_netcdf(path, engine="netcdf4", format="NETCDF4", encoding=encoding)


def _fsync(path: Path) -> None:
    if os.name != "posix":
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _alive(pid: int) -> bool:
    if pid <= 0 or pid == os.getpid():
        return pid > 0
    try:
        os.kill(pid, 0)  # signal 0: is there such a process (POSIX only)
    except ProcessLookupError:
        return False
    except OSError:  # it exists (another user's), or the question failed: keep its folder
        return True
    return True


def _remove_leftovers(parent: Path, name: str) -> None:
    """Remove `.<name>.tmp-<pid>-*`, `.<name>.old-<pid>-*` and `.<name>.probe-<pid>-*` in
    `parent` whose process `<pid>` is gone (a run killed while it wrote)."""
    if os.name != "posix":  # os.kill(pid, 0) would end the process elsewhere
        return
    prefix = f".{name}."
    try:
        entries = [e for e in os.scandir(parent) if e.name.startswith(prefix)]
    except OSError:
        return
    for entry in entries:
        match = _LEFTOVER.fullmatch(entry.name[len(prefix) :])
        if match and entry.is_dir(follow_symlinks=False) and not _alive(int(match[1])):
            shutil.rmtree(entry.path, ignore_errors=True)


def _umask() -> int:
    try:  # Linux reports it without changing it
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _apply_umask(tmp: Path) -> None:
    """Give `tmp` (made 0700 by `mkdtemp`) and its files the modes the umask gives."""
    mask = _umask()
    for file in tmp.iterdir():
        os.chmod(file, (0o777 if file.is_dir() else 0o666) & ~mask)
    os.chmod(tmp, 0o777 & ~mask)


def _move_into_place(tmp: Path, path: Path, parent: Path, force: bool) -> None:
    """Rename `tmp` to `path`: at once when `path` does not exist or is an empty folder (one
    atomic `rename`, which fails on a folder that is not empty); with `force`, a non-empty
    `path` holding the marker file is moved aside first and removed after."""
    if os.name != "posix" and path.is_dir() and not any(path.iterdir()):
        path.rmdir()  # elsewhere a rename does not replace an empty folder
    try:
        os.rename(tmp, path)
        return
    except OSError as err:
        if err.errno not in (errno.EEXIST, errno.ENOTEMPTY) or not path.is_dir():
            raise
        if not force:
            raise OutputDirError(
                f"out={str(path)!r} was written by another process while this run went on "
                "(it is no longer empty); nothing was replaced and these results were not "
                "written."
            ) from None
    old = parent / f".{path.name}.old-{os.getpid()}-{secrets.token_hex(4)}"
    os.rename(path, old)
    if not (old / MARKER).is_file():
        os.rename(old, path)
        raise OutputDirError(
            f"out={str(path)!r} was replaced while this run went on by a folder mascot did "
            f"not write (it has no {MARKER} file); nothing was replaced."
        )
    try:
        os.rename(tmp, path)
    except BaseException:
        try:
            os.rename(old, path)
        except OSError:
            if path.exists():  # another run wrote path meanwhile: its results stand
                shutil.rmtree(old, ignore_errors=True)
        raise
    shutil.rmtree(old, ignore_errors=True)


def write_results(
    out: str | os.PathLike[str],
    *,
    dataset: xr.Dataset,
    metrics: Mapping[str, Any] | Metrics,
    scenario_text: str,
    figures: Mapping[str, Figure] | None = None,
    force: bool = False,
    complete: bool = True,
    formats: tuple[str, ...] = ("png",),
    dpi: int = 120,
) -> Path:
    """Write a run's results into the folder `out`, atomically.

    **Arguments:**

    - `out`: the folder to create. It may not exist, or be empty; a non-empty folder is refused
        unless `force`, in which case its content is replaced if mascot wrote it (it holds
        the marker file `.mascot-output`).
    - `dataset`: the simulation result, written to `trajectory.nc`.
    - `metrics`: summary numbers, written to `metrics.json`: a [`mascot.Metrics`][] (its
        `to_dict()`) or a mapping. Non-finite floats become `null` and their key paths are
        listed under `"non_finite_replaced"`.
    - `scenario_text`: the scenario TOML, written verbatim to `scenario.toml`.
    - `figures`: `{name: Figure}`, each saved as `<name>.<format>` for every `formats`.
    - `force`: replace a non-empty `out` that mascot wrote.
    - `complete`: false for partial results of a diverged run; recorded as `complete` in
        `metrics.json` and in the dataset attributes.
    - `formats`: the file formats of each figure (`png`, `pdf`, `svg`), saved as
        `<name>.<format>`.
    - `dpi`: the resolution of the PNG figures, in dots per inch.

    **Returns:** the absolute path of `out`. If anything fails (or is interrupted) the
    previous content of `out` is left untouched and no temporary folder remains.
    """
    import xarray as xr
    from matplotlib.figure import Figure

    if not isinstance(dataset, xr.Dataset):
        raise MascotError(f"dataset must be an xarray.Dataset, got {type(dataset).__name__}.")
    if not isinstance(scenario_text, str):
        raise MascotError(f"scenario_text must be a str, got {type(scenario_text).__name__}.")
    figures = {} if figures is None else dict(figures)
    for name, fig in figures.items():
        if not isinstance(name, str) or not _FIGURE_NAME.fullmatch(name):
            raise MascotError(
                f"figures key {name!r} is not a valid file stem; use letters, digits, '_', "
                "'-' and '.', not starting with '.' or '-'."
            )
        if not isinstance(fig, Figure):
            raise MascotError(f"figures[{name!r}] must be a matplotlib Figure, got {fig!r}.")
    complete = bool(complete)
    text = _metrics_text(metrics, complete)
    path = check_output_dir(out, force=force)

    def fill(tmp: Path) -> None:
        _write_dataset(dataset, tmp / TRAJECTORY, complete)
        (tmp / METRICS).write_text(text, encoding="utf-8")
        (tmp / SCENARIO).write_text(scenario_text, encoding="utf-8")
        for name, fig in figures.items():
            # the figures use constrained layout: no second "tight" drawing pass needed
            for fmt in formats:
                fig.savefig(tmp / f"{name}.{fmt}", dpi=dpi)

    return write_folder(path, fill, force=force)


def write_folder(
    path: Path, fill: Callable[[Path], None], *, force: bool, what: str = "results"
) -> Path:
    """Write the output folder `path` (checked by `check_output_dir`) atomically.

    **Arguments:**

    - `path`: the folder.
    - `fill`: writes the folder's files into the temporary folder it is given, beside
      `path`; the marker file is there already.
    - `force`: replace a folder mascot wrote.
    - `what`: what the folder holds, for the message when the final move fails.

    **Returns:** `path`. The temporary folder is moved into place once every file is
    complete and synced; on any failure (or an interruption) it is removed and `path` is
    left as it was.
    """
    from ._version import __version__

    parent = path.parent
    parent.mkdir(parents=True, exist_ok=True)
    _remove_leftovers(parent, path.name)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp-{os.getpid()}-", dir=parent))
    try:
        (tmp / MARKER).write_text(f"written by mascot {__version__}\n", encoding="utf-8")
        fill(tmp)
        _apply_umask(tmp)
        for file in tmp.iterdir():
            _fsync(file)
        _fsync(tmp)
        try:
            _move_into_place(tmp, path, parent, force)
        except OutputDirError:
            raise
        except OSError as error:
            raise OutputDirError(
                f"could not move the {what} into out={str(path)!r} (did something else "
                f"write there meanwhile?): {error}"
            ) from error
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _fsync(parent)
    return path


def read_results(out: str | os.PathLike[str]) -> tuple[xr.Dataset, dict[str, Any]]:
    """Load a folder written by [`mascot.write_results`][].

    **Arguments:**

    - `out`: the results folder.

    **Returns:** `(dataset, metrics)`: the Dataset of `trajectory.nc`, loaded into memory and
    its file closed (times stay float seconds), and the content of `metrics.json`.
    """
    import xarray as xr

    path = _target(out)
    missing = [f for f in (TRAJECTORY, METRICS) if not (path / f).is_file()]
    if missing:
        raise OutputDirError(
            f"out={str(path)!r} is not a results folder: missing {', '.join(missing)}; "
            "expected a folder written by write_results."
        )
    dataset = xr.load_dataset(path / TRAJECTORY, engine="netcdf4", decode_timedelta=False)
    metrics = json.loads((path / METRICS).read_text(encoding="utf-8"))
    return dataset, metrics


def write_file(
    path: str | os.PathLike[str],
    content: str | bytes | Callable[[Any], None],
    *,
    binary: bool | None = None,
    mode_like: str | os.PathLike[str] | None = None,
) -> Path:
    """Write one file atomically: into a temporary file beside it, flushed to disk, then
    renamed over `path`, so that a reader sees the old file or the new one, never half.

    **Arguments:**

    - `path`: the file to write.
    - `content`: text, bytes, or a callable that writes into the open file.
    - `binary`: whether the file is opened in binary mode (default: unless `content` is
      text); text is UTF-8 with `newline=""`.
    - `mode_like`: a file whose permission bits the new file takes (default: the umask's).

    **Returns:** `path`. On any failure the temporary file is removed and `path` is as it was.
    """
    path = Path(path)
    binary = not isinstance(content, str) if binary is None else binary
    options = {} if binary else {"encoding": "utf-8", "newline": ""}
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb" if binary else "w", **options) as handle:
            if callable(content):
                content(handle)
            else:
                handle.write(content)
            handle.flush()
            os.fsync(handle.fileno())
        if mode_like is not None:
            shutil.copymode(mode_like, tmp)
        else:
            os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
