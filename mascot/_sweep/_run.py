"""Running a sweep on Dask distributed: tasks of points of one structure submitted to a
client, each finished task's results written at once (`DIR/parts/`), the collected results
as an `xarray.Dataset` (`DIR/sweep.nc`, `DIR/sweep.json`)."""

from __future__ import annotations

import json
import logging
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from .._errors import MascotError, ScenarioError
from .._io import write_file
from ._spec import SweepSpec, load_sweep

__all__ = ["sweep", "plan_tasks", "TASKS_PER_WORKER"]

# tasks per worker when the points per task are chosen automatically
TASKS_PER_WORKER = 4
EXTRA = 'mascot sweep needs Dask distributed: pip install "mascot[sweep]"'
LOCK = "sweep.lock.json"


def _dask():
    try:
        import distributed
    except ImportError:
        raise MascotError(EXTRA) from None
    return distributed


def local_cluster(workers: int | None = None):
    """A `dask.distributed.LocalCluster` of `workers` one-thread worker processes (default:
    one per core this process may use), each running JAX's CPU client on one thread
    (`PJRT_NPROC=1`), with its dashboard on a free port."""
    from .._runtime._xla import cores

    return _dask().LocalCluster(
        n_workers=workers or cores(),
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        env={"PJRT_NPROC": "1"},
        silence_logs=logging.ERROR,
    )


def plan_tasks(spec: SweepSpec, missing: set[int], workers: int) -> list[list[int]]:
    """The tasks of the points `missing`: each holds points of one structure, at most
    `points_per_task` of them (default: the points split into `TASKS_PER_WORKER` tasks per
    worker, `ceil(points / (TASKS_PER_WORKER * workers))`)."""
    size = spec.points_per_task or max(
        1, math.ceil(len(missing) / (TASKS_PER_WORKER * max(workers, 1)))
    )
    tasks = []
    for group in spec.groups:
        todo = [p for p in group if p in missing]
        for k in range(0, len(todo), size):
            tasks.append(todo[k : k + size])
    return tasks


def _prepare(out: Path, spec: SweepSpec, force: bool) -> dict[int, dict[str, Any]]:
    """Check `out` and return the point results already written there."""
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"{out}: exists and is not a folder")
    lock = out / LOCK
    if out.is_dir() and any(out.iterdir()) and not lock.exists() and not force:
        raise ScenarioError(
            f"{out}: a folder that is not empty and holds no sweep; choose a new folder or "
            "pass --force"
        )
    done: dict[int, dict[str, Any]] = {}
    if lock.exists():
        try:
            held = json.loads(lock.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            held = {}
        if held.get("digest") != spec.digest and not force:
            raise ScenarioError(
                f"{out}: holds results of a different sweep file or base scenario; pass "
                "--force to start again"
            )
        if held.get("digest") == spec.digest:
            for part in sorted((out / "parts").glob("task-*.json")):
                try:
                    content = json.loads(part.read_text(encoding="utf-8"))
                except (OSError, ValueError):
                    continue
                for entry in content["points"]:
                    done[int(entry["point"])] = entry
        else:  # --force on a changed sweep: start again
            for part in (out / "parts").glob("task-*.json"):
                part.unlink()
    return done


def _lock(out: Path, spec: SweepSpec) -> None:
    (out / "parts").mkdir(parents=True, exist_ok=True)
    write_file(
        out / LOCK,
        json.dumps({"digest": spec.digest, "source": spec.source, "points": len(spec.points)}),
    )


class _Progress:
    """Points done, failed, rate and ETA: one line redrawn on a terminal, plain lines (at most
    every few seconds) otherwise."""

    def __init__(self, total: int, already: int, quiet: bool, stream=None):
        self.total, self.done, self.failed = total, already, 0
        self.already = already
        self.quiet = quiet
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.start = time.perf_counter()
        self.last = 0.0
        self.printed = -1

    def line(self) -> str:
        elapsed = time.perf_counter() - self.start
        new = self.done - self.already
        rate = new / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = f"{left / rate:.0f} s" if rate > 0 else "-"
        return (
            f"points {self.done}/{self.total} done, {self.failed} failed, "
            f"{rate:.2f} points/s, ETA {eta}"
        )

    def update(self, points: int, failed: int, final: bool = False) -> None:
        self.done += points
        self.failed += failed
        if self.quiet:
            return
        now = time.perf_counter()
        if self.tty:
            self.stream.write("\r" + self.line() + "\033[K" + ("\n" if final else ""))
            self.stream.flush()
        elif (final and self.printed != self.done) or (not final and now - self.last >= 5.0):
            self.stream.write(self.line() + "\n")
            self.stream.flush()
            self.last, self.printed = now, self.done


def _point_failed(entry: Mapping[str, Any]) -> bool:
    return entry.get("failed") is not None


def sweep(
    path_or_spec: str | os.PathLike[str] | Mapping[str, Any] | SweepSpec,
    *,
    client=None,
    workers: int | None = None,
    out: str | os.PathLike[str] | None = None,
    force: bool = False,
    quiet: bool = True,
    say: Callable[[str], None] | None = None,
):
    """Run a sweep on Dask distributed and return its results.

    **Arguments:**

    - `path_or_spec`: a sweep file (docs/sweep.md), its parsed table, or a `SweepSpec`.
    - `client`: a `distributed.Client`; by default a `LocalCluster` of `workers` processes
      of one thread each is started and closed again.
    - `workers`: the worker processes of the default cluster (default: the CPU cores).
    - `out`: a folder for the results (`parts/`, `sweep.nc`, `sweep.json`, `sweep.lock.json`);
      a second call on the same folder runs only the points still missing.
    - `force`: start again in an `out` that holds the results of a different sweep.
    - `quiet`: no progress lines on stderr.
    - `say`: called with messages for the user (the dashboard address).

    **Returns:** an `xarray.Dataset`: one dimension per grid axis (or `point` for a
    space-filling design), a `member` dimension when the sweep has members; the kept metrics
    and `complete` as variables; the sweep file and the base scenario as attributes.
    """
    spec = path_or_spec if isinstance(path_or_spec, SweepSpec) else load_sweep(path_or_spec)
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise MascotError(f"workers must be an integer >= 1, got {workers!r}")
    target = None if out is None else Path(out).absolute()
    done = _prepare(target, spec, force) if target is not None else {}
    distributed = _dask()
    if target is not None:
        _lock(target, spec)
    own = client is None
    cluster = None
    started = time.perf_counter()
    if own:
        cluster = local_cluster(workers)
        client = distributed.Client(cluster)
    try:
        if say is not None:
            say(f"dashboard: {client.dashboard_link}")
        n_workers = max(1, len(client.scheduler_info().get("workers", {})) or (workers or 1))
        results = dict(done)
        missing = {p for p in range(len(spec.points)) if p not in done}
        tasks = plan_tasks(spec, missing, n_workers)
        progress = _Progress(len(spec.points), len(done), quiet)
        failed_tasks: list[tuple[list[int], str]] = []
        if tasks:
            _submit_all(distributed, client, spec, tasks, target, results, progress, failed_tasks)
        for points, reason in failed_tasks:
            for p in points:
                results[p] = {"point": p, "failed": reason}
        progress.update(0, 0, final=True)
    finally:
        if own:
            client.close()
            cluster.close()
    wall = time.perf_counter() - started
    from ._result import assemble, summary

    ds = assemble(spec, results)
    info = summary(spec, results, wall)
    if target is not None:
        from .._io import _netcdf_attrs

        fd, tmp = tempfile.mkstemp(prefix=".sweep.nc.", dir=target)
        os.close(fd)
        try:
            out_ds = ds.copy()
            out_ds.attrs = _netcdf_attrs(ds.attrs)
            out_ds.to_netcdf(tmp)
            os.replace(tmp, target / "sweep.nc")
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        write_file(target / "sweep.json", json.dumps(info, indent=2) + "\n")
    ds.attrs["wall_time_s"] = wall
    return ds


def _submit_all(distributed, client, spec, tasks, target, results, progress, failed_tasks):
    from ._task import run_task

    futures = {}
    for task in tasks:
        key = f"mascot-sweep-{spec.digest[:12]}-{task[0]:06d}-{len(task)}"
        fut = client.submit(
            run_task,
            task,
            [spec.documents[p] for p in task],
            members=spec.members,
            seed=spec.seed,
            metrics=spec.metrics,
            source=spec.source,
            key=key,
            pure=False,
        )
        futures[fut] = task
    seen: set[str] = set()
    for fut in distributed.as_completed(list(futures)):
        task = futures[fut]
        if fut.key in seen:  # a result recomputed after its worker died: already written
            continue
        seen.add(fut.key)
        try:
            content = fut.result()
        except Exception as err:  # the task itself failed (e.g. killed worker, too often)
            reason = f"{type(err).__name__}: {err}".splitlines()[0]
            failed_tasks.append((task, reason))
            progress.update(len(task), len(task))
            continue
        content["task"] = task
        if target is not None:
            # named by the task's first point: written once; a repeat writes the same content
            write_file(
                target / "parts" / f"task-{task[0]:06d}.json",
                json.dumps(content, sort_keys=True),
            )
        failed = 0
        for entry in content["points"]:
            results[int(entry["point"])] = entry
            failed += _point_failed(entry) or not all(entry.get("complete", [False]))
        progress.update(len(task), failed)
