"""Bad design input is refused with messages that name what is wrong."""

import numpy as np
import pytest

import mascot


@pytest.mark.parametrize(
    ("lam", "shown"),
    [
        ([1.0, 1.0], "-0.5-0.866025j"),
        ([2.0, -3.0], "got 1, 2"),
        ([0.0, 2.0], "got -2, 0"),
        ([2.0, 3.0, 1.0], "-0.142387+1.66615j"),
    ],
)
def test_lambda_roots_must_be_negative_real(lam, shown):
    with pytest.raises(mascot.DesignError) as err:
        mascot.ReferenceGenerator(lam)
    assert "negative real" in str(err.value) and shown in str(err.value)


@pytest.mark.parametrize("m", [1, 2, 3, 4, 6])
def test_repeated_negative_roots_are_accepted(m):
    lam = mascot.binomial_lambda(m, pole=2.0)
    mascot.ReferenceGenerator(lam)
    np.testing.assert_allclose(np.sort(mascot.lambda_roots(lam).real), -2.0, atol=2e-2)


def test_lambda_must_be_finite():
    with pytest.raises(mascot.DesignError, match="finite"):
        mascot.check_lambda([1.0, float("nan")])


def test_gamma_is_lambda1_over_in_degree_and_root_is_settable():
    topo = mascot.Topology.from_edges([(1, 2), (1, 3), (2, 3)])
    ref = mascot.ReferenceGenerator([2.0, 3.0], root_gamma=0.25)
    np.testing.assert_allclose(ref.gammas(topo.in_degree, np.zeros(3)), [0.25, 2.0, 1.0])
    default = mascot.ReferenceGenerator([2.0, 3.0])
    np.testing.assert_allclose(
        default.gammas(topo.in_degree, np.array([0.7, 0, 0])), [0.7, 2.0, 1.0]
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"c": [1.0, -1.0]}, "c_2 = -1.0 must be a positive"),
        ({"mu": 0.0}, "mu_1 = 0.0"),
        ({"rho": float("inf")}, "rho_1 = inf"),
        ({"known_gains": [0.0]}, r"known_gains\[0\]"),
    ],
)
def test_design_constants_are_checked(kwargs, match):
    with pytest.raises(mascot.DesignError, match=match):
        mascot.BacksteppingDesign(**kwargs)


def test_agent_gains_must_be_nonzero():
    with pytest.raises(mascot.ModelError, match=r"g_2\) is 0"):
        mascot.Agent(mascot.example2_agent(1).regressor, gains=[1.0, 0.0], theta=[1.0])


def test_known_gain_step_must_carry_no_regressor():
    topo = mascot.Topology.paper_s1()
    design = mascot.BacksteppingDesign(5.0, 0.5, 1.0, known_gains=[1.0])
    ref = mascot.ReferenceGenerator([1.0, 2.0])

    def agent(i, phi1="0", tau1="0"):
        return mascot.expression_agent(
            i,
            phi=[phi1, "x1*sin(x2)"],
            gains=[1, "(-1)**i*(0.5 + 0.1*i)"],
            theta=["1"],
            tau=[tau1, "0.1*cos(t)"],
        )

    with pytest.raises(mascot.DesignError, match="agent 1 has a nonzero regressor phi_1"):
        mascot.Network(topo, [agent(i, phi1="cos(x1)") for i in range(1, 6)], design, ref)
    agents = [agent(i, tau1="0.1*sin(t)" if i == 4 else "0") for i in range(1, 6)]
    with pytest.raises(mascot.DesignError, match="agent 4 has a nonzero disturbance tau_1"):
        mascot.Network(topo, agents, design, ref)
    with pytest.raises(mascot.DesignError, match="but agent 2 has g_1 = 0.9; a known gain"):
        mascot.Network(topo, [mascot.example2_agent(i) for i in range(1, 6)], design, ref)
    mascot.Network(topo, [agent(i) for i in range(1, 6)], design, ref)


def test_network_checks_orders_sizes_and_spanning_tree():
    design, ref = mascot.BacksteppingDesign(), mascot.ReferenceGenerator([1.0, 2.0])
    agents = [mascot.example2_agent(i) for i in range(1, 6)]
    with pytest.raises(mascot.ModelError, match="4 agents given"):
        mascot.Network(mascot.Topology.paper_s1(), agents[:4], design, ref)
    two_roots = mascot.Topology.from_edges([(1, 2), (2, 3), (3, 4)], n=5)
    with pytest.raises(mascot.TopologyError, match="1, 5"):
        mascot.Network(two_roots, agents, design, ref)
    with pytest.raises(mascot.DesignError, match="lambda has 3 entries"):
        mascot.Network(
            mascot.Topology.paper_s1(), agents, design, mascot.ReferenceGenerator([1, 3, 3])
        )
