"""Scenario files: the loader, custom expression models, templates, graphs, draws and the
resolved scenario written back. None of these tests simulates."""

import copy
import tomllib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import SCENARIOS, scenario_document

import mascot
from mascot._network import ClosedLoop
from mascot._scenario._check import check_document
from mascot._scenario._expression_models import ExpressionRegressor
from mascot._scenario._load import resolve_scenario, scenario_from_dict
from mascot._scenario._templates import EXAMPLES, example_names, example_text

PAPER = ("example1_s1", "example1_s2", "example2")


def small(**changes) -> dict:
    """A valid three-agent, second-order scenario document."""
    doc = {
        "t1": 1.0,
        "graph": {"n": 3, "edges": [[1, 2], [2, 3], [3, 1]]},
        "agents": {
            "phi": [["cos(x1)"], ["x1*sin(x2)"]],
            "gains": ["1.1 - 0.1*i", "(-1)**i*(0.5 + 0.1*i)"],
            "theta": ["1 - 0.1*i"],
            "tau": ["0.1*sin(t)", "0.1*i*cos(t)"],
        },
        "design": {"c": 5.0, "mu": 0.5, "rho": 1.0, "lambda": [1.0, 2.0]},
        "initial": {"x0": [[1.0, 0.0], [-1.0, 0.5], [0.5, -0.5]]},
    }
    for key, value in changes.items():
        doc[key] = value
    return doc


def error_of(doc, source="s.toml") -> str:
    with pytest.raises(mascot.ScenarioError) as info:
        scenario_from_dict(doc, source=source)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{source}: ")
    return message


# -- the shipped files ------------------------------------------------------------------------


def test_shipped_files_are_the_package_examples():
    shipped = sorted(p.stem for p in SCENARIOS.glob("*.toml"))
    assert shipped == sorted(EXAMPLES)
    for name in EXAMPLES:
        assert (SCENARIOS / f"{name}.toml").read_text(encoding="utf-8") == example_text(name)
    assert set(example_names()) == {"custom", *EXAMPLES}


@pytest.mark.parametrize("name", PAPER)
def test_paper_files_use_custom_expressions_only(name):
    doc = scenario_document(name)
    assert "kind" not in doc["agents"]
    assert isinstance(doc["agents"]["phi"], list)
    # mascot reproduce builds its cases from exactly these documents.
    assert mascot.paper_case_spec(name) == doc


@pytest.mark.parametrize("name", example_names())
def test_every_example_loads_and_its_assumptions_hold(name):
    report = check_document(tomllib.loads(example_text(name)), source=name)
    assert report.ok, report.text
    assert report.exit_code == 0
    scenario = scenario_from_dict(tomllib.loads(example_text(name)), source=name)
    assert scenario.network.n == report.resolved.n


def test_check_reports_the_paper_cases():
    s1 = check_document(scenario_document("example1_s1"), source="s1").text
    assert "case C1" in s1 and "roots -1 (x2)" in s1 and "gamma_i      1: 1, 2: 1, 3: 1" in s1
    assert "n = 5, order m = 2, dim(theta) = 2" in s1
    assert "ODE states   45 (9 per agent)" in s1
    s2 = check_document(scenario_document("example1_s2"), source="s2").text
    assert "agent 1 -> case C2" in s2 and "root 1 holds xi_1 = gamma" in s2
    ex2 = check_document(scenario_document("example2"), source="ex2").text
    assert "ODE states   55 (11 per agent)" in ex2 and "dim(theta) = 1" in ex2


def test_paper_agents_equal_the_library_functions():
    ex1 = mascot.paper_scenario("example1_s1", t1=1.0).network.agents
    ex2 = mascot.paper_scenario("example2", t1=1.0).network.agents
    for i in range(1, 6):
        for built, lib in (
            (ex1[i - 1], mascot.norrbin_vessel(i)),
            (ex2[i - 1], mascot.example2_agent(i)),
        ):
            assert built.regressor.phi == lib.regressor.phi
            np.testing.assert_array_equal(built.gains, lib.gains)
            np.testing.assert_array_equal(built.theta, lib.theta)
            np.testing.assert_array_equal(built.regressor.values, lib.regressor.values)
    # The values the paper states.
    v3 = mascot.norrbin_vessel(3)
    T, W, M = -1 + 0.06, 0.4 - 0.15, 21.5
    np.testing.assert_allclose(v3.gains, [1.0, M / T], rtol=1e-15)
    np.testing.assert_allclose(v3.theta, [-1 / T, -W / T], rtol=1e-15)
    np.testing.assert_allclose(v3.disturbance(0.7), [0.0, 0.6 * np.cos(0.7) / T], rtol=1e-14)
    a4 = mascot.example2_agent(4)
    np.testing.assert_allclose(a4.gains, [0.7, 0.9], rtol=1e-15)
    np.testing.assert_allclose(a4.disturbance(1.3), [0.2 * np.sin(1.3), 0.4 * np.cos(1.3)])
    x = jnp.asarray([0.4, -1.2])
    np.testing.assert_allclose(a4.regressor(2, x), [0.4 * np.sin(-1.2)], rtol=1e-15)
    w = mascot.norrbin_vessel(W=0.3, M=20.0, T=-1.0, rho=0.2)
    np.testing.assert_allclose(w.theta, [1.0, 0.3])


def test_builtin_kinds_are_the_same_expression_templates():
    custom = scenario_from_dict(scenario_document("example2", t1=1.0), source="a")
    doc = scenario_document("example2", t1=1.0)
    doc["agents"] = {"kind": "example2"}
    kind = scenario_from_dict(doc, source="b")
    assert eqx.tree_equal(custom.network, kind.network)
    # Keys beside kind override the template, parameters name by name.
    doc = scenario_document("example1_s1", t1=1.0)
    doc["agents"] = {"kind": "norrbin_vessel", "parameters": {"W": 0.3}}
    vessels = scenario_from_dict(doc, source="c").network.agents
    T = (-1) ** 2 + 0.04
    np.testing.assert_allclose(vessels[1].theta, [-1 / T, -0.3 / T], rtol=1e-15)


# -- custom models ----------------------------------------------------------------------------


def test_equal_texts_share_compiled_expressions_and_one_group():
    sc = scenario_from_dict(small(), source="s")
    a = sc.network.agents
    assert a[0].regressor.phi[1][0] is a[2].regressor.phi[1][0]
    assert a[0].disturbance.tau[1] is a[1].disturbance.tau[1]
    closed = ClosedLoop(sc.network, sc.network.gammas(sc.x0[:, 0]))
    assert len(closed.groups) == 1


def test_ten_thousand_agents_from_one_template_are_one_group():
    n = 10_000
    doc = small(
        seed=1,
        graph={"generator": "ring", "n": n},
        initial={"x0": {"uniform": [[-1.0, 1.0], [-0.5, 0.5]]}},
    )
    doc["agents"]["parameters"] = {"a": "1 + 0.5*sin(i)"}
    doc["agents"]["gains"] = ["a", "(-1)**i*(0.5 + 0.0001*i)"]
    sc = scenario_from_dict(doc, source="big")
    closed = ClosedLoop(sc.network, sc.network.gammas(sc.x0[:, 0]))
    assert len(closed.groups) == 1
    gains = np.asarray(closed.groups[0].agents.gains)
    i = np.arange(1, n + 1)
    np.testing.assert_allclose(gains[:, 0], 1 + 0.5 * np.sin(i), rtol=1e-14)
    np.testing.assert_allclose(gains[:, 1], (-1.0) ** i * (0.5 + 1e-4 * i), rtol=1e-14)


def test_parameters_use_i_constants_and_earlier_parameters():
    doc = small(constants={"k": 2.0, "k2": "k**2"})
    doc["agents"]["parameters"] = {"W": "0.4 - 0.05*i", "V": "k2*W"}
    doc["agents"]["theta"] = ["V + 1"]
    agents = scenario_from_dict(doc, source="s").network.agents
    for i, a in enumerate(agents, start=1):
        np.testing.assert_allclose(a.theta, [4 * (0.4 - 0.05 * i) + 1], rtol=1e-14)
    doc["agents"]["parameters"] = {"V": "2*W", "W": "0.4"}
    assert "agents.parameters.V: unknown name 'W'" in error_of(doc)


def test_overrides_replace_keys_for_some_agents():
    doc = small()
    doc["agents"]["parameters"] = {"a": "i", "b": "10*a"}
    doc["agents"]["theta"] = ["b"]
    doc["agents"]["override"] = [
        {"index": 2, "parameters": {"a": 7.0}},
        {"index": [1, 3], "tau": [0, "sin(t)"]},
        {"index": 3, "phi": [["sin(x1)"], ["x2"]]},
    ]
    sc = scenario_from_dict(doc, source="s")
    a = sc.network.agents
    assert [float(x.theta[0]) for x in a] == [10.0, 70.0, 30.0]
    assert (
        a[0].disturbance.tau[1].text == "sin(t)" and a[1].disturbance.tau[1].text == "0.1*i*cos(t)"
    )
    assert a[2].regressor.phi[0][0].text == "sin(x1)"
    closed = ClosedLoop(sc.network, sc.network.gammas(sc.x0[:, 0]))
    assert len(closed.groups) == 3
    doc["agents"]["override"] = [{"index": 2, "phi": [["x3"], ["x1"]]}]
    message = error_of(doc)
    assert "agents.override[0].phi[0][0]: unknown name 'x3'" in message


def test_array_of_agents():
    doc = small()
    model = doc.pop("agents")
    doc["agents"] = [dict(model), dict(model, theta=["5.0"]), {"kind": "example2"}]
    a = scenario_from_dict(doc, source="s").network.agents
    assert float(a[1].theta[0]) == 5.0 and float(a[2].theta[0]) == pytest.approx(0.7)
    doc["agents"][2] = dict(model, phi=[["x1"], ["x1"], ["x3"]], gains=[1, 1, 1], tau=[0, 0, 0])
    assert "agents[2].phi: agent 3 has order m = 3" in error_of(doc)


def test_expression_regressor_is_differentiable_and_vectorisable():
    reg = ExpressionRegressor(
        [["sin(x1)", "x1**2"], ["x1*x2", "exp(-x2)*W"]], parameters={"i": 1.0, "W": 3.0}
    )
    assert (reg.order, reg.dim) == (2, 2)
    x = jnp.asarray([0.3, -0.4])
    np.testing.assert_allclose(reg(2, x), [0.3 * -0.4, 3 * np.exp(0.4)], rtol=1e-15)
    jac = jax.jacfwd(lambda v: reg(2, v))(x)
    np.testing.assert_allclose(jac, [[-0.4, 0.3], [0.0, -3 * np.exp(0.4)]], rtol=1e-14)
    with pytest.raises(mascot.ModelError, match=r"phi\[0\]\[1\]: 'x2' uses x2, but phi_1"):
        ExpressionRegressor([["x1", "x2"], ["x1", "x2"]])
    agent = mascot.expression_agent(
        2, phi=["cos(x1)"], gains=["1 + i"], theta=[0.5], tau=["0.1*i*sin(t)"]
    )
    np.testing.assert_allclose(
        agent.dynamics(jnp.asarray([0.2]), 1.5, 0.3),
        [3 * 1.5 + 0.5 * np.cos(0.2) + 0.2 * np.sin(0.3)],
    )


def test_expression_epsilon():
    doc = small()
    doc["design"]["epsilon"] = "2*exp(-0.1*t)"
    sc = scenario_from_dict(doc, source="s")
    eps = sc.network.design.epsilon
    assert isinstance(eps, mascot.ExpressionEpsilon)
    assert float(eps(1.0)) == pytest.approx(2 * np.exp(-0.1))
    assert eps.integral() == pytest.approx(20.0, rel=1e-4)
    assert mascot.ExpressionEpsilon("1/(1 + 0.1*t)**2").integral() == pytest.approx(10.0, rel=1e-3)
    assert mascot.ExpressionEpsilon("1/(1 + t)").integral() == float("inf")
    doc["design"]["epsilon"] = {"kind": "expression", "expression": "0.5"}
    report = check_document(doc, source="s")
    assert report.exit_code == 1 and "epsilon (after eq. (5))" in report.text


def test_known_gain_steps_are_checked():
    doc = scenario_document("example1_s1", t1=1.0)
    doc["agents"]["phi"][0] = ["0", "x1"]
    assert "agents.phi[0][1]: 'x1' is not 0, but step 1 has a known gain" in error_of(doc)
    doc = scenario_document("example1_s1", t1=1.0)
    doc["agents"]["tau"][0] = "0.1*sin(t)"
    assert "agents.tau[0]: '0.1*sin(t)' is not 0" in error_of(doc)


def test_register_agent_kind():
    seen = []

    def builder(table, index):
        seen.append((dict(table), index))
        if table.get("bad"):
            raise mascot.ScenarioError("bad: is not allowed")
        return mascot.example2_agent(index)

    mascot.register_agent_kind("python_example2", builder)
    doc = small(agents={"kind": "python_example2", "override": [{"index": 2, "note": 1}]})
    agents = scenario_from_dict(doc, source="s").network.agents
    np.testing.assert_array_equal(agents[1].gains, mascot.example2_agent(2).gains)
    assert seen == [({}, 1), ({}, 3), ({"note": 1}, 2)]
    doc["agents"]["bad"] = True
    assert "s.toml: agents: bad: is not allowed" in error_of(doc)
    doc = small(agents=[{"kind": "python_example2", "bad": 1}] + [{"kind": "example2"}] * 2)
    assert "s.toml: agents[0]: bad: is not allowed" in error_of(doc)
    with pytest.raises(mascot.ScenarioError, match="kind must be a name"):
        mascot.register_agent_kind("example2", builder)


def test_register_agent_template():
    mascot.register_agent_template(
        "damped_test",
        {
            "phi": [["sin(x1)"], ["x2"]],
            "gains": [1, "g"],
            "theta": [-0.5],
            "parameters": {"g": "1 + 0.1*i"},
        },
    )
    sc = scenario_from_dict(small(agents={"kind": "damped_test"}), source="s")
    np.testing.assert_allclose(np.asarray(sc.network.agents[2].gains), [1.0, 1.3])
    doc = small(agents={"kind": "damped_test", "parameters": {"g": "0*i"}})
    assert "g_2 = 'g' is 0 for agent 1" in error_of(doc)


# -- graph ------------------------------------------------------------------------------------


def graph_of(graph, n_agents, seed=None):
    doc = small(graph=graph, initial={"x0": {"uniform": [-1.0, 1.0]}}, seed=seed or 0)
    return resolve_scenario(doc, source="g")


def test_graph_generators():
    r = graph_of({"generator": "path", "n": 4}, 4)
    assert r.topology.edges() == [(1, 2, 1.0), (2, 3, 1.0), (3, 4, 1.0)] and r.ok
    assert graph_of({"generator": "ring", "n": 3, "weight": 2.0}, 3).topology.edges()[0] == (
        3,
        1,
        2.0,
    )
    star = graph_of({"generator": "star", "n": 5, "centre": 3}, 5).topology
    assert star.roots == (3,) and star.num_edges == 4
    assert graph_of({"generator": "complete", "n": 4}, 4).topology.num_edges == 12
    rnd = {"generator": "random", "n": 50, "mean_in_degree": 3.0, "rooted": True, "seed": 5}
    a, b = graph_of(rnd, 50), graph_of(dict(rnd), 50)
    assert a.topology.edges() == b.topology.edges() and a.topology.num_edges == 150
    assert a.topology.case == "C2" and a.topology.has_spanning_tree
    assert a.spec["graph"] == {"n": 50, "edges": [list(e) for e in a.topology.edges()]}
    other = graph_of(dict(rnd, seed=6), 50).topology.edges()
    assert other != a.topology.edges()
    # The top-level seed seeds the generator when graph.seed is absent.
    del rnd["seed"]
    assert graph_of(rnd, 50, seed=5).topology.edges() == a.topology.edges()


def test_graph_adjacency():
    A = [[0, 0, 1.5], [1, 0, 0], [0, 2, 0]]
    r = resolve_scenario(small(graph={"adjacency": A}), source="a")
    np.testing.assert_array_equal(r.topology.adjacency, A)
    msg = error_of(small(graph={"adjacency": [[0, 1], [1, 0, 0], [0, 1, 0]]}))
    assert "graph.adjacency[0]: must be a row of n = 3 numbers" in msg
    msg = error_of(small(graph={"adjacency": [[0, -1, 0], [1, 0, 0], [0, 1, 0]]}))
    assert "graph.adjacency[0][1]: is -1" in msg
    assert "give exactly one of edges, adjacency or generator" in error_of(
        small(graph={"adjacency": A, "edges": [[1, 2]]})
    )
    msg = error_of(small(graph={"generator": "ring", "n": 3, "centre": 2}))
    assert "graph.centre: unknown key; allowed here: generator, n, weight" in msg


# -- draws, constants and the resolved scenario -----------------------------------------------


def test_random_initial_values_are_drawn_from_the_seed_and_written_back():
    doc = small(seed=11, initial={"x0": {"uniform": [[-1.0, 1.0], [0.0, 0.0]]}})
    doc["graph"] = {"generator": "random", "n": 6, "rooted": True}
    doc["design"]["root_gamma"] = {"uniform": ["-pi/2", "pi/2"]}
    doc["initial"]["xi0"] = {"uniform": [-0.5, 0.5]}
    sc = scenario_from_dict(copy.deepcopy(doc), source="d")
    assert np.all(np.abs(sc.x0[:, 0]) <= 1) and np.all(sc.x0[:, 1] == 0)
    assert set(sc.draws) == {"x0", "xi1_0", "root_gamma"}
    assert abs(sc.draws["root_gamma"]) <= np.pi / 2
    again = scenario_from_dict(copy.deepcopy(doc), source="d")
    np.testing.assert_array_equal(sc.x0, again.x0)
    # The written-back scenario holds every draw's value and rebuilds the same scenario.
    text = sc.to_toml()
    back = mascot.scenario_from_text(text, source="back")
    assert back.draws == {}
    np.testing.assert_array_equal(back.x0, sc.x0)
    np.testing.assert_array_equal(back.xi0, sc.xi0)
    assert back.network.reference.root_gamma == sc.network.reference.root_gamma
    assert back.network.topology.edges() == sc.network.topology.edges()
    assert eqx.tree_equal(back.network, sc.network)
    np.testing.assert_array_equal(back.ts, sc.ts)


def test_written_back_scenarios_reproduce_the_shipped_ones():
    for name in example_names():
        sc = scenario_from_dict(tomllib.loads(example_text(name)), source=name)
        back = mascot.scenario_from_text(sc.to_toml(), source=name)
        assert eqx.tree_equal(back.network, sc.network), name
        np.testing.assert_array_equal(back.x0, sc.x0)
        np.testing.assert_array_equal(back.xi0, sc.xi0)


def test_constant_expressions_in_numbers():
    doc = small(constants={"a0": 0.25})
    doc["initial"]["x0"] = [["pi/2", 0], ["-pi/4", "a0"], [0, "2*a0"]]
    doc["design"]["c"] = ["4*a0*5", 5.0]
    sc = scenario_from_dict(doc, source="s")
    np.testing.assert_array_equal(sc.x0, [[np.pi / 2, 0], [-np.pi / 4, 0.25], [0, 0.5]])
    assert sc.network.design.c == (5.0, 5.0)


def test_output_grids():
    def grid(output, t1=1.0):
        return scenario_from_dict(small(t1=t1, output=output), source="o").ts

    np.testing.assert_allclose(grid({"dt": 0.25}), [0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(grid({"dt": 0.3}), [0, 0.3, 0.6, 0.9, 1.0])
    assert grid({"points": 11}).size == 11
    np.testing.assert_array_equal(grid({"times": [0.0, 0.5, 1.0]}), [0.0, 0.5, 1.0])
    assert grid({}).size == 101
    assert "output: give one of dt, points or times" in error_of(
        small(output={"dt": 0.1, "points": 3})
    )
    assert "output.times: ts must be strictly increasing" in error_of(
        small(output={"times": [0.0, 0.5, 0.4]})
    )


def test_errors_name_the_file_the_key_and_the_value():
    doc = small()
    doc["agents"]["phi"][1] = ["x1*sin(x2) + bogus"]
    message = error_of(doc, source="net.toml")
    assert message.startswith("net.toml: agents.phi[1][0]: unknown name 'bogus'")
    doc = small()
    doc["design"]["lambda"] = [1.0, "nope"]
    message = error_of(doc)
    assert "design.lambda[1]: unknown name 'nope'" in message
    doc = small()
    doc["agents"]["theta"] = ["1/(i - 2)"]
    assert "agents.theta[0]: '1/(i - 2)' evaluates to inf for agent 2" in error_of(doc)


def test_check_reports_failed_assumptions_without_raising():
    doc = small(graph={"n": 4, "edges": [[1, 2], [3, 4]]})
    doc["initial"]["x0"] = [[0.0, 0.0]] * 4
    doc["agents"]["gains"] = ["i - 2", 1.0]
    doc["design"]["lambda"] = [5.0, 2.0]
    report = check_document(doc, source="bad.toml")
    labels = [f.label for f in report.failures]
    assert labels.count("Assumption 1") == 1
    assert "Theorem 1 (spanning tree)" in labels
    assert "eq. (2) (roots of the lambda polynomial)" in labels
    text = report.text
    assert "roots (hear nobody): agents 1, 3 -> neither C1 nor C2" in text
    assert "directed spanning tree: no" in text
    assert "root 1 does not reach agents 3, 4" in text
    assert "s^2 + 2 s + 5: roots -1-2j, -1+2j" in text
    assert report.exit_code == 1
    with pytest.raises(mascot.ScenarioError, match="run mascot check for all"):
        scenario_from_dict(doc, source="bad.toml")


# -- hostile values and limits ----------------------------------------------------------------


def test_escape_writes_control_characters_as_escapes():
    from mascot._keypath import escape

    assert escape("plain text, é and ｘ") == "plain text, é and ｘ"
    assert escape("a\nb\r\tc") == "a\\nb\\r\\tc"
    assert escape("\x1b[31mred\x00") == "\\x1b[31mred\\x00"
    assert escape("x\u2028y\u202ez\ud800") == "x\\u2028y\\u202ez\\ud800"
    assert escape(escape("a\nb")) == "a\\nb"


def test_numbers_are_range_checked_before_any_conversion():
    huge = 10**400
    for doc, key in [
        (small(t1=huge), "t1"),
        (small(seed=2**63), "seed"),
        (small(design={**small()["design"], "mu": -huge}), "design.mu[0]"),
        (small(graph={"n": 3, "edges": [[1, 2], [2, 3], [huge, 1]]}), "graph.edges[2][0]"),
    ]:
        message = error_of(doc)
        assert message.startswith(f"s.toml: {key}: must be at most "), message
        assert "in magnitude, got " in message


def test_a_kind_must_be_a_string():
    design = small()["design"]
    for doc, key in [
        (small(graph={"n": 3, "generator": {"ring": 1}}), "graph.generator"),
        (small(design={**design, "nussbaum": {"kind": [1]}}), "design.nussbaum.kind"),
        (small(design={**design, "epsilon": {"kind": {}}}), "design.epsilon.kind"),
        (small(agents={"kind": [1, 2]}), "agents.kind"),
    ]:
        assert error_of(doc).startswith(f"s.toml: {key}: must be a"), error_of(doc)


def _order(m: int, **limits) -> dict:
    doc = small(
        agents={
            "phi": [[f"sin(x{k})"] for k in range(1, m + 1)],
            "gains": [1.0] * m,
            "theta": [0.5],
        },
        design={"c": 5.0, "mu": 0.5, "rho": 1.0, "lambda": [1.0] * m},
        initial={"x0": [[0.5] + [0.0] * (m - 1)] * 3},
    )
    if limits:
        doc["limits"] = limits
    return doc


def test_the_order_and_the_work_are_bounded_by_limits_the_file_may_raise():
    from mascot._scenario._limits_table import MAX_ORDER

    m = MAX_ORDER + 1
    message = error_of(_order(m))
    assert f"agents: order m = {m} exceeds the limit of {MAX_ORDER}" in message
    assert f"[limits] max_order = {m}" in message
    assert resolve_scenario(_order(m, max_order=m), source="s.toml").m == m
    message = error_of(small(limits={"max_work": 1000}))
    assert "limits.max_work: the run would take about" in message
    assert "(33 ODE states x 1000 steps expected" in message
    assert "raise [limits] max_work" in message
    doc = small(limits={"max_work": 10**6}, solver={"max_steps": 1000})
    assert resolve_scenario(doc, source="s.toml").solver.max_steps == 1000
    message = error_of(small(output={"points": 11}, limits={"max_output_times": 10}))
    assert "output.points: gives 11 output times" in message and "at most 10 times" in message


@pytest.mark.parametrize("name", example_names())
def test_the_shipped_scenarios_are_far_inside_the_limits(name):
    from mascot._scenario._limits_table import MAX_ORDER, MAX_WORK, expected_steps
    from mascot._scenario._output_table import ode_states

    resolved = resolve_scenario(tomllib.loads(example_text(name)), source=name)
    assert resolved.m < MAX_ORDER
    states = ode_states(resolved.m, resolved.dims, resolved.design)
    assert states * expected_steps(resolved.t1, resolved.solver.max_steps) <= MAX_WORK / 100


def test_an_ensemble_counts_its_members_in_the_work(tmp_path):
    from mascot._scenario._members import scenario_members

    doc = small(limits={"max_work": 200_000})
    doc["seed"] = 1
    doc["initial"] = {"x0": {"uniform": [-1.0, 1.0]}}
    path = tmp_path / "e.toml"
    path.write_text(mascot._scenario._toml.spec_to_toml(doc))
    _, x0s, _ = scenario_members(path, members=6, seed=0)  # 33 states x 1000 steps x 6
    assert x0s.shape == (6, 3, 2)
    with pytest.raises(mascot.ScenarioError) as err:
        scenario_members(path, members=7, seed=0)
    message = str(err.value)
    assert "limits.max_work" in message and "x 7 members" in message
