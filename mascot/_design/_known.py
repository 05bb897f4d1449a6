"""The condition on known-gain steps (`BacksteppingDesign.known_gains`, docs/algorithm.md
section 5, Example 1).

A leading step `l <= r` of the design has a known gain when its gain `g_{i,l}` is the plant's and
it carries no uncertainty: `phi_{i,l} = 0` and `tau_{i,l} = 0` for every agent. The regressors
and disturbances are probed at fixed random points, every group of agents that share a
structure at once.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .._agent import Agent, stack, structure_key
from .._errors import DesignError

_PROBES = 7


@dataclasses.dataclass(frozen=True)
class KnownStepViolation:
    """Where the condition fails first: the 1-based `agent` and `step`, `what` fails
    (`"gain"`, `"phi"` or `"tau"`), the regressor's `component` (for `"phi"`) and the agent's
    `gain` `g_{i,step}` (for `"gain"`)."""

    agent: int
    step: int
    what: str
    component: int = 0
    gain: float = 0.0


class KnownStepError(DesignError):
    """A known-gain step whose agent does not satisfy the condition; `violation` says where."""

    def __init__(self, message: str, violation: KnownStepViolation):
        super().__init__(message)
        self.violation = violation


def _groups(agents: Sequence[Agent]) -> list[list[int]]:
    """The 0-based indices of the agents that share one structure, in order of appearance."""
    groups: dict[object, list[int]] = {}
    for k, agent in enumerate(agents):
        groups.setdefault(structure_key(agent), []).append(k)
    return list(groups.values())


def _probe(agents: Sequence[Agent], r: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`phi_{i,l}` at the probe states, `(agents, r, probes, p)`; `tau_{i,l}` at the probe
    times, `(agents, probes, m)`; the gains, `(agents, m)`."""
    m = agents[0].order
    probes_x = jnp.asarray(np.random.default_rng(0).normal(scale=2.0, size=(_PROBES, m)))
    probes_t = jnp.asarray(np.linspace(0.0, 10.0, _PROBES))
    stacked = stack(agents)

    def one(agent: Agent):
        phi = [
            jax.vmap(lambda x, l=l: agent.regressor(l, x[:l]))(probes_x) for l in range(1, r + 1)
        ]
        return jnp.stack(phi), jax.vmap(agent.disturbance)(probes_t)

    phi, tau = jax.vmap(one)(stacked)
    return np.asarray(phi), np.asarray(tau), np.asarray(stacked.gains)


def find_known_step_violation(
    known_gains: Sequence[float], agents: Sequence[Agent]
) -> KnownStepViolation | None:
    """The first violation of the known-gain condition, or None.

    **Arguments:**

    - `known_gains`: `g_1, ..., g_r` of the leading known-gain steps.
    - `agents`: the agents, all of one order `m > r`.

    **Returns:** for the first step `l` where some agent fails, the first agent whose gain
    differs from `g_l`, else the first agent with a nonzero `phi_{i,l}`, else the first with a
    nonzero `tau_{i,l}`; None when the condition holds.
    """
    r = len(known_gains)
    if r == 0 or not agents:
        return None
    found: dict[tuple[int, int], KnownStepViolation] = {}
    for members in _groups(agents):
        phi, tau, gains = _probe([agents[k] for k in members], r)
        for l in range(1, r + 1):
            checks = (
                ("gain", gains[:, l - 1] != known_gains[l - 1]),
                ("phi", np.any(phi[:, l - 1] != 0, axis=1)),
                ("tau", np.any(tau[:, :, l - 1] != 0, axis=1)),
            )
            for code, (what, bad) in enumerate(checks):
                rows = np.flatnonzero(np.reshape(bad, (len(members), -1)).any(axis=1))
                if not rows.size:
                    continue
                row = int(rows[0])
                component = int(np.flatnonzero(bad[row])[0]) if what == "phi" else 0
                violation = KnownStepViolation(
                    members[row] + 1, l, what, component, float(gains[row, l - 1])
                )
                key = (l, code)
                if key not in found or violation.agent < found[key].agent:
                    found[key] = violation
    return found[min(found)] if found else None


def check_known_steps(known_gains: Sequence[float], agents: Sequence[Agent]) -> None:
    """Raises [`KnownStepError`] unless every known-gain step of every agent has the plant's
    gain and carries no uncertainty (see `find_known_step_violation`)."""
    v = find_known_step_violation(known_gains, agents)
    if v is None:
        return
    l, i = v.step, v.agent
    if v.what == "gain":
        message = (
            f"known_gains[{l - 1}] = {known_gains[l - 1]:g} but agent {i} has g_{l} = "
            f"{v.gain:.6g}; a known gain must be the plant's gain"
        )
    else:
        name = "regressor phi" if v.what == "phi" else "disturbance tau"
        message = (
            f"known_gains makes step {l} a known-gain step, which carries no uncertainty, but "
            f"agent {i} has a nonzero {name}_{l}; use an adaptive step"
        )
    raise KnownStepError(message, v)
