"""Multirate steps for large networks: `Multirate`.

A coarse step of size `H` (the explicit pair of `AutoSwitch`, or now and then its Rosenbrock
method) is taken by every agent and gives each agent its own error estimate (Savcenco,
Hundsdorfer & Verwer, "A multirate time stepping strategy for stiff ordinary differential
equations", BIT 47, 2007). The agents above the tolerance (and, with `halo`, the agents that
hear them) form a part of the network, which is integrated again over the same step by the
single-rate solver `fine`, with the neighbours outside the part interpolated (cubic Hermite in
their outputs `x_{j,1}` over the coarse step: the only thing an agent hears of another is
`x_{j,1}`, docs/algorithm.md section 3). The coarse step size is controlled so that about
`fraction` of the agents need the second integration; a coarse step that would send more than
`capacity` of them is rejected.

The compiled pieces are in `_multirate_steps`; the loop over coarse steps runs on the host
(`_multirate_run`), since the part changes size from step to step.
"""

from __future__ import annotations

import numpy as np

from .._errors import MascotError
from ._base import AbstractSolver, check_tol
from ._multirate_run import run_multirate
from ._rk_tableau import ExplicitTableau
from ._switch import AutoSwitch

# default shares of a network of n agents: about DEFAULT_ABOVE agents above the tolerance per
# coarse step, parts of at most DEFAULT_PART (see Multirate)
DEFAULT_ABOVE, DEFAULT_PART = 100, 500


class Multirate(AbstractSolver):
    """Coarse steps for every agent, and the agents that miss the tolerance integrated again by
    `fine` (see the module docstring). The agents must share one structure (one group).

    **Arguments:**

    - `fine`: the single-rate solver of the parts, an [`mascot.AutoSwitch`][]; the coarse
      steps share its tolerances, explicit pair and explicit tolerance.
    - `fraction`: the share of the agents that the coarse step size aims to send to the
      second integration (None: `min(0.05, 100/n)` for `n` agents).
    - `capacity`: a coarse step that would send more than this share is rejected (None:
      `min(0.2, 500/n)`). A `fraction` given alone sets `capacity = min(1, 4 fraction)`; a
      `capacity` given alone caps the default `fraction` at a quarter of it.
    - `halo`: also send the agents that hear an agent above the tolerance (their coarse step
      used that agent's coarse output).

    The coarse steps are explicit or Rosenbrock steps: every so many accepted steps one is
    taken with the other kind, and the kind that allows the longer step per cost goes on
    (`_multirate_run`).
    """

    fine: AutoSwitch = AutoSwitch()
    fraction: float | None = None
    capacity: float | None = None
    halo: bool = True

    def __check_init__(self):
        if not isinstance(self.fine, AutoSwitch):
            raise MascotError(f"fine must be an AutoSwitch, got {type(self.fine).__name__}")
        for name in ("fraction", "capacity"):
            value = getattr(self, name)
            if value is not None:
                check_tol(name, value)
                if not value <= 1.0:
                    raise MascotError(f"{name} must be at most 1, got {value!r}")
        if self.fraction is not None and self.capacity is not None:
            if not self.fraction < self.capacity:
                raise MascotError(
                    f"need 0 < fraction < capacity <= 1, got fraction = {self.fraction!r}, "
                    f"capacity = {self.capacity!r}"
                )
        elif self.fraction is not None and not self.fraction < 1.0:
            raise MascotError(
                f"fraction must be below 1 (capacity, not given, is above it), got "
                f"{self.fraction!r}"
            )
        if not isinstance(self.halo, bool):
            raise MascotError(f"halo must be True or False, got {self.halo!r}")

    def shares(self, n: int) -> tuple[float, float]:
        """`(fraction, capacity)` for a network of `n` agents (see the arguments)."""
        fraction = min(0.05, DEFAULT_ABOVE / n)  # the defaults
        capacity = min(0.2, DEFAULT_PART / n)
        if self.fraction is not None and self.capacity is not None:
            return self.fraction, self.capacity
        if self.fraction is not None:
            return self.fraction, min(1.0, 4 * self.fraction)
        if self.capacity is not None:
            return min(fraction, self.capacity / 4), self.capacity
        return fraction, capacity

    @property
    def tableau(self) -> ExplicitTableau:
        return self.fine.tableau

    @property
    def rtol(self) -> float:
        return self.fine.rtol

    @property
    def atol(self) -> float:
        return self.fine.atol

    @property
    def max_steps(self) -> int:
        return self.fine.max_steps

    @property
    def implicit(self):
        return self.fine.implicit

    @property
    def label(self) -> str:
        return f"Multirate({self.fine.label})"

    @property
    def kinds(self) -> tuple[None]:
        """One compiled program per part size (the parts run `fine`'s combined loop)."""
        return (None,)

    @property
    def starts_stiff(self) -> bool:
        return False

    @property
    def supports_events(self) -> bool:
        return False

    @property
    def supports_ensembles(self) -> bool:
        return False

    def longest_kind(self, layouts) -> None:
        return None

    def init(self, field):
        """`fine`'s: the parts take `fine`'s steps."""
        return self.fine.init(field)

    def step(self, field, consts, st, t_end, kind=None):
        """`fine`'s step (a part's)."""
        return self.fine.step(field, consts, st, t_end, kind)

    def integrate(self, field, t0, t1, grid, y0, *, progress=None, compiled=None):
        """The host loop over coarse steps (`_multirate_run.run_multirate`); the statistics
        are `parts`, `part_steps`, `largest_part` and `agent_steps`."""
        state = run_multirate(field, self, t0, t1, grid, np.asarray(y0[0], float), progress)
        stats = {
            "parts": state.parts,
            "part_steps": state.part_steps,
            "largest_part": state.largest_part,
            "agent_steps": state.agent_steps,
        }
        return state, stats

    def to_dict(self) -> dict:
        table = {**self.fine.to_dict(), "method": "multirate"}
        for key in ("fraction", "capacity"):  # the shares given (the others follow n)
            if getattr(self, key) is not None:
                table[key] = getattr(self, key)
        return table


__all__ = ["Multirate"]
