"""Automatic switching between an explicit method and the Rosenbrock integrator."""

from __future__ import annotations

from .._errors import MascotError
from . import _explicit
from ._rosenbrock import AbstractSolver, RosenbrockW, check_count, check_tol


class AutoSwitch(AbstractSolver):
    """Dormand-Prince 5(4) while the closed loop is not stiff, ``stiff`` (a
    :class:`RosenbrockW`) while it is, switching automatically in both directions (the idea
    of LSODA and of ``AutoTsit5(Rodas5P())`` in DifferentialEquations.jl).

    The paper's transients are often accuracy-limited rather than stiff: while a Nussbaum gain
    searches, the solution oscillates fast and every method takes steps far inside the explicit
    stability region (Example 1: about 56,000 steps of ``5e-6`` in its first 0.3 s, where
    ``h |lambda| < 0.5``). An explicit step costs a few field evaluations and no Jacobian
    or factorisation. Once the robust terms dominate (``|lambda|`` in the thousands, and growing
    like ``1/epsilon``), the Rosenbrock method takes steps a hundred times longer.

    **Switching.** In the explicit phase each accepted step estimates ``h |lambda|`` (Hairer's
    test, see ``_explicit``); after ``stiff_after`` accepted steps above ``stiff_threshold``
    (a run of ``nonstiff_reset`` steps below it clears the count) the run goes on with
    ``stiff``. In the implicit phase each accepted step bounds the spectral radius of the full
    Jacobian by its largest absolute row sum (the per-agent blocks plus the neighbour coupling);
    after ``nonstiff_after`` accepted steps in a row with ``h`` times that bound below
    ``nonstiff_threshold`` the run goes back to the explicit method. A run starts explicit.

    **Accuracy.** The explicit steps are controlled to ``explicit_tolerance`` times ``stiff``'s
    tolerances (the same error norm). At equal tolerances the explicit transient of Example 2
    came out twice as far from a reference solution as the Rosenbrock run (1.2e-8 against
    5.8e-9 in ``x_{i,1}``); at an eighth of them it is closer (2.7e-9), and Example 1 is closer
    in every variant (3e-9 against 3.9e-7).

    **Stiffness threshold.** Dormand-Prince is stable up to ``h |lambda|`` of about 3.3 on the
    negative real axis, but its step size controller settles below that where stability limits
    the step: in Example 2, once ``1/epsilon`` has grown, the explicit steps sat at
    ``h |lambda|`` between 1.75 and 2.25 without rejections, taking 8 times the Rosenbrock
    method's steps. The accuracy-limited transient of Example 1 stays almost entirely below
    ``h |lambda| = 1``. Hence the default threshold of 2.

    Error norm, step limit and failure handling are ``stiff``'s. In an ensemble
    (:func:`simulate_ensemble`) the members are integrated with ``stiff`` alone: under ``vmap``
    both branches of the switch would be computed at every step."""

    stiff: RosenbrockW = RosenbrockW()
    explicit_tolerance: float = 0.125
    stiff_threshold: float = 2.0
    stiff_after: int = 15
    nonstiff_reset: int = 6
    nonstiff_threshold: float = 1.0
    nonstiff_after: int = 5

    def __check_init__(self):
        if not isinstance(self.stiff, RosenbrockW):
            raise MascotError(f"stiff must be a RosenbrockW, got {type(self.stiff).__name__}")
        check_tol("explicit_tolerance", self.explicit_tolerance)
        check_tol("stiff_threshold", self.stiff_threshold)
        check_tol("nonstiff_threshold", self.nonstiff_threshold)
        for name in ("stiff_after", "nonstiff_reset", "nonstiff_after"):
            check_count(name, getattr(self, name))

    @property
    def rtol(self) -> float:
        return self.stiff.rtol

    @property
    def atol(self) -> float:
        return self.stiff.atol

    @property
    def max_steps(self) -> int:
        return self.stiff.max_steps

    @property
    def implicit(self) -> RosenbrockW:
        return self.stiff

    @property
    def label(self) -> str:
        return f"AutoSwitch({_explicit.NAME}, {self.stiff.label})"
