"""Ensemble members of a scenario file: the network, horizon and solver of the file, with the
random initial values it declares (`{uniform = [low, high]}`) drawn again for every member.
Its `[control]`, `[channel]` and `[actuator]` apply to every member.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ScenarioError
from ._context import _Ctx, _draw
from ._initial_table import initial_x0
from ._limits_table import check_work, read_limits
from ._load import scenario_from_dict
from ._models import evaluate_constants
from ._output_table import ode_states
from ._scenario import Scenario
from ._toml import read_document

MAX_MEMBERS = 1_000_000


def member_rng(seed: int, member: int) -> np.random.Generator:
    """The random stream of `member` (1-based) of an ensemble with seed `seed`."""
    return np.random.default_rng([seed, member])


def scenario_members(
    path: str | Path, *, members: int, seed: int = 0
) -> tuple[Scenario, np.ndarray, np.ndarray]:
    """The scenario of the file `path` and `members` sets of initial values `(x0, xi0)`,
    each `(members, n, m)`: member `b` draws every random initial value of the file
    (`initial.x0`, `initial.xi0`) from `numpy.random.default_rng([seed, b])`. What is not
    random (graph, agents, design, a fixed `x0`) is the file's own, shared by every member.
    A file with a `[control]`, `[channel]` or `[actuator]` table is refused.
    """
    if isinstance(members, bool) or not isinstance(members, int) or members < 1:
        raise ScenarioError(f"members must be an integer >= 1, got {members!r}")
    if members > MAX_MEMBERS:
        raise ScenarioError(f"members = {members} is more than {MAX_MEMBERS}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"seed must be an integer >= 0, got {seed!r}")
    data, _ = read_document(path)
    source = str(path)
    scenario = scenario_from_dict(data, source=source)
    ctx = _Ctx(source)
    init: dict[str, Any] = data["initial"]
    xi_spec = init.get("xi0", "x0")
    if not isinstance(init["x0"], dict) and not isinstance(xi_spec, dict):
        ctx.fail(
            "initial.x0",
            "is fixed, so every member would be the same run; an ensemble draws its members' "
            "initial values from x0 = {uniform = [low, high]} (or a random xi0)",
        )
    m = scenario.network.m
    dims = np.asarray([agent.dim for agent in scenario.network.agents])
    states = ode_states(
        m, dims, scenario.network.design, scenario.control, scenario.channel, scenario.actuator
    )
    limits = read_limits(ctx, data)
    check_work(ctx, states, scenario.t1, scenario.solver.max_steps, limits, members=members)
    x0s, xi0s = draw_initial_values(
        data, scenario, [member_rng(seed, b + 1) for b in range(members)], source=source
    )
    return scenario, x0s, xi0s


def draw_initial_values(
    data: dict[str, Any], scenario: Scenario, rngs: list[np.random.Generator], *, source: str
) -> tuple[np.ndarray, np.ndarray]:
    """`(x0s, xi0s)`, each `(len(rngs), n, m)`: run `b` draws every random initial value of
    the scenario document `data` (`initial.x0`, `initial.xi0`) from `rngs[b]`; what is not
    random is `scenario`'s own.

    **Arguments:**

    - `data`: the scenario document; `scenario`: the scenario built from it.
    - `rngs`: one random stream per run.
    - `source`: the name in front of error messages.
    """
    ctx = _Ctx(source)
    init: dict[str, Any] = data["initial"]
    xi_spec = init.get("xi0", "x0")
    n, m = scenario.network.n, scenario.network.m
    constants = evaluate_constants(data.get("constants", {}), "constants", {}, ctx.fail)
    x0s = np.empty((len(rngs), n, m))
    xi0s = np.empty((len(rngs), n, m))
    for b, rng in enumerate(rngs):
        xi1 = _draw(ctx, xi_spec, "initial.xi0", rng, n, constants)
        x0s[b] = initial_x0(ctx, init["x0"], n, m, rng, constants, {})
        if xi1 is not None:
            xi0s[b] = 0.0
            xi0s[b, :, 0] = xi1
        elif xi_spec == "x0":
            xi0s[b] = x0s[b]
        else:
            xi0s[b] = scenario.xi0
    return x0s, xi0s


__all__ = [
    "draw_initial_values",
    "member_rng",
    "scenario_members",
]
