"""Scenario files: a TOML document turned into a [`mascot.Scenario`][].

Top-level keys (docs/scenario.md documents every key): `name`, `description`, `t1`, `seed`,
`constants` and the tables `[output]`, `[solver]`, `[graph]`, `[agents]`, `[design]`,
`[initial]`, `[control]`, `[channel]`, `[actuator]`, `[limits]`.

Loading happens in two stages. `resolve_scenario` validates the document (every error names
the file, the key path, the value received and what would be valid, in one line) and evaluates
it, without requiring the paper's assumptions; it records each assumption that fails
(Assumption 1, the spanning-tree condition of Theorem 1, the root condition on lambda of
eq. (2), the conditions on epsilon). `scenario_from_dict` then refuses a scenario whose
assumptions fail and builds the `Scenario`; `mascot check` reports them instead.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import MascotError, ScenarioError
from .._graph import Topology
from .._graph_dict import written_table
from .._keypath import escape, key_path_of
from .._solver._base import AbstractSolver
from .._solver._table import solver_from_dict
from ._agents_table import read_agents
from ._assumptions import Finding, assumption_1, spanning_tree
from ._context import _Ctx, _kind, _number, _show, _table, _unknown
from ._design_table import check_known_steps, read_design
from ._initial_table import read_initial
from ._limits_table import check_order, check_work, read_limits
from ._models import evaluate_constants
from ._output_table import ode_states, read_output
from ._practice_table import read_practice
from ._resolved import ResolvedScenario
from ._scenario import Scenario
from ._toml import TOP_LEVEL, parse_text, read_document

# The shortest horizon accepted (docs/scenario.md): the integrator's first step is at least
# 1e-10 s and a step below 1e-13 s collapses.
MIN_T1 = 1e-9


def resolve_scenario(data: Mapping[str, Any], *, source: str = "<scenario>") -> ResolvedScenario:
    """Validates a scenario document (the parsed TOML) and evaluates it, recording instead of
    raising the assumptions of the paper that do not hold.

    **Arguments:**

    - `data`: the document.
    - `source`: the name put in front of every error message (a file name).

    **Returns:** the `ResolvedScenario`.
    """
    ctx = _Ctx(source)
    prefix = f"{escape(source)}: "
    try:
        with np.errstate(all="ignore"):  # every derived value is checked to be finite
            return _resolve(ctx, data)
    except ScenarioError as err:
        message = escape(str(err))
        if message == str(err) and message.startswith(prefix):
            raise
        raise ScenarioError(message if message.startswith(prefix) else prefix + message) from None
    except MascotError as err:
        raise ScenarioError(prefix + escape(str(err))) from None


def _graph(ctx: _Ctx, data, seed) -> tuple[Topology, dict]:
    g = _table(ctx, data, "graph", "", required=True)
    try:
        topology = Topology.from_dict(g, seed=seed)
    except MascotError as err:
        ctx.fail(*key_path_of(err, "graph"))
    return topology, written_table(g, topology)


def _solver(ctx: _Ctx, data) -> AbstractSolver:
    s = _table(ctx, data, "solver", "")
    try:
        return solver_from_dict(s)
    except MascotError as err:
        ctx.fail(*key_path_of(err, "solver"))


def _resolve(ctx: _Ctx, data: Mapping[str, Any]) -> ResolvedScenario:
    if not isinstance(data, Mapping):
        ctx.fail("(top level)", "must be a table")
    _unknown(ctx, data, TOP_LEVEL, "")
    spec: dict[str, Any] = copy.deepcopy(dict(data))
    source = ctx.source
    name = data.get("name", Path(source).stem if not source.startswith("<") else "scenario")
    if not isinstance(name, str) or not name.strip():
        ctx.fail("name", f"must be a non-empty string, got {_show(name)}")
    if not name.isprintable():
        char = next(c for c in name if not c.isprintable())
        ctx.fail(
            "name", f"holds the control character U+{ord(char):04X}; a name is one line of text"
        )
    description = data.get("description", "")
    if not isinstance(description, str):
        ctx.fail("description", f"must be a string, got {_kind(description)} {_show(description)}")
    if "t1" not in data:
        ctx.fail("t1", "missing (required): the final time in seconds, a number > 0")
    t1 = float(_number(ctx, data["t1"], "t1", positive=True))
    if t1 < MIN_T1:
        ctx.fail(
            "t1",
            f"must be >= {MIN_T1:g} s, the shortest horizon the integrator resolves (its first "
            f"step is at least 1e-10 s), got {t1!r}",
        )
    seed = data.get("seed")
    if seed is not None:
        _number(ctx, seed, "seed", integer=True, minimum=0)
    rng = np.random.default_rng(seed) if seed is not None else None
    limits = read_limits(ctx, data)
    constants = evaluate_constants(data.get("constants", {}), "constants", {}, ctx.fail)
    failures: list[Finding] = []
    warnings: list[Finding] = []

    topology, spec["graph"] = _graph(ctx, data, seed)
    n = topology.n
    models, m, dims = read_agents(ctx, data, n, constants)
    check_order(ctx, m, limits, "agents")
    design, lam, root_gamma_spec = read_design(ctx, data, m, n, constants, t1, failures)
    check_known_steps(ctx, models, design)
    assumption_1(models, t1, failures, warnings)
    spanning_tree(topology, failures)

    x0, xi0, root_gamma, draws = read_initial(ctx, data, n, m, rng, constants, root_gamma_spec)
    if root_gamma is not None:
        spec["design"]["root_gamma"] = root_gamma
    spec.setdefault("initial", {})
    spec["initial"]["x0"] = x0.tolist()
    spec["initial"]["xi0"] = xi0.tolist()

    solver = _solver(ctx, data)
    practice = read_practice(ctx, data, t1, topology, limits, solver)
    states = ode_states(m, dims, design, practice.control, practice.channel, practice.actuator)
    ts, spec["output"] = read_output(
        ctx,
        data,
        t1,
        states,
        n,
        m,
        max_points=limits.max_output_times,
        max_bytes=limits.max_output_gib * 1024**3,
    )
    check_work(ctx, states, t1, solver.max_steps, limits)
    spec["name"] = name
    spec["solver"] = solver.to_dict()
    spec.update(practice.tables())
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
        control=practice.control,
        channel=practice.channel,
        actuator=practice.actuator,
    )


def scenario_from_dict(data: Mapping[str, Any], *, source: str = "<scenario>") -> Scenario:
    """Validates a scenario document (the parsed TOML) and builds the [`mascot.Scenario`][];
    raises [`mascot.ScenarioError`][] (one line: file, key path, problem) if it is invalid or
    an assumption of the paper fails."""
    return resolve_scenario(data, source=source).build()


def load_scenario(path: str | Path) -> Scenario:
    """Reads, validates and builds the scenario file `path`."""
    data, _ = read_document(path)
    return scenario_from_dict(data, source=str(path))


def scenario_from_text(text: str, *, source: str = "<scenario>") -> Scenario:
    """Validates and builds a scenario from TOML text."""
    return scenario_from_dict(parse_text(text, source=source), source=source)
