"""Validators of plain data (a parsed TOML or JSON table) that name the key path of a bad value.

Each takes `fail(path, message)`, a callable that raises; the caller decides the error type and
what goes in front of the path (a file name, the enclosing table). The messages are one line:
the key path's problem, the value received and what would be valid.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NoReturn

Fail = Callable[[str, str], NoReturn]


def fail_with(error: type[Exception]) -> Fail:
    """A `fail` that raises `error("{path}: {problem}")` (`error(problem)` for the table
    itself, `path = ""`), with the two parts in the error's `key_path` and `problem`."""

    def fail(path: str, problem: str) -> NoReturn:
        err = error(f"{path}: {problem}" if path else problem)
        err.key_path, err.problem = path, problem  # type: ignore[attr-defined]
        raise err

    return fail


def key_path_of(err: Exception, path: str) -> tuple[str, str]:
    """`(key path, problem)` of an error of a table read at `path`; an error without a key
    path concerns the table itself."""
    return join(path, getattr(err, "key_path", "")), getattr(err, "problem", str(err))


def join(path: str, key: str) -> str:
    """`path.key`, or `key` at the top level."""
    return f"{path}.{key}" if path else key


def show(value: Any, limit: int = 60) -> str:
    """`repr(value)`, shortened to `limit` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def kind_of(value: Any) -> str:
    """The TOML name of a value's type: `boolean`, `string`, `array`, `table` or the type's."""
    return {bool: "boolean", str: "string", list: "array", dict: "table"}.get(
        type(value), type(value).__name__
    )


def check_keys(table: Mapping, allowed: Sequence[str], path: str, fail: Fail) -> None:
    """Fails on the first key of `table` that is not in `allowed`."""
    for key in table:
        if key not in allowed:
            fail(join(path, key), f"unknown key; allowed here: {', '.join(allowed)}")


def check_number(
    value: Any,
    path: str,
    fail: Fail,
    *,
    positive: bool = False,
    integer: bool = False,
    nonzero: bool = False,
    minimum: float | None = None,
    or_expression: bool = False,
) -> Any:
    """`value` if it is a finite number with the properties asked for.

    **Arguments:**

    - `value`, `path`, `fail`: the value, its key path and the callable that raises.
    - `positive`, `integer`, `nonzero`, `minimum`: what `value` must be.
    - `or_expression`: whether the message on a wrong type says that an expression of the
      constants would do too.

    **Returns:** `value` unchanged.
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        what = "an integer" if integer else "a number"
        if or_expression and not integer:
            what += " or an expression of the constants"
        fail(path, f"must be {what}, got {kind_of(value)} {show(value)}")
    if integer and not isinstance(value, int):
        fail(path, f"must be an integer, got {value!r}")
    if not math.isfinite(value):
        fail(path, f"must be finite, got {value!r}")
    if positive and not value > 0:
        fail(path, f"must be > 0, got {value!r}")
    if nonzero and value == 0:
        fail(path, "must be nonzero, got 0")
    if minimum is not None and value < minimum:
        fail(path, f"must be >= {minimum}, got {value!r}")
    return value


def check_interval(lo: float, hi: float, path: str, fail: Fail) -> tuple[float, float]:
    """`(lo, hi)` if `lo <= hi`."""
    if not lo <= hi:
        fail(path, f"needs low <= high, got [{lo:g}, {hi:g}]")
    return lo, hi


def check_pair(value: Any, path: str, fail: Fail) -> list:
    """`value` if it is a list of two entries (an interval `[low, high]`)."""
    if not isinstance(value, list) or len(value) != 2:
        fail(path, f"must be [low, high], got {show(value)}")
    return value
