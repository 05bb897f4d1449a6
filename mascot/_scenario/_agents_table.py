"""The `[agents]` table of a scenario file, and the registry of agent kinds.

`[agents]` is one table for all agents (with `[[agents.override]]` tables for some of them) or
one `[[agents]]` table per agent. Each gives a custom model (`phi`, `gains`, `theta`, `tau`,
`parameters`, `constants`) or a `kind`: a named expression template
([`mascot.register_agent_template`][]) whose keys the table's own keys override, or a kind that
Python code builds ([`mascot.register_agent_kind`][]).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .._agent import Agent
from .._errors import MascotError, ScenarioError
from ._context import _Ctx, _kind, _number, _show, _unknown
from ._models import MODEL_KEYS, ResolvedModels, resolve_models
from ._templates import AGENT_TEMPLATES

AgentBuilder = Callable[[Mapping[str, Any], int], Agent]
_BUILDERS: dict[str, AgentBuilder] = {}


def register_agent_kind(kind: str, builder: AgentBuilder) -> None:
    """Makes `kind = "<kind>"` available in the `[agents]` table of scenario files, for agents
    that Python code builds.

    **Arguments:**

    - `kind`: the name.
    - `builder`: `builder(table, index)` gets the agent's table as the file gives it (with its
      overrides applied), without `kind`, and the agent's 1-based `index`, and returns a
      [`mascot.Agent`][]. It refuses a table by raising [`mascot.ScenarioError`][] (or any
      [`mascot.MascotError`][]) with a message; the file name and the key path of the table go
      in front of it.
    """
    if not isinstance(kind, str) or not kind or kind == "custom" or kind in AGENT_TEMPLATES:
        raise ScenarioError(
            "register_agent_kind: kind must be a name that is not custom or a template, "
            f"got {kind!r}"
        )
    if not callable(builder):
        raise ScenarioError(f"register_agent_kind: builder must be callable, got {builder!r}")
    _BUILDERS[kind] = builder


def _kinds() -> str:
    return ", ".join(["custom", *AGENT_TEMPLATES, *_BUILDERS])


def _is_built(kind: Any) -> bool:
    """Whether `kind` names an agent kind that Python builds."""
    return isinstance(kind, str) and kind in _BUILDERS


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
        """This entry with `other`'s keys on top (`parameters`, `constants` merged by name)."""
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
    """`kind` replaced by its template (the entry's own keys win); a built kind's entry
    without `kind`."""
    table = entry.table
    if "kind" not in table:
        if "phi" not in table:
            ctx.fail(
                entry.where,
                "give a custom model (phi, gains, theta, ...) or a kind; kinds: " + _kinds(),
            )
        return "custom", entry
    kind = table["kind"]
    if not isinstance(kind, str):
        ctx.fail(
            f"{entry.where}.kind",
            f"must be an agent kind name (a string), got {_kind(kind)} {_show(kind)}",
        )
    rest = _Entry({k: v for k, v in table.items() if k != "kind"}, entry.where)
    rest.paths = {k: v for k, v in entry.paths.items() if k != "kind"}
    if kind == "custom":
        return kind, rest
    if kind in AGENT_TEMPLATES:
        template = _Entry(copy.deepcopy(AGENT_TEMPLATES[kind]), f"{entry.where}(kind {kind})")
        return kind, template.overlay(rest)
    if kind in _BUILDERS:
        return kind, rest
    ctx.fail(f"{entry.where}.kind", f"unknown agent kind {_show(kind)}; one of {_kinds()}")


def _indices(ctx, value, path, n) -> list[int]:
    """The agents (1-based) of an override's `index`: one or a list."""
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


def _groups(ctx, a, n) -> list[tuple[_Entry, list[int], str]]:
    """The model entries of `[agents]`, each with its agents and kind."""
    groups: list[tuple[_Entry, list[int], str]] = []
    if isinstance(a, dict):
        allowed = ("kind", "count", "override", *MODEL_KEYS)
        if not _is_built(a.get("kind")):  # a Python builder checks its own keys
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
            if not _is_built(a.get("kind")):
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
            kind, entry = _expand_kind(ctx, base)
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
            if not _is_built(entry.get("kind")):
                _unknown(ctx, entry, ("kind", *MODEL_KEYS), where)
            kind, expanded = _expand_kind(ctx, _Entry(entry, where))
            groups.append((expanded, [i + 1], kind))
    else:
        ctx.fail(
            "agents",
            f"must be a table [agents] or an array of tables [[agents]], got {_kind(a)}",
        )
    return groups


def _built(ctx: _Ctx, kind: str, entry: _Entry, i: int) -> Agent:
    """Agent `i` of a kind that Python code builds."""
    try:
        agent = _BUILDERS[kind](copy.deepcopy(entry.table), i)
    except MascotError as err:
        ctx.fail(entry.where, str(err))
    if not isinstance(agent, Agent):
        ctx.fail(entry.where, f"kind {kind!r} built a {type(agent).__name__}, not an Agent")
    return agent


def read_agents(ctx: _Ctx, data, n, constants) -> tuple[list, int, np.ndarray]:
    """The `[agents]` table: per model entry its evaluated `ResolvedModels`, or
    `(index, agent)` for a built kind; the common order `m`; `dim(theta_i)` per agent."""
    a = data.get("agents")
    if a is None:
        ctx.fail(
            "agents",
            "missing (required): an [agents] table (a model for all agents) or one [[agents]] "
            "table per agent",
        )
    models: list[ResolvedModels | tuple[int, Agent]] = []
    order: list[tuple[int, int, str]] = []  # (agent, m, path) for the order check
    dims = np.zeros(n, dtype=int)
    for entry, members, kind in _groups(ctx, a, n):
        if kind in _BUILDERS:
            for i in members:
                agent = _built(ctx, kind, entry, i)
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
