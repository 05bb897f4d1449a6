"""The solver protocol, the status codes of a run and argument checks."""

from __future__ import annotations

import abc
import math
from collections.abc import Callable
from typing import Any

import equinox as eqx

from .._errors import MascotError

# Status codes of a run.
RUNNING, DONE, MAX_STEPS, STEP_COLLAPSE, NON_FINITE = 0, 1, 2, 3, 4
STATUS_TEXT = {
    RUNNING: "running",
    DONE: "completed",
    MAX_STEPS: "reached the maximum number of steps",
    STEP_COLLAPSE: "the step size collapsed",
    NON_FINITE: "the vector field became non-finite",
}


class AbstractSolver(eqx.Module):
    """A time-stepping method for a closed loop (an `AbstractField`).

    A solver owns its step (`init` once per compiled loop, then `step` per attempt) and its
    driver (`integrate`, which `simulate` calls). `kinds` names the compiled loops it runs:
    `(None,)` for one loop, `("explicit", "implicit")` for a solver that switches between two
    kinds of step, each compiled as a loop of its own.
    """

    @property
    @abc.abstractmethod
    def rtol(self) -> float:
        """Relative tolerance of the error norm."""

    @property
    @abc.abstractmethod
    def atol(self) -> float:
        """Absolute tolerance of the error norm."""

    @property
    @abc.abstractmethod
    def max_steps(self) -> int:
        """The run stops after this many steps."""

    @property
    @abc.abstractmethod
    def implicit(self) -> AbstractSolver:
        """The [`mascot.RosenbrockW`][] of the stiff phases: the solver itself, or the one
        a switching solver hands over to. Its tolerances, Jacobian method and step-size
        controller apply to every step."""

    @property
    @abc.abstractmethod
    def label(self) -> str:
        """A short description for results and logs, e.g. `"RosenbrockW/RODAS5P"`."""

    @property
    @abc.abstractmethod
    def kinds(self) -> tuple[str | None, ...]:
        """The kinds of compiled loop the solver runs: `(None,)` or
        `("explicit", "implicit")`."""

    @property
    @abc.abstractmethod
    def starts_stiff(self) -> bool:
        """Whether a run starts with the Rosenbrock method (else with explicit steps)."""

    @property
    def supports_ensembles(self) -> bool:
        """Whether [`mascot.simulate_ensemble`][] can run the solver (its batches of members
        run the compiled loops of `kinds`)."""
        return True

    @property
    def supports_events(self) -> bool:
        """Whether the solver stops its steps at a field's events (`AbstractField.has_events`:
        a sampled controller, a channel), as a run with those needs."""
        return True

    @abc.abstractmethod
    def init(self, field) -> Any:
        """What every step of a compiled loop reads and the loop computes once, before it
        starts (for example the dense adjacency matrix of an exact coupling)."""

    @abc.abstractmethod
    def step(self, field, consts, st, t_end, kind: str | None = None):
        """One step attempt from the refreshed loop state `st` (a `LoopState`), towards
        `t_end`.

        **Arguments:**

        - `field`: the closed loop, an `AbstractField`.
        - `consts`: what `init(field)` returned.
        - `st`: the loop state, its point evaluated (`_refresh.refresh`).
        - `t_end`: the end of the integration.
        - `kind`: for a solver of two kinds, the kind of step of this loop (None: both).

        **Returns:** the loop state after the attempt; a state that is not running or has
        reached `t_end` comes back as it is.
        """

    @abc.abstractmethod
    def longest_kind(self, layouts) -> str | None:
        """Of `kinds`, the loop with the longer compilation (traced first when both compile
        at once); None for a solver of one kind."""

    @abc.abstractmethod
    def integrate(
        self,
        field,
        t0: float,
        t1: float,
        grid,
        y0: tuple,
        *,
        progress: Callable[[float, float], None] | None = None,
        compiled: Callable[[], None] | None = None,
    ) -> tuple[Any, dict]:
        """Integrate `field` from `(t0, y0)` to `t1`, saving the state at the times `grid`.

        **Arguments:**

        - `field`: the closed loop, an `AbstractField`.
        - `t0`, `t1`: the interval.
        - `grid`: the output times, a NumPy array in `[t0, t1]`.
        - `y0`: the initial state, one NumPy array `(n_g, W_g)` per group.
        - `progress`: called as `progress(t, t1)` as the run advances.
        - `compiled`: called once, when the run's compiled loops are ready.

        **Returns:** `(state, stats)`: the final state (with the fields of a `LoopState` that
        `SimulationResult.from_loop` reads) and the solver's own statistics.
        """

    @abc.abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """The `[solver]` table of a scenario file that gives this solver
        (`_table.solver_from_dict` reads it back)."""


def check_tol(name: str, value, *, positive: bool = True) -> float:
    """`value` as a float if it is a finite number (and > 0 with `positive`), else a
    `MascotError` naming `name`."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise MascotError(f"{name} must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise MascotError(f"{name} must be > 0, got {value!r}")
    return float(value)


def check_count(name: str, value) -> int:
    """`value` if it is an int >= 1, else a `MascotError` naming `name`."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise MascotError(f"{name} must be an int, got {value!r}")
    if value < 1:
        raise MascotError(f"{name} must be >= 1, got {value}")
    return value
