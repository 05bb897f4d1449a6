"""Tests of the communication graph against NetworkX and dense linear algebra."""

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import networkx as nx  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from mascot._errors import MascotError, TopologyError  # noqa: E402
from mascot._graph import Topology  # noqa: E402


def _random_nx(rng: np.random.Generator) -> nx.DiGraph:
    """A random weighted digraph on 1..n, with or without a spanning tree."""
    n = int(rng.integers(1, 10))
    p = rng.uniform(0.05, 0.6)
    G = nx.DiGraph()
    G.add_nodes_from(range(1, n + 1))
    for u in range(1, n + 1):
        for v in range(1, n + 1):
            if u != v and rng.random() < p:
                G.add_edge(u, v, weight=float(rng.uniform(0.1, 3.0)))
    return G


def _nx_spanning_roots(G: nx.DiGraph) -> tuple[int, ...]:
    n = G.number_of_nodes()
    return tuple(sorted(v for v in G if len(nx.descendants(G, v)) == n - 1))


RANDOM_GRAPHS = [_random_nx(np.random.default_rng(seed)) for seed in range(300)]


def test_random_graphs_cover_both_outcomes():
    has = [bool(_nx_spanning_roots(G)) for G in RANDOM_GRAPHS]
    assert 50 < sum(has) < 250


@pytest.mark.parametrize("index", range(0, 300, 3))
def test_matrices_and_reachability_agree_with_networkx(index):
    G = RANDOM_GRAPHS[index]
    n = G.number_of_nodes()
    nodes = list(range(1, n + 1))
    t = Topology.from_networkx(G)
    A_nx = nx.to_numpy_array(G, nodelist=nodes, weight="weight")  # A_nx[u, v]: u -> v
    np.testing.assert_array_equal(t.adjacency, A_nx.T)
    d_nx = np.array([G.in_degree(v, weight="weight") for v in nodes])
    np.testing.assert_allclose(t.in_degree, d_nx, rtol=1e-14)
    L = t.laplacian
    np.testing.assert_allclose(L @ np.ones(n), 0.0, atol=1e-12)
    np.testing.assert_array_equal(L - np.diag(np.diag(L)), -A_nx.T)
    roots = tuple(v for v in nodes if G.in_degree(v) == 0)
    assert t.roots == t.V2 == roots
    v1 = tuple(v for v in nodes if v not in roots)
    assert v1 == t.V1
    for v in nodes:
        assert t.reachable_from(v) == tuple(sorted(nx.descendants(G, v) | {v}))
    spanning = _nx_spanning_roots(G)
    assert t.has_spanning_tree == bool(spanning)
    assert t.spanning_tree_roots == spanning
    # A digraph has a spanning tree iff its condensation has exactly one source component.
    C = nx.condensation(G)
    sources = [c for c in C if C.in_degree(c) == 0]
    assert t.has_spanning_tree == (len(sources) == 1)
    if spanning:
        t.check_spanning_tree()
        assert t.case == ("C2" if roots else "C1")
    else:
        with pytest.raises(TopologyError, match="spanning tree") as info:
            t.check_spanning_tree()
        if len(roots) <= 1:
            groups = sorted(sorted(C.nodes[c]["members"]) for c in sources)
            listed = ", ".join("{" + ", ".join(map(str, g)) + "}" for g in groups)
            assert f"hear nobody outside their own group: {listed}." in str(info.value)
    if len(roots) > 1:
        with pytest.raises(TopologyError, match="no neighbour"):
            _ = t.case


@pytest.mark.parametrize("index", range(1, 300, 7))
def test_constructors_agree(index):
    G = RANDOM_GRAPHS[index]
    n = G.number_of_nodes()
    t = Topology.from_networkx(G)
    edges = [(u, v, d["weight"]) for u, v, d in G.edges(data=True)]
    assert Topology.from_edges(edges, n=n) == t
    pairs = [(u, v) for u, v, _ in edges]
    assert Topology.from_edges(pairs, n=n, weights=[w for *_, w in edges]) == t
    assert Topology.from_edges(np.array(edges).reshape(-1, 3), n=n) == t
    assert Topology.from_adjacency(t.adjacency) == t
    assert Topology.from_dict(t.to_dict()) == t
    assert Topology.from_networkx(t.to_networkx()) == t
    assert hash(Topology.from_dict(t.to_dict())) == hash(t)
    assert sorted(t.edges()) == sorted(edges)
    # Edges are kept sorted by (receiver, sender).
    keys = t.receivers * n + t.senders
    assert np.all(np.diff(keys) > 0)


def test_neighbour_sum_equals_dense_product():
    rng = np.random.default_rng(0)
    # Each call compiles afresh (new edge count), so a dozen graphs keep this quick.
    for k, G in enumerate(RANDOM_GRAPHS[:12]):
        t = Topology.from_networkx(G)
        y = rng.normal(size=[(t.n,), (t.n, 3), (t.n, 2, 2)][k % 3])
        expected = np.tensordot(t.adjacency, y, axes=(1, 0))
        np.testing.assert_allclose(t.neighbour_sum(y), expected, rtol=1e-13, atol=1e-13)
    t = Topology.paper_s1()
    y = jnp.arange(5.0)
    np.testing.assert_allclose(jax.jit(t.neighbour_sum)(y), t.adjacency @ np.arange(5.0))
    # Traced topology: the edges become tracers and the sum still works.
    traced = eqx.filter_jit(lambda topo, x: topo.neighbour_sum(x))(t, y)
    np.testing.assert_allclose(traced, t.adjacency @ np.arange(5.0))
    # d/dy_j sum_i s_i = sum_i a_ij, the column sums of A.
    grad = jax.grad(lambda x: jnp.sum(t.neighbour_sum(x)))(y)
    np.testing.assert_allclose(grad, t.adjacency.sum(axis=0))


def test_neighbour_sum_dtypes_and_shape_errors():
    t = Topology.paper_s2()
    assert t.neighbour_sum(jnp.ones(5, jnp.float32)).dtype == jnp.float32
    assert t.neighbour_sum(np.ones(5, np.int32)).dtype == jnp.float64
    np.testing.assert_array_equal(t.neighbour_sum(np.ones(5)), [0, 1, 1, 1, 2])
    np.testing.assert_array_equal(Topology.path(1).neighbour_sum(np.ones((1, 2))), [[0, 0]])
    for bad in [np.ones(4), np.ones((6, 2)), 1.0]:
        with pytest.raises(MascotError, match="leading axis"):
            t.neighbour_sum(bad)


def test_paper_topologies():
    s1, s2 = Topology.paper_s1(), Topology.paper_s2()
    assert sorted((j, i) for j, i, _ in s1.edges()) == sorted(
        [(1, 2), (2, 1), (2, 3), (3, 4), (4, 5), (1, 5)]
    )
    assert sorted((j, i) for j, i, _ in s2.edges()) == sorted(
        [(1, 2), (2, 3), (3, 4), (4, 5), (1, 5)]
    )
    assert s1.case == "C1" and s1.roots == () and s1.V1 == (1, 2, 3, 4, 5)
    assert s2.case == "C2" and s2.roots == s2.V2 == (1,) and s2.V1 == (2, 3, 4, 5)
    assert s1.spanning_tree_roots == (1, 2)
    assert s2.spanning_tree_roots == (1,)
    np.testing.assert_array_equal(s1.in_degree, [1, 1, 1, 1, 2])
    s1.check_spanning_tree()
    s2.check_spanning_tree()
    assert repr(s2) == "Topology(n=5, edges=[1->2, 2->3, 3->4, 1->5, 4->5])"
    assert "(0.5)" in repr(Topology.from_edges([(1, 2, 0.5)]))
    assert repr(Topology.complete(5)) == "Topology(n=5, 20 edges, 0 root(s))"


def test_immutable():
    t = Topology.paper_s1()
    with pytest.raises(AttributeError):
        t.n = 3  # type: ignore[misc]
    with pytest.raises(ValueError):
        t.weights[0] = 2.0


@pytest.mark.parametrize(
    "edges, kwargs, match",
    [
        ([(1, 2), (3, 3)], {}, "agent 3 would hear itself"),
        ([(1, 2, -1.0)], {}, r"edge 1 -> 2 has weight -1\.0"),
        ([(1, 2, 0.0)], {}, r"edge 1 -> 2 has weight 0\.0"),
        ([(2, 1, float("nan"))], {}, "edge 2 -> 1 has weight nan"),
        ([(2, 1, float("inf"))], {}, "edge 2 -> 1 has weight inf"),
        ([(1, 6)], {"n": 5}, r"names agent 6, but the agents are numbered 1\.\.5"),
        ([(0, 2)], {}, "names agent 0"),
        ([(1, 2), (2, 3), (1, 2)], {}, "duplicate edge: 1 -> 2 appears"),
        ([(1, 2), (1, 2), (2, 3), (2, 3)], {}, "1 -> 2, 2 -> 3 appear"),
        ([], {"n": 0}, "n must be an integer >= 1"),
        ([], {}, "n .* must be given"),
        ([(1.5, 2)], {}, "names agent 1.5, which is not an integer"),
        ([("a", 2)], {}, "names agent 'a'"),
        ([(True, 2)], {}, "names agent True"),
        ([(1,)], {}, r"edges\[0\] = \(1,\) is not a \(j, i\) pair"),
        ([(1, 2)], {"weights": [1.0, 2.0]}, "weights has 2 entries but edges has 1"),
        ([(1, 2, 1.0)], {"weights": [1.0]}, "either in"),
        ([(1, 2, "x")], {}, "weights must be real numbers"),
    ],
)
def test_from_edges_errors(edges, kwargs, match):
    with pytest.raises(TopologyError, match=match):
        Topology.from_edges(edges, **kwargs)


def test_low_level_constructor_errors():
    with pytest.raises(TopologyError, match="n must be"):
        Topology(0, [], [], [])
    with pytest.raises(TopologyError, match=r"receivers\[0\] = 5 is not a 0-based"):
        Topology(5, [0], [5], [1.0])
    with pytest.raises(TopologyError, match="integer agent indices"):
        Topology(3, [0.0], [1.0], [1.0])
    with pytest.raises(TopologyError, match="one entry per edge"):
        Topology(3, [0, 1], [1], [1.0])


@pytest.mark.parametrize(
    "A, match",
    [
        (np.ones((2, 3)), "square"),
        (np.zeros((0, 0)), "square"),
        (np.array([[0.0, np.nan], [1.0, 0.0]]), r"A\[0, 1\] = nan is not finite"),
        (np.array([[0.0, -1.0], [1.0, 0.0]]), r"A\[0, 1\] = -1\.0 is negative"),
        (np.array([[0.0, 1.0], [1.0, 2.0]]), "agent 2 hear itself"),
    ],
)
def test_from_adjacency_errors(A, match):
    with pytest.raises(TopologyError, match=match):
        Topology.from_adjacency(A)


def test_from_networkx_labels_and_errors():
    G = nx.DiGraph([("b", "a"), ("b", "c")])
    t = Topology.from_networkx(G)  # sorted: a=1, b=2, c=3
    assert t.edges() == [(2, 1, 1.0), (2, 3, 1.0)]
    assert Topology.from_networkx(nx.DiGraph([(0, 1), (1, 2)])) == Topology.path(3)
    assert Topology.from_networkx(nx.DiGraph([(1, 2)]), weight="w") == Topology.path(2)
    G = nx.DiGraph()
    G.add_nodes_from([1, 2])
    assert Topology.from_networkx(G).num_edges == 0
    with pytest.raises(TopologyError, match="to_directed"):
        Topology.from_networkx(nx.Graph([(1, 2)]))
    with pytest.raises(TopologyError, match="multigraph"):
        Topology.from_networkx(nx.MultiDiGraph([(1, 2)]))
    with pytest.raises(TopologyError, match="cannot be sorted"):
        Topology.from_networkx(nx.DiGraph([(1, "a")]))
    with pytest.raises(TopologyError, match="no nodes"):
        Topology.from_networkx(nx.DiGraph())
    with pytest.raises(TopologyError, match="edge 1 -> 2 has weight -2"):
        Topology.from_networkx(nx.DiGraph([(1, 2, {"weight": -2.0})]))


def test_from_dict_errors():
    with pytest.raises(TopologyError, match="give exactly one of edges, adjacency or generator"):
        Topology.from_dict({"n": 2, "edge": [[1, 2]]})
    with pytest.raises(TopologyError, match="give exactly one of edges, adjacency or generator"):
        Topology.from_dict({"n": 2})
    with pytest.raises(TopologyError, match="^weight: unknown key; allowed here: n, edges") as e:
        Topology.from_dict({"n": 2, "edges": [[1, 2]], "weight": 2.0})
    assert e.value.key_path == "weight"
    with pytest.raises(TopologyError, match=r"^edges\[1\]: \[2, 2\] is a self-loop"):
        Topology.from_dict({"edges": [[1, 2], [2, 2]]})
    with pytest.raises(TopologyError, match=r"^adjacency\[0\]\[1\]: is -1"):
        Topology.from_dict({"adjacency": [[0, -1], [1, 0]]})
    with pytest.raises(TopologyError, match="^seed: missing"):
        Topology.from_dict({"generator": "random", "n": 5})
    assert Topology.from_dict({"generator": "ring", "n": 4}) == Topology.ring(4)
    assert Topology.from_dict({"generator": "star", "n": 4, "centre": 2}) == Topology.star(4, 2)
    rnd = {"generator": "random", "n": 30, "mean_in_degree": 2.0}
    assert Topology.from_dict(rnd, seed=3) == Topology.random(30, 2.0, seed=3)
    t = Topology.random(12, 3.0, seed=1, weight_range=(0.5, 2.0))
    assert Topology.from_dict(t.to_dict()) == t
    assert Topology.from_dict({"adjacency": t.adjacency.tolist()}) == t
    assert Topology.from_dict({"edges": [[1, 2], [2, 3, 1.0]]}) == Topology.path(3)


def test_spanning_tree_messages():
    # Two agents without a neighbour.
    t = Topology.from_edges([(1, 3), (2, 3), (3, 5), (4, 5)])
    msg = "agents 1, 2, 4 have no neighbour \\(in-degree 0\\); a directed spanning tree allows"
    with pytest.raises(TopologyError, match=msg):
        t.check_spanning_tree()
    with pytest.raises(TopologyError, match=msg):
        _ = t.case
    assert not t.has_spanning_tree and t.spanning_tree_roots == ()
    # One root that does not reach everybody.
    t = Topology.from_edges([(1, 2), (3, 4), (4, 3)])
    assert t.case == "C2" and not t.has_spanning_tree
    with pytest.raises(TopologyError) as info:
        t.check_spanning_tree()
    assert "{1}, {3, 4}" in str(info.value)
    assert "From agent 1 (the only agent with no neighbour" in str(info.value)
    assert "agents 3, 4 are unreachable" in str(info.value)
    # No root: two closed groups; agent 3's group reaches more, so it is the best candidate.
    t = Topology.from_edges([(1, 2), (2, 1), (3, 4), (4, 3), (4, 5)])
    assert t.case == "C1" and not t.has_spanning_tree
    with pytest.raises(TopologyError) as info:
        t.check_spanning_tree()
    assert "2 groups of agents hear nobody outside their own group: {1, 2}, {3, 4}" in str(
        info.value
    )
    assert "From agent 3 (best candidate root) agents 1, 2 are unreachable" in str(info.value)
    # Long lists are truncated.
    t = Topology.from_edges([], n=30)
    with pytest.raises(TopologyError, match=r"agents 1, 2, .*, 10, \.\.\. \(30 agents in all\)"):
        t.check_spanning_tree()


def test_reachable_from_errors():
    t = Topology.paper_s2()
    assert t.reachable_from(3) == (3, 4, 5)
    for bad in [0, 6, 1.0]:
        with pytest.raises(TopologyError, match=r"agent must be an integer in 1\.\.5"):
            t.reachable_from(bad)


def test_deterministic_generators():
    assert Topology.path(4).edges() == [(1, 2, 1.0), (2, 3, 1.0), (3, 4, 1.0)]
    assert Topology.path(4).case == "C2" and Topology.path(4).spanning_tree_roots == (1,)
    assert Topology.ring(4).case == "C1" and Topology.ring(4).spanning_tree_roots == (1, 2, 3, 4)
    assert Topology.ring(2) == Topology.from_edges([(1, 2), (2, 1)])
    s = Topology.star(5, centre=3)
    assert s.roots == (3,) and s.spanning_tree_roots == (3,)
    assert sorted(s.edges()) == [(3, i, 1.0) for i in (1, 2, 4, 5)]
    assert Topology.star(1).num_edges == 0 and Topology.star(1).case == "C2"
    c = Topology.complete(4)
    np.testing.assert_array_equal(c.adjacency, 1.0 - np.eye(4))
    assert c.spanning_tree_roots == (1, 2, 3, 4)
    with pytest.raises(TopologyError, match="n must be an integer >= 2"):
        Topology.ring(1)
    with pytest.raises(TopologyError, match=r"centre must be an agent in 1\.\.5"):
        Topology.star(5, centre=6)
    with pytest.raises(TopologyError, match="n must be an integer >= 1"):
        Topology.path(0)


@pytest.mark.parametrize("rooted", [False, True])
def test_random_spanning_digraph(rooted):
    for seed in range(40):
        rng = np.random.default_rng(1000 + seed)
        n = int(rng.integers(2, 60))
        low = (n - 1) / n if rooted else 1.0
        high = (n - 1) ** 2 / n if rooted else n - 1.0
        mean = float(rng.uniform(low, high)) if seed % 2 else float(rng.uniform(low, min(high, 3)))
        t = Topology.random(n, mean, rooted=rooted, seed=seed, weight_range=(0.5, 2.0))
        assert t.num_edges == round(mean * n)
        assert t.case == ("C2" if rooted else "C1")
        G = t.to_networkx()
        assert t.spanning_tree_roots == _nx_spanning_roots(G) != ()
        assert np.all((t.weights >= 0.5) & (t.weights <= 2.0))
        if rooted:
            assert len(nx.descendants(G, t.roots[0])) == n - 1
    # The extremes: a bare tree and the complete graph.
    assert Topology.random(2, 0.5, rooted=True) == Topology.path(2)
    assert Topology.random(1, 0, rooted=True) == Topology.path(1)
    assert Topology.random(6, 5, seed=3) == Topology.complete(6)
    assert Topology.random(6, 25 / 6, rooted=True).num_edges == 25


def test_random_spanning_digraph_seed_and_scale():
    a = Topology.random(500, 4.0, seed=7)
    assert a == Topology.random(500, 4.0, seed=7)
    assert a != Topology.random(500, 4.0, seed=8)
    assert np.all(a.weights == 1.0)
    big = Topology.random(20_000, 5.0, rooted=True, seed=1)
    assert big.num_edges == 100_000 and big.case == "C2"
    assert big.has_spanning_tree and big.spanning_tree_roots == big.roots
    np.testing.assert_allclose(big.in_degree.mean(), 5.0)
    y = np.random.default_rng(0).normal(size=big.n)
    s = np.zeros(big.n)
    np.add.at(s, big.receivers, big.weights * y[big.senders])
    np.testing.assert_allclose(big.neighbour_sum(y), s, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        ((1, 0), {}, "pass rooted=True"),
        ((5, 0.5), {}, r"mean_in_degree must lie in \[1, 4\] for n=5, rooted=False"),
        ((5, 4.5), {}, r"\[1, 4\]"),
        ((5, 4.5), {"rooted": True}, r"\[0\.8, 3\.2\] for n=5, rooted=True"),
        ((5, float("nan")), {}, "finite number"),
        ((5, "2"), {}, "finite number"),
        ((0, 1), {}, "n must be an integer >= 1"),
        ((5, 2), {"weight_range": (0.0, 1.0)}, "0 < low <= high"),
        ((5, 2), {"weight_range": (2.0, 1.0)}, "0 < low <= high"),
        ((5, 2), {"weight_range": 1.0}, "pair"),
    ],
)
def test_random_spanning_digraph_errors(args, kwargs, match):
    with pytest.raises(TopologyError, match=match):
        Topology.random(*args, **kwargs)
