"""Built-in agent models: the two examples of the paper's simulation study (Section IV).

Each is a named expression template (`mascot._scenario._templates`), the very model a
scenario file writes with `phi`, `gains`, `theta`, `tau` and `parameters`, so an agent
built here and one read from a scenario file are the same computation.
"""

from __future__ import annotations

import math

from ._agent import Agent
from ._errors import ModelError
from ._scenario._models import resolve_models
from ._scenario._templates import agent_template


def _from_template(kind: str, i: int, parameters: dict[str, float] | None = None) -> Agent:
    entry = agent_template(kind)
    if parameters:
        entry["parameters"] = {**entry.get("parameters", {}), **parameters}
    return resolve_models(entry, [i], where=kind).agents()[0]


def _check_index(name: str, i) -> int:
    if isinstance(i, bool) or not isinstance(i, int) or i < 1:
        raise ModelError(f"{name}: the agent index i must be an int >= 1, got {i!r}")
    return i


def norrbin_parameters(i: int) -> dict[str, float]:
    """Example 1's vessel constants: `W_i = 0.4 - 0.05 i`, `M_i = 20 + 0.5 i`,
    `T_i = (-1)^i + 0.02 i` and the disturbance amplitude `0.2 i` of `rho_i = 0.2 i cos t`."""
    i = _check_index("norrbin_parameters", i)
    return {"W": 0.4 - 0.05 * i, "M": 20 + 0.5 * i, "T": (-1) ** i + 0.02 * i, "rho": 0.2 * i}


def norrbin_vessel(
    i: int | None = None,
    *,
    W: float | None = None,
    M: float | None = None,
    T: float | None = None,
    rho: float | None = None,
) -> Agent:
    """The Norrbin course model of Example 1, `T theta'' + theta' + W theta'^3 = M psi + rho(t)`
    with `x_1 = theta`, `x_2 = theta'`, `u = psi`:

        g = [1, M/T],  phi_1 = 0,  phi_2 = [x_2, x_2^3],  theta = [-1/T, -W/T],
        tau = [0, rho cos(t) / T].

    Give the paper's vessel index `i` (its constants follow from [`mascot.norrbin_parameters`][]) or
    the constants `W, M, T, rho` explicitly (explicit values override those of `i`).
    """
    values = norrbin_parameters(i) if i is not None else {}
    for name, v in (("W", W), ("M", M), ("T", T), ("rho", rho)):
        if v is not None:
            values[name] = v
    missing = [k for k in ("W", "M", "T", "rho") if k not in values]
    if missing:
        raise ModelError(f"norrbin_vessel: give i or all of W, M, T, rho; missing {missing}")
    for name, v in values.items():
        if not (isinstance(v, int | float) and math.isfinite(v)):
            raise ModelError(f"norrbin_vessel: {name} must be a finite number, got {v!r}")
    if values["T"] == 0 or values["M"] == 0:
        raise ModelError(
            f"norrbin_vessel: T and M must be nonzero (g_2 = M/T), got T={values['T']}, "
            f"M={values['M']}"
        )
    overrides = {
        k: float(v) for k, v in (("W", W), ("M", M), ("T", T), ("rho", rho)) if v is not None
    }
    return _from_template("norrbin_vessel", 1 if i is None else i, overrides)


def example2_agent(i: int) -> Agent:
    """Example 2's agent `i`: `phi_1 = cos x_1`, `phi_2 = x_1 sin x_2`,
    `g = [1.1 - 0.1 i, (-1)^i (0.5 + 0.1 i)]`, `theta = 1 - 0.1 i`,
    `tau = [(0.6 - 0.1 i) sin t, 0.1 i cos t]`."""
    i = _check_index("example2_agent", i)
    return _from_template("example2", i)


def third_order_agent(i: int) -> Agent:
    """A third-order agent in the spirit of Example 2 (not from the paper), for benchmarks and
    tests of `m = 3`: `phi = [cos x_1, x_1 sin x_2, x_2 cos x_3]`, `theta = 1 - 0.1 i`,
    `g = [1.1 - 0.1 i, 1 + 0.05 i, (-1)^i (0.5 + 0.1 i)]`,
    `tau = [0.2 sin t, 0.1 cos t, 0.05 i sin t]`."""
    i = _check_index("third_order_agent", i)
    return _from_template("third_order", i)
