"""Where the reader of a scenario file is, and the validators of its values.

Every error names the file, the key path, the value received and what would be valid, in one
line (`_Ctx.fail`). Numbers may be written as expressions of the document's `constants` where
a validator is given them; random values `{uniform = [low, high]}` are drawn from the
scenario's seed (`_draw`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NoReturn

import numpy as np

from .._errors import ScenarioError
from .._keypath import (
    check_interval,
    check_keys,
    check_number,
    check_pair,
    escape,
    join,
    kind_of,
    show,
)
from ._expr import compile_expression

_join, _show, _kind = join, show, kind_of


class _Ctx:
    """The source of the document being read (a file name or `<scenario>`), for errors."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, path: str, message: str) -> NoReturn:
        """Raises [`mascot.ScenarioError`][] `"{source}: {path}: {message}"`, every part with
        its control characters escaped (`mascot._keypath.escape`)."""
        raise ScenarioError(f"{escape(self.source)}: {escape(path)}: {escape(message)}")


def _table(ctx: _Ctx, data: Mapping, key: str, path: str, *, required: bool = False) -> dict:
    """The sub-table `data[key]` (`{}` when absent and not `required`)."""
    if key not in data:
        if required:
            ctx.fail(_join(path, key), "missing (required table)")
        return {}
    value = data[key]
    if not isinstance(value, dict):
        ctx.fail(_join(path, key), f"must be a table, got {_kind(value)} {_show(value)}")
    return value


def _unknown(ctx: _Ctx, table: Mapping, allowed, path: str) -> None:
    """Fails on the first key of `table` not in `allowed`."""
    check_keys(table, allowed, path, ctx.fail)


def _number(
    ctx,
    value,
    path,
    *,
    positive=False,
    integer=False,
    nonzero=False,
    minimum=None,
    maximum=None,
    constants=None,
):
    """A finite number; with `constants` also an expression string of the constants."""
    if isinstance(value, str) and constants is not None and not integer:
        expr = compile_expression(value, variables=(), constants=constants, where=path)
        number = float(expr())
        if not math.isfinite(number):
            ctx.fail(path, f"{value!r} evaluates to {number!r}; it must be finite")
        value = number
    return check_number(
        value,
        path,
        ctx.fail,
        positive=positive,
        integer=integer,
        nonzero=nonzero,
        minimum=minimum,
        maximum=maximum,
        or_expression=constants is not None,
    )


def _vector(ctx, value, path, *, length=None, positive=False, constants=None) -> list[float]:
    """A list of numbers (a single number is a list of one)."""
    if isinstance(value, int | float | str) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list):
        ctx.fail(path, f"must be a list of numbers, got {_kind(value)} {_show(value)}")
    if length is not None and len(value) != length:
        ctx.fail(path, f"must have {length} entries, got {len(value)}")
    return [
        float(_number(ctx, v, f"{path}[{k}]", positive=positive, constants=constants))
        for k, v in enumerate(value)
    ]


def _matrix(ctx, value, path, shape, constants, what) -> np.ndarray:
    """One row of `shape[1]` numbers per agent, as an array of `shape`."""
    if not isinstance(value, list) or len(value) != shape[0]:
        got = f"{len(value)} rows" if isinstance(value, list) else f"{_kind(value)} {_show(value)}"
        ctx.fail(path, f"must be a list of {shape[0]} rows (one per agent) {what}, got {got}")
    rows = []
    for i, row in enumerate(value):
        if not isinstance(row, list):
            ctx.fail(f"{path}[{i}]", f"must be a list of m = {shape[1]} numbers, got {_show(row)}")
        rows.append(_vector(ctx, row, f"{path}[{i}]", length=shape[1], constants=constants))
    return np.asarray(rows, dtype=float).reshape(shape)


def _interval(ctx, value, path, constants) -> tuple[float, float]:
    """`[low, high]` with `low <= high`."""
    check_pair(value, path, ctx.fail)
    lo, hi = _vector(ctx, value, path, length=2, constants=constants)
    return check_interval(lo, hi, path, ctx.fail)


def _need_rng(ctx, rng, path):
    """`rng`, or a failure saying that a random value needs the top-level `seed`."""
    if rng is None:
        ctx.fail(path, "a random value needs a seed: add the top-level key seed = <integer>")
    return rng


def _draw(ctx, value, path, rng, size, constants) -> Any:
    """`{uniform = [lo, hi]}` drawn from the scenario's seed; None if `value` is no draw."""
    if not isinstance(value, dict):
        return None
    _unknown(ctx, value, ("uniform",), path)
    if "uniform" not in value:
        ctx.fail(path, "a random value is written {uniform = [low, high]}")
    lo, hi = _interval(ctx, value["uniform"], _join(path, "uniform"), constants)
    if not math.isfinite(hi - lo):
        ctx.fail(
            _join(path, "uniform"),
            "the width high - low overflows float64; give a narrower interval",
        )
    return _need_rng(ctx, rng, path).uniform(lo, hi, size=size)
