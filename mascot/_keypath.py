"""Validators of plain data (a parsed TOML or JSON table) that name the key path of a bad value.

Each takes `fail(path, message)`, a callable that raises; the caller decides the error type and
what goes in front of the path (a file name, the enclosing table). The messages are one line:
the key path's problem, the value received and what would be valid.
"""

from __future__ import annotations

import math
import sys
import unicodedata
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NoReturn

Fail = Callable[[str, str], NoReturn]

# The largest magnitude of an integer where an integer is asked for (int64), and of any number
# (the largest finite float64).
MAX_INTEGER = 2**63 - 1
MAX_FLOAT = sys.float_info.max


def fail_with(error: type[Exception]) -> Fail:
    """A `fail` that raises `error("{path}: {problem}")` (`error(problem)` for the table
    itself, `path = ""`), with the two parts in the error's `key_path` and `problem`."""

    def fail(path: str, problem: str) -> NoReturn:
        path, problem = escape(path), escape(problem)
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


_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape_char(char: str) -> str:
    if char in _NAMED:
        return _NAMED[char]
    if unicodedata.category(char) not in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"):
        return char
    code = ord(char)
    if code < 0x100:
        return f"\\x{code:02x}"
    return f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}"


def escape(text: str) -> str:
    """`text` with every control character, line break, format character (such as a
    bidirectional override), lone surrogate, private-use or unassigned code point written as
    its escape, the way `repr` writes it:
    `\\n`, `\\t`, `\\x1b`, `\\u2028`. Other characters, backslashes included, are kept, so
    text without such characters comes back unchanged.

    **Arguments:**

    - `text`: the text to show, usually taken from an input.

    **Returns:** the text, one printable line.
    """
    return text if text.isprintable() else "".join(map(_escape_char, text))


def show(value: Any, limit: int = 60) -> str:
    """`repr(value)`, shortened to `limit` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def describe_number(value: int | float) -> str:
    """`repr(value)`, or `an integer of N digits` for an integer too long to show."""
    if isinstance(value, int) and not -(10**20) < value < 10**20:
        digits = int(abs(value).bit_length() * math.log10(2)) + 1
        return f"an integer of about {digits} digits"
    return repr(value)


def in_range(value: int | float, *, integer: bool = False) -> bool:
    """Whether a number is within the range of its kind: `|value| <= 2**63 - 1` for an integer
    where an integer is asked for (`integer`), a finite float64 otherwise. Never converts an
    integer to float, so an integer of any length is answered."""
    if isinstance(value, int):
        return -MAX_INTEGER <= value <= MAX_INTEGER if integer else abs(value) <= MAX_FLOAT
    return math.isfinite(value)


def check_kind(value: Any, path: str, fail: Fail, kinds: Sequence[str], what: str = "kind") -> str:
    """`value` if it is a string among `kinds`; a list, table or number fails with its type
    named before any lookup, so an unhashable value never reaches one.

    **Arguments:**

    - `value`, `path`, `fail`: the value, its key path and the callable that raises.
    - `kinds`: the accepted names.
    - `what`: the name of the thing chosen, for the message (`kind`, `generator`).

    **Returns:** `value` unchanged.
    """
    if not isinstance(value, str):
        fail(path, f"must be a {what} name (a string), got {kind_of(value)} {show(value)}")
    if value not in kinds:
        fail(path, f"unknown {what} {show(value)}; one of {', '.join(kinds)}")
    return value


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
    maximum: float | None = None,
    or_expression: bool = False,
) -> Any:
    """`value` if it is a finite number with the properties asked for.

    **Arguments:**

    - `value`, `path`, `fail`: the value, its key path and the callable that raises.
    - `positive`, `integer`, `nonzero`, `minimum`, `maximum`: what `value` must be. Every
      number is range-checked before any conversion: an integer is at most `2**63 - 1` in
      magnitude where an integer is asked for, at most the largest float64 otherwise.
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
    if isinstance(value, int) and not in_range(value, integer=integer):
        if maximum is not None and value > maximum:
            fail(path, f"must be <= {maximum}, got {describe_number(value)}")
        if minimum is not None and value < minimum:
            fail(path, f"must be >= {minimum}, got {describe_number(value)}")
        limit = "2**63 - 1" if integer else f"{MAX_FLOAT:.4g}"
        fail(path, f"must be at most {limit} in magnitude, got {describe_number(value)}")
    if not math.isfinite(value):
        fail(path, f"must be finite, got {value!r}")
    if positive and not value > 0:
        fail(path, f"must be > 0, got {value!r}")
    if nonzero and value == 0:
        fail(path, "must be nonzero, got 0")
    if minimum is not None and value < minimum:
        fail(path, f"must be >= {minimum}, got {describe_number(value)}")
    if maximum is not None and value > maximum:
        fail(path, f"must be <= {maximum}, got {describe_number(value)}")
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
