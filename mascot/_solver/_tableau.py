"""Rosenbrock-W tableaus in the transformed form of Hairer & Wanner (Solving ODEs II, IV.7).

A method `(alpha, Gamma, b, bhat)` with stages

    (I - h gamma J) k_i = h f(t + c_i h, y + sum_j alpha_ij k_j) + h J sum_{j<i} Gamma_ij k_j
                          + h^2 d_i f_t

is run through `u_i = sum_j Gamma_ij k_j` as

    (I/(h gamma) - J) u_i = f(t + c_i h, y + sum_j a_ij u_j) + sum_{j<i} (C_ij / h) u_j + h d_i f_t,
    y_new = y + sum_i m_i u_i,   error = sum_i (m_i - mhat_i) u_i,

with `a = alpha Gamma^-1`, `C = diag(1/gamma) - Gamma^-1`, `m = b Gamma^-1`. Only the stage
right-hand sides and one factorisation per step are needed, never a product with `J`.

Derivation of the transformed form (Hairer & Wanner II, Sec. IV.7, implementation): with
`Gamma` lower triangular (diagonal `gamma`), `u = Gamma k` gives `k = Gamma^-1 u` and
`(Gamma^-1)_ii = 1/gamma`, so `k_i = u_i / gamma - sum_{j<i} C_ij u_j`. Substituting into
`k_i - h J sum_{j<=i} Gamma_ij k_j = k_i - h J u_i = h f(...) + h^2 d_i f_t` and dividing by
`h` yields the stage equation above, where `d_i = sum_j Gamma_ij` (diagonal included) and
`c_i = sum_j alpha_ij`. Consequently `C` enters with a plus sign and divided by `h`, and
`d` multiplies `h f_t`. This is exactly the convention of Hairer's Fortran code RODAS
(`AK_i = f(x + C_i h, y + sum A_ij AK_j) + sum (C_ij/h) AK_j + h D_i f_x` solved with
`(1/(h gamma) I - J)`), so coefficients published in that form are used verbatim through
`_from_transformed`.

The classical coefficients are recovered from a tableau by `Gamma^-1 = diag(1/gamma) - C`,
`alpha = a Gamma`, `b = m Gamma` and `bhat = (m - m_error) Gamma`.

`w_order` is the order the method keeps when `J` is replaced by an arbitrary matrix (the
W-method order conditions); `is_w_method` tells whether that is the full order.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class RosenbrockTableau:
    name: str
    order: int
    embedded_order: int
    gamma: float
    a: np.ndarray  # (s, s) strictly lower
    C: np.ndarray  # (s, s) strictly lower
    c: np.ndarray  # (s,)
    d: np.ndarray  # (s,)
    m: np.ndarray  # (s,)
    m_error: np.ndarray  # (s,) = m - mhat
    # Order kept for an arbitrary approximation of the Jacobian (None: not established).
    w_order: int | None = None

    @property
    def stages(self) -> int:
        return self.c.size

    @property
    def is_w_method(self) -> bool:
        """True when the full order is kept for any approximation of the Jacobian."""
        return self.w_order is not None and self.w_order >= self.order

    @property
    def stiffly_accurate(self) -> bool:
        """True when `y_new` is the last stage argument plus the last stage increment.

        In classical form this is `b_i = alpha_si + Gamma_si`; transformed, `m = a_s + e_s`.
        """
        s = self.stages
        return bool(
            np.allclose(self.m[: s - 1], self.a[s - 1, : s - 1], rtol=1e-14, atol=1e-14)
            and abs(self.m[s - 1] - 1.0) < 1e-14
        )


def _transform(
    name, order, embedded_order, alpha, Gamma, b, bhat, *, w_order=None
) -> RosenbrockTableau:
    alpha, Gamma = np.asarray(alpha, float), np.asarray(Gamma, float)
    inv = np.linalg.inv(Gamma)
    gamma = Gamma[0, 0]
    return RosenbrockTableau(
        name=name,
        order=order,
        embedded_order=embedded_order,
        gamma=float(gamma),
        a=np.tril(alpha @ inv, -1),
        C=np.tril(np.diag(1.0 / np.diag(Gamma)) - inv, -1),
        c=alpha.sum(axis=1),
        d=Gamma.sum(axis=1),
        m=np.asarray(b, float) @ inv,
        m_error=(np.asarray(b, float) - np.asarray(bhat, float)) @ inv,
        w_order=w_order,
    )


def _lower(rows, s) -> np.ndarray:
    """Strictly lower (s, s) matrix from sub-diagonal rows `rows[i-1] = (x_i1, ..., x_i,i-1)`."""
    out = np.zeros((s, s))
    for i, row in enumerate(rows, start=1):
        out[i, : len(row)] = row
    return out


def _from_transformed(
    name, order, embedded_order, *, gamma, a, C, m, m_error, c, d, w_order=None
) -> RosenbrockTableau:
    """Tableau from coefficients already in the transformed form used here (see module doc).

    `a` and `C` are given by their sub-diagonal rows (stage 2 first); `C` is the matrix
    that is divided by `h` and added with a plus sign, `d` multiplies `h f_t`.
    """
    c = np.asarray(c, float)
    s = c.size
    return RosenbrockTableau(
        name=name,
        order=order,
        embedded_order=embedded_order,
        gamma=float(gamma),
        a=_lower(a, s),
        C=_lower(C, s),
        c=c,
        d=np.asarray(d, float),
        m=np.asarray(m, float),
        m_error=np.asarray(m_error, float),
        w_order=w_order,
    )


# ROS34PW2 (Rang & Angermann, BIT 45, 2005): 4 stages, order 3 with an embedded order-2 method,
# a W-method (order kept for any approximation of the Jacobian), L-stable and stiffly accurate.
_G = 0.435866521508459
ROS34PW2 = _transform(
    "ROS34PW2",
    3,
    2,
    alpha=[
        [0.0, 0.0, 0.0, 0.0],
        [0.87173304301691801, 0.0, 0.0, 0.0],
        [0.84457060015369423, -0.11299064236484185, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ],
    Gamma=[
        [_G, 0.0, 0.0, 0.0],
        [-0.87173304301691801, _G, 0.0, 0.0],
        [-0.90338057013044082, 0.054180672388095326, _G, 0.0],
        [0.24212380706095346, -1.2232505839045147, 0.54526025533510214, _G],
    ],
    b=[0.24212380706095346, -1.2232505839045147, 1.545260255335102, _G],
    bhat=[0.37810903145819369, -0.096042292212423178, 0.5, 0.2179332607542295],
    w_order=3,
)


# ROS34PW3 (Rang & Angermann, BIT 45, 2005): 4 stages, order 4, A-stable with R(inf) ~ -0.63
# (neither L-stable nor stiffly accurate). As a W-method (arbitrary Jacobian approximation) it
# keeps order 3 only. Its embedded weights bhat, as distributed, give order 2, not 3: with 4
# stages the four order-3 conditions determine the weights uniquely (they are b), so no distinct
# order-3 embedding exists. Note c_2 = alpha_21 ~ 2.52: the second stage evaluates f at t + 2.52 h,
# beyond the end of the step.
_G3 = 1.0685790213016289
ROS34PW3 = _transform(
    "ROS34PW3",
    4,
    2,
    alpha=[
        [0.0, 0.0, 0.0, 0.0],
        [2.5155456020628817, 0.0, 0.0, 0.0],
        [0.50777280103144085, 0.75, 0.0, 0.0],
        [0.13959081404277204, -0.33111001065419338, 0.82040559712714178, 0.0],
    ],
    Gamma=[
        [_G3, 0.0, 0.0, 0.0],
        [-2.5155456020628817, _G3, 0.0, 0.0],
        [-0.87991339217106512, -0.96014187766190695, _G3, 0.0],
        [-0.41731389379448741, 0.41091047035857703, -1.3558873204765276, _G3],
    ],
    b=[0.22047681286931747, 0.0027828278331185935, 0.0071844787635140066, 0.76955588053404989],
    bhat=[0.31300297285209688, -0.28946895245112692, 0.97646597959903003, 0.0],
    w_order=3,
)

# RODAS4 (Hairer & Wanner, Solving ODEs II, Sec. VI.4; Fortran code RODAS, METH=1): 6 stages,
# order 4 with an embedded order-3 method, L-stable, stiffly accurate (both the solution and the
# embedded solution are stage arguments, so the error estimate is the last increment u_6).
# Coefficients as published in transformed form (A_ij, C_ij, C_i, D_i, GAMMA of RODAS). Stages 5
# and 6 are at t + h and take a_5j = a_6j (j < 5), a_65 = 1; y_new = y + sum_j a_5j u_j + u_5 + u_6.
# With an approximate Jacobian only order 1 remains.
RODAS4 = _from_transformed(
    "RODAS4",
    4,
    3,
    gamma=0.25,
    a=[
        [1.544],
        [0.9466785280815826, 0.2557011698983284],
        [3.314825187068521, 2.896124015972201, 0.9986419139977817],
        [1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950],
        [1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 1.0],
    ],
    C=[
        [-5.6688],
        [-2.430093356833875, -0.2063599157091915],
        [-0.1073529058151375, -9.594562251023355, -20.47028614809616],
        [7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160],
        [
            8.083246795921522,
            -7.981132988064893,
            -31.52159432874371,
            16.31930543123136,
            -6.058818238834054,
        ],
    ],
    m=[1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 1.0, 1.0],
    m_error=[0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
    c=[0.0, 0.386, 0.21, 0.63, 1.0, 1.0],
    d=[0.25, -0.1043, 0.1035, -0.0362, 0.0, 0.0],
    w_order=1,
)

# RODAS5P (G. Steinebach, "Construction of Rosenbrock-Wanner method Rodas5P and numerical
# benchmarks within the Julia Differential Equations package", BIT Numer. Math. 63, 27 (2023)):
# 8 stages, order 5 with an embedded order-4 method, stiffly accurate; transformed coefficients.
# Stages 6-8 are at t + h with a_7 = a_6 + e_6, a_8 = a_7 + e_7, y_new = y + sum_j a_6j u_j
# + u_6 + u_7 + u_8, and the error estimate is the last increment u_8. With an approximate
# Jacobian it keeps order 2 (its embedded method order 1).
_A6_5P = [
    -7.502846399306121,
    2.561846144803919,
    -11.627539656261098,
    -0.18268767659942256,
    0.030198172008377946,
]
RODAS5P = _from_transformed(
    "RODAS5P",
    5,
    4,
    gamma=0.21193756319429014,
    a=[
        [3.0],
        [2.849394379747939, 0.45842242204463923],
        [-6.954028509809101, 2.489845061869568, -10.358996098473584],
        [2.8029986275628964, 0.5072464736228206, -0.3988312541770524, -0.04721187230404641],
        _A6_5P,
        [*_A6_5P, 1.0],
        [*_A6_5P, 1.0, 1.0],
    ],
    C=[
        [-14.155112264123755],
        [-17.97296035885952, -2.859693295451294],
        [147.12150275711716, -1.41221402718213, 71.68940251302358],
        [165.43517024871676, -0.4592823456491126, 42.90938336958603, -5.961986721573306],
        [
            24.854864614690072,
            -3.0009227002832186,
            47.4931110020768,
            5.5814197821558125,
            -0.6610691825249471,
        ],
        [
            30.91273214028599,
            -3.1208243349937974,
            77.79954646070892,
            34.28646028294783,
            -19.097331116725623,
            -28.087943162872662,
        ],
        [
            37.80277123390563,
            -3.2571969029072276,
            112.26918849496327,
            66.9347231244047,
            -40.06618937091002,
            -54.66780262877968,
            -9.48861652309627,
        ],
    ],
    m=[*_A6_5P, 1.0, 1.0, 1.0],
    m_error=[0.0] * 7 + [1.0],
    c=[
        0.0,
        0.6358126895828704,
        0.4095798393397535,
        0.9769306725060716,
        0.4288403609558664,
        1.0,
        1.0,
        1.0,
    ],
    d=[
        0.21193756319429014,
        -0.42387512638858027,
        -0.3384627126235924,
        1.8046452872882734,
        2.325825639765069,
        0.0,
        0.0,
        0.0,
    ],
    w_order=2,
)

TABLEAUS: dict[str, RosenbrockTableau] = {t.name: t for t in (ROS34PW2, ROS34PW3, RODAS4, RODAS5P)}
