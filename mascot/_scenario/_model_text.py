"""Model expressions of a scenario file compiled: the regressors `phi_{i,l}` in `x1..xl`
(strict-feedback form, eq. (1)) and the disturbances `tau_{i,l}` in `t`, with the names a
model may choose for its parameters and constants.
"""

from __future__ import annotations

import keyword
import re
from collections.abc import Callable, Mapping
from typing import Any, NoReturn

from .._errors import ModelError, ScenarioError
from .._keypath import check_number
from ._expr import BUILTIN_CONSTANTS, FUNCTIONS, Expression, compile_expression

_STATE = re.compile(r"x([0-9]+)\Z")
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_RESERVED = ("i", "t")


def state_names(l: int) -> tuple[str, ...]:
    """`("x1", ..., "xl")`."""
    return tuple(f"x{q}" for q in range(1, l + 1))


def fail_model(path: str, message: str) -> NoReturn:
    """Raises [`mascot.ModelError`][] `"{path}: {message}"`."""
    raise ModelError(f"{path}: {message}")


Fail = Callable[[str, str], NoReturn]


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def text_or_number(value: Any, path: str, fail: Fail, what: str = "expression") -> str | float:
    """An expression string or a finite number (a TOML number without quotes)."""
    if isinstance(value, str):
        return value
    if _is_number(value):
        return float(check_number(value, path, fail))
    fail(path, f"must be an {what} string or a number, got {type(value).__name__} {value!r}")


def check_name(name: Any, path: str, fail: Fail, *, what: str) -> str:
    """A user-chosen name of a parameter or a constant: an identifier that is not reserved."""
    if not isinstance(name, str) or not _IDENT.match(name) or keyword.iskeyword(name):
        fail(path, f"{what} name {name!r} is not a valid name (letters, digits, _)")
    reserved = (
        name in _RESERVED
        or _STATE.match(name)
        or name in FUNCTIONS
        or name in BUILTIN_CONSTANTS
        or name.startswith("__")
    )
    if reserved:
        fail(
            path,
            f"{what} name {name!r} is reserved (i, t, x1, x2, ..., pi, e and the function "
            "names); choose another name",
        )
    return name


def _steps(value: Any, path: str, fail: Fail) -> list[list[str | float]]:
    if not isinstance(value, list) or not value:
        fail(
            path,
            "must be a non-empty list with one entry per step l = 1..m, each a list of p "
            f'expressions in x1..xl, e.g. [["cos(x1)"], ["x1*sin(x2)"]]; got {value!r}',
        )
    steps = []
    for l, entry in enumerate(value):
        items = entry if isinstance(entry, list) else [entry]
        if not items:
            fail(f"{path}[{l}]", "is empty; give p >= 1 expressions")
        steps.append([text_or_number(v, f"{path}[{l}][{k}]", fail) for k, v in enumerate(items)])
    p = len(steps[0])
    for l, items in enumerate(steps):
        if len(items) != p:
            fail(
                f"{path}[{l}]",
                f"has {len(items)} entries but {path}[0] has {p}; every phi_l returns "
                "p = dim(theta) values",
            )
    return steps


def compile_regressors(
    phi: Any, names: tuple[str, ...], constants: Mapping[str, float], where: str, fail: Fail
) -> tuple[tuple[Expression, ...], ...]:
    """Compiles `phi` (see [`mascot.ExpressionRegressor`][]), checking the strict-feedback form."""
    steps = _steps(list(phi) if isinstance(phi, tuple) else phi, where, fail)
    m = len(steps)
    wide = (*state_names(m), "t")
    out = []
    for l, items in enumerate(steps, start=1):
        row = []
        for k, text in enumerate(items):
            path = f"{where}[{l - 1}][{k}]"
            exact = state_names(l)
            try:
                expr = compile_expression(
                    text, variables=wide, parameters=names, constants=constants, where=path
                )
            except ScenarioError:
                # Report the error with the names phi_l may really use.
                compile_expression(
                    text, variables=exact, parameters=names, constants=constants, where=path
                )
                raise
            used = expr.names_used
            if "t" in used:
                fail(
                    path,
                    f"{text!r} uses t, but a regressor phi_{l} is a function of the state only "
                    "(eq. (1)); put time-varying terms into tau",
                )
            late = sorted((int(mt.group(1)) for v in used if (mt := _STATE.match(v))), reverse=True)
            if late and late[0] > l:
                fail(
                    path,
                    f"{text!r} uses x{late[0]}, but phi_{l} may depend on x1..x{l} only "
                    "(strict-feedback form, eq. (1))",
                )
            row.append(
                compile_expression(
                    text,
                    variables=exact,
                    parameters=names,
                    constants=constants,
                    where=path,
                )
            )
        out.append(tuple(row))
    return tuple(out)


def compile_disturbances(
    tau: Any,
    m: int | None,
    names: tuple[str, ...],
    constants: Mapping[str, float],
    where: str,
    fail: Fail,
) -> tuple[Expression, ...]:
    """Compiles `tau`: one expression in `t` per step."""
    if isinstance(tau, tuple):
        tau = list(tau)
    if not isinstance(tau, list) or not tau:
        fail(where, f"must be a list of m expressions in t (one per step), got {tau!r}")
    if m is not None and len(tau) != m:
        fail(where, f"has {len(tau)} entries; give m = {m} (one per step, 0 for none)")
    out = []
    for l, value in enumerate(tau):
        path = f"{where}[{l}]"
        text = text_or_number(value, path, fail)
        out.append(
            compile_expression(
                text, variables=("t",), parameters=names, constants=constants, where=path
            )
        )
    return tuple(out)
