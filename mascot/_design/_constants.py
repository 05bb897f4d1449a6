"""The design constants of the controller, eqs. (3)-(11): `c`, `mu`, `rho` per step, the
Nussbaum function, the smoothing schedule `epsilon`, the known-gain leading steps and the
controller (the paper's Nussbaum design or the known-gain baseline); their validation and the
`[design]` table they are read from and written to."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal, get_args

import equinox as eqx
import numpy as np

from .._epsilon import EPSILON_KINDS, AbstractEpsilon, ExponentialDecay
from .._errors import DesignError, MascotError
from .._keypath import Fail, check_keys, check_kind, check_number, fail_with, join, show
from .._nussbaum import NUSSBAUM_KINDS, AbstractNussbaum, SquaredCosine
from ._layout import StateLayout

__all__ = ["BacksteppingDesign"]


def _step_constants(name: str, value, m: int | None) -> tuple[float, ...]:
    arr = np.atleast_1d(np.asarray(value, dtype=float)) if _numeric(value) else None
    if arr is None or arr.ndim != 1:
        raise DesignError(f"{name} must be a positive number or a list of them, got {value!r}")
    for l, v in enumerate(arr, start=1):
        if not (math.isfinite(v) and v > 0):
            raise DesignError(f"{name}_{l} = {v} must be a positive finite number")
    if m is not None and arr.size not in (1, m):
        raise DesignError(f"{name} has {arr.size} entries; give 1 (all steps) or m = {m}")
    return tuple(float(v) for v in arr)


def _numeric(value) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


_KEYS = ("c", "mu", "rho", "known_gains", "nussbaum", "epsilon", "controller")

Controller = Literal["nussbaum", "known_gains"]
CONTROLLERS: tuple[str, ...] = get_args(Controller)
"""The controllers: `"nussbaum"`, the paper's (`alpha_l = N(k_l) v_l`), and `"known_gains"`,
the baseline that is given the plant's gains (`alpha_l = -v_l / g_l`, no `k`)."""


def _strategy(value: Any, path: str, kinds: Mapping[str, type], base: type, fail: Fail) -> Any:
    """A Nussbaum function or epsilon schedule: None (the default, the first of `kinds`), an
    instance of `base`, a kind name or a table `{kind = ..., <parameter> = ...}`."""
    if value is None:
        return next(iter(kinds.values()))()
    if isinstance(value, base):
        return value
    if isinstance(value, str):
        value = {"kind": value}
    if not isinstance(value, dict) or "kind" not in value:
        fail(path, f"must be a kind name or a table with kind = one of {', '.join(kinds)}")
    kind = check_kind(value["kind"], join(path, "kind"), fail, tuple(kinds))
    params = {k: v for k, v in value.items() if k != "kind"}
    cls = kinds[kind]
    check_keys(params, ("kind", *cls.__dataclass_fields__), path, fail)
    for k, v in params.items():
        check_number(v, join(path, k), fail, positive=True)
    try:
        return cls(**params)
    except MascotError as err:
        fail(path, str(err))


class BacksteppingDesign(eqx.Module):
    """The design constants of eqs. (3)-(11), shared by all agents.

    `c`, `mu`, `rho` (the paper's `c_{i,l}`, `mu_{i,l}`, `varrho_{i,l}`) are positive,
    one value for all steps or one per step. `nussbaum` is `N` (default `k^2 cos k`);
    `epsilon` the smoothing schedule (default `exp(-0.05 t)`); `known_gains` the gains of
    leading steps that are known and carry no uncertainty (Example 1 uses `(1.0,)`).
    `controller` is `"nussbaum"` (the paper's design, the default) or `"known_gains"`: the
    baseline that is given every agent's true gains and uses `alpha_l = -v_l / g_l` at every
    adaptive step, with no Nussbaum gain and no `k` state (docs/algorithm.md, "The known-gain
    baseline").
    """

    c: tuple[float, ...] = eqx.field(static=True)
    mu: tuple[float, ...] = eqx.field(static=True)
    rho: tuple[float, ...] = eqx.field(static=True)
    nussbaum: AbstractNussbaum
    epsilon: AbstractEpsilon
    known_gains: tuple[float, ...] = eqx.field(static=True)
    controller: Controller = eqx.field(static=True)

    def __init__(
        self,
        c=1.0,
        mu=1.0,
        rho=1.0,
        *,
        nussbaum: AbstractNussbaum | None = None,
        epsilon: AbstractEpsilon | None = None,
        known_gains: Sequence[float] = (),
        controller: Controller = "nussbaum",
    ):
        self.c = _step_constants("c", c, None)
        self.mu = _step_constants("mu", mu, None)
        self.rho = _step_constants("rho", rho, None)
        self.nussbaum = SquaredCosine() if nussbaum is None else nussbaum
        self.epsilon = ExponentialDecay() if epsilon is None else epsilon
        if not isinstance(self.nussbaum, AbstractNussbaum):
            raise DesignError(
                f"nussbaum must be an AbstractNussbaum, got {type(self.nussbaum).__name__}"
            )
        if not isinstance(self.epsilon, AbstractEpsilon):
            raise DesignError(
                f"epsilon must be an AbstractEpsilon, got {type(self.epsilon).__name__}"
            )
        gains = tuple(known_gains)
        for l, g in enumerate(gains, start=1):
            if not (isinstance(g, int | float) and math.isfinite(g) and g != 0):
                raise DesignError(f"known_gains[{l - 1}] (g_{l}) must be finite and nonzero: {g!r}")
        self.known_gains = tuple(float(g) for g in gains)
        if not (isinstance(controller, str) and controller in CONTROLLERS):
            raise DesignError(
                f"controller must be one of {', '.join(CONTROLLERS)}, got {controller!r}"
            )
        self.controller = controller

    def per_step(self, m: int) -> dict[str, np.ndarray]:
        """`c`, `mu`, `rho` broadcast to `m` steps (DesignError on a length mismatch)."""
        out = {}
        for name in ("c", "mu", "rho"):
            vals = getattr(self, name)
            if len(vals) not in (1, m):
                raise DesignError(f"{name} has {len(vals)} entries; the agents have order m = {m}")
            out[name] = np.broadcast_to(np.asarray(vals), (m,)).copy()
        if len(self.known_gains) >= m:
            raise DesignError(
                f"known_gains has {len(self.known_gains)} entries; at most m - 1 = {m - 1} leading "
                "steps can be known (the last step always adapts with a Nussbaum gain)"
            )
        return out

    @property
    def uses_nussbaum(self) -> bool:
        """Whether the adaptive steps search with Nussbaum gains (`controller = "nussbaum"`)
        rather than divide by the plant's gains (the known-gain baseline)."""
        return self.controller == "nussbaum"

    def layout(self, m: int, p: int) -> StateLayout:
        return StateLayout(m=m, p=p, known=len(self.known_gains), nussbaum=self.uses_nussbaum)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, m: int | None = None) -> BacksteppingDesign:
        """Builds a design from a table such as [`BacksteppingDesign.to_dict`][] writes.

        **Arguments:**

        - `data`: `c`, `mu`, `rho` (lists of positive numbers, one for all steps or one per
          step; default 1), `known_gains` (nonzero numbers), `nussbaum` and `epsilon` (a kind
          name, a table `{kind = ..., <parameter> = ...}`, or the object itself),
          `controller` (`"nussbaum"`, the default, or `"known_gains"`).
        - `m`: the agents' order, if known: then the lengths are checked against it.

        A bad value raises [`mascot.DesignError`][] whose message starts with its key path in
        `data`, e.g. `c[0]: must be > 0, got 0.0`.
        """
        fail = fail_with(DesignError)
        check_keys(data, _KEYS, "", fail)
        vals = {}
        for key in ("c", "mu", "rho"):
            value = data.get(key, [1.0])
            value = list(value) if isinstance(value, list | tuple) else [value]
            for q, v in enumerate(value):
                check_number(v, f"{key}[{q}]", fail, positive=True)
            vals[key] = [float(v) for v in value]
        for key, v in vals.items():
            if m is not None and len(v) not in (1, m):
                fail(key, f"has {len(v)} entries; give 1 (all steps) or m = {m}")
        known = list(data.get("known_gains", []))
        for k, g in enumerate(known):
            if check_number(g, f"known_gains[{k}]", fail) == 0:
                fail(f"known_gains[{k}]", "must be nonzero (a gain of 0 cannot be known)")
        if m is not None and len(known) >= m:
            fail(
                "known_gains",
                f"has {len(known)} entries; at most m - 1 = {m - 1} leading steps can have a "
                "known gain (the last step always adapts with a Nussbaum gain)",
            )
        controller = data.get("controller", "nussbaum")
        if not (isinstance(controller, str) and controller in CONTROLLERS):
            fail("controller", f"is {show(controller)}; one of {', '.join(CONTROLLERS)}")
        epsilon = _strategy(data.get("epsilon"), "epsilon", EPSILON_KINDS, AbstractEpsilon, fail)
        nussbaum = _strategy(
            data.get("nussbaum"), "nussbaum", NUSSBAUM_KINDS, AbstractNussbaum, fail
        )
        try:
            return cls(
                vals["c"],
                vals["mu"],
                vals["rho"],
                known_gains=known,
                nussbaum=nussbaum,
                epsilon=epsilon,
                controller=controller,
            )
        except DesignError as err:
            fail("", str(err))

    def to_dict(self) -> dict:
        """The constants as plain data (lists, numbers, kind tables); the inverse of
        [`BacksteppingDesign.from_dict`][]."""
        return {
            "c": list(self.c),
            "mu": list(self.mu),
            "rho": list(self.rho),
            "known_gains": list(self.known_gains),
            "nussbaum": self.nussbaum.to_dict(),
            "epsilon": self.epsilon.to_dict(),
            "controller": self.controller,
        }
