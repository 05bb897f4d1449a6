"""A network: the communication graph, one agent per node, the controller design and the
reference generator. `Network` validates the combination once; `ClosedLoop` is
its vectorised closed-loop vector field."""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._agent import Agent, check_same_order, stack, structure_key
from ._design._backstepping import AgentConstants, ControlSignals, control
from ._design._constants import BacksteppingDesign
from ._design._known import check_known_steps
from ._design._layout import StateLayout
from ._errors import DesignError, ModelError, TopologyError
from ._graph import Topology
from ._groups import Group, group_field, group_linearise
from ._reference import ReferenceGenerator
from ._solver._field import AbstractField

# Up to this many agents the neighbour sums are one dense product with the adjacency matrix.
DENSE_MAX_AGENTS = 100


class Network(eqx.Module):
    """`n` agents on `topology` (agent `i` is node `i`), all controlled by `design`
    with reference generator `reference` (eq. (2)).

    Construction checks: one order `m` for all agents; the spanning-tree condition of
    Theorem 1; `lambda` of order `m`; known-gain steps carry no regressor."""

    topology: Topology
    agents: tuple[Agent, ...]
    design: BacksteppingDesign
    reference: ReferenceGenerator

    def __init__(
        self,
        topology: Topology,
        agents: Sequence[Agent],
        design: BacksteppingDesign,
        reference: ReferenceGenerator,
    ):
        if not isinstance(topology, Topology):
            raise TopologyError(f"topology must be a Topology, got {type(topology).__name__}")
        agents = tuple(agents)
        m = check_same_order(agents)
        if len(agents) != topology.n:
            raise ModelError(
                f"{len(agents)} agents given but the topology has n = {topology.n} agents"
            )
        topology.check_spanning_tree()
        if not isinstance(design, BacksteppingDesign):
            raise DesignError(f"design must be a BacksteppingDesign, got {type(design).__name__}")
        if not isinstance(reference, ReferenceGenerator):
            raise DesignError(
                f"reference must be a ReferenceGenerator, got {type(reference).__name__}"
            )
        design.per_step(m)
        if reference.order != m:
            raise DesignError(
                f"lambda has {reference.order} entries per agent; the agents have order m = {m}"
            )
        reference.lambdas(topology.n)
        check_known_steps(design.known_gains, agents)
        self.topology, self.agents, self.design, self.reference = (
            topology,
            agents,
            design,
            reference,
        )

    @property
    def n(self) -> int:
        return self.topology.n

    @property
    def m(self) -> int:
        return self.agents[0].order

    def layout(self, i: int) -> StateLayout:
        """State layout of agent `i` (1-based)."""
        agent = self.agents[i - 1]
        return self.design.layout(agent.order, agent.dim)

    def gammas(self, y0: Float[np.ndarray, " n"]) -> np.ndarray:
        """`gamma_i` of eq. (2); `y0` (initial outputs) fixes a root's default constant."""
        return self.reference.gammas(self.topology.in_degree, y0)


class ClosedLoop(AbstractField):
    """The closed-loop vector field of a network (eqs. (1)-(11) for every agent). The state is a
    tuple with one array of shape `(n_g, W_g)` per group of agents that share a structure (see
    `StateLayout`).

    **Arguments:**

    - `network`: the [`mascot.Network`][].
    - `gammas`: `gamma_i` of eq. (2), one per agent.
    """

    design: BacksteppingDesign
    groups: tuple[Group, ...]
    n: int = eqx.field(static=True)
    # agent order -> position in the concatenated groups (None: the groups are already in order)
    order: tuple[int, ...] | None = eqx.field(static=True)
    # the edges of a large network (None for a small one, whose sums use `dense`: two small
    # networks that differ in their edges then share one compiled loop)
    senders: Array | None
    receivers: Array | None
    weights: Array | None
    dense: Array | None  # the (n, n) adjacency matrix of a small network (one product per sum)

    def __init__(self, network: Network, gammas: np.ndarray):
        n, m = network.n, network.m
        per = network.design.per_step(m)
        lam = network.reference.lambdas(n)
        root = network.topology.in_degree == 0
        keys: dict = {}
        for i, agent in enumerate(network.agents):
            keys.setdefault(structure_key(agent), []).append(i)
        groups = []
        for members in keys.values():
            idx = np.asarray(members)
            # the true gains reach the controller only in the known-gain baseline
            gains = (
                None
                if network.design.uses_nussbaum
                else jnp.asarray(np.stack([np.asarray(network.agents[i].gains) for i in members]))
            )
            const = AgentConstants(
                c=jnp.asarray(np.tile(per["c"], (idx.size, 1))),
                mu=jnp.asarray(np.tile(per["mu"], (idx.size, 1))),
                rho=jnp.asarray(np.tile(per["rho"], (idx.size, 1))),
                lam=jnp.asarray(lam[idx]),
                gamma=jnp.asarray(np.asarray(gammas, float)[idx]),
                is_root=jnp.asarray(root[idx].astype(float)),
                g=gains,
            )
            first = network.agents[members[0]]
            groups.append(
                Group(
                    index=tuple(int(i) for i in idx),
                    agents=stack([network.agents[i] for i in members]),
                    const=const,
                    layout=network.design.layout(m, first.dim),
                )
            )
        self.design = network.design
        self.groups = tuple(groups)
        self.n = n
        concat = np.concatenate([g.idx for g in groups])
        identity = np.array_equal(concat, np.arange(n))
        self.order = None if identity else tuple(int(k) for k in np.argsort(concat))
        topo = network.topology
        small = n <= DENSE_MAX_AGENTS
        self.senders = None if small else jnp.asarray(topo.senders)
        self.receivers = None if small else jnp.asarray(topo.receivers)
        self.weights = None if small else jnp.asarray(topo.weights)
        self.dense = jnp.asarray(topo.adjacency) if small else None

    def subset(self, idx: Array, links) -> ClosedLoop:
        """The closed loop of the agents `idx` (0-based, a network of one group) alone, hearing
        each other through `links`: the `(K, K)` matrix `a_{idx[k], idx[l]}` for at most
        `DENSE_MAX_AGENTS` agents, else `(senders, receivers, weights)` in positions of `idx`
        (padding edges of weight 0). Traceable: every array may be traced."""
        if len(self.groups) != 1:
            raise ValueError("subset() needs a network whose agents share one structure")
        (g,) = self.groups
        k = int(idx.shape[0])
        pick = jax.tree.map(lambda a: a[idx], (g.agents, g.const))
        sub = object.__new__(type(self))
        group = Group(index=tuple(range(k)), agents=pick[0], const=pick[1], layout=g.layout)
        small = self.dense_links(k)
        senders, receivers, weights = (None, None, None) if small else links
        fields = {
            "design": self.design,
            "groups": (group,),
            "n": k,
            "order": None,
            "senders": senders,
            "receivers": receivers,
            "weights": weights,
            "dense": links if small else None,
        }
        for name, value in fields.items():
            object.__setattr__(sub, name, value)
        return sub

    def dense_links(self, k: int) -> bool:
        return k <= DENSE_MAX_AGENTS

    def edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`(senders, receivers, weights)` on the host: the topology's edges for a large
        network, the nonzero entries of the adjacency matrix for a small one."""
        if self.dense is None:
            return tuple(np.asarray(a) for a in (self.senders, self.receivers, self.weights))
        dense = np.asarray(self.dense)
        receivers, senders = np.nonzero(dense)
        return senders, receivers, dense[receivers, senders]

    def with_groups(self, groups) -> ClosedLoop:
        return eqx.tree_at(lambda c: c.groups, self, groups)

    def neighbour_sum(self, z: Float[Array, " n"]) -> Float[Array, " n"]:
        """`sum_j a_ij z_j` for an agent-ordered vector `z`: one dense product for a small
        network, a sparse sum over the edges for a large one."""
        if self.dense is not None:
            return jnp.sum(self.dense * z[None, :], axis=1)
        return jax.ops.segment_sum(
            self.weights * z[self.senders], self.receivers, num_segments=self.n
        )

    def adjacency(self) -> Float[Array, "n n"]:
        """The dense `(n, n)` adjacency matrix (for the exact coupling of small networks)."""
        if self.dense is not None:
            return self.dense
        return jnp.zeros((self.n, self.n)).at[self.receivers, self.senders].add(self.weights)

    @property
    def layouts(self) -> tuple[StateLayout, ...]:
        return tuple(g.layout for g in self.groups)

    @property
    def index(self) -> tuple[np.ndarray, ...]:
        """The 0-based agent numbers of each group."""
        return tuple(g.idx for g in self.groups)

    def gather(self, z: Array) -> tuple[Array, ...]:
        """Split an agent-ordered array (agents first) into the groups: inverse of
        `scatter`."""
        if len(self.groups) == 1:  # one group holds every agent, in agent order
            return (z,)
        return tuple(z[g.idx] for g in self.groups)

    def scatter(self, per_group: Sequence[Array], axis: int = 0) -> Array:
        """Reassemble per-group arrays (agents on `axis`) into agent order."""
        joined = per_group[0] if len(per_group) == 1 else jnp.concatenate(per_group, axis=axis)
        if self.order is None:
            return joined
        return jnp.take(joined, np.asarray(self.order), axis=axis)

    def inputs(self, t, y: tuple[Array, ...]) -> tuple[Array, ...]:
        """Each agent's `s_i = sum_j a_ij x_{j,1}` (eq. (2)), per group."""
        return self.neighbour_sums(y)

    def field_given(self, t, y, s):
        """`f(t, y)` and every agent's control input `u` (per group), with the inputs `s`."""
        out = [
            group_field(self.design, g, w, t, sg)
            for g, w, sg in zip(self.groups, y, s, strict=True)
        ]
        return tuple(o[0] for o in out), tuple(o[1] for o in out)

    def linearise_given(self, t, y, s, method: str = "autodiff"):
        """`f`, `u`, the per-agent Jacobian blocks `df_i/dw_i` (the inputs `s` held fixed),
        `df/dt` and `df_i/ds_i`, each per group (see `_groups.group_linearise`)."""
        out = [
            group_linearise(self.design, g, w, t, sg, method)
            for g, w, sg in zip(self.groups, y, s, strict=True)
        ]
        return tuple(tuple(o[k] for o in out) for k in range(5))

    def signals(self, t, y) -> tuple[ControlSignals, ...]:
        """Every agent's `ControlSignals` (per group) at one instant."""
        s = self.inputs(t, y)
        out = []
        for g, w, sg in zip(self.groups, y, s, strict=True):
            fn = jax.vmap(
                lambda a, c, w_, s_, lay=g.layout: control(
                    self.design, lay, a.regressor, c, w_, t, s_
                )
            )
            out.append(fn(g.agents, g.const, w, sg))
        return tuple(out)
