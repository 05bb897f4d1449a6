"""Built-in agent models: the two examples of the paper's simulation study (Section IV)."""

from __future__ import annotations

import math

import jax.numpy as jnp

from ._agent import Agent, FunctionRegressor, Sinusoid
from ._errors import ModelError


def _check_index(name: str, i) -> int:
    if isinstance(i, bool) or not isinstance(i, int) or i < 1:
        raise ModelError(f"{name}: the agent index i must be an int >= 1, got {i!r}")
    return i


def _zero_phi1(x):
    return jnp.zeros(2, x.dtype)


def _norrbin_phi2(x):
    return jnp.stack([x[1], x[1] ** 3])


NORRBIN_REGRESSOR = FunctionRegressor((_zero_phi1, _norrbin_phi2), dim=2)


def norrbin_parameters(i: int) -> dict[str, float]:
    """Example 1's vessel constants: ``W_i = 0.4 - 0.05 i``, ``M_i = 20 + 0.5 i``,
    ``T_i = (-1)^i + 0.02 i`` and the disturbance amplitude ``0.2 i`` of ``rho_i = 0.2 i cos t``."""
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
    """The Norrbin course model of Example 1, ``T theta'' + theta' + W theta'^3 = M psi + rho(t)``
    with ``x_1 = theta``, ``x_2 = theta'``, ``u = psi``:

        g = [1, M/T],  phi_1 = 0,  phi_2 = [x_2, x_2^3],  theta = [-1/T, -W/T],
        tau = [0, rho cos(t) / T].

    Give the paper's vessel index ``i`` (its constants follow from :func:`norrbin_parameters`) or
    the constants ``W, M, T, rho`` explicitly (explicit values override those of ``i``).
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
    Wv, Mv, Tv, rv = values["W"], values["M"], values["T"], values["rho"]
    return Agent(
        NORRBIN_REGRESSOR,
        gains=[1.0, Mv / Tv],
        theta=[-1.0 / Tv, -Wv / Tv],
        disturbance=Sinusoid([0.0, rv / Tv], frequency=1.0, phase=[0.0, math.pi / 2]),
    )


def _cos_phi1(x):
    return jnp.cos(x[:1])


def _example2_phi2(x):
    return x[:1] * jnp.sin(x[1:2])


EXAMPLE2_REGRESSOR = FunctionRegressor((_cos_phi1, _example2_phi2), dim=1)


def example2_agent(i: int) -> Agent:
    """Example 2's agent ``i``: ``phi_1 = cos x_1``, ``phi_2 = x_1 sin x_2``,
    ``g = [1.1 - 0.1 i, (-1)^i (0.5 + 0.1 i)]``, ``theta = 1 - 0.1 i``,
    ``tau = [(0.6 - 0.1 i) sin t, 0.1 i cos t]``."""
    i = _check_index("example2_agent", i)
    return Agent(
        EXAMPLE2_REGRESSOR,
        gains=[1.1 - 0.1 * i, (-1) ** i * (0.5 + 0.1 * i)],
        theta=[1.0 - 0.1 * i],
        disturbance=Sinusoid([0.6 - 0.1 * i, 0.1 * i], frequency=1.0, phase=[0.0, math.pi / 2]),
    )


AGENT_KINDS = {"norrbin_vessel": norrbin_vessel, "example2": example2_agent}


def _third_phi1(x):
    return jnp.cos(x[:1])


def _third_phi2(x):
    return x[:1] * jnp.sin(x[1:2])


def _third_phi3(x):
    return x[1:2] * jnp.cos(x[2:3])


THIRD_ORDER_REGRESSOR = FunctionRegressor((_third_phi1, _third_phi2, _third_phi3), dim=1)


def third_order_agent(i: int) -> Agent:
    """A third-order agent in the spirit of Example 2 (not from the paper), for benchmarks and
    tests of ``m = 3``: ``phi = [cos x_1, x_1 sin x_2, x_2 cos x_3]``, ``theta = 1 - 0.1 i``,
    ``g = [1.1 - 0.1 i, 1 + 0.05 i, (-1)^i (0.5 + 0.1 i)]``,
    ``tau = [0.2 sin t, 0.1 cos t, 0.05 i sin t]``."""
    i = _check_index("third_order_agent", i)
    return Agent(
        THIRD_ORDER_REGRESSOR,
        gains=[1.1 - 0.1 * i, 1.0 + 0.05 * i, (-1) ** i * (0.5 + 0.1 * i)],
        theta=[1.0 - 0.1 * i],
        disturbance=Sinusoid([0.2, 0.1, 0.05 * i], frequency=1.0, phase=[0.0, math.pi / 2, 0.0]),
    )


AGENT_KINDS["third_order"] = third_order_agent
