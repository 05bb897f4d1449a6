"""The defining property of each Nussbaum function, checked numerically."""

import numpy as np
import pytest

import mascot


def running_mean_integral(N, kmax, num=400_001):
    k = np.linspace(0.0, kmax, num)
    vals = np.asarray(N(k))
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (vals[1:] + vals[:-1]) * np.diff(k))])
    return k[1:], integral[1:] / k[1:]


def nussbaum_growth(N, kmax):
    """(sup, inf) of (1/k) int_0^k N over (kmax/2, kmax]."""
    k, F = running_mean_integral(N, kmax)
    tail = k > kmax / 2
    return F[tail].max(), F[tail].min()


@pytest.mark.parametrize(
    ("N", "kmax"),
    [
        (mascot.SquaredCosine(), 400.0),
        (mascot.SquaredSine(), 400.0),
        (mascot.ExponentialCosine(scale=50.0), 120.0),
    ],
    ids=["k2cos", "k2sin", "expcos"],
)
def test_nussbaum_property(N, kmax):
    sup1, inf1 = nussbaum_growth(N, kmax / 2)
    sup2, inf2 = nussbaum_growth(N, kmax)
    assert sup1 > 10 and inf1 < -10
    assert sup2 > 1.5 * sup1 and inf2 < 1.5 * inf1  # unbounded both ways as k grows


def test_squared_cosine_integral_matches_closed_form():
    # int_0^k s^2 cos s ds = k^2 sin k + 2 k cos k - 2 sin k
    k, F = running_mean_integral(mascot.SquaredCosine(), 50.0)
    exact = (k**2 * np.sin(k) + 2 * k * np.cos(k) - 2 * np.sin(k)) / k
    np.testing.assert_allclose(F[k > 1], exact[k > 1], atol=1e-6)


def test_a_function_that_is_not_nussbaum_fails_the_check():
    sup, inf = nussbaum_growth(lambda k: k**2, 100.0)
    assert inf > 0  # never drives the mean integral to -infinity


def test_exponential_cosine_rejects_bad_scale():
    with pytest.raises(mascot.DesignError, match="scale"):
        mascot.ExponentialCosine(scale=0.0)
