"""The reference-output generator of eq. (2).

For an agent with neighbours (`d_i > 0`):

    xi'_{i,l} = xi_{i,l+1},  l < m
    xi'_{i,m} = gamma_i s_i - sum_p lambda_{i,p} xi_{i,p},   s_i = sum_j a_ij y_j,
    gamma_i = lambda_{i,1} / d_i,

with `lambda` chosen so that `s^m + lambda_m s^{m-1} + ... + lambda_1` has only negative real
roots. A root agent (`d_i = 0`) holds `xi_{i,1} = gamma_i` (a designer's constant) and
`xi_{i,l} = 0` for `l >= 2`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from fractions import Fraction

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._errors import DesignError


def lambda_roots(lam: Sequence[float]) -> np.ndarray:
    """Roots of `s^m + lam[m-1] s^{m-1} + ... + lam[0]` (`lam = (lambda_1, ..., lambda_m)`)."""
    return np.roots(np.concatenate([[1.0], np.asarray(lam, float)[::-1]]))


# Exact root location (Sturm's theorem in rational arithmetic): floating-point root finders
# scatter a k-fold root over a circle of radius ~ (1e-16)^(1/k), which for the usual choice of
# repeated poles would look complex.


def _trim(p: list[Fraction]) -> list[Fraction]:
    while len(p) > 1 and p[0] == 0:
        p = p[1:]
    return p


def _rem(a: list[Fraction], b: list[Fraction]) -> list[Fraction]:
    a = list(a)
    while len(a) >= len(b) and any(a):
        q = a[0] / b[0]
        for k in range(len(b)):
            a[k] -= q * b[k]
        a = a[1:]
    return _trim(a) if a else [Fraction(0)]


def _gcd(a: list[Fraction], b: list[Fraction]) -> list[Fraction]:
    while any(b):
        a, b = b, _rem(a, b)
    return [c / a[0] for c in a]


def _div(a: list[Fraction], b: list[Fraction]) -> list[Fraction]:
    a, out = list(a), []
    while len(a) >= len(b):
        q = a[0] / b[0]
        out.append(q)
        for k in range(len(b)):
            a[k] -= q * b[k]
        a = a[1:]
    return out


def _sign_changes(values) -> int:
    signs = [v > 0 for v in values if v != 0]
    return sum(1 for a, b in zip(signs, signs[1:], strict=False) if a != b)


def _roots_negative_real(lam: np.ndarray) -> bool:
    """All roots of `s^m + ... + lambda_1` are real and negative (exactly, with multiplicity)."""
    poly = [Fraction(1)] + [Fraction(float(v)) for v in lam[::-1]]  # highest power first
    if poly[-1] == 0:
        return False  # a root at 0
    deg = len(poly) - 1
    deriv = [c * (deg - k) for k, c in enumerate(poly[:-1])]
    square_free = _div(poly, _gcd(poly, deriv)) if deg > 1 else poly
    n = len(square_free) - 1
    if n == 0:
        return True
    chain = [square_free, [c * (n - k) for k, c in enumerate(square_free[:-1])]]
    while len(chain[-1]) > 1:
        r = _rem(chain[-2], chain[-1])
        if not any(r):
            break
        chain.append([-c for c in r])
    at_minus_inf = [p[0] * (-1) ** (len(p) - 1) for p in chain]
    at_zero = [p[-1] for p in chain]
    return _sign_changes(at_minus_inf) - _sign_changes(at_zero) == n


def check_lambda(lam, *, where: str = "lambda") -> np.ndarray:
    """Validate the design constants of eq. (2); return them as a float array.

    Raises DesignError listing the roots when one is not a negative real number."""
    try:
        arr = np.asarray(lam, dtype=float)
    except (TypeError, ValueError):
        raise DesignError(f"{where} must be a list of m positive numbers, got {lam!r}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise DesignError(f"{where} must be a list of m >= 1 numbers, got shape {arr.shape}")
    bad = [(p + 1, v) for p, v in enumerate(arr) if not math.isfinite(v)]
    if bad:
        p, v = bad[0]
        raise DesignError(f"{where}: lambda_{p} = {v} must be a finite number")
    roots = lambda_roots(arr)
    if not _roots_negative_real(arr):
        shown = ", ".join(_fmt_root(r) for r in sorted(roots, key=_root_key))
        poly = polynomial_text(arr)
        raise DesignError(
            f"{where} = {arr.tolist()}: the roots of {poly} must all be negative real numbers "
            f"(eq. (2)), got {shown}"
        )
    return arr


def polynomial_text(lam) -> str:
    """`s^m + lambda_m s^{m-1} + ... + lambda_1` with the numbers filled in."""
    m = len(lam)
    terms = [f"s^{m}" if m > 1 else "s"]
    for p in range(m - 1, -1, -1):
        power = "" if p == 0 else (" s" if p == 1 else f" s^{p}")
        value = float(lam[p])
        terms.append(f"{'-' if value < 0 else '+'} {abs(value):g}{power}")
    return " ".join(terms)


def _root_key(r: complex) -> tuple[float, float]:
    return (r.real, r.imag)


def _fmt_root(r: complex, scale: float = 0.0) -> str:
    """A root for reading: real when its imaginary part is below `1e-12 max(1, scale)`."""
    if abs(r.imag) < 1e-12 * max(1.0, scale):
        return f"{r.real:.6g}"
    return f"{r.real:.6g}{r.imag:+.6g}j"


def format_roots(lam) -> str:
    """The roots of the lambda polynomial for reading: a k-fold root, which rounding spreads
    into a small cluster, is shown once with its multiplicity, e.g. `-1 (x3)`."""
    remaining = sorted(lambda_roots(lam), key=_root_key)
    shown = []
    while remaining:
        r0 = remaining.pop(0)
        scale = 1e-3 * max(1.0, abs(r0))
        cluster = [r0] + [r for r in remaining if abs(r - r0) <= scale]
        remaining = [r for r in remaining if abs(r - r0) > scale]
        mean = complex(np.mean(cluster))
        if len(cluster) > 1 and abs(mean.imag) <= scale:
            mean = complex(round(mean.real, 6), 0.0)
        text = _fmt_root(mean, abs(mean))
        shown.append(text if len(cluster) == 1 else f"{text} (x{len(cluster)})")
    return ", ".join(shown)


def binomial_lambda(m: int, pole: float = 1.0) -> tuple[float, ...]:
    """`lambda` placing all `m` roots at `-pole`: the coefficients of `(s + pole)^m`."""
    if not (isinstance(m, int) and m >= 1):
        raise DesignError(f"binomial_lambda: m must be an int >= 1, got {m!r}")
    if not (math.isfinite(pole) and pole > 0):
        raise DesignError(f"binomial_lambda: pole must be positive, got {pole!r}")
    return tuple(math.comb(m, p) * pole ** (m - p) for p in range(m))


class ReferenceGenerator(eqx.Module):
    """Design of eq. (2): `lambda` (`(lambda_1, ..., lambda_m)`, shared by all agents or one
    row per agent) and the root agent's constant `root_gamma`.

    `root_gamma = None` lets the root hold its own initial output, `gamma = y_root(0)`."""

    lam: tuple[float, ...] | tuple[tuple[float, ...], ...] = eqx.field(static=True)
    root_gamma: float | None = eqx.field(static=True, default=None)

    def __init__(self, lam, root_gamma: float | None = None):
        arr = np.asarray(lam, dtype=float) if _is_numeric(lam) else None
        if arr is not None and arr.ndim == 2:
            for i, row in enumerate(arr, start=1):
                check_lambda(row, where=f"lambda of agent {i}")
            self.lam = tuple(tuple(float(v) for v in row) for row in arr)
        else:
            self.lam = tuple(float(v) for v in check_lambda(lam))
        if root_gamma is not None and not (
            isinstance(root_gamma, int | float) and math.isfinite(root_gamma)
        ):
            raise DesignError(f"root_gamma must be a finite number or None, got {root_gamma!r}")
        self.root_gamma = None if root_gamma is None else float(root_gamma)

    @property
    def order(self) -> int:
        return len(self.lam[0]) if isinstance(self.lam[0], tuple) else len(self.lam)

    def lambdas(self, n: int) -> np.ndarray:
        """`lambda` as an `(n, m)` array."""
        arr = np.asarray(self.lam, float)
        if arr.ndim == 1:
            return np.broadcast_to(arr, (n, arr.size)).copy()
        if arr.shape[0] != n:
            raise DesignError(f"lambda has {arr.shape[0]} rows, the network has {n} agents")
        return arr

    def gammas(self, in_degree: np.ndarray, y0: np.ndarray) -> np.ndarray:
        """`gamma_i` of eq. (2) (see `gamma_values`) for this design."""
        return gamma_values(self.lambdas(len(in_degree))[:, 0], in_degree, y0, self.root_gamma)


def gamma_values(
    lam1: np.ndarray, in_degree: np.ndarray, y0: np.ndarray, root_gamma: float | None
) -> np.ndarray:
    """`gamma_i = lambda_{i,1} / d_i` of eq. (2) for `d_i > 0`; for a root (`d_i = 0`) the
    constant `root_gamma`, or its initial output `y0[i]` when that is None."""
    root = in_degree == 0
    safe = np.where(root, 1.0, in_degree)
    root_value = np.asarray(y0, float) if root_gamma is None else root_gamma
    return np.where(root, root_value, lam1 / safe)


def _is_numeric(value) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


def xi_dot(
    xi: Float[Array, " m"],
    s: Float[Array, ""],
    lam: Float[Array, " m"],
    gamma: Float[Array, ""],
    is_root: Float[Array, ""],
) -> Float[Array, " m"]:
    """Eq. (2) for one agent; all zero for a root agent (`is_root = 1`)."""
    top = gamma * s - jnp.sum(lam * xi)
    law = jnp.concatenate([xi[1:], jnp.reshape(top, (1,))])
    return (1.0 - is_root) * law
