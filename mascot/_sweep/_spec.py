"""Sweep files: a base scenario, axes over its keys by key path, members at each point and the
metrics to keep (docs/sweep.md). Every point's scenario document is built and validated before
anything runs."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ScenarioError
from .._keypath import show

__all__ = ["SweepSpec", "load_sweep", "METRICS", "DEFAULT_METRICS"]

# the scalar fields of `mascot.Metrics` a sweep can keep
METRICS = (
    "final_spread",
    "initial_spread",
    "spread_reduction",
    "settling_time",
    "peak_abs_u_max",
    "t_final",
    "gamma_root",
    "settling_band",
    "practical_bound",
    "control_energy_total",
    "saturation_time_max",
    "time_within_limit_max",
)
DEFAULT_METRICS = ("final_spread", "peak_abs_u_max", "settling_time")
TOP_LEVEL = (
    "name",
    "description",
    "scenario",
    "set",
    "axes",
    "design",
    "members",
    "seed",
    "metrics",
    "points_per_task",
)
MAX_POINTS = 10_000_000
MAX_AXIS = 1_000_000


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A validated sweep.

    `axes` maps each key path to its values (a grid axis) or, for a space-filling design, to
    the sampled values of every point; `points[p]` is point `p`'s `{key path: value}`;
    `documents[p]` its scenario document; `groups` the point indices of each structure.
    """

    source: str
    name: str
    text: str
    base_text: str
    base: dict[str, Any]
    axes: dict[str, list[Any]]
    grid: bool
    members: int | None
    seed: int
    metrics: tuple[str, ...]
    points: list[dict[str, Any]]
    documents: list[dict[str, Any]]
    groups: list[list[int]]
    points_per_task: int | None
    spec: dict[str, Any]

    @property
    def shape(self) -> tuple[int, ...]:
        """The grid's shape (one entry per axis), or `(points,)` for a space-filling design."""
        if self.grid:
            return tuple(len(v) for v in self.axes.values())
        return (len(self.points),)

    @property
    def digest(self) -> str:
        """SHA-256 of the sweep file's text and the base scenario's text."""
        h = hashlib.sha256()
        h.update(self.text.encode("utf-8"))
        h.update(b"\0")
        h.update(self.base_text.encode("utf-8"))
        return h.hexdigest()


def _fail(source: str, path: str, problem: str):
    raise ScenarioError(f"{source}: {path}: {problem}")


def _int(source: str, path: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        _fail(source, path, f"must be an integer >= {minimum}, got {show(value)}")
    return value


def _number(source: str, path: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        _fail(source, path, f"must be a finite number, got {show(value)}")
    return float(value)


def _spaced(source: str, path: str, spec: Any, kind: str) -> list[float]:
    if not isinstance(spec, list) or len(spec) != 3:
        _fail(source, path, f"is written {{{kind} = [first, last, count]}}, got {show(spec)}")
    lo = _number(source, f"{path}[0]", spec[0])
    hi = _number(source, f"{path}[1]", spec[1])
    count = _int(source, f"{path}[2]", spec[2], 1)
    if count > MAX_AXIS:
        _fail(source, f"{path}[2]", f"{count} values are more than {MAX_AXIS}")
    if kind == "logspace":
        if lo <= 0 or hi <= 0:
            _fail(source, path, f"logspace needs first and last > 0, got [{lo:g}, {hi:g}]")
        return [float(v) for v in np.geomspace(lo, hi, count)]
    return [float(v) for v in np.linspace(lo, hi, count)]


def _axis(source: str, key: str, spec: Any) -> tuple[str, Any]:
    """`("grid", values)` or `("range", (lo, hi))` of the axis `key`."""
    path = _axis_path(key)
    if isinstance(spec, list):
        if not spec:
            _fail(source, path, "is empty; give at least one value")
        if len(spec) > MAX_AXIS:
            _fail(source, path, f"{len(spec)} values are more than {MAX_AXIS}")
        return "grid", list(spec)
    if not isinstance(spec, dict) or len(spec) != 1:
        _fail(
            source,
            path,
            "must be a list of values, {linspace = [first, last, count]}, "
            f"{{logspace = [first, last, count]}} or {{range = [low, high]}}, got {show(spec)}",
        )
    ((kind, value),) = spec.items()
    if kind in ("linspace", "logspace"):
        return "grid", _spaced(source, f"{path}.{kind}", value, kind)
    if kind == "range":
        if not isinstance(value, list) or len(value) != 2:
            _fail(source, f"{path}.range", f"is written [low, high], got {show(value)}")
        lo = _number(source, f"{path}.range[0]", value[0])
        hi = _number(source, f"{path}.range[1]", value[1])
        if not lo < hi:
            _fail(source, f"{path}.range", f"needs low < high, got [{lo:g}, {hi:g}]")
        return "range", (lo, hi)
    _fail(
        source,
        path,
        f"unknown axis kind {kind!r}; one of linspace, logspace, range (or a list of values)",
    )


def _axis_path(key: str) -> str:
    """How messages name the axis `key`: `axes."design.c"`."""
    return f"axes.{json.dumps(key)}"


def _lookup(document: Mapping[str, Any], key: str) -> tuple[bool, Any]:
    from .._scenario._overrides import split_path

    node: Any = document
    for part in split_path(key):
        if isinstance(part, int):
            if not isinstance(node, list) or not 0 <= part < len(node):
                return False, None
        elif not isinstance(node, dict) or part not in node:
            return False, None
        node = node[part]
    return True, node


def _latin_hypercube(ranges: list[tuple[float, float]], samples: int, seed: int) -> np.ndarray:
    """`(samples, axes)`: one value in each of `samples` equal strata of every range, the
    strata of the axes paired by independent random permutations."""
    rng = np.random.default_rng(seed)
    out = np.empty((samples, len(ranges)))
    for k, (lo, hi) in enumerate(ranges):
        u = (rng.permutation(samples) + rng.uniform(size=samples)) / samples
        out[:, k] = lo + u * (hi - lo)
    return out


def _base(source: str, data: Mapping[str, Any], folder: Path) -> tuple[dict, str, str]:
    from .._scenario._toml import parse_text, spec_to_toml

    if "scenario" not in data:
        _fail(
            source,
            "scenario",
            'missing: give a file (scenario = "base.toml") or a [scenario] table',
        )
    value = data["scenario"]
    if isinstance(value, str):
        path = folder / value
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            why = getattr(err, "strerror", None) or "not UTF-8 text"
            _fail(source, "scenario", f"cannot read {value!r} (relative to the sweep file): {why}")
        try:
            return parse_text(text, source=str(path)), text, str(path)
        except ScenarioError as err:
            _fail(source, "scenario", str(err))
    if isinstance(value, dict):
        return dict(value), spec_to_toml(value), f"{source}: scenario"
    _fail(source, "scenario", f"must be a file name or a table, got {show(value)}")


def _structure(point: Mapping[str, Any]) -> str:
    """The values of a point that may change the compiled model: every axis outside
    `initial.` (initial values are inputs of the compiled program; design constants, graph
    and agents are part of it)."""
    return json.dumps({k: v for k, v in point.items() if not k.startswith("initial.")})


def load_sweep(source: str | Path | Mapping[str, Any], *, validate: bool = True) -> SweepSpec:
    """Read and validate a sweep: a sweep file's path or its parsed table.

    **Arguments:**

    - `source`: the sweep file (TOML) or the table it would hold (a `scenario` path in a
      table is relative to the current folder).
    - `validate`: build and check every point's scenario document (no simulation).

    **Returns:** a `SweepSpec`. Raises [`mascot.ScenarioError`][] with one line
    `"{file}: {key path}: {problem}"` when the sweep or one of its points is invalid.
    """
    if isinstance(source, Mapping):
        data, text, name, folder = (
            dict(source),
            json.dumps(source, sort_keys=True),
            "<sweep>",
            Path(),
        )
    else:
        path = Path(source)
        name, folder = str(path), path.parent
        try:
            raw = path.read_bytes()
        except OSError as err:
            raise ScenarioError(f"{name}: cannot read: {err.strerror}") from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise ScenarioError(f"{name}: not UTF-8 text; save it as UTF-8") from None
        if not text.strip():
            raise ScenarioError(f"{name}: the file is empty; a sweep needs scenario and [axes]")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise ScenarioError(f"{name}: invalid TOML: {str(err).splitlines()[0]}") from None
    src = name
    for key in data:
        if key not in TOP_LEVEL:
            _fail(src, key, f"unknown key; a sweep file has {', '.join(TOP_LEVEL)}")
    base, base_text, base_source = _base(src, data, folder)
    fixed = data.get("set", {})
    if not isinstance(fixed, dict):
        _fail(src, "set", f"must be a table of key paths and values, got {show(fixed)}")
    axes_in = data.get("axes")
    if axes_in is None:
        _fail(src, "axes", 'missing: give at least one axis, e.g. "design.c" = [1, 2, 5]')
    if not isinstance(axes_in, dict) or not axes_in:
        _fail(src, "axes", f"must be a non-empty table of key paths, got {show(axes_in)}")

    from .._scenario._overrides import apply_overrides, split_path

    try:
        base = apply_overrides(base, fixed)
    except ScenarioError as err:
        _fail(src, "set", str(err))
    kinds: dict[str, tuple[str, Any]] = {}
    for key, spec in axes_in.items():
        try:
            split_path(key)
        except ScenarioError as err:
            _fail(src, "axes", str(err))
        kinds[key] = _axis(src, key, spec)
    ranges = [k for k, (kind, _) in kinds.items() if kind == "range"]
    design = data.get("design")
    if design is not None or ranges:
        if design is None:
            _fail(src, _axis_path(ranges[0]), "a range axis needs [design] latin_hypercube")
        if not isinstance(design, dict) or set(design) != {"latin_hypercube"}:
            _fail(src, "design", "must be a table with latin_hypercube = {samples = N, seed = S}")
        lhs = design["latin_hypercube"]
        if not isinstance(lhs, dict) or set(lhs) - {"samples", "seed"} or "samples" not in lhs:
            _fail(src, "design.latin_hypercube", "is written {samples = N, seed = S}")
        samples = _int(src, "design.latin_hypercube.samples", lhs["samples"], 1)
        if samples > MAX_POINTS:
            _fail(src, "design.latin_hypercube.samples", f"is more than {MAX_POINTS}")
        lhs_seed = _int(src, "design.latin_hypercube.seed", lhs.get("seed", 0), 0)
        grids = [k for k, (kind, _) in kinds.items() if kind == "grid"]
        if grids:
            _fail(src, _axis_path(grids[0]), "with [design] latin_hypercube every axis is a range")
        for key in ranges:
            found, value = _lookup(base, key)
            if found and (isinstance(value, bool) or not isinstance(value, int | float)):
                _fail(
                    src,
                    _axis_path(key),
                    f"a Latin hypercube needs a numeric key; the scenario's value is {show(value)}",
                )
        table = _latin_hypercube([kinds[k][1] for k in ranges], samples, lhs_seed)
        axes = {k: [float(v) for v in table[:, j]] for j, k in enumerate(ranges)}
        points = [{k: axes[k][p] for k in ranges} for p in range(samples)]
        grid = False
    else:
        axes = {k: v for k, (_, v) in kinds.items()}
        total = math.prod(len(v) for v in axes.values())
        if total > MAX_POINTS:
            _fail(src, "axes", f"the grid has {total} points, more than {MAX_POINTS}")
        points = [dict(zip(axes, combo, strict=True)) for combo in _product(list(axes.values()))]
        grid = True
    members = data.get("members")
    if members is not None:
        members = _int(src, "members", members, 1)
        if members * len(points) > MAX_POINTS:
            _fail(
                src, "members", f"{members} x {len(points)} points are more than {MAX_POINTS} runs"
            )
    seed = _int(src, "seed", data.get("seed", 0), 0)
    metrics = data.get("metrics", list(DEFAULT_METRICS))
    if not isinstance(metrics, list) or not metrics:
        _fail(src, "metrics", f"must be a non-empty list of metric names, got {show(metrics)}")
    for k, m in enumerate(metrics):
        if m not in METRICS:
            _fail(src, f"metrics[{k}]", f"unknown metric {show(m)}; one of {', '.join(METRICS)}")
    if len(set(metrics)) != len(metrics):
        _fail(src, "metrics", "names a metric twice")
    ppt = data.get("points_per_task")
    if ppt is not None:
        ppt = _int(src, "points_per_task", ppt, 1)
    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            _fail(src, key, f"must be a string, got {show(data[key])}")

    documents: list[dict[str, Any]] = []
    for point in points:
        try:
            documents.append(apply_overrides(base, point))
        except ScenarioError as err:
            _fail(src, f"axes ({_describe(point)})", str(err))
    if validate:
        _validate(src, axes, grid, points, documents, members)
    groups: dict[str, list[int]] = {}
    for p, point in enumerate(points):
        groups.setdefault(_structure(point), []).append(p)
    return SweepSpec(
        source=src,
        name=str(data.get("name", Path(name).stem if name != "<sweep>" else "sweep")),
        text=text,
        base_text=base_text,
        base=base,
        axes=axes,
        grid=grid,
        members=members,
        seed=seed,
        metrics=tuple(metrics),
        points=points,
        documents=documents,
        groups=list(groups.values()),
        points_per_task=ppt,
        spec=data,
    )


def _product(values: list[list[Any]]):
    import itertools

    return itertools.product(*values)


def _describe(point: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} = {show(v)}" for k, v in point.items())


def _validate(src, axes, grid, points, documents, members) -> None:
    """Resolve every point's document (validation, no simulation); a grid's axis values are
    first checked one at a time so that the message names the value."""
    from .._scenario._load import resolve_scenario
    from .._scenario._overrides import apply_overrides

    if grid:
        base = documents[0]
        for key, values in axes.items():
            for k, value in enumerate(values):
                doc = apply_overrides(base, {key: value})
                where = f"{_axis_path(key)}[{k}] = {show(value)}"
                resolve_scenario(doc, source=f"{src}: {where}")
    seen: set[str] = set()
    for point, doc in zip(points, documents, strict=True):
        key = json.dumps(point, sort_keys=True)
        if key in seen:
            continue
        seen.add(key)
        resolve_scenario(doc, source=f"{src}: point ({_describe(point)})")
    if members is not None:
        init = documents[0].get("initial", {})
        if isinstance(init, dict):
            x0, xi0 = init.get("x0"), init.get("xi0", "x0")
            if not isinstance(x0, dict) and not isinstance(xi0, dict):
                _fail(
                    src,
                    "members",
                    "the scenario's initial.x0 is fixed, so every member would be the same run; "
                    'draw it (set."initial.x0" = {uniform = [low, high]})',
                )
