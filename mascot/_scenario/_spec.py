"""Scenario files: a TOML document turned into a :class:`Scenario`, and back.

Top-level keys (``docs/scenario.md`` documents every key): ``name``, ``description``, ``t1``,
``seed``, ``constants`` and the tables ``[output]``, ``[solver]``, ``[graph]``, ``[agents]``,
``[design]``, ``[initial]``.

Loading happens in two stages. :func:`resolve_scenario` validates the document (every error
names the file, the key path, the value received and what would be valid, in one line) and
evaluates it, without requiring the paper's assumptions; it records each assumption that fails
(Assumption 1, the spanning-tree condition of Theorem 1, the root condition on lambda of
eq. (2), the conditions on epsilon). :func:`scenario_from_dict` then refuses a scenario whose
assumptions fail and builds the :class:`Scenario`; ``mascot check`` reports them instead.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import tomli_w

from .._agent import Agent
from .._design._backstepping import BacksteppingDesign
from .._design._layout import StateLayout
from .._epsilon import EPSILON_KINDS, AbstractEpsilon
from .._errors import MascotError, ScenarioError
from .._graph import Topology
from .._graph_generators import complete, path, random_spanning_digraph, ring, star
from .._network import Network
from .._nussbaum import NUSSBAUM_KINDS
from .._reference import ReferenceGenerator, check_lambda, lambda_roots
from .._simulate import output_grid
from .._solver._base import AbstractSolver
from .._solver._multirate import Multirate
from .._solver._rk_tableau import TABLEAUX
from .._solver._rosenbrock import RosenbrockW
from .._solver._switch import AutoSwitch
from ._expr import compile_expression
from ._models import (
    MODEL_KEYS,
    ExpressionEpsilon,
    ResolvedModels,
    evaluate_constants,
    resolve_models,
)
from ._scenario import Scenario
from ._templates import AGENT_TEMPLATES

MAX_OUTPUT_POINTS = 1_000_000
# What the output grid may hold: the solver keeps every state at every output time, and the
# results hold about as much again.
MAX_OUTPUT_BYTES = 2 * 1024**3
MAX_AGENTS = 1_000_000
TOP_LEVEL = (
    "name",
    "description",
    "t1",
    "seed",
    "constants",
    "output",
    "solver",
    "graph",
    "agents",
    "design",
    "initial",
)
GENERATORS: dict[str, tuple[str, ...]] = {
    "path": ("weight",),
    "ring": ("weight",),
    "star": ("centre", "weight"),
    "complete": ("weight",),
    "random": ("mean_in_degree", "rooted", "seed", "weight_range"),
}

# Labels of the paper's conditions, as ``mascot check`` names them.
ASSUMPTION_1 = "Assumption 1"
THEOREM_1 = "Theorem 1 (spanning tree)"
LAMBDA_ROOTS = "eq. (2) (roots of the lambda polynomial)"
EPSILON = "epsilon (after eq. (3))"


class _Ctx:
    """Where we are in the file, for error messages."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, path: str, message: str) -> NoReturn:
        raise ScenarioError(f"{self.source}: {path}: {message}")


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _show(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _kind(value: Any) -> str:
    return {bool: "boolean", str: "string", list: "array", dict: "table"}.get(
        type(value), type(value).__name__
    )


def _table(ctx: _Ctx, data: Mapping, key: str, path: str, *, required: bool = False) -> dict:
    if key not in data:
        if required:
            ctx.fail(_join(path, key), "missing (required table)")
        return {}
    value = data[key]
    if not isinstance(value, dict):
        ctx.fail(_join(path, key), f"must be a table, got {_kind(value)} {_show(value)}")
    return value


def _unknown(ctx: _Ctx, table: Mapping, allowed, path: str) -> None:
    for key in table:
        if key not in allowed:
            ctx.fail(_join(path, key), f"unknown key; allowed here: {', '.join(allowed)}")


def _number(
    ctx,
    value,
    path,
    *,
    positive=False,
    integer=False,
    nonzero=False,
    minimum=None,
    constants=None,
):
    """A finite number; with ``constants`` also an expression string of the constants."""
    if isinstance(value, str) and constants is not None and not integer:
        expr = compile_expression(value, variables=(), constants=constants, where=path)
        number = float(expr())
        if not math.isfinite(number):
            ctx.fail(path, f"{value!r} evaluates to {number!r}; it must be finite")
        value = number
    if isinstance(value, bool) or not isinstance(value, int | float):
        what = "an integer" if integer else "a number"
        if constants is not None and not integer:
            what += " or an expression of the constants"
        ctx.fail(path, f"must be {what}, got {_kind(value)} {_show(value)}")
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


def _vector(ctx, value, path, *, length=None, positive=False, constants=None) -> list[float]:
    if isinstance(value, int | float | str) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list):
        ctx.fail(path, f"must be a list of numbers, got {_kind(value)} {_show(value)}")
    if length is not None and len(value) != length:
        ctx.fail(path, f"must have {length} entries, got {len(value)}")
    return [
        float(_number(ctx, v, f"{path}[{k}]", positive=positive, constants=constants))
        for k, v in enumerate(value)
    ]


def _matrix(ctx, value, path, shape, constants, what) -> np.ndarray:
    if not isinstance(value, list) or len(value) != shape[0]:
        got = f"{len(value)} rows" if isinstance(value, list) else f"{_kind(value)} {_show(value)}"
        ctx.fail(path, f"must be a list of {shape[0]} rows (one per agent) {what}, got {got}")
    rows = []
    for i, row in enumerate(value):
        if not isinstance(row, list):
            ctx.fail(f"{path}[{i}]", f"must be a list of m = {shape[1]} numbers, got {_show(row)}")
        rows.append(_vector(ctx, row, f"{path}[{i}]", length=shape[1], constants=constants))
    return np.asarray(rows, dtype=float).reshape(shape)


def _interval(ctx, value, path, constants) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        ctx.fail(path, f"must be [low, high], got {_show(value)}")
    lo, hi = _vector(ctx, value, path, length=2, constants=constants)
    if not lo <= hi:
        ctx.fail(path, f"needs low <= high, got [{lo:g}, {hi:g}]")
    return lo, hi


def _need_rng(ctx, rng, path):
    if rng is None:
        ctx.fail(path, "a random value needs a seed: add the top-level key seed = <integer>")
    return rng


def _draw(ctx, value, path, rng, size, constants):
    """``{uniform = [lo, hi]}`` drawn from the scenario's seed; None if ``value`` is no draw."""
    if not isinstance(value, dict):
        return None
    _unknown(ctx, value, ("uniform",), path)
    if "uniform" not in value:
        ctx.fail(path, "a random value is written {uniform = [low, high]}")
    lo, hi = _interval(ctx, value["uniform"], _join(path, "uniform"), constants)
    return _need_rng(ctx, rng, path).uniform(lo, hi, size=size)


# -- top level -------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Finding:
    """An assumption of the paper that does not hold: its ``label`` (e.g. ``"Assumption 1"``),
    the key path it concerns and a one-line message."""

    label: str
    path: str
    message: str


@dataclasses.dataclass
class ResolvedScenario:
    """A validated, evaluated scenario document; :meth:`build` makes the :class:`Scenario`.
    ``failures`` lists the assumptions that do not hold, ``warnings`` what looks doubtful."""

    source: str
    name: str
    description: str
    t1: float
    seed: int | None
    topology: Topology
    models: list[ResolvedModels | tuple[int, Agent]]  # per group, or (index, prebuilt agent)
    n: int
    m: int
    dims: np.ndarray  # dim(theta_i) per agent
    design: BacksteppingDesign
    lam: np.ndarray  # (n, m)
    root_gamma: float | None
    x0: np.ndarray
    xi0: np.ndarray
    ts: np.ndarray
    solver: AbstractSolver
    spec: dict[str, Any]
    draws: dict[str, Any]
    failures: list[Finding]
    warnings: list[Finding]

    @property
    def ok(self) -> bool:
        return not self.failures

    def raise_failures(self) -> None:
        if self.failures:
            order = [ASSUMPTION_1, THEOREM_1, LAMBDA_ROOTS, EPSILON]
            f = min(self.failures, key=lambda f: order.index(f.label))
            more = len(self.failures) - 1
            tail = f" ({more} more; run mascot check for all)" if more else ""
            raise ScenarioError(f"{self.source}: {f.path}: {f.message}{tail}")

    def agents(self) -> list[Agent]:
        out: list[Agent | None] = [None] * self.n
        for item in self.models:
            if isinstance(item, ResolvedModels):
                for i, agent in zip(item.indices.tolist(), item.agents(), strict=True):
                    out[i - 1] = agent
            else:
                out[item[0] - 1] = item[1]
        return out  # type: ignore[return-value]

    def gammas(self) -> np.ndarray:
        """``gamma_i`` of eq. (2) (``lambda_{i,1} / d_i``; a root holds ``root_gamma`` or
        its initial output)."""
        d = self.topology.in_degree
        root = d == 0
        lam1 = self.lam[:, 0]
        value = self.x0[:, 0] if self.root_gamma is None else self.root_gamma
        return np.where(root, value, lam1 / np.where(root, 1.0, d))

    def ode_states(self) -> int:
        return _ode_states(self.m, self.dims, len(self.design.known_gains))

    def build(self) -> Scenario:
        """The :class:`Scenario` (raises ScenarioError if an assumption fails)."""
        self.raise_failures()
        reference = ReferenceGenerator(
            self.lam[0].tolist() if np.all(self.lam == self.lam[0]) else self.lam.tolist(),
            root_gamma=self.root_gamma,
        )
        try:
            network = Network(self.topology, self.agents(), self.design, reference)
        except MascotError as err:
            raise ScenarioError(f"{self.source}: {err}") from None
        return Scenario(
            name=self.name,
            network=network,
            t1=self.t1,
            x0=self.x0,
            xi0=self.xi0,
            ts=self.ts,
            solver=self.solver,
            seed=self.seed,
            draws=self.draws,
            spec=self.spec,
            description=self.description,
        )


def resolve_scenario(data: Mapping[str, Any], *, source: str = "<scenario>") -> ResolvedScenario:
    """Validate a scenario document (the parsed TOML) and evaluate it, recording instead of
    raising the assumptions of the paper that do not hold."""
    ctx = _Ctx(source)
    try:
        return _resolve(ctx, data)
    except ScenarioError as err:
        if str(err).startswith(f"{source}: "):
            raise
        raise ScenarioError(f"{source}: {err}") from None
    except MascotError as err:
        raise ScenarioError(f"{source}: {err}") from None


def _resolve(ctx: _Ctx, data: Mapping[str, Any]) -> ResolvedScenario:
    if not isinstance(data, Mapping):
        ctx.fail("(top level)", "must be a table")
    _unknown(ctx, data, TOP_LEVEL, "")
    spec: dict[str, Any] = copy.deepcopy(dict(data))
    source = ctx.source
    name = data.get("name", Path(source).stem if not source.startswith("<") else "scenario")
    if not isinstance(name, str) or not name.strip():
        ctx.fail("name", f"must be a non-empty string, got {_show(name)}")
    description = data.get("description", "")
    if not isinstance(description, str):
        ctx.fail("description", f"must be a string, got {_kind(description)} {_show(description)}")
    if "t1" not in data:
        ctx.fail("t1", "missing (required): the final time in seconds, a number > 0")
    t1 = float(_number(ctx, data["t1"], "t1", positive=True))
    seed = data.get("seed")
    if seed is not None:
        _number(ctx, seed, "seed", integer=True, minimum=0)
    rng = np.random.default_rng(seed) if seed is not None else None
    constants = evaluate_constants(data.get("constants", {}), "constants", {}, ctx.fail)
    failures: list[Finding] = []
    warnings: list[Finding] = []

    topology, graph_spec = _graph(ctx, data, seed)
    spec["graph"] = graph_spec
    n = topology.n
    models, m, dims = _agents(ctx, data, n, constants)
    design, lam, root_gamma_spec = _design(ctx, data, m, n, constants, t1, failures)
    for item in models:
        if isinstance(item, ResolvedModels):
            _check_known_steps(ctx, item, design)
    _assumption_1(models, t1, failures, warnings)
    try:
        topology.check_spanning_tree()
    except MascotError as err:
        failures.append(Finding(THEOREM_1, "graph", str(err)))

    init = _table(ctx, data, "initial", "", required=True)
    _unknown(ctx, init, ("x0", "xi0"), "initial")
    draws: dict[str, Any] = {}
    xi_spec = init.get("xi0", "x0")
    xi0 = None
    if isinstance(xi_spec, str):
        if xi_spec != "x0":
            ctx.fail(
                "initial.xi0", f'must be "x0", rows or {{uniform = [low, high]}}, got {xi_spec!r}'
            )
    elif isinstance(xi_spec, dict):
        xi1 = _draw(ctx, xi_spec, "initial.xi0", rng, n, constants)
        xi0 = np.zeros((n, m))
        xi0[:, 0] = xi1
        draws["xi1_0"] = xi1.tolist()
    else:
        xi0 = _matrix(ctx, xi_spec, "initial.xi0", (n, m), constants, "of m reference states")
    root_gamma = None
    if root_gamma_spec is not None:
        drawn = _draw(ctx, root_gamma_spec, "design.root_gamma", rng, None, constants)
        if drawn is not None:
            root_gamma = float(drawn)
            draws["root_gamma"] = root_gamma
        else:
            root_gamma = float(
                _number(ctx, root_gamma_spec, "design.root_gamma", constants=constants)
            )
        spec["design"]["root_gamma"] = root_gamma
    if "x0" not in init:
        ctx.fail(
            "initial.x0",
            "missing (required): one row [x_1, ..., x_m] per agent, or {uniform = [low, high]}",
        )
    x0 = _initial_x0(ctx, init["x0"], n, m, rng, constants, draws)
    if xi0 is None:
        xi0 = x0.copy()
    spec.setdefault("initial", {})
    spec["initial"]["x0"] = x0.tolist()
    spec["initial"]["xi0"] = xi0.tolist()

    states = _ode_states(m, dims, len(design.known_gains))
    ts, out_spec = _output(ctx, data, t1, states, n, m)
    solver = _solver(ctx, data)
    spec["name"] = name
    spec["output"] = out_spec
    spec["solver"] = {
        "method": solver_method(solver),
        **({} if solver.implicit is solver else {"explicit": solver.tableau.name}),
        "rtol": solver.rtol,
        "atol": solver.atol,
        "max_steps": solver.max_steps,
        "jacobian": solver.implicit.jacobian,
        "coupling": solver.implicit.coupling,
    }
    if isinstance(solver, Multirate):  # the shares given (the others follow n)
        for key in ("fraction", "capacity"):
            if getattr(solver, key) is not None:
                spec["solver"][key] = getattr(solver, key)
    return ResolvedScenario(
        source=source,
        name=name,
        description=description,
        t1=t1,
        seed=seed,
        topology=topology,
        models=models,
        n=n,
        m=m,
        dims=dims,
        design=design,
        lam=lam,
        root_gamma=root_gamma,
        x0=x0,
        xi0=xi0,
        ts=ts,
        solver=solver,
        spec=spec,
        draws=draws,
        failures=failures,
        warnings=warnings,
    )


def _ode_states(m: int, dims: np.ndarray, known: int) -> int:
    p, count = np.unique(dims, return_counts=True)
    sizes = [StateLayout(m=m, p=int(q), known=known).size for q in p]
    return int(np.dot(sizes, count))


def _initial_x0(ctx, value, n, m, rng, constants, draws) -> np.ndarray:
    path = "initial.x0"
    if isinstance(value, dict):
        _unknown(ctx, value, ("uniform",), path)
        if "uniform" not in value:
            ctx.fail(path, "a random x0 is written {uniform = [low, high]}")
        bounds = value["uniform"]
        upath = f"{path}.uniform"
        if isinstance(bounds, list) and bounds and all(isinstance(b, list) for b in bounds):
            if len(bounds) != m:
                ctx.fail(
                    upath, f"has {len(bounds)} intervals; give one [low, high] per step, m = {m}"
                )
            lo, hi = zip(
                *(_interval(ctx, b, f"{upath}[{k}]", constants) for k, b in enumerate(bounds)),
                strict=True,
            )
        else:
            lo, hi = _interval(ctx, bounds, upath, constants)
            lo, hi = (lo,) * m, (hi,) * m
        x0 = _need_rng(ctx, rng, path).uniform(np.asarray(lo), np.asarray(hi), size=(n, m))
        draws["x0"] = x0.tolist()
        return x0
    return _matrix(ctx, value, path, (n, m), constants, "of m plant states")


# -- graph -----------------------------------------------------------------------------------


def _graph(ctx, data, top_seed) -> tuple[Topology, dict]:
    g = _table(ctx, data, "graph", "", required=True)
    forms = [k for k in ("edges", "adjacency", "generator") if k in g]
    if len(forms) != 1:
        ctx.fail(
            "graph",
            "give exactly one of edges, adjacency or generator"
            + (f", got {', '.join(forms)}" if forms else ""),
        )
    form = forms[0]
    if form == "generator":
        return _generated(ctx, g, top_seed)
    _unknown(ctx, g, ("n", form), "graph")
    n = g.get("n")
    if n is not None:
        n = _number(ctx, n, "graph.n", integer=True, minimum=1)
        if n > MAX_AGENTS:
            ctx.fail("graph.n", f"{n} agents; at most {MAX_AGENTS}")
    if form == "adjacency":
        topology = _adjacency(ctx, g["adjacency"], n)
        return topology, {"n": topology.n, "adjacency": g["adjacency"]}
    edges = g["edges"]
    if not isinstance(edges, list):
        ctx.fail(
            "graph.edges",
            f"must be a list of [j, i] or [j, i, weight] (i hears j), got {_show(edges)}",
        )
    senders, receivers, weights, seen = [], [], [], {}
    for k, e in enumerate(edges):
        where = f"graph.edges[{k}]"
        if not isinstance(e, list) or len(e) not in (2, 3):
            ctx.fail(
                where, f"must be [j, i] or [j, i, weight] (agent i hears agent j), got {_show(e)}"
            )
        j, i = (_number(ctx, v, f"{where}[{q}]", integer=True) for q, v in enumerate(e[:2]))
        for q, a in ((0, j), (1, i)):
            if a < 1 or (n is not None and a > n):
                valid = f"1..{n}" if n is not None else "1, 2, ..."
                ctx.fail(f"{where}[{q}]", f"agent {a} is out of range; agents are numbered {valid}")
        if i == j:
            ctx.fail(
                where, f"{e!r} is a self-loop (agent {i} would hear itself); a_ii = 0, remove it"
            )
        w = 1.0
        if len(e) == 3:
            w = _number(ctx, e[2], f"{where}[2]")
            if not w > 0:
                ctx.fail(
                    f"{where}[2]",
                    f"weight {w!r} of edge {j} -> {i}; weights a_ij must be > 0 (leave the edge "
                    "out instead)",
                )
        if (j, i) in seen:
            ctx.fail(
                where,
                f"duplicate edge {j} -> {i}: also graph.edges[{seen[(j, i)]}]; give each edge once",
            )
        seen[(j, i)] = k
        senders.append(j)
        receivers.append(i)
        weights.append(float(w))
    if n is None:
        if not edges:
            ctx.fail("graph", "edges is empty, so give n (the number of agents)")
        n = max(max(senders), max(receivers))
        if n > MAX_AGENTS:
            ctx.fail("graph.edges", f"names agent {n}; at most {MAX_AGENTS} agents")
    topology = Topology(
        n, np.asarray(senders, int) - 1, np.asarray(receivers, int) - 1, np.asarray(weights)
    )
    return topology, {"n": n, "edges": [list(e) for e in topology.edges()]}


def _adjacency(ctx, A, n) -> Topology:
    path = "graph.adjacency"
    if not isinstance(A, list) or not A:
        ctx.fail(path, f"must be a square matrix, a list of n rows of n numbers, got {_show(A)}")
    size = len(A)
    if n is not None and size != n:
        ctx.fail(path, f"has {size} rows but graph.n = {n}")
    rows = []
    for i, row in enumerate(A):
        if not isinstance(row, list) or len(row) != size:
            got = f"{len(row)} entries" if isinstance(row, list) else _show(row)
            ctx.fail(f"{path}[{i}]", f"must be a row of n = {size} numbers, got {got}")
        vals = []
        for j, v in enumerate(row):
            v = _number(ctx, v, f"{path}[{i}][{j}]")
            if v < 0:
                ctx.fail(
                    f"{path}[{i}][{j}]",
                    f"is {v!r}; a_ij (the weight with which agent {i + 1} hears agent "
                    f"{j + 1}) must be >= 0, 0 for no edge",
                )
            if i == j and v != 0:
                ctx.fail(
                    f"{path}[{i}][{j}]",
                    f"is {v!r}: a self-loop (agent {i + 1} would hear itself); the diagonal "
                    "must be 0",
                )
            vals.append(float(v))
        rows.append(vals)
    return Topology.from_adjacency(np.asarray(rows))


def _generated(ctx, g, top_seed) -> tuple[Topology, dict]:
    kind = g["generator"]
    if kind not in GENERATORS:
        ctx.fail(
            "graph.generator",
            f"unknown generator {_show(kind)}; one of {', '.join(GENERATORS)}",
        )
    options = GENERATORS[kind]
    _unknown(ctx, g, ("generator", "n", *options), "graph")
    if "n" not in g:
        ctx.fail("graph.n", f"missing (required by generator {kind!r}): the number of agents")
    n = _number(ctx, g["n"], "graph.n", integer=True, minimum=2 if kind == "ring" else 1)
    if n > MAX_AGENTS:
        ctx.fail("graph.n", f"{n} agents; at most {MAX_AGENTS}")
    resolved: dict[str, Any] = {"generator": kind, "n": n}
    try:
        if kind == "random":
            rooted = g.get("rooted", False)
            if not isinstance(rooted, bool):
                ctx.fail("graph.rooted", f"must be true or false, got {_show(rooted)}")
            low = (n - 1) / n if rooted else 1.0
            high = (n - 1) ** 2 / n if rooted else float(n - 1)
            mean = g.get("mean_in_degree", min(2.0, high))
            mean = _number(ctx, mean, "graph.mean_in_degree")
            if not low - 1e-9 <= mean <= high + 1e-9:
                ctx.fail(
                    "graph.mean_in_degree",
                    f"is {mean!r}; for n = {n} ({'rooted' if rooted else 'not rooted'}) it "
                    f"must lie in [{low:g}, {high:g}]",
                )
            seed = g.get("seed", top_seed)
            if seed is None:
                ctx.fail(
                    "graph.seed",
                    "missing: the random generator needs a seed (graph.seed or the top-level seed)",
                )
            _number(ctx, seed, "graph.seed", integer=True, minimum=0)
            wr = g.get("weight_range", [1.0, 1.0])
            lo, hi = _interval(ctx, wr, "graph.weight_range", None)
            if not lo > 0:
                ctx.fail("graph.weight_range", f"needs 0 < low <= high, got [{lo:g}, {hi:g}]")
            topology = random_spanning_digraph(
                n, mean, rooted=rooted, seed=seed, weight_range=(lo, hi)
            )
            # A draw: written back as the edges it gave.
            return topology, {"n": n, "edges": [list(e) for e in topology.edges()]}
        weight = float(_number(ctx, g.get("weight", 1.0), "graph.weight", positive=True))
        if kind == "star":
            centre = _number(ctx, g.get("centre", 1), "graph.centre", integer=True, minimum=1)
            if centre > n:
                ctx.fail("graph.centre", f"agent {centre} is out of range; agents are 1..{n}")
            topology = star(n, centre)
            resolved["centre"] = centre
        else:
            topology = {"path": path, "ring": ring, "complete": complete}[kind](n)
    except ScenarioError:
        raise
    except MascotError as err:
        ctx.fail("graph", str(err))
    if weight != 1.0:
        topology = Topology(n, topology.senders, topology.receivers, topology.weights * weight)
        resolved["weight"] = weight
    return topology, resolved


# -- agents ----------------------------------------------------------------------------------

AgentBuilder = Callable[[_Ctx, dict, str], Agent]
_BUILDERS: dict[str, AgentBuilder] = {}


def register_agent_kind(kind: str, builder: AgentBuilder) -> None:
    """Make ``kind = "<kind>"`` available in ``[agents]``: ``builder(ctx, entry, path)`` gets
    the agent's table (with ``index``, 1-based) and returns an :class:`mascot.Agent`; it reports
    errors with ``ctx.fail(key_path, message)``."""
    _BUILDERS[kind] = builder


def _kinds() -> str:
    return ", ".join(["custom", *AGENT_TEMPLATES, *_BUILDERS])


class _Entry:
    """A model entry with the key path every key came from."""

    def __init__(self, table: Mapping[str, Any], where: str):
        self.table = dict(table)
        self.where = where
        self.paths = {key: f"{where}.{key}" for key in table}
        for key in ("parameters", "constants"):
            if isinstance(table.get(key), dict):
                for name in table[key]:
                    self.paths[f"{key}.{name}"] = f"{where}.{key}.{name}"

    def overlay(self, other: _Entry) -> _Entry:
        out = _Entry({}, self.where)
        out.table, out.paths = dict(self.table), dict(self.paths)
        for key, value in other.table.items():
            if key in ("parameters", "constants") and isinstance(value, dict):
                base = out.table.get(key, {})
                out.table[key] = {**(base if isinstance(base, dict) else {}), **value}
            else:
                out.table[key] = value
        out.paths.update(other.paths)
        return out


def _expand_kind(ctx, entry: _Entry) -> tuple[str, _Entry]:
    """``kind`` replaced by its template (the entry's own keys win)."""
    table = entry.table
    if "kind" not in table:
        if "phi" not in table:
            ctx.fail(
                entry.where,
                "give a custom model (phi, gains, theta, ...) or a kind; kinds: " + _kinds(),
            )
        return "custom", entry
    kind = table["kind"]
    rest = _Entry({k: v for k, v in table.items() if k != "kind"}, entry.where)
    rest.paths = {k: v for k, v in entry.paths.items() if k != "kind"}
    if kind == "custom":
        return kind, rest
    if kind in AGENT_TEMPLATES:
        template = _Entry(copy.deepcopy(AGENT_TEMPLATES[kind]), f"{entry.where}(kind {kind})")
        return kind, template.overlay(rest)
    if kind in _BUILDERS:
        return kind, entry
    ctx.fail(f"{entry.where}.kind", f"unknown agent kind {_show(kind)}; one of {_kinds()}")


def _indices(ctx, value, path, n) -> list[int]:
    items = value if isinstance(value, list) else [value]
    if not items:
        ctx.fail(path, "is empty; give an agent index 1..n or a list of them")
    out = []
    for k, v in enumerate(items):
        where = path if not isinstance(value, list) else f"{path}[{k}]"
        v = _number(ctx, v, where, integer=True)
        if not 1 <= v <= n:
            ctx.fail(where, f"agent {v} is out of range; agents are numbered 1..{n}")
        out.append(int(v))
    return out


def _agents(ctx, data, n, constants) -> tuple[list, int, np.ndarray]:
    a = data.get("agents")
    if a is None:
        ctx.fail(
            "agents",
            "missing (required): an [agents] table (a model for all agents) or one [[agents]] "
            "table per agent",
        )
    groups: list[tuple[_Entry, list[int]]] = []
    if isinstance(a, dict):
        allowed = ("kind", "count", "override", *MODEL_KEYS)
        if a.get("kind") not in _BUILDERS:  # a Python builder checks its own keys
            _unknown(ctx, a, allowed, "agents")
        if "count" in a:
            count = _number(ctx, a["count"], "agents.count", integer=True, minimum=1)
            if count != n:
                ctx.fail("agents.count", f"is {count} but the graph has n = {n} agents")
        base = _Entry({k: v for k, v in a.items() if k not in ("count", "override")}, "agents")
        overrides = a.get("override", [])
        if not isinstance(overrides, list) or not all(isinstance(o, dict) for o in overrides):
            ctx.fail(
                "agents.override",
                f"must be an array of tables [[agents.override]], got {_show(overrides)}",
            )
        applied: dict[int, list[int]] = {}
        parsed = []
        for j, o in enumerate(overrides):
            where = f"agents.override[{j}]"
            if a.get("kind") not in _BUILDERS:
                _unknown(ctx, o, ("index", *MODEL_KEYS), where)
            if "index" not in o:
                ctx.fail(f"{where}.index", "missing (required): the agent (1..n) or a list of them")
            for i in _indices(ctx, o["index"], f"{where}.index", n):
                applied.setdefault(i, []).append(j)
            parsed.append(_Entry({k: v for k, v in o.items() if k != "index"}, where))
        by_key: dict[tuple[int, ...], list[int]] = {}
        for i in range(1, n + 1):
            by_key.setdefault(tuple(applied.get(i, ())), []).append(i)
        for key, members in by_key.items():
            entry = base
            kind, entry = _expand_kind(ctx, entry)
            for j in key:
                entry = entry.overlay(parsed[j])
            groups.append((entry, members, kind))
    elif isinstance(a, list):
        if len(a) != n:
            ctx.fail(
                "agents",
                f"lists {len(a)} agents but the graph has n = {n}; give one [[agents]] table per "
                "agent, or a single [agents] table for all",
            )
        for i, entry in enumerate(a):
            where = f"agents[{i}]"
            if not isinstance(entry, dict):
                ctx.fail(where, f"must be a table, got {_kind(entry)} {_show(entry)}")
            if entry.get("kind") not in _BUILDERS:
                _unknown(ctx, entry, ("kind", *MODEL_KEYS), where)
            kind, expanded = _expand_kind(ctx, _Entry(entry, where))
            groups.append((expanded, [i + 1], kind))
    else:
        ctx.fail(
            "agents",
            f"must be a table [agents] or an array of tables [[agents]], got {_kind(a)}",
        )
    models: list[ResolvedModels | tuple[int, Agent]] = []
    order: list[tuple[int, int, str]] = []  # (agent, m, path) for the order check
    dims = np.zeros(n, dtype=int)
    for entry, members, kind in groups:
        if kind in _BUILDERS:
            for i in members:
                try:
                    agent = _BUILDERS[kind](ctx, dict(entry.table, index=i), entry.where)
                except ScenarioError:
                    raise
                except MascotError as err:
                    ctx.fail(entry.where, str(err))
                if not isinstance(agent, Agent):
                    ctx.fail(
                        entry.where, f"kind {kind!r} built a {type(agent).__name__}, not an Agent"
                    )
                models.append((i, agent))
                order.append((i, agent.order, entry.where))
                dims[i - 1] = agent.dim
            continue
        resolved = resolve_models(
            entry.table,
            members,
            where=entry.where,
            constants=constants,
            paths=entry.paths,
            fail=ctx.fail,
        )
        models.append(resolved)
        order.append((members[0], resolved.order, resolved.paths["phi"]))
        dims[np.asarray(members) - 1] = resolved.dim
    order.sort()
    m = order[0][1]
    for i, mi, where in order:
        if mi != m:
            ctx.fail(
                where,
                f"agent {i} has order m = {mi} but agent {order[0][0]} has m = {m}; all agents "
                "of a network have the same order",
            )
    return models, m, dims


def _check_known_steps(ctx, item: ResolvedModels, design: BacksteppingDesign) -> None:
    """A known-gain step (``design.known_gains``) has the plant's gain, no regressor and no
    disturbance."""
    probes_x = np.random.default_rng(0).normal(scale=2.0, size=(7, item.order))
    probes_t = np.linspace(0.0, 10.0, 7)
    for l, g in enumerate(design.known_gains, start=1):
        gains = item.gains[:, l - 1]
        bad = np.flatnonzero(gains != g)
        if bad.size:
            i = int(item.indices[bad[0]])
            ctx.fail(
                f"design.known_gains[{l - 1}]",
                f"is {g:g} but agent {i} has g_{l} = {gains[bad[0]]:.6g} "
                f"({item.paths['gains']}[{l - 1}]); a known gain must be the plant's gain",
            )
        params = np.asarray(item.values)[:, None, :]  # (agents, probes, parameters)
        for k, expr in enumerate(item.phi[l - 1]):
            vals = expr.numpy(probes_x[None, :, :l], params)
            if np.any(vals != 0):
                ctx.fail(
                    f"{item.paths['phi']}[{l - 1}][{k}]",
                    f"{expr.text!r} is not 0, but step {l} has a known gain "
                    "(design.known_gains), which requires phi_l = 0 (no uncertainty)",
                )
        expr = item.tau[l - 1]
        vals = expr.numpy(probes_t[None, :, None], params)
        if np.any(vals != 0):
            ctx.fail(
                f"{item.paths['tau']}[{l - 1}]",
                f"{expr.text!r} is not 0, but step {l} has a known gain (design.known_gains), "
                "which requires tau_l = 0 (no uncertainty)",
            )


def _assumption_1(models, t1, failures: list[Finding], warnings: list[Finding]) -> None:
    """Nonzero gains; bounded disturbances (probed on ``[0, 10 t1]``)."""
    early = np.linspace(0.0, t1, 401)
    late = np.linspace(t1, 10.0 * t1, 401)[1:]
    times = np.concatenate([early, late])
    for item in models:
        if not isinstance(item, ResolvedModels):
            continue  # a prebuilt Agent has nonzero gains by construction
        for _, _, message in item.zero_gains():
            path, _, rest = message.partition(": ")
            failures.append(Finding(ASSUMPTION_1, path, rest))
        for l, expr in enumerate(item.tau):
            if not (expr.names_used & {"t"}) and not expr.names_used:
                continue
            vals = expr.numpy(times[None, :, None], np.asarray(item.values)[:, None, :])
            path = f"{item.paths['tau']}[{l}]"
            bad = np.argwhere(~np.isfinite(vals))
            if bad.size:
                k, q = bad[0]
                failures.append(
                    Finding(
                        ASSUMPTION_1,
                        path,
                        f"tau_{l + 1} = {expr.text!r} is {float(vals[k, q])!r} at t = "
                        f"{float(times[q]):.4g} for agent {int(item.indices[k])}; Assumption 1 "
                        "requires bounded disturbances",
                    )
                )
                continue
            head = np.max(np.abs(vals[:, : early.size]))
            tail = np.max(np.abs(vals[:, early.size :]))
            if tail > 5.0 * head + 1e-12 and tail > 1e-6:
                warnings.append(
                    Finding(
                        ASSUMPTION_1,
                        path,
                        f"tau_{l + 1} = {expr.text!r} may be unbounded: max |tau| is {head:.3g} "
                        f"on [0, t1] but {tail:.3g} on [t1, 10 t1] (Assumption 1 requires "
                        "bounded disturbances)",
                    )
                )


# -- design ----------------------------------------------------------------------------------


def _strategy(ctx, value, path, kinds: Mapping[str, type], default: str):
    if value is None:
        return kinds[default]()
    if isinstance(value, str):
        value = {"kind": value}
    if not isinstance(value, dict) or "kind" not in value:
        ctx.fail(path, f"must be a kind name or a table with kind = one of {', '.join(kinds)}")
    kind = value["kind"]
    if kind not in kinds:
        ctx.fail(_join(path, "kind"), f"unknown kind {_show(kind)}; one of {', '.join(kinds)}")
    params = {k: v for k, v in value.items() if k != "kind"}
    cls = kinds[kind]
    allowed = ("kind", *cls.__dataclass_fields__)
    _unknown(ctx, params, allowed, path)
    for k, v in params.items():
        _number(ctx, v, _join(path, k), positive=True)
    try:
        return cls(**params)
    except MascotError as err:
        ctx.fail(path, str(err))


def _epsilon(ctx, value, constants, t1, failures) -> AbstractEpsilon | None:
    path = "design.epsilon"
    text = None
    if isinstance(value, str) and value not in EPSILON_KINDS:
        text = value
    elif isinstance(value, dict) and value.get("kind") == "expression":
        _unknown(ctx, value, ("kind", "expression"), path)
        if "expression" not in value:
            ctx.fail(f"{path}.expression", 'missing: an expression in t, e.g. "exp(-0.05*t)"')
        text = value["expression"]
        if not isinstance(text, str | int | float) or isinstance(text, bool):
            ctx.fail(f"{path}.expression", f"must be an expression string, got {_show(text)}")
        path = f"{path}.expression"
    if text is None:
        return _strategy(ctx, value, path, EPSILON_KINDS, "exponential")
    compile_expression(text, variables=("t",), constants=constants, where=path)
    try:
        eps = ExpressionEpsilon(text, constants=constants, horizon=t1, where=path)
    except MascotError as err:
        failures.append(Finding(EPSILON, path, str(err).partition(": ")[2] or str(err)))
        return None
    if not math.isfinite(eps.integral()):
        failures.append(
            Finding(
                EPSILON,
                path,
                f"{text!r} does not look integrable over [0, inf) (t epsilon(t) has not "
                "decayed by t = 1e6); epsilon must have a finite integral (after eq. (3))",
            )
        )
    return eps


def _design(ctx, data, m: int, n: int, constants, t1, failures):
    d = _table(ctx, data, "design", "", required=True)
    keys = ("c", "mu", "rho", "lambda", "known_gains", "nussbaum", "epsilon", "root_gamma")
    _unknown(ctx, d, keys, "design")
    for key in ("c", "mu", "rho", "lambda"):
        if key not in d:
            what = "a positive number or one per step" if key != "lambda" else "m numbers"
            ctx.fail(f"design.{key}", f"missing (required): {what}")
    vals = {
        k: _vector(ctx, d[k], f"design.{k}", positive=True, constants=constants)
        for k in ("c", "mu", "rho")
    }
    for k, v in vals.items():
        if len(v) not in (1, m):
            ctx.fail(f"design.{k}", f"has {len(v)} entries; give 1 (all steps) or m = {m}")
    lam_spec = d["lambda"]
    if isinstance(lam_spec, list) and lam_spec and all(isinstance(r, list) for r in lam_spec):
        lam = _matrix(ctx, lam_spec, "design.lambda", (n, m), constants, "of m values")
        rows = [(f"design.lambda[{i}]", row, f" of agent {i + 1}") for i, row in enumerate(lam)]
    else:
        row = np.asarray(_vector(ctx, lam_spec, "design.lambda", length=m, constants=constants))
        lam = np.broadcast_to(row, (n, m)).copy()
        rows = [("design.lambda", row, "")]
    for where, row, whose in rows:
        try:
            check_lambda(row, where=where)
        except MascotError:
            roots = format_roots(row)
            failures.append(
                Finding(
                    LAMBDA_ROOTS,
                    where,
                    f"lambda{whose} = {[float(v) for v in row]}: the roots of "
                    f"{_polynomial(row)} must all be negative real numbers (eq. (2)), got {roots}",
                )
            )
            break
    known = _vector(ctx, d.get("known_gains", []), "design.known_gains", constants=constants)
    for k, g in enumerate(known):
        if g == 0:
            ctx.fail(f"design.known_gains[{k}]", "must be nonzero (a gain of 0 cannot be known)")
    if len(known) >= m:
        ctx.fail(
            "design.known_gains",
            f"has {len(known)} entries; at most m - 1 = {m - 1} leading steps can have a known "
            "gain (the last step always adapts with a Nussbaum gain)",
        )
    epsilon = _epsilon(ctx, d.get("epsilon"), constants, t1, failures)
    try:
        design = BacksteppingDesign(
            vals["c"],
            vals["mu"],
            vals["rho"],
            known_gains=known,
            nussbaum=_strategy(
                ctx, d.get("nussbaum"), "design.nussbaum", NUSSBAUM_KINDS, "squared_cosine"
            ),
            epsilon=epsilon,
        )
    except ScenarioError:
        raise
    except MascotError as err:
        ctx.fail("design", str(err))
    return design, lam, d.get("root_gamma")


def _root_key(r: complex):
    return (r.real, r.imag)


def _fmt_root(r: complex) -> str:
    if abs(r.imag) < 1e-12 * max(1.0, abs(r)):
        return f"{r.real:.6g}"
    return f"{r.real:.6g}{r.imag:+.6g}j"


def format_roots(lam) -> str:
    """The roots of the lambda polynomial for reading: a k-fold root, which rounding spreads
    into a small cluster, is shown once with its multiplicity, e.g. ``-1 (x3)``."""
    remaining = sorted(lambda_roots(lam), key=_root_key)
    shown = []
    while remaining:
        r0 = remaining.pop(0)
        scale = 1e-3 * max(1.0, abs(r0))
        cluster = [r0] + [r for r in remaining if abs(r - r0) <= scale]
        remaining = [r for r in remaining if abs(r - r0) > scale]
        mean = complex(np.mean(cluster))
        if len(cluster) > 1 and abs(mean.imag) <= scale:
            mean = complex(round(mean.real, 6), 0.0)
        text = _fmt_root(mean)
        shown.append(text if len(cluster) == 1 else f"{text} (x{len(cluster)})")
    return ", ".join(shown)


def _polynomial(lam) -> str:
    m = len(lam)
    text = f"s^{m}" if m > 1 else "s"
    for p in range(m - 1, -1, -1):
        power = f" s^{p}" if p > 1 else (" s" if p == 1 else "")
        value = float(lam[p])
        text += f" {'-' if value < 0 else '+'} {abs(value):g}{power}"
    return text


# -- output and solver -----------------------------------------------------------------------


def solver_method(solver: AbstractSolver) -> str:
    """The ``[solver] method`` of a solver: ``"rosenbrock"``, ``"auto"`` or ``"multirate"``."""
    if isinstance(solver, Multirate):
        return "multirate"
    return "rosenbrock" if solver.implicit is solver else "auto"


def _solver(ctx, data) -> AbstractSolver:
    s = _table(ctx, data, "solver", "")
    choices = {
        "jacobian": ("autodiff", "finite_difference"),
        "coupling": ("auto", "exact", "krylov", "none"),
    }
    methods = ("auto", "rosenbrock", "multirate")
    shares = ("fraction", "capacity")
    keys = ("method", "explicit", "rtol", "atol", "max_steps", *choices, *shares)
    _unknown(ctx, s, keys, "solver")
    method = s.get("method", "auto")
    if method not in methods:
        ctx.fail("solver.method", f"is {_show(method)}; one of {', '.join(methods)}")
    explicit = s.get("explicit", "DOP853")
    if explicit not in TABLEAUX:
        ctx.fail("solver.explicit", f"is {_show(explicit)}; one of {', '.join(TABLEAUX)}")
    # keys that only some methods read
    only = {"explicit": ("auto", "multirate"), **{key: ("multirate",) for key in shares}}
    for key, valid in only.items():
        if key in s and method not in valid:
            names = " or ".join(map(repr, valid))
            ctx.fail(f"solver.{key}", f"applies to method = {names} only, not {_show(method)}")
    kw: dict[str, Any] = {}
    for key in ("rtol", "atol"):
        if key in s:
            kw[key] = float(_number(ctx, s[key], f"solver.{key}", positive=True))
    if "max_steps" in s:
        kw["max_steps"] = _number(ctx, s["max_steps"], "solver.max_steps", integer=True, minimum=1)
    for key, valid in choices.items():
        if key in s:
            if s[key] not in valid:
                ctx.fail(f"solver.{key}", f"is {_show(s[key])}; one of {', '.join(valid)}")
            kw[key] = s[key]
    try:
        stiff = RosenbrockW(**kw)
    except MascotError as err:
        ctx.fail("solver", str(err))
    if method == "rosenbrock":
        return stiff
    switching = AutoSwitch(stiff=stiff, explicit=explicit)
    if method != "multirate":
        return switching
    given = {k: float(_number(ctx, s[k], f"solver.{k}", positive=True)) for k in shares if k in s}
    try:
        return Multirate(fine=switching, **given)
    except MascotError as err:
        ctx.fail(f"solver.{next(iter(given))}" if len(given) == 1 else "solver", str(err))


def _output(ctx, data, t1: float, states: int, n: int, m: int) -> tuple[np.ndarray, dict]:
    o = _table(ctx, data, "output", "")
    _unknown(ctx, o, ("dt", "points", "times"), "output")
    if len(o) > 1:
        ctx.fail("output", f"give one of dt, points or times, got {', '.join(sorted(o))}")
    # Per output time: every ODE state (solver), about 10 signals per agent and step (results).
    per_time = 8 * (states + 10 * n * m)

    def check_size(key: str, count: float) -> None:
        if count > MAX_OUTPUT_POINTS or count * per_time > MAX_OUTPUT_BYTES:
            size = count * per_time / 1024**3
            ctx.fail(
                f"output.{key}" if key else "output (default: 20 output times per second of t1)",
                f"gives {count:.4g} output times x {states} states, about {size:.3g} GiB; at "
                f"most {MAX_OUTPUT_POINTS} times and {MAX_OUTPUT_BYTES / 1024**3:g} GiB: choose "
                "a larger dt or fewer points",
            )

    if "dt" in o:
        dt = _number(ctx, o["dt"], "output.dt", positive=True)
        check_size("dt", t1 / dt + 1)
        grid = np.arange(0.0, t1 + 0.5 * dt, dt)
        grid[-1] = min(grid[-1], t1)
        if grid[-1] < t1:
            grid = np.append(grid, t1)
        return grid, {"dt": dt}
    if "points" in o:
        pts = _number(ctx, o["points"], "output.points", integer=True, minimum=2)
        check_size("points", pts)
        return np.linspace(0.0, t1, pts), {"points": pts}
    if "times" in o:
        times = _vector(ctx, o["times"], "output.times")
        check_size("times", len(times))
        try:
            return output_grid(0.0, t1, times), {"times": times}
        except MascotError as err:
            ctx.fail("output.times", str(err))
    check_size("", max(101, round(20 * t1) + 1))
    grid = output_grid(0.0, t1, None)
    return grid, {"points": int(grid.size)}


# -- entry points ----------------------------------------------------------------------------


def scenario_from_dict(data: Mapping[str, Any], *, source: str = "<scenario>") -> Scenario:
    """Validate a scenario document (the parsed TOML) and build the :class:`Scenario`; raises
    :class:`mascot.ScenarioError` (one line: file, key path, problem) if it is invalid or an
    assumption of the paper fails."""
    return resolve_scenario(data, source=source).build()


def read_document(path: str | Path) -> tuple[dict[str, Any], str]:
    """The parsed TOML of a scenario file and its text; ScenarioError if unreadable."""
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
            f"{source}: not UTF-8 text (byte {err.start} is 0x{raw[err.start]:02x}); save it "
            "as UTF-8"
        ) from None
    return parse_text(text, source=source), text


def parse_text(text: str, *, source: str = "<scenario>") -> dict[str, Any]:
    if text.startswith("\ufeff"):
        text = text[1:]
    if not text.strip():
        raise ScenarioError(
            f"{source}: the file is empty; a scenario needs t1, [graph], [agents], [design] "
            "and [initial] (mascot init writes a template)"
        )
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{source}: invalid TOML: {str(err).splitlines()[0]}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read, validate and build a scenario file."""
    data, _ = read_document(path)
    return scenario_from_dict(data, source=str(path))


def scenario_from_text(text: str, *, source: str = "<scenario>") -> Scenario:
    """Validate and build a scenario from TOML text."""
    return scenario_from_dict(parse_text(text, source=source), source=source)


# -- writing ---------------------------------------------------------------------------------


def spec_to_toml(spec: Mapping[str, Any]) -> str:
    """TOML text of a resolved scenario description, arrays written inline."""
    ordered = {k: spec[k] for k in TOP_LEVEL if k in spec}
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
        if k and k.replace("_", "").replace("-", "").isalnum() and k.isascii()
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
