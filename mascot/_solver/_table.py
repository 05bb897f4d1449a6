"""The `[solver]` table of a scenario file: `solver_from_dict` builds a solver from it, and each
solver's `to_dict` writes it."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .._errors import MascotError
from .._keypath import check_keys, check_number, fail_with, show
from ._base import AbstractSolver
from ._multirate import Multirate
from ._options import Coupling, ExplicitPair, JacobianMethod, choices
from ._rosenbrock import RosenbrockW
from ._switch import AutoSwitch

METHODS = ("auto", "rosenbrock", "multirate")
SHARES = ("fraction", "capacity")
CHOICES = {"jacobian": JacobianMethod, "coupling": Coupling}
KEYS = ("method", "explicit", "rtol", "atol", "max_steps", *CHOICES, *SHARES)
# keys that only some methods read
ONLY = {"explicit": ("auto", "multirate"), **{key: ("multirate",) for key in SHARES}}


# The smallest tolerances accepted: a relative tolerance of 100 float64 epsilons (2.2e-14) is
# the tightest that rounding lets a step meet; below 1e-30 an absolute tolerance asks of a state
# near zero what no float64 step can deliver. And the most steps a run may be given.
MIN_TOLERANCE = {"rtol": 100 * float(np.finfo(np.float64).eps), "atol": 1e-30}
_WHY = {
    "rtol": "100 times the float64 epsilon; a tighter one cannot be met in float64",
    "atol": "a smaller one cannot be met in float64 near zero",
}
MAX_STEPS = 10**9

_fail = fail_with(MascotError)


def _number(value, key: str, **conditions):
    """`value` if it is a finite number with `conditions` (see `mascot._keypath.check_number`)."""
    return check_number(value, key, _fail, **conditions)


def solver_from_dict(table: Mapping[str, Any]) -> AbstractSolver:
    """The solver of a scenario file's `[solver]` table (what `AbstractSolver.to_dict`
    writes).

    **Arguments:**

    - `table`: the keys `method` (`"auto"`, default; `"rosenbrock"`; `"multirate"`),
      `explicit` (an `ExplicitPair`, for `auto` and `multirate`), `rtol`, `atol`, `max_steps`,
      `jacobian` (a `JacobianMethod`), `coupling` (a `Coupling`), and `fraction`, `capacity`
      (for `multirate`).

    **Returns:** a [`mascot.RosenbrockW`][], [`mascot.AutoSwitch`][] or [`mascot.Multirate`][].

    **Raises:** `MascotError` with the message `"{key}: {message}"`, `key` the offending key
    of the table (e.g. `"method: is 'lsoda'; one of auto, rosenbrock, multirate"`), or the
    message alone where the table as a whole is at fault (a combination of keys, e.g.
    `"need 0 < fraction < capacity <= 1, ..."`). The error carries `key_path` (`""` for the table
    as a whole) and `problem` (the message without the key), so that a caller can prefix its
    own path with `mascot._keypath.key_path_of`: `solver.method`, or `solver` for the table.
    """
    check_keys(table, KEYS, "", _fail)
    method = table.get("method", "auto")
    if method not in METHODS:
        _fail("method", f"is {show(method)}; one of {', '.join(METHODS)}")
    explicit = table.get("explicit", "DOP853")
    if explicit not in choices(ExplicitPair):
        _fail("explicit", f"is {show(explicit)}; one of {', '.join(choices(ExplicitPair))}")
    for key, valid in ONLY.items():
        if key in table and method not in valid:
            names = " or ".join(map(repr, valid))
            _fail(key, f"applies to method = {names} only, not {show(method)}")
    kw: dict[str, Any] = {}
    for key in ("rtol", "atol"):
        if key in table:
            kw[key] = float(_number(table[key], key, positive=True))
            if kw[key] < MIN_TOLERANCE[key]:
                _fail(
                    key,
                    f"must be >= {MIN_TOLERANCE[key]:.2g} ({_WHY[key]}), got {kw[key]!r}",
                )
    if "max_steps" in table:
        kw["max_steps"] = _number(
            table["max_steps"], "max_steps", integer=True, minimum=1, maximum=MAX_STEPS
        )
    for key, alias in CHOICES.items():
        if key in table:
            if table[key] not in choices(alias):
                _fail(key, f"is {show(table[key])}; one of {', '.join(choices(alias))}")
            kw[key] = table[key]
    try:
        stiff = RosenbrockW(**kw)
    except MascotError as err:
        _fail("", str(err))
    if method == "rosenbrock":
        return stiff
    switching = AutoSwitch(stiff=stiff, explicit=explicit)
    if method != "multirate":
        return switching
    given = {k: float(_number(table[k], k, positive=True)) for k in SHARES if k in table}
    try:
        return Multirate(fine=switching, **given)
    except MascotError as err:
        _fail(next(iter(given)) if len(given) == 1 else "", str(err))


__all__ = ["solver_from_dict"]
