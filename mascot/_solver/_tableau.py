"""Rosenbrock-W tableaus in the transformed form of Hairer & Wanner (Solving ODEs II, IV.7).

A method ``(alpha, Gamma, b, bhat)`` with stages

    (I - h gamma J) k_i = h f(t + c_i h, y + sum_j alpha_ij k_j) + h J sum_{j<i} Gamma_ij k_j
                          + h^2 d_i f_t

is run through ``u_i = sum_j Gamma_ij k_j`` as

    (I/(h gamma) - J) u_i = f(t + c_i h, y + sum_j a_ij u_j) + sum_{j<i} (C_ij / h) u_j + h d_i f_t,
    y_new = y + sum_i m_i u_i,   error = sum_i (m_i - mhat_i) u_i,

with ``a = alpha Gamma^-1``, ``C = diag(1/gamma) - Gamma^-1``, ``m = b Gamma^-1``. Only the stage
right-hand sides and one factorisation per step are needed, never a product with ``J``.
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

    @property
    def stages(self) -> int:
        return self.c.size


def _transform(name, order, embedded_order, alpha, Gamma, b, bhat) -> RosenbrockTableau:
    alpha, Gamma = np.asarray(alpha, float), np.asarray(Gamma, float)
    inv = np.linalg.inv(Gamma)
    gamma = Gamma[0, 0]
    return RosenbrockTableau(
        name=name,
        order=order,
        embedded_order=embedded_order,
        gamma=float(gamma),
        a=alpha @ inv,
        C=np.diag(1.0 / np.diag(Gamma)) - inv,
        c=alpha.sum(axis=1),
        d=Gamma.sum(axis=1),
        m=np.asarray(b, float) @ inv,
        m_error=(np.asarray(b, float) - np.asarray(bhat, float)) @ inv,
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
)
