"""A scenario: a network with its initial values, horizon, output grid and solver, and the
practical conditions of its run (a sampled controller, a channel, an actuator); what a
scenario file describes and what `mascot run` simulates."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import numpy as np

from .._network import Network
from .._practice._options import Actuator, Channel, SampledControl
from .._result import SimulationResult
from .._simulate import simulate
from .._solver._base import AbstractSolver
from ._toml import spec_to_toml


class Scenario(eqx.Module):
    """Everything one simulation needs. `spec` is the complete, resolved description (every
    random draw replaced by its value) from which the scenario file is written back;
    `draws` records the values drawn from `seed`. `control`, `channel` and `actuator`
    ([`mascot.SampledControl`][], [`mascot.Channel`][], [`mascot.Actuator`][]) are None for
    the paper's ideal loop: a continuous controller that hears its neighbours' outputs
    exactly and at once, and drives its plant with any input."""

    name: str = eqx.field(static=True)
    network: Network
    t1: float = eqx.field(static=True)
    x0: np.ndarray
    xi0: np.ndarray | None
    ts: np.ndarray
    solver: AbstractSolver
    seed: int | None = eqx.field(static=True)
    draws: dict[str, Any] = eqx.field(static=True)
    spec: dict[str, Any] = eqx.field(static=True)
    description: str = eqx.field(static=True, default="")
    control: SampledControl | None = None
    channel: Channel | None = None
    actuator: Actuator | None = None

    @property
    def practical(self) -> bool:
        """Whether the run has a `control`, `channel` or `actuator`."""
        return any(v is not None for v in self.conditions.values())

    @property
    def conditions(self) -> dict[str, Any]:
        """`control`, `channel` and `actuator` by name: the keyword arguments of
        [`mascot.simulate`][] and [`mascot.simulate_ensemble`][] for them."""
        return {"control": self.control, "channel": self.channel, "actuator": self.actuator}

    def simulate(
        self, *, progress: Callable[[float, float], None] | None = None, throw: bool = True
    ) -> SimulationResult:
        """Run [`mascot.simulate`][] with this scenario's settings; the random draws of the
        channel and of the measurement noise come from `seed` (0 without one)."""
        return simulate(
            self.network,
            self.t1,
            self.x0,
            xi0=self.xi0,
            ts=self.ts,
            solver=self.solver,
            **self.conditions,
            seed=self.seed or 0,
            progress=progress,
            throw=throw,
        )

    def to_toml(self) -> str:
        """The complete scenario as TOML text (`mascot run` on it reproduces this run)."""
        return spec_to_toml(self.spec)
