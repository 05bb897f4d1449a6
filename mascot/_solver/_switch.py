"""Automatic switching between an explicit pair and the Rosenbrock method: `AutoSwitch`."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .._errors import MascotError
from ._base import RUNNING, AbstractSolver, check_count, check_tol
from ._driver import run_rounds
from ._explicit import ExplicitRK
from ._linalg import batched_matvec
from ._loop import KINDS
from ._options import ExplicitPair, choices
from ._rk_tableau import TABLEAUX, ExplicitTableau
from ._rosenbrock import RosenbrockW
from ._state import LoopState

# power iterations per accepted implicit step for the switch back to the explicit method
POWER_ITERATIONS = 2


class AutoSwitch(AbstractSolver):
    """An explicit Runge-Kutta pair while the closed loop is not stiff, `stiff` (a
    [`mascot.RosenbrockW`][]) while it is, switching automatically in both directions (the
    idea of LSODA). A run starts explicit.

    **Arguments:**

    - `stiff`: the Rosenbrock method of the stiff phases; its tolerances, step limit, error
      norm and failure handling apply to every step.
    - `explicit`: the pair, an `ExplicitPair` (`_options`): `"DOP853"` (default) or
      `"DOPRI5"`.
    - `explicit_tolerance`: the explicit steps are controlled to this fraction of `stiff`'s
      tolerances.
    - `stiff_threshold`: `h |lambda|` above which an explicit step counts as stiff (Hairer's
      test, `_explicit`); None: the pair's default (DOPRI5 2.0, DOP853 3.66).
    - `stiff_after`: switch to `stiff` after this many accepted steps above the threshold;
      `nonstiff_reset` accepted steps in a row below it clear the count.
    - `nonstiff_threshold`, `nonstiff_after`: switch back after `nonstiff_after` accepted
      implicit steps in a row with `h |lambda|` below `nonstiff_threshold`, `|lambda|` of the
      full Jacobian (blocks and coupling) estimated by power iterations that continue from the
      last step's vector.
    - `unroll`: the explicit stages unrolled (True), in a rolled loop (False), or unrolled up to
      order m = 2 (None).

    `simulate` compiles the explicit and the implicit steps as two loops, each of which returns
    where the run switches; in an ensemble a batch of members takes one kind of step at a time.
    """

    stiff: RosenbrockW = RosenbrockW()
    explicit: ExplicitPair = "DOP853"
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
        if self.explicit not in choices(ExplicitPair):
            names = ", ".join(map(repr, choices(ExplicitPair)))
            raise MascotError(f"explicit must be one of {names}, got {self.explicit!r}")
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
        """The explicit pair's tableau."""
        return TABLEAUX[self.explicit]

    @property
    def pair(self) -> ExplicitRK:
        """The explicit steps."""
        return ExplicitRK(self.tableau, self.explicit_tolerance, self.unroll)

    @property
    def threshold(self) -> float:
        """`stiff_threshold`, or the pair's default (DOPRI5 2.0, DOP853 3.66)."""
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

    @property
    def kinds(self) -> tuple[str, str]:
        return KINDS

    @property
    def starts_stiff(self) -> bool:
        return False

    def longest_kind(self, layouts) -> str:
        """Unrolled, the explicit loop is the larger program; rolled, the implicit one."""
        return "explicit" if self.pair.unrolled(layouts) else "implicit"

    def init(self, field) -> tuple:
        """`(stiff.init(field), unroll)`: the Rosenbrock method's constants and whether the
        explicit stages are unrolled."""
        return self.stiff.init(field), self.pair.unrolled(field.layouts)

    def implicit_step(self, problem, consts, st: LoopState, t_end) -> LoopState:
        """A step of `stiff`, and the switch back to the explicit pair once `h |lambda|`
        stays small."""
        new, accept, h = self.stiff.take_step(problem, consts[0], st, t_end)
        rho, probe = dominant_eigenvalue(problem, st)
        calm = jnp.where(h * rho < self.nonstiff_threshold, st.stiff_count + 1, 0)
        count = jnp.where(accept, calm, st.stiff_count)
        switch = accept & (count >= self.nonstiff_after)
        return eqx.tree_at(
            lambda q: (q.stiff, q.stiff_count, q.calm_count, q.switches, q.probe),
            new,
            (
                ~switch,
                jnp.where(switch, 0, count),
                jnp.zeros_like(st.calm_count),
                st.switches + switch,
                probe,
            ),
        )

    def explicit_step(self, problem, consts, st: LoopState, t_end) -> LoopState:
        """A step of the pair, and Hairer's stiffness test on accepted steps."""
        new, accept, h_lambda = self.pair.take_step(problem, self.stiff, consts[1], st, t_end)
        above = h_lambda > self.threshold
        calm = jnp.where(above, 0, st.calm_count + 1)
        count = jnp.where(
            above, st.stiff_count + 1, jnp.where(calm >= self.nonstiff_reset, 0, st.stiff_count)
        )
        count = jnp.where(accept, count, st.stiff_count)
        calm = jnp.where(accept, calm, st.calm_count)
        switch = accept & (count >= self.stiff_after)
        return eqx.tree_at(
            lambda q: (q.f_known, q.stiff, q.stiff_count, q.calm_count, q.switches, q.jac_age),
            new,
            (
                accept & ~switch,
                switch,
                jnp.where(switch, 0, count),
                jnp.where(switch, 0, calm),
                st.switches + switch,
                jnp.where(switch, 10**9, st.jac_age),
            ),
        )

    def step(self, field, consts, st, t_end, kind=None):
        go = (st.status == RUNNING) & (st.t < t_end)

        def implicit(q):
            return self.implicit_step(field, consts, q, t_end)

        def explicit(q):
            return self.explicit_step(field, consts, q, t_end)

        # A branch that leaves the state as it is instead of a select of every leaf, and the
        # output buffer kept out of the branches.
        core = eqx.tree_at(lambda q: q.saved, st, ())
        if kind is None:
            branch = jnp.where(go, jnp.where(st.stiff, 0, 1), 2)
            new = jax.lax.switch(branch, (implicit, explicit, lambda q: q), core)
        else:
            one = implicit if kind == "implicit" else explicit
            new = jax.lax.cond(go, one, lambda q: q, core)
        return eqx.tree_at(lambda q: q.saved, new, st.saved)

    def integrate(self, field, t0, t1, grid, y0, *, progress=None, compiled=None):
        return run_rounds(self, field, t0, t1, grid, y0, progress=progress, compiled=compiled)

    def to_dict(self) -> dict:
        return {"method": "auto", "explicit": self.explicit, **_without_method(self.stiff)}


def _without_method(stiff: RosenbrockW) -> dict:
    table = stiff.to_dict()
    del table["method"]
    return table


def dominant_eigenvalue(problem, st: LoopState):
    """`|lambda|` of the full Jacobian (the blocks plus the coupling `f_s a_ij`) by power
    iterations that go on from the last step's vector, and the new vector."""
    v, rho = st.probe, jnp.zeros((), st.t.dtype)
    for _ in range(POWER_ITERATIONS):
        sv = problem.neighbour_sums(v)
        jv = tuple(
            batched_matvec(j, a) + fs * b[:, None]
            for j, a, fs, b in zip(st.jac, v, st.f_s, sv, strict=True)
        )
        norm_v = jnp.sqrt(sum(jnp.sum(a**2) for a in v))
        norm_jv = jnp.sqrt(sum(jnp.sum(a**2) for a in jv))
        rho = norm_jv / norm_v
        ok = (norm_jv > 0) & jnp.isfinite(norm_jv)
        v = tuple(jnp.where(ok, a / norm_jv, b) for a, b in zip(jv, v, strict=True))
    return rho, v


__all__ = ["AutoSwitch"]
