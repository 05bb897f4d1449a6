"""The closed loop as the solvers see it: the field protocol `AbstractField`, and `field`, the
vector field as one traced function.

The state `y` of a field is a tuple with one array `(n_g, W_g)` per group of agents that share
a structure; agent `i` hears the others only through its input `s_i = sum_j a_ij x_{j,1}`
(eq. (2)), so the full Jacobian is the per-agent blocks `df_i/dw_i` plus
`(df_i/ds_i) a_ij e_1^T`.

Every call of `field` with the same field structure and shapes reuses one trace (and one
lowering) of `field.rhs_and_control`: the controller's nested derivatives are traced once
however many stages of a compiled step evaluate the field. XLA inlines the calls, so the
compiled program is the one that calling the field directly would give. The state enters as
a value that XLA computes once (`_runtime._once.kept`, which leaves a finite state as it is
and makes an infinite entry NaN): a stage's state `y + h sum_j a_ij k_j` would otherwise be
recomputed inside each loop fusion of the field that reads it.
"""

import abc
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from equinox import AbstractVar
from jaxtyping import Array, Float

from .._runtime._once import kept


class AbstractField(eqx.Module):
    """A network's closed loop `y' = f(t, y)`, as the solvers use it.

    A field provides each agent's input `inputs(t, y)` and the field given the inputs
    (`field_given`, `linearise_given`); `rhs_and_control` and `linearise` combine the two. The
    neighbour coupling is `neighbour_sum` (agent order) with `scatter` and `gather` between
    agent order and the groups. `subset`, `edges` and `dense_links` serve the parts of
    `Multirate` runs.
    """

    n: AbstractVar[int]  # the number of agents

    @property
    @abc.abstractmethod
    def layouts(self) -> tuple:
        """The `StateLayout` of each group."""

    @abc.abstractmethod
    def inputs(self, t, y: tuple[Array, ...]) -> tuple[Array, ...]:
        """Each agent's `s_i` at `(t, y)`, per group."""

    @abc.abstractmethod
    def field_given(self, t, y: tuple[Array, ...], s: tuple[Array, ...]):
        """`(f, u)`: the field and every agent's control at `(t, y)` with the inputs `s`
        (per group)."""

    @abc.abstractmethod
    def linearise_given(self, t, y: tuple[Array, ...], s: tuple[Array, ...], method: str):
        """`(f, u, jac, f_t, f_s)` at `(t, y)` with the inputs `s` held as given: the field,
        the controls, the blocks `df_i/dw_i` `(n_g, W_g, W_g)`, `df/dt` and `df_i/ds_i`, per
        group. `method`: a `JacobianMethod`."""

    @abc.abstractmethod
    def neighbour_sum(self, z: Float[Array, " n"]) -> Float[Array, " n"]:
        """`sum_j a_ij z_j` for an agent-ordered vector `z`."""

    @abc.abstractmethod
    def adjacency(self) -> Float[Array, "n n"]:
        """The dense `(n, n)` adjacency matrix `a_ij`."""

    @abc.abstractmethod
    def scatter(self, per_group, axis: int = 0) -> Array:
        """Per-group arrays (agents on `axis`) in agent order."""

    @abc.abstractmethod
    def gather(self, z: Array) -> tuple[Array, ...]:
        """An agent-ordered array (agents first) split into the groups: inverse of
        `scatter`."""

    @abc.abstractmethod
    def with_groups(self, groups) -> "AbstractField":
        """The same field with other agent parameters (`groups`, shaped like the field's
        own: an ensemble member's)."""

    @abc.abstractmethod
    def subset(self, idx: Array, links) -> "AbstractField":
        """The closed loop of the agents `idx` (0-based; a field of one group) alone, hearing
        each other through `links`: the `(K, K)` matrix `a_{idx[k], idx[l]}` where
        `dense_links(K)`, else the edges `(senders, receivers, weights)` in positions of
        `idx`. Traceable."""

    @abc.abstractmethod
    def dense_links(self, k: int) -> bool:
        """Whether `subset` of `k` agents takes its links as a dense matrix."""

    @abc.abstractmethod
    def edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`(senders, receivers, weights)` of the graph's edges, on the host."""

    # -- events: a discrete state that changes at instants no step crosses -------------------

    @property
    def has_events(self) -> bool:
        """Whether the field has a discrete state (`initial_events`) that changes at event
        times (`next_event`, `jump`); the loop then stops every step at the next event."""
        return False

    def initial_events(self, t0: float, y0: tuple) -> Any:
        """The discrete state at `t0`, with NumPy leaves (`()`: none)."""
        return ()

    def next_event(self, events) -> Array:
        """The time of the next event after the discrete state `events` (`inf`: none)."""
        return jnp.asarray(jnp.inf)

    def jump(self, t, y, events) -> tuple[tuple[Array, ...], Any]:
        """`(y, events)` after the events due at `t` (those within `EVENT_TOLERANCE` of
        it)."""
        return y, events

    def given(self, events) -> "AbstractField":
        """The field between events, with the discrete state `events` in force."""
        return self

    # -- what the results read ----------------------------------------------------------------

    @property
    def commands(self) -> bool:
        """Whether the results record the commanded input `u_c` beside the applied `u`
        (`actuation`): a field with an actuator or a held command."""
        return False

    def actuation(self, t, y) -> tuple[tuple[Array, ...], tuple[Array, ...]]:
        """`(u_c, u)` per group: every agent's commanded and applied input."""
        u = self.rhs_and_control(t, y)[1]
        return u, u

    def state_names(self) -> list[list[str]]:
        """Per group, the name of each entry of an agent's state."""
        return [lay.names() for lay in self.layouts]

    # -- combined ---------------------------------------------------------------------------

    def rhs_and_control(self, t, y):
        """`(f(t, y), u)`: the vector field and every agent's control, per group."""
        return self.field_given(t, y, self.inputs(t, y))

    def rhs(self, t, y: tuple[Array, ...]) -> tuple[Array, ...]:
        """The vector field `y' = f(t, y)`."""
        return self.rhs_and_control(t, y)[0]

    def linearise(self, t, y, method: str = "autodiff"):
        """`(f, u, jac, f_t, f_s)` at `(t, y)` (see `linearise_given`)."""
        return self.linearise_given(t, y, self.inputs(t, y), method)

    def outputs(self, y: tuple[Array, ...]) -> Float[Array, " n"]:
        """`y_i = x_{i,1}` of every agent, in agent order."""
        return self.scatter([w[..., 0] for w in y])

    def neighbour_sums(self, y: tuple[Array, ...]) -> tuple[Array, ...]:
        """`s_i = sum_j a_ij x_{j,1}` for each group's agents."""
        return self.gather(self.neighbour_sum(self.outputs(y)))


class AbstractWrappedField(AbstractField):
    """A field that changes what `inner` computes and keeps its agents, groups and coupling:
    the number of agents, the layouts, the neighbour sums, the adjacency, `scatter`,
    `gather`, `dense_links` and `edges` are the inner field's."""

    inner: AbstractVar[AbstractField]

    @property
    def n(self) -> int:
        return self.inner.n

    @property
    def layouts(self) -> tuple:
        return self.inner.layouts

    def neighbour_sum(self, z):
        return self.inner.neighbour_sum(z)

    def adjacency(self):
        return self.inner.adjacency()

    def scatter(self, per_group, axis: int = 0):
        return self.inner.scatter(per_group, axis)

    def gather(self, z):
        return self.inner.gather(z)

    def dense_links(self, k: int) -> bool:
        return self.inner.dense_links(k)

    def edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.inner.edges()


@eqx.filter_jit
def field(problem: AbstractField, t, y):
    """`(f(t, y), u)`: the vector field and every agent's control, per group."""
    return problem.rhs_and_control(t, jax.tree.map(kept, y))


def coincide(a, b) -> Array:
    """Whether times `a` and `b` count as one instant: within `EVENT_TOLERANCE` of
    `max(1, |b|)`, so that an event time computed by two formulas (`k h` and `d + j P`) is
    one event."""
    return jnp.abs(a - b) <= EVENT_TOLERANCE * jnp.maximum(1.0, jnp.abs(b))


# Event times closer than this (relative to max(1, |t|)) are one instant.
EVENT_TOLERANCE = 1e-12

__all__ = ["EVENT_TOLERANCE", "AbstractField", "AbstractWrappedField", "coincide", "field"]
