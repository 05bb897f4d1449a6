"""The `[initial]` table of a scenario file (`x0`, `xi0`) and the random draws of a scenario.

`x0` is one row `[x_1, ..., x_m]` per agent or `{uniform = [low, high]}` (one interval for all
steps or one per step); `xi0` is `"x0"` (the default), rows of `m` reference states, or
`{uniform = [low, high]}` for `xi_{i,1}`. The draws are taken from the scenario's seed in a
fixed order: `xi0`, then `design.root_gamma`, then `x0`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._context import _Ctx, _draw, _interval, _matrix, _need_rng, _number, _table, _unknown


def initial_x0(ctx: _Ctx, value, n, m, rng, constants, draws) -> np.ndarray:
    """`initial.x0`, `(n, m)`; a draw is recorded in `draws["x0"]`."""
    path = "initial.x0"
    if isinstance(value, dict):
        _unknown(ctx, value, ("uniform",), path)
        if "uniform" not in value:
            ctx.fail(path, "a random x0 is written {uniform = [low, high]}")
        bounds = value["uniform"]
        upath = f"{path}.uniform"
        if isinstance(bounds, list) and bounds and all(isinstance(b, list) for b in bounds):
            if len(bounds) != m:
                ctx.fail(
                    upath, f"has {len(bounds)} intervals; give one [low, high] per step, m = {m}"
                )
            lo, hi = zip(
                *(_interval(ctx, b, f"{upath}[{k}]", constants) for k, b in enumerate(bounds)),
                strict=True,
            )
        else:
            lo, hi = _interval(ctx, bounds, upath, constants)
            lo, hi = (lo,) * m, (hi,) * m
        if not all(math.isfinite(h - lo_) for lo_, h in zip(lo, hi, strict=True)):
            ctx.fail(upath, "the width high - low overflows float64; give a narrower interval")
        x0 = _need_rng(ctx, rng, path).uniform(np.asarray(lo), np.asarray(hi), size=(n, m))
        draws["x0"] = x0.tolist()
        return x0
    return _matrix(ctx, value, path, (n, m), constants, "of m plant states")


def read_initial(
    ctx: _Ctx, data, n: int, m: int, rng, constants, root_gamma_spec
) -> tuple[np.ndarray, np.ndarray, float | None, dict[str, Any]]:
    """`x0`, `xi0` (both `(n, m)`), the root's `root_gamma` (None: its initial output) and the
    values drawn, by name."""
    init = _table(ctx, data, "initial", "", required=True)
    _unknown(ctx, init, ("x0", "xi0"), "initial")
    draws: dict[str, Any] = {}
    xi_spec = init.get("xi0", "x0")
    xi0 = None
    if isinstance(xi_spec, str):
        if xi_spec != "x0":
            ctx.fail(
                "initial.xi0", f'must be "x0", rows or {{uniform = [low, high]}}, got {xi_spec!r}'
            )
    elif isinstance(xi_spec, dict):
        xi1 = _draw(ctx, xi_spec, "initial.xi0", rng, n, constants)
        xi0 = np.zeros((n, m))
        xi0[:, 0] = xi1
        draws["xi1_0"] = xi1.tolist()
    else:
        xi0 = _matrix(ctx, xi_spec, "initial.xi0", (n, m), constants, "of m reference states")
    root_gamma = None
    if root_gamma_spec is not None:
        drawn = _draw(ctx, root_gamma_spec, "design.root_gamma", rng, None, constants)
        if drawn is not None:
            root_gamma = float(drawn)
            draws["root_gamma"] = root_gamma
        else:
            root_gamma = float(
                _number(ctx, root_gamma_spec, "design.root_gamma", constants=constants)
            )
    if "x0" not in init:
        ctx.fail(
            "initial.x0",
            "missing (required): one row [x_1, ..., x_m] per agent, or {uniform = [low, high]}",
        )
    x0 = initial_x0(ctx, init["x0"], n, m, rng, constants, draws)
    if xi0 is None:
        xi0 = x0.copy()
    return x0, xi0, root_gamma, draws
