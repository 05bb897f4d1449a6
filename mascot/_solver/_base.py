"""The family of time-stepping methods, the status codes of a run and argument checks."""

from __future__ import annotations

import abc
import math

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
    """A time-stepping method for the closed loop."""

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
        """The Rosenbrock integrator of the stiff phases (a :class:`RosenbrockW`: the solver
        itself, or the one a switching solver hands over to)."""

    @property
    @abc.abstractmethod
    def label(self) -> str:
        """A short description for results and logs, e.g. ``"RosenbrockW/RODAS5P"``."""


def check_tol(name: str, value, *, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise MascotError(f"{name} must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise MascotError(f"{name} must be > 0, got {value!r}")
    return float(value)


def check_count(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise MascotError(f"{name} must be an int, got {value!r}")
    if value < 1:
        raise MascotError(f"{name} must be >= 1, got {value}")
    return value
