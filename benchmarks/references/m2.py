"""The controller of order `m = 2` by hand, every partial derivative of `alpha_1` written out.

Two designs (docs/algorithm.md): `general`, unknown gains at both steps (Example 2, eqs. (3)-(9)),
and `known`, Example 1's design with a known first gain and no uncertainty at step 1. Both take
the array module `xp` (see `agents.SCALAR`), so they evaluate one agent at one instant or every
agent of a network at many states at once.

The reference generator's law, eq. (2), is `xi_1' = xi_2`, `xi_2' = gamma s - lam_1 xi_1 -
lam_2 xi_2` for an agent with neighbours and zero for the root, and step 1 uses that `xi_1'`.
`where` rather than a product with `nonroot` keeps a finite-difference probe of a root's
(unused) `xi_2` from turning into `0 * inf`.
"""

from __future__ import annotations

from typing import NamedTuple

from .agents import nussbaum


class Constants(NamedTuple):
    """The numbers of one agent's controller (or arrays of them, one row per agent).

    - `c`, `mu`, `rho`: the design constants of steps 1 and 2.
    - `lam1`, `lam2`: the reference generator's `lambda_1`, `lambda_2`.
    - `gamma`: `gamma_i = lambda_1 / d_i`.
    - `nonroot`: 1 for an agent with neighbours, 0 for the root.
    - `eps_scale`, `eps_rate`: the robustness width `epsilon(t) = scale exp(-rate t)`.
    - `known_gain`: the known first gain `g_1` of `known`.
    """

    c: tuple
    mu: tuple
    rho: tuple
    lam1: object
    lam2: object
    gamma: object
    nonroot: object
    eps_scale: float = 1.0
    eps_rate: float = 0.05
    known_gain: float = 1.0


def _dot(a, b):
    return sum(u * v for u, v in zip(a, b, strict=True))


def _generator(xp, K: Constants, xi, s):
    nr = K.nonroot
    xi1, xi2 = xi
    xi1d = xp.where(nr > 0, xi2, 0.0)
    xi2d = xp.where(nr > 0, K.gamma * s - K.lam1 * xi1 - K.lam2 * xi2, 0.0)
    return xi1d, xi2d


def general(xp, K: Constants, t, x, xi, zeta, k, th, s, phis, dphi1) -> dict:
    """Unknown gains at both steps, eqs. (3)-(9).

    **Arguments:**

    - `xp`: the array module.
    - `K`: the constants.
    - `t`, `s`: time and the neighbour output sum `s_i = sum_j a_ij x_{j,1}`.
    - `x`, `xi`, `zeta`, `k`: pairs (steps 1 and 2).
    - `th`: `(theta_hat_1, theta_hat_2)` of `p` and `1 + p` entries.
    - `phis`, `dphi1`: `(phi_1, phi_2)` and `d phi_1 / d x_1`, lists of `p` entries.

    **Returns:** a dict of `u`, `z` (2), `alpha1`, `v` (2, `alpha_l = N(k_l) v_l`), `phibar2`
    (`1 + p`), `eta2`, `varpi1`, `dalpha1` (the partials of `alpha_1`: `x1`, `xi1`, `xi2`, `k1`,
    `theta_hat1` (p), `zeta1`, `t`) and the laws `xi_dot` (2), `zeta_dot` (2), `k_dot` (2),
    `theta_hat_dot` (`p` and `1 + p`).
    """
    c1, c2 = K.c
    mu1, mu2 = K.mu
    rho1, rho2 = K.rho
    x1, x2 = x
    xi1, xi2 = xi
    z1_, z2_ = zeta
    k1, k2 = k
    th1, th2 = th
    phi1, phi2 = phis
    eps = K.eps_scale * xp.exp(-K.eps_rate * t)
    xi1d, xi2d = _generator(xp, K, xi, s)
    # step 1, eqs. (3)-(4)
    z1 = x1 - xi1
    T1 = xp.tanh(z1 / eps)
    S1 = 1.0 - T1 * T1  # sech^2(z1/eps)
    v1 = c1 * z1 + _dot(th1, phi1) + z1_ * T1 - xi1d
    N1, dN1 = nussbaum(xp, k1)
    k1d = v1 * z1
    th1d = [rho1 * f * z1 for f in phi1]
    z1d = mu1 * z1 * T1
    # partial derivatives of alpha_1 = N(k1) v1
    dv_dz = c1 + z1_ * S1 / eps  # d v1 / d z1 through c1 z1 + Delta1
    da_dx1 = N1 * (dv_dz + _dot(th1, dphi1))
    da_dxi1 = -N1 * dv_dz
    da_dxi2 = -N1 * K.nonroot
    da_dk1 = dN1 * v1
    da_dth1 = [N1 * f for f in phi1]
    da_dzeta1 = N1 * T1
    # eps' = -rate eps, so d/dt tanh(z1/eps) = S1 z1 rate / eps
    da_dt = N1 * z1_ * S1 * z1 * K.eps_rate / eps
    varpi1 = (
        da_dk1 * k1d
        + _dot(da_dth1, th1d)
        + da_dzeta1 * z1d
        + da_dt
        + da_dxi1 * xi1d
        + da_dxi2 * xi2d
    )
    alpha1 = N1 * v1
    # step 2, eqs. (5)-(9)
    z2 = x2 - alpha1
    phibar2 = [da_dx1 * x2] + [f2 - da_dx1 * f1 for f1, f2 in zip(phi1, phi2, strict=True)]
    eta2 = xp.sqrt(1.0 + da_dx1 * da_dx1)
    T2 = xp.tanh(eta2 * z2 / eps)
    v2 = c2 * z2 + _dot(th2, phibar2) + z2_ * eta2 * T2 - varpi1
    N2, _ = nussbaum(xp, k2)
    return {
        "u": N2 * v2,
        "z": [z1, z2],
        "alpha1": alpha1,
        "v": [v1, v2],
        "phibar2": phibar2,
        "eta2": eta2,
        "varpi1": varpi1,
        "dalpha1": {
            "x1": da_dx1,
            "xi1": da_dxi1,
            "xi2": da_dxi2,
            "k1": da_dk1,
            "theta_hat1": da_dth1,
            "zeta1": da_dzeta1,
            "t": da_dt,
        },
        "xi_dot": [xi1d, xi2d],
        "zeta_dot": [z1d, mu2 * eta2 * z2 * T2],
        "k_dot": [k1d, v2 * z2],
        "theta_hat_dot": [th1d, [rho2 * f * z2 for f in phibar2]],
    }


def known(xp, K: Constants, t, x, xi, zeta, k, th, s, phis) -> dict:
    """Example 1's design: known first gain `g_1`, `phi_1 = 0`.

    `alpha = -(c_1 z_1 + Delta_1 - xi_1') / g_1` with `Delta_1 = zeta_1 tanh(z_1/eps)`;
    `u = N(k) (c_2 z_2 + theta_hat^T phi_2 + Delta_2 - alpha')` with
    `Delta_2 = zeta_2 tanh(z_2/eps)` and the exact `alpha'` along `x_1' = g_1 x_2`.

    **Arguments:** as `general`, with `k = (k,)` and `th = (theta_hat,)` of the adaptive
    step 2 only (`theta_hat` of `p` entries).

    **Returns:** a dict of `u`, `z` (2), `alpha1`, `alpha1_dot`, `v` (the bracket of `u`), and
    the laws `xi_dot` (2), `zeta_dot` (2), `k_dot` (1), `theta_hat_dot` (one list of `p`).
    """
    c1, c2 = K.c
    mu1, mu2 = K.mu
    rho2 = K.rho[1]
    g1 = K.known_gain
    x1, x2 = x
    z1_, z2_ = zeta
    (k2,) = k
    (th2,) = th
    phi2 = phis[1]
    eps = K.eps_scale * xp.exp(-K.eps_rate * t)
    xi1d, xi2d = _generator(xp, K, xi, s)
    z1 = x1 - xi[0]
    T1 = xp.tanh(z1 / eps)
    S1 = 1.0 - T1 * T1
    z1d = mu1 * z1 * T1
    alpha = -(c1 * z1 + z1_ * T1 - xi1d) / g1
    dD_dz = z1_ * S1 / eps
    da_dx1 = -(c1 + dD_dz) / g1
    da_dxi1 = (c1 + dD_dz) / g1
    da_dxi2 = K.nonroot / g1
    da_dzeta1 = -T1 / g1
    da_dt = -(z1_ * S1 * z1 * K.eps_rate / eps) / g1
    alpha_dot = da_dx1 * g1 * x2 + da_dxi1 * xi1d + da_dxi2 * xi2d + da_dzeta1 * z1d + da_dt
    z2 = x2 - alpha
    T2 = xp.tanh(z2 / eps)
    v2 = c2 * z2 + _dot(th2, phi2) + z2_ * T2 - alpha_dot
    N2, _ = nussbaum(xp, k2)
    return {
        "u": N2 * v2,
        "z": [z1, z2],
        "alpha1": alpha,
        "alpha1_dot": alpha_dot,
        "v": v2,
        "xi_dot": [xi1d, xi2d],
        "zeta_dot": [z1d, mu2 * z2 * T2],
        "k_dot": [v2 * z2],
        "theta_hat_dot": [[rho2 * f * z2 for f in phi2]],
    }
