"""Automatic switching between an explicit method and the Rosenbrock integrator."""

from __future__ import annotations

from .._errors import MascotError
from ._base import AbstractSolver, check_count, check_tol
from ._rk_tableau import TABLEAUX, ExplicitTableau
from ._rosenbrock import RosenbrockW


class AutoSwitch(AbstractSolver):
    """An explicit Runge-Kutta pair (default DOP853, Dormand & Prince's 8(5,3)) while the
    closed loop is not stiff, ``stiff`` (a :class:`RosenbrockW`) while it is, switching
    automatically in both directions (the idea of LSODA and of ``AutoTsit5(Rodas5P())`` in
    DifferentialEquations.jl).

    The paper's transients are often accuracy-limited rather than stiff: while a Nussbaum gain
    searches, the solution oscillates fast and every method takes steps far inside the explicit
    stability region (Example 1: 56,000 Dormand-Prince 5(4) steps of ``5e-6`` in its first
    0.3 s, where ``h |lambda| < 0.5``). An explicit step costs a few field evaluations and no
    Jacobian or factorisation. Once the robust terms dominate (``|lambda|`` in the thousands,
    and growing like ``1/epsilon``), the Rosenbrock method takes steps a hundred times longer.

    **The pair.** ``explicit="DOP853"`` (12 evaluations a step, order 8) or ``"DOPRI5"`` (6,
    order 5). At the default tolerances, an eighth of ``3e-9``, the higher order pays: Example
    1's transient takes 18,500 DOP853 steps instead of 55,500 (0.53 s instead of 0.69 s warm), and
    ``x_{i,1}`` is closer to a reference solution (2e-9 against 3e-9). The explicit steps end
    at the output times (they are not interpolated across a long step) and use Hairer's PI
    step-size controller for DOP853.

    **Switching.** In the explicit phase each accepted step estimates ``h |lambda|`` (Hairer's
    test, see ``_explicit``); after ``stiff_after`` accepted steps above ``stiff_threshold``
    (a run of ``nonstiff_reset`` steps below it clears the count) the run goes on with
    ``stiff``. In the implicit phase each accepted step estimates ``|lambda|`` of the full
    Jacobian (the per-agent blocks plus the neighbour coupling) by two power iterations that
    continue from the last step's vector; after ``nonstiff_after`` accepted steps in a row with
    ``h |lambda|`` below ``nonstiff_threshold`` the run goes back to the explicit method. A
    run starts explicit. (A bound by the largest absolute row sum, used before, overestimated
    ``|lambda|`` so much that Example 2 never switched back: its Rosenbrock steps went through
    a second fast transient at ``h = 5e-5``, 2,000 steps where DOP853 takes 1,100.)

    **Accuracy.** The explicit steps are controlled to ``explicit_tolerance`` times ``stiff``'s
    tolerances (the same error norm). At equal tolerances the explicit transient of Example 2
    came out twice as far from a reference solution as the Rosenbrock run did with Dormand-
    Prince 5(4); at an eighth of them every paper case is closer than with the Rosenbrock
    method alone.

    **Stiffness threshold.** A pair is stable up to ``h |lambda|`` of about 3.3 (DOPRI5) or 6.1
    (DOP853) on the negative real axis, but its step-size controller settles below that where
    stability limits the step: in Example 2, once ``1/epsilon`` has grown, the DOPRI5 steps sat
    at ``h |lambda|`` between 1.75 and 2.25 without rejections, taking 8 times the Rosenbrock
    method's steps. The defaults (``stiff_threshold=None``) are 2.0 for DOPRI5 and 0.6 times
    the boundary, 3.66, for DOP853.

    **Compilation.** Up to order m = 2 the stages are unrolled: each calls one traced field
    function, which XLA inlines and compiles once per stage (for DOP853 about 1 s more XLA
    compilation for Example 1 than a rolled loop, whose steps are 1.5 times slower); from
    m = 3, or with ``unroll=False``, they run in a rolled loop. ``unroll=True`` forces the
    unrolled stages. :func:`simulate` compiles the explicit and the implicit steps as two
    loops, each of which returns where the run switches, on two threads at once (see
    ``mascot._compile``); the explicit loop evaluates no Jacobian.

    Error norm, step limit and failure handling are ``stiff``'s. In an ensemble
    (:func:`simulate_ensemble`) a batch of members takes one kind of step at a time (under
    ``vmap`` both branches of the switch would be computed at every step): a member that
    switches waits for a batch of the other kind."""

    stiff: RosenbrockW = RosenbrockW()
    explicit: str = "DOP853"
    explicit_tolerance: float = 0.125
    stiff_threshold: float | None = None
    stiff_after: int = 15
    nonstiff_reset: int = 6
    nonstiff_threshold: float = 1.0
    nonstiff_after: int = 5
    unroll: bool | None = None

    def __check_init__(self):
        if not isinstance(self.stiff, RosenbrockW):
            raise MascotError(f"stiff must be a RosenbrockW, got {type(self.stiff).__name__}")
        if self.explicit not in TABLEAUX:
            raise MascotError(
                f"explicit must be one of {', '.join(map(repr, TABLEAUX))}, got {self.explicit!r}"
            )
        check_tol("explicit_tolerance", self.explicit_tolerance)
        if self.stiff_threshold is not None:
            check_tol("stiff_threshold", self.stiff_threshold)
        check_tol("nonstiff_threshold", self.nonstiff_threshold)
        for name in ("stiff_after", "nonstiff_reset", "nonstiff_after"):
            check_count(name, getattr(self, name))
        if self.unroll is not None and not isinstance(self.unroll, bool):
            raise MascotError(f"unroll must be True, False or None, got {self.unroll!r}")

    @property
    def tableau(self) -> ExplicitTableau:
        """The explicit pair."""
        return TABLEAUX[self.explicit]

    @property
    def threshold(self) -> float:
        """``stiff_threshold``, or the pair's default (DOPRI5 2.0, DOP853 3.66)."""
        if self.stiff_threshold is not None:
            return self.stiff_threshold
        return self.tableau.stiff_threshold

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
        return f"AutoSwitch({self.explicit}, {self.stiff.label})"
