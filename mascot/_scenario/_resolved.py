"""A validated, evaluated scenario document, before the paper's assumptions are required."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .._agent import Agent
from .._design._constants import BacksteppingDesign
from .._errors import MascotError, ScenarioError
from .._graph import Topology
from .._network import Network
from .._practice._options import Actuator, Channel, SampledControl
from .._reference import ReferenceGenerator, gamma_values
from .._solver._base import AbstractSolver
from ._assumptions import LABELS, Finding
from ._models import ResolvedModels
from ._output_table import ode_states
from ._scenario import Scenario


@dataclasses.dataclass
class ResolvedScenario:
    """A validated, evaluated scenario document; `build` makes the [`mascot.Scenario`][].
    `failures` lists the assumptions that do not hold, `warnings` what looks doubtful;
    `control`, `channel` and `actuator` are the options of the file's tables of those names
    (None where it has none)."""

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
    control: SampledControl | None = None
    channel: Channel | None = None
    actuator: Actuator | None = None

    @property
    def ok(self) -> bool:
        """Whether every assumption holds."""
        return not self.failures

    def raise_failures(self) -> None:
        """Raises [`mascot.ScenarioError`][] for the first failing assumption, in the
        paper's order, saying how many more fail."""
        if self.failures:
            f = min(self.failures, key=lambda f: LABELS.index(f.label))
            more = len(self.failures) - 1
            tail = f" ({more} more; run mascot check for all)" if more else ""
            raise ScenarioError(f"{self.source}: {f.path}: {f.message}{tail}")

    def agents(self) -> list[Agent]:
        """The agents, in order."""
        out: list[Agent | None] = [None] * self.n
        for item in self.models:
            if isinstance(item, ResolvedModels):
                for i, agent in zip(item.indices.tolist(), item.agents(), strict=True):
                    out[i - 1] = agent
            else:
                out[item[0] - 1] = item[1]
        return out  # type: ignore[return-value]

    def gammas(self) -> np.ndarray:
        """`gamma_i` of eq. (2) (a root holds `root_gamma` or its initial output)."""
        return gamma_values(self.lam[:, 0], self.topology.in_degree, self.x0[:, 0], self.root_gamma)

    def ode_states(self) -> int:
        """The number of ODE states of the closed loop."""
        return ode_states(self.m, self.dims, self.design, self.control, self.channel, self.actuator)

    def build(self) -> Scenario:
        """The [`mascot.Scenario`][] (raises ScenarioError if an assumption fails)."""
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
            control=self.control,
            channel=self.channel,
            actuator=self.actuator,
        )
