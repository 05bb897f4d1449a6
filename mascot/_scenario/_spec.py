"""Scenario files: a TOML document turned into a :class:`Scenario`, and back.

Top-level keys (see ``docs/scenario.md``): ``name``, ``description``, ``t1``, ``seed`` and the
tables ``[output]``, ``[solver]``, ``[graph]``, ``[agents]``, ``[design]``, ``[initial]``. Every
error names the file, the key path and the value received, in one line.
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from .._design._backstepping import BacksteppingDesign
from .._epsilon import EPSILON_KINDS
from .._errors import MascotError, ScenarioError
from .._graph import Topology
from .._library import AGENT_KINDS
from .._network import Network
from .._nussbaum import NUSSBAUM_KINDS
from .._reference import ReferenceGenerator
from .._simulate import output_grid
from .._solver._rosenbrock import RosenbrockW
from ._scenario import Scenario

MAX_OUTPUT_POINTS = 1_000_000
TOP_LEVEL = {
    "name",
    "description",
    "t1",
    "seed",
    "output",
    "solver",
    "graph",
    "agents",
    "design",
    "initial",
}


class _Ctx:
    """Where we are in the file, for error messages."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, path: str, message: str):
        raise ScenarioError(f"{self.source}: {path}: {message}")


def _table(ctx: _Ctx, data: Mapping, key: str, path: str, *, required: bool = False) -> dict:
    if key not in data:
        if required:
            ctx.fail(path or key, "missing (required)")
        return {}
    value = data[key]
    if not isinstance(value, dict):
        ctx.fail(_join(path, key), f"must be a table, got {type(value).__name__} {value!r}")
    return value


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _unknown(ctx: _Ctx, table: Mapping, allowed: set[str], path: str) -> None:
    for key in table:
        if key not in allowed:
            where = _join(path, key)
            ctx.fail(where, f"unknown key; allowed here: {', '.join(sorted(allowed))}")


def _number(ctx, value, path, *, positive=False, integer=False, nonzero=False, minimum=None):
    if isinstance(value, bool) or not isinstance(value, int | float):
        ctx.fail(path, f"must be a number, got {type(value).__name__} {value!r}")
    if integer and not isinstance(value, int):
        ctx.fail(path, f"must be an integer, got {value!r}")
    if not math.isfinite(value):
        ctx.fail(path, f"must be finite, got {value!r}")
    if positive and not value > 0:
        ctx.fail(path, f"must be > 0, got {value!r}")
    if nonzero and value == 0:
        ctx.fail(path, "must be nonzero, got 0")
    if minimum is not None and value < minimum:
        ctx.fail(path, f"must be >= {minimum}, got {value!r}")
    return value


def _vector(ctx, value, path, *, length=None, positive=False) -> list[float]:
    if isinstance(value, int | float) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list):
        ctx.fail(path, f"must be a list of numbers, got {type(value).__name__} {value!r}")
    if length is not None and len(value) != length:
        ctx.fail(path, f"must have {length} entries, got {len(value)}")
    return [_number(ctx, v, f"{path}[{k}]", positive=positive) for k, v in enumerate(value)]


def _matrix(ctx, value, path, shape) -> np.ndarray:
    if not isinstance(value, list) or len(value) != shape[0]:
        got = len(value) if isinstance(value, list) else type(value).__name__
        ctx.fail(path, f"must be a list of {shape[0]} rows (one per agent), got {got}")
    rows = [_vector(ctx, row, f"{path}[{i}]", length=shape[1]) for i, row in enumerate(value)]
    return np.asarray(rows, dtype=float)


def _draw(ctx, value, path, rng, size):
    """A number, or ``{uniform = [lo, hi]}`` drawn from the scenario's seed."""
    if isinstance(value, dict):
        _unknown(ctx, value, {"uniform"}, path)
        if "uniform" not in value:
            ctx.fail(path, "a random value needs uniform = [low, high]")
        lo, hi = _vector(ctx, value["uniform"], _join(path, "uniform"), length=2)
        if not lo < hi:
            ctx.fail(_join(path, "uniform"), f"needs low < high, got [{lo}, {hi}]")
        if rng is None:
            ctx.fail(path, "a random value needs a seed (top-level key seed)")
        return rng.uniform(lo, hi, size=size)
    return None


# -- sections -------------------------------------------------------------------------------


def _graph(ctx, data) -> Topology:
    g = _table(ctx, data, "graph", "", required=True)
    _unknown(ctx, g, {"n", "edges", "adjacency"}, "graph")
    try:
        if "edges" in g and "adjacency" in g:
            ctx.fail("graph", "give either edges or adjacency, not both")
        if "adjacency" in g:
            return Topology.from_adjacency(np.asarray(g["adjacency"], dtype=float))
        if "edges" not in g:
            ctx.fail("graph", "missing edges (a list of [j, i] or [j, i, weight]: i hears j)")
        edges = g["edges"]
        if not isinstance(edges, list) or not all(isinstance(e, list) for e in edges):
            ctx.fail("graph.edges", f"must be a list of [j, i] or [j, i, weight], got {edges!r}")
        for k, e in enumerate(edges):
            if len(e) not in (2, 3):
                ctx.fail(f"graph.edges[{k}]", f"must be [j, i] or [j, i, weight], got {e!r}")
            for q, v in enumerate(e[:2]):
                _number(ctx, v, f"graph.edges[{k}][{q}]", integer=True)
        n = g.get("n")
        if n is not None:
            _number(ctx, n, "graph.n", integer=True, minimum=1)
        return Topology.from_edges([tuple(e) for e in edges], n=n)
    except ScenarioError:
        raise
    except (MascotError, ValueError, TypeError) as err:
        ctx.fail("graph", str(err))


def _agents(ctx, data, n: int):
    a = data.get("agents")
    if a is None:
        ctx.fail("agents", "missing (required): a table with kind = ... for all agents")
    if isinstance(a, dict):
        entries = [dict(a, index=i) for i in range(1, n + 1)]
        paths = ["agents"] * n
    elif isinstance(a, list):
        if len(a) != n:
            ctx.fail("agents", f"lists {len(a)} agents but the graph has n = {n}")
        entries, paths = [], []
        for i, entry in enumerate(a):
            if not isinstance(entry, dict):
                ctx.fail(f"agents[{i}]", f"must be a table, got {entry!r}")
            entries.append(dict({"index": i + 1}, **entry))
            paths.append(f"agents[{i}]")
    else:
        ctx.fail("agents", f"must be a table or an array of tables, got {type(a).__name__}")
    agents = []
    for entry, path in zip(entries, paths, strict=True):
        agents.append(_agent(ctx, entry, path))
    return agents


AgentBuilder = Callable[[_Ctx, dict, str], Any]
_BUILDERS: dict[str, AgentBuilder] = {}


def register_agent_kind(kind: str, builder: AgentBuilder) -> None:
    """Make ``kind = "<kind>"`` available in ``[agents]``."""
    _BUILDERS[kind] = builder


def _builtin(ctx, entry, path):
    kind = entry["kind"]
    _unknown(ctx, entry, {"kind", "index"}, path)
    index = _number(ctx, entry["index"], _join(path, "index"), integer=True, minimum=1)
    try:
        return AGENT_KINDS[kind](index)
    except MascotError as err:
        ctx.fail(path, str(err))


for _kind in AGENT_KINDS:
    register_agent_kind(_kind, _builtin)


def _agent(ctx, entry, path):
    kind = entry.get("kind")
    if kind is None:
        ctx.fail(path, f"missing kind; one of {', '.join(sorted(_BUILDERS))}")
    if kind not in _BUILDERS:
        ctx.fail(
            _join(path, "kind"),
            f"unknown agent kind {kind!r}; one of {', '.join(sorted(_BUILDERS))}",
        )
    return _BUILDERS[kind](ctx, entry, path)


def _strategy(ctx, value, path, kinds: Mapping[str, type], default: str):
    if value is None:
        return kinds[default]()
    if isinstance(value, str):
        value = {"kind": value}
    if not isinstance(value, dict) or "kind" not in value:
        ctx.fail(path, f"must be a kind name or a table with kind = one of {sorted(kinds)}")
    kind = value["kind"]
    if kind not in kinds:
        ctx.fail(_join(path, "kind"), f"unknown kind {kind!r}; one of {', '.join(sorted(kinds))}")
    params = {k: v for k, v in value.items() if k != "kind"}
    cls = kinds[kind]
    allowed = set(cls.__dataclass_fields__)
    _unknown(ctx, params, allowed | {"kind"}, path)
    for k, v in params.items():
        _number(ctx, v, _join(path, k))
    try:
        return cls(**params)
    except MascotError as err:
        ctx.fail(path, str(err))


def _design(ctx, data, m: int):
    d = _table(ctx, data, "design", "", required=True)
    _unknown(
        ctx,
        d,
        {"c", "mu", "rho", "lambda", "known_gains", "nussbaum", "epsilon", "root_gamma"},
        "design",
    )
    for key in ("c", "mu", "rho", "lambda"):
        if key not in d:
            ctx.fail(f"design.{key}", "missing (required)")
    vals = {k: _vector(ctx, d[k], f"design.{k}", positive=True) for k in ("c", "mu", "rho")}
    for k, v in vals.items():
        if len(v) not in (1, m):
            ctx.fail(f"design.{k}", f"must have 1 or m = {m} entries, got {len(v)}")
    lam = _vector(ctx, d["lambda"], "design.lambda", length=m, positive=True)
    known = _vector(ctx, d.get("known_gains", []), "design.known_gains")
    for k, g in enumerate(known):
        if g == 0:
            ctx.fail(f"design.known_gains[{k}]", "must be nonzero (a gain of 0 cannot be known)")
    try:
        design = BacksteppingDesign(
            vals["c"],
            vals["mu"],
            vals["rho"],
            known_gains=known,
            nussbaum=_strategy(
                ctx, d.get("nussbaum"), "design.nussbaum", NUSSBAUM_KINDS, "squared_cosine"
            ),
            epsilon=_strategy(
                ctx, d.get("epsilon"), "design.epsilon", EPSILON_KINDS, "exponential"
            ),
        )
        reference = ReferenceGenerator(lam)
    except ScenarioError:
        raise
    except MascotError as err:
        ctx.fail("design", str(err))
    return design, reference, d.get("root_gamma")


def _solver(ctx, data) -> RosenbrockW:
    s = _table(ctx, data, "solver", "")
    _unknown(ctx, s, {"rtol", "atol", "max_steps"}, "solver")
    kw = {}
    for key in ("rtol", "atol"):
        if key in s:
            kw[key] = float(_number(ctx, s[key], f"solver.{key}", positive=True))
    if "max_steps" in s:
        kw["max_steps"] = _number(ctx, s["max_steps"], "solver.max_steps", integer=True, minimum=1)
    return RosenbrockW(**kw)


def _output(ctx, data, t1: float) -> tuple[np.ndarray, dict]:
    o = _table(ctx, data, "output", "")
    _unknown(ctx, o, {"dt", "points", "times"}, "output")
    if len(o) > 1:
        ctx.fail("output", f"give one of dt, points or times, got {sorted(o)}")
    if "dt" in o:
        dt = _number(ctx, o["dt"], "output.dt", positive=True)
        count = t1 / dt + 1
        if count > MAX_OUTPUT_POINTS:
            ctx.fail(
                "output.dt", f"{dt} gives {count:.3g} output times; at most {MAX_OUTPUT_POINTS}"
            )
        grid = np.arange(0.0, t1 + 0.5 * dt, dt)
        grid[-1] = min(grid[-1], t1)
        return grid, {"dt": dt}
    if "points" in o:
        pts = _number(ctx, o["points"], "output.points", integer=True, minimum=2)
        if pts > MAX_OUTPUT_POINTS:
            ctx.fail("output.points", f"{pts} output times; at most {MAX_OUTPUT_POINTS}")
        return np.linspace(0.0, t1, pts), {"points": pts}
    if "times" in o:
        times = _vector(ctx, o["times"], "output.times")
        try:
            return output_grid(0.0, t1, times), {"times": times}
        except MascotError as err:
            ctx.fail("output.times", str(err))
    grid = output_grid(0.0, t1, None)
    return grid, {"points": int(grid.size)}


def scenario_from_dict(data: Mapping[str, Any], *, source: str = "<scenario>") -> Scenario:
    """Validate a scenario document (the parsed TOML) and build the :class:`Scenario`."""
    ctx = _Ctx(source)
    if not isinstance(data, Mapping):
        ctx.fail("(top level)", "must be a table")
    _unknown(ctx, data, TOP_LEVEL, "")
    spec = copy.deepcopy(dict(data))
    name = data.get("name", Path(source).stem if source != "<scenario>" else "scenario")
    if not isinstance(name, str) or not name:
        ctx.fail("name", f"must be a non-empty string, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        ctx.fail("description", f"must be a string, got {description!r}")
    if "t1" not in data:
        ctx.fail("t1", "missing (required): the final time in seconds")
    t1 = float(_number(ctx, data["t1"], "t1", positive=True))
    seed = data.get("seed")
    if seed is not None:
        _number(ctx, seed, "seed", integer=True, minimum=0)
    rng = np.random.default_rng(seed) if seed is not None else None
    topology = _graph(ctx, data)
    n = topology.n
    agents = _agents(ctx, data, n)
    m = agents[0].order
    for i, a in enumerate(agents, start=1):
        if a.order != m:
            ctx.fail("agents", f"agent {i} has order {a.order}, agent 1 has order {m}")
    design, reference, root_gamma = _design(ctx, data, m)
    init = _table(ctx, data, "initial", "", required=True)
    _unknown(ctx, init, {"x0", "xi0"}, "initial")
    if "x0" not in init:
        ctx.fail("initial.x0", "missing (required): one row [x_1, ..., x_m] per agent")
    x0 = _matrix(ctx, init["x0"], "initial.x0", (n, m))
    draws: dict[str, Any] = {}
    xi_spec = init.get("xi0", "x0")
    if xi_spec == "x0":
        xi0 = x0.copy()
    elif isinstance(xi_spec, dict):
        xi1 = _draw(ctx, xi_spec, "initial.xi0", rng, n)
        xi0 = np.zeros((n, m))
        xi0[:, 0] = xi1
        draws["xi1_0"] = xi1.tolist()
    else:
        xi0 = _matrix(ctx, xi_spec, "initial.xi0", (n, m))
    spec.setdefault("initial", {})["xi0"] = xi0.tolist()
    if root_gamma is not None:
        drawn = _draw(ctx, root_gamma, "design.root_gamma", rng, None)
        if drawn is not None:
            root_gamma = float(drawn)
            draws["root_gamma"] = root_gamma
        else:
            root_gamma = float(_number(ctx, root_gamma, "design.root_gamma"))
        spec["design"]["root_gamma"] = root_gamma
        reference = ReferenceGenerator(reference.lam, root_gamma=root_gamma)
    try:
        network = Network(topology, agents, design, reference)
    except MascotError as err:
        ctx.fail("(network)", str(err))
    ts, out_spec = _output(ctx, data, t1)
    solver = _solver(ctx, data)
    spec["name"] = name
    spec["output"] = out_spec
    spec["solver"] = {"rtol": solver.rtol, "atol": solver.atol, "max_steps": solver.max_steps}
    return Scenario(
        name=name,
        network=network,
        t1=t1,
        x0=x0,
        xi0=xi0,
        ts=ts,
        solver=solver,
        seed=seed,
        draws=draws,
        spec=spec,
        description=description,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    path = Path(path)
    source = str(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise ScenarioError(f"{source}: cannot read: {err.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError(
            f"{source}: not UTF-8 text (byte {err.start}); save it as UTF-8"
        ) from None
    return scenario_from_text(text, source=source)


def scenario_from_text(text: str, *, source: str = "<scenario>") -> Scenario:
    if not text.strip():
        raise ScenarioError(f"{source}: the file is empty; see docs/scenario.md for the format")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{source}: invalid TOML: {err}") from None
    return scenario_from_dict(data, source=source)


def spec_to_toml(spec: Mapping[str, Any]) -> str:
    """TOML text of a resolved scenario description, arrays written inline."""
    order = [
        "name",
        "description",
        "t1",
        "seed",
        "output",
        "solver",
        "graph",
        "agents",
        "design",
        "initial",
    ]
    ordered = {k: spec[k] for k in order if k in spec}
    ordered.update({k: v for k, v in spec.items() if k not in ordered})
    text = _emit_table(_plain(ordered), [])
    tomllib.loads(text)  # the writer's own check: what we write must read back
    return text


def _emit_value(value) -> str:
    if isinstance(value, dict):
        inner = ", ".join(f"{_key(k)} = {_emit_value(v)}" for k, v in value.items())
        return "{ " + inner + " }" if inner else "{}"
    if isinstance(value, list):
        return "[" + ", ".join(_emit_value(v) for v in value) + "]"
    return tomli_w.dumps({"v": value})[4:].strip()


def _key(k: str) -> str:
    return (
        k
        if k.replace("_", "").replace("-", "").isalnum()
        else tomli_w.dumps({k: 0}).split(" = ")[0]
    )


def _emit_table(table: Mapping[str, Any], path: list[str]) -> str:
    plain = {k: v for k, v in table.items() if not _is_section(v)}
    sections = {k: v for k, v in table.items() if _is_section(v)}
    lines = [f"{_key(k)} = {_emit_value(v)}" for k, v in plain.items()]
    out = "\n".join(lines) + ("\n" if lines else "")
    for k, v in sections.items():
        sub = path + [k]
        name = ".".join(_key(p) for p in sub)
        if isinstance(v, list):
            for item in v:
                out += f"\n[[{name}]]\n" + _emit_table(item, sub)
        else:
            out += f"\n[{name}]\n" + _emit_table(v, sub)
    return out


def _is_section(value) -> bool:
    if isinstance(value, dict):
        return True
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
