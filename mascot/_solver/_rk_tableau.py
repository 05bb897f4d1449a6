"""Explicit Runge-Kutta pairs for the non-stiff phases of a run: Butcher tableaus and their
error estimators.

A pair has `s` stages `k_i = f(t + c_i h, y + h sum_{j<i} a_ij k_j)`, the solution
`y_new = y + h sum_i b_i k_i` and the field at the new point, `k_{s+1} = f(t + h, y_new)`,
which is the next step's first stage (first same as last). The local error estimate is
`h sum_i e_i k_i` over the `s + 1` evaluations. The last stage of both pairs is at
`c_s = 1`, like `k_{s+1}`: Hairer's stiffness test compares the two (see `_explicit`).
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction as F

import numpy as np


@dataclasses.dataclass(frozen=True, eq=False)
class ExplicitTableau:
    """`a` (`s x s`, strictly lower), `b` and `c` (`s`); `e` the error weights over
    the `s + 1` evaluations; `e_low` a second, lower-order estimate that DOP853 combines
    with the first (`None` for a plain pair). `error_order` is the order of the error
    estimate; the step-size controller multiplies `h` by `0.9 err^-alpha err_prev^beta`
    (`beta = 0`: the classical `alpha = 1 / (error_order + 1)`). `stability` is the end
    of the stability region on the negative real axis and `stiff_threshold` the default
    `h |lambda|` above which `AutoSwitch` counts a step as stiff."""

    name: str
    order: int
    error_order: int
    a: np.ndarray
    b: np.ndarray
    e: np.ndarray
    stability: float
    stiff_threshold: float
    alpha: float
    beta: float = 0.0
    e_low: np.ndarray | None = None

    @property
    def stages(self) -> int:
        return self.b.size

    @property
    def c(self) -> np.ndarray:
        return self.a.sum(axis=1)

    def extended(self) -> tuple[np.ndarray, np.ndarray]:
        """`(a, c)` of the `s + 1` evaluations: the last row of `a` is `b`."""
        s = self.stages
        a = np.zeros((s + 1, s + 1))
        a[:s, :s] = self.a
        a[s, :s] = self.b
        return a, a.sum(axis=1)


def _lower(rows) -> np.ndarray:
    """A strictly lower `s x s` matrix from rows `1..s-1` given as `{column: value}`."""
    s = len(rows) + 1
    a = np.zeros((s, s))
    for i, row in enumerate(rows, start=1):
        for j, v in row.items():
            a[i, j] = float(v)
    return a


def _check(tab: ExplicitTableau) -> ExplicitTableau:
    s = tab.stages
    assert tab.a.shape == (s, s) and not np.any(np.triu(tab.a))
    assert tab.e.shape == (s + 1,) and (tab.e_low is None or tab.e_low.shape == (s + 1,))
    assert abs(tab.c[-1] - 1.0) < 1e-14  # the stiffness test needs the last stage at t + h
    return tab


# Dormand & Prince (1980): Hairer, Norsett & Wanner, Solving ODEs I, II.5, Table 5.2.
_DP5_A = (
    {0: F(1, 5)},
    {0: F(3, 40), 1: F(9, 40)},
    {0: F(44, 45), 1: F(-56, 15), 2: F(32, 9)},
    {0: F(19372, 6561), 1: F(-25360, 2187), 2: F(64448, 6561), 3: F(-212, 729)},
    {0: F(9017, 3168), 1: F(-355, 33), 2: F(46732, 5247), 3: F(49, 176), 4: F(-5103, 18656)},
)
_DP5_B = (F(35, 384), F(0), F(500, 1113), F(125, 192), F(-2187, 6784), F(11, 84))
_DP5_BHAT = (F(5179, 57600), F(0), F(7571, 16695), F(393, 640), F(-92097, 339200))
_DP5_BHAT += (F(187, 2100), F(1, 40))  # the last weight is that of k_7 = f(t + h, y_new)

DOPRI5 = _check(
    ExplicitTableau(
        name="DOPRI5",
        order=5,
        error_order=4,
        a=_lower(_DP5_A),
        b=np.array([float(x) for x in _DP5_B]),
        e=np.array([float(x - y) for x, y in zip((*_DP5_B, F(0)), _DP5_BHAT, strict=True)]),
        stability=3.3,
        # Example 2's explicit steps settled at h |lambda| of 1.75 to 2.25 without rejections
        # once 1/epsilon had grown, at 8 times the Rosenbrock method's steps: switch above 2
        stiff_threshold=2.0,
        alpha=1 / 5,
    )
)

# DOP853, Dormand & Prince's 8(5,3) pair as Hairer, Norsett & Wanner give it (Solving ODEs I,
# 2nd ed., II.10, the code DOP853): 12 stages, an order-5 and an order-3 error estimate that
# the norm combines as err5^2 / sqrt(err5^2 + 0.01 err3^2), stable up to h |lambda| = 6.1.
# The coefficients to double precision.
_DOP853_A = (
    {0: 0.05260015195876773},
    {0: 0.0197250569845379, 1: 0.0591751709536137},
    {0: 0.02958758547680685, 2: 0.08876275643042054},
    {0: 0.2413651341592667, 2: -0.8845494793282861, 3: 0.924834003261792},
    {0: 0.037037037037037035, 3: 0.17082860872947386, 4: 0.12546768756682242},
    {0: 0.037109375, 3: 0.17025221101954405, 4: 0.06021653898045596, 5: -0.017578125},
    {
        0: 0.03709200011850479,
        3: 0.17038392571223998,
        4: 0.10726203044637328,
        5: -0.015319437748624402,
        6: 0.008273789163814023,
    },
    {
        0: 0.6241109587160757,
        3: -3.3608926294469414,
        4: -0.868219346841726,
        5: 27.59209969944671,
        6: 20.154067550477894,
        7: -43.48988418106996,
    },
    {
        0: 0.47766253643826434,
        3: -2.4881146199716677,
        4: -0.590290826836843,
        5: 21.230051448181193,
        6: 15.279233632882423,
        7: -33.28821096898486,
        8: -0.020331201708508627,
    },
    {
        0: -0.9371424300859873,
        3: 5.186372428844064,
        4: 1.0914373489967295,
        5: -8.149787010746927,
        6: -18.52006565999696,
        7: 22.739487099350505,
        8: 2.4936055526796523,
        9: -3.0467644718982196,
    },
    {
        0: 2.273310147516538,
        3: -10.53449546673725,
        4: -2.0008720582248625,
        5: -17.9589318631188,
        6: 27.94888452941996,
        7: -2.8589982771350235,
        8: -8.87285693353063,
        9: 12.360567175794303,
        10: 0.6433927460157636,
    },
)
_DOP853_B = np.zeros(12)
_DOP853_B[[0, 5, 6, 7, 8, 9, 10, 11]] = (
    0.054293734116568765,
    4.450312892752409,
    1.8915178993145003,
    -5.801203960010585,
    0.3111643669578199,
    -0.1521609496625161,
    0.20136540080403034,
    0.04471061572777259,
)
# the order-5 estimate: weights of y_new - yhat_5 (the 13th weight, of f(t + h, y_new), is 0)
_DOP853_E5 = np.zeros(13)
_DOP853_E5[[0, 5, 6, 7, 8, 9, 10, 11]] = (
    0.01312004499419488,
    -1.2251564463762044,
    -0.4957589496572502,
    1.6643771824549864,
    -0.35032884874997366,
    0.3341791187130175,
    0.08192320648511571,
    -0.022355307863886294,
)
# the order-3 solution yhat_3 uses k_1, k_9 and k_12
_DOP853_BHAT3 = np.zeros(13)
_DOP853_BHAT3[[0, 8, 11]] = [float(x) for x in (F(31, 127), 1 - F(31, 127) - F(3, 136), F(3, 136))]

DOP853 = _check(
    ExplicitTableau(
        name="DOP853",
        order=8,
        error_order=7,
        a=_lower(_DOP853_A),
        b=_DOP853_B,
        e=_DOP853_E5,
        stability=6.1,
        stiff_threshold=0.6 * 6.1,
        # Hairer's DOP853 controller with beta = 0.04, his setting for steps that stability
        # limits: alpha = 1/8 - 0.2 beta.
        alpha=1 / 8 - 0.2 * 0.04,
        beta=0.04,
        e_low=np.append(_DOP853_B, 0.0) - _DOP853_BHAT3,
    )
)

TABLEAUX = {t.name: t for t in (DOPRI5, DOP853)}
