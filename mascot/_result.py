"""The outcome of a simulation: states on the output grid, solver statistics, peaks over every
accepted step, and the conversion to an xarray Dataset."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._cf import describe
from ._network import ClosedLoop, Network
from ._solver._base import DONE, STATUS_TEXT

if TYPE_CHECKING:  # xarray loads on the first conversion
    import xarray as xr

    from ._scenario._scenario import Scenario


@eqx.filter_jit
def signals_on_grid(closed, ts, states):
    """Every agent's `ControlSignals` (per group) at the times `ts` and states `states`."""
    return jax.vmap(closed.signals)(ts, states)


@eqx.filter_jit
def actuation_on_grid(closed, ts, states):
    """`(u_c, u)` per group at the times `ts` and states `states`."""
    return jax.vmap(closed.actuation)(ts, states)


@dataclasses.dataclass(frozen=True)
class SimulationResult:
    """States of every agent on the output grid `ts` (up to where the run got), with solver
    statistics. `complete` is False when the run diverged; `message` says where and why."""

    network: Network
    closed: ClosedLoop
    ts: np.ndarray  # (T,) the output times reached
    states: tuple[np.ndarray, ...]  # per group (T, n_g, W_g)
    status: int
    message: str
    t_final: float
    stats: dict[str, Any]
    peak_u: np.ndarray  # (n,) over every accepted step
    peak_x: np.ndarray  # (n, m)
    gammas: np.ndarray  # (n,)
    x0: np.ndarray
    xi0: np.ndarray
    diverged: dict[str, Any] | None = None
    energy: np.ndarray | None = None  # (n,) int u^2 dt over every accepted step
    events: Any = None  # the discrete state at the end (a run with control or a channel)
    options: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    t0: float = 0.0

    @property
    def complete(self) -> bool:
        return self.status == DONE

    @classmethod
    def from_loop(
        cls,
        *,
        network,
        closed,
        state,
        status,
        gammas,
        x0,
        xi0,
        wall_time,
        solver,
        options=None,
        t0=0.0,
    ):
        upto = int(state.saved_upto)
        states = tuple(np.asarray(a)[:upto] for a in state.saved)
        ts = np.asarray(state.ts)[:upto]
        stats = {
            "steps": int(state.steps),
            "accepted_steps": int(state.steps) - int(state.rejected),
            "rejected_steps": int(state.rejected),
            "rhs_evaluations": int(state.rhs_evals),
            "jacobian_evaluations": int(state.jac_evals),
            "wall_time_s": float(wall_time),
            "explicit_steps": int(state.explicit_steps),
            "switches": int(state.switches),
            "solver": solver.label,
            "rtol": solver.rtol,
            "atol": solver.atol,
        }
        peak_u = np.asarray(closed.scatter([jnp.asarray(a) for a in state.peak_u]))
        peak_x = np.asarray(closed.scatter([jnp.asarray(a) for a in state.peak_x]))
        energy = (
            None
            if state.energy is None
            else np.asarray(closed.scatter([jnp.asarray(a) for a in state.energy]))
        )
        t_final = float(state.t)
        diverged = None
        if status == DONE:
            message = f"completed: t = {t_final:g} s in {stats['accepted_steps']} steps"
        else:
            diverged = _locate(closed, int(state.worst))
            diverged["time"] = t_final
            where = (
                f" at agent {diverged['agent']}, signal {diverged['signal']}"
                if diverged["agent"] is not None
                else ""
            )
            message = (
                f"simulation stopped at t = {t_final:.6g} s: {STATUS_TEXT[status]}{where} "
                f"(after {stats['steps']} steps, step size h = {float(state.h):.3g}); results up "
                f"to t = {ts[-1] if ts.size else float('nan'):.6g} s are kept"
            )
        return cls(
            network=network,
            closed=closed,
            ts=ts,
            states=states,
            status=status,
            message=message,
            t_final=t_final,
            stats=stats,
            peak_u=peak_u,
            peak_x=peak_x,
            gammas=np.asarray(gammas),
            x0=x0,
            xi0=xi0,
            diverged=diverged,
            energy=energy,
            events=jax.device_get(state.events) if jax.tree.leaves(state.events) else None,
            options=dict(options or {}),
            t0=float(t0),
        )

    # -- agent-ordered views ------------------------------------------------------------

    def _gather(self, pick) -> np.ndarray:
        """Agent-ordered `(T, n, ...)` array from `pick(layout, group_states)`."""
        parts = [pick(g.layout, w) for g, w in zip(self.closed.groups, self.states, strict=True)]
        shape = (self.ts.size, self.network.n) + parts[0].shape[2:]
        out = np.full(shape, np.nan)
        for g, p in zip(self.closed.groups, parts, strict=True):
            out[:, g.idx] = p
        return out

    @property
    def x(self) -> np.ndarray:
        """Plant states `x` of shape `(T, n, m)`."""
        return self._gather(lambda lay, w: w[..., lay.x])

    @property
    def y(self) -> np.ndarray:
        """Outputs `y_i = x_{i,1}`, shape `(T, n)`."""
        return self.x[..., 0]

    @property
    def spread(self) -> np.ndarray:
        """`max_ij |y_i - y_j|` on the output grid, shape `(T,)`."""
        y = self.y
        return y.max(axis=1) - y.min(axis=1) if y.size else np.zeros(0)

    def variables(self, times: int | None = None) -> dict[str, tuple[tuple[str, ...], np.ndarray]]:
        """Every variable of `to_xarray` as `(dims, values)`, on the output times
        reached, or on `times` output times with NaN after the last one reached (an
        ensemble stacks its members' variables). Variables without a `time` dimension
        (the graph, the plant data, the peaks over every step) are not padded."""
        n, m, T = self.network.n, self.network.m, self.ts.size
        sigs = signals_on_grid(
            self.closed, jnp.asarray(self.ts), tuple(map(jnp.asarray, self.states))
        )
        q = self.theta_size

        def pad_k(lay, w):
            out = np.full(w.shape[:2] + (m,), np.nan)
            out[..., [l - 1 for l in lay.k_steps]] = w[..., lay.k]
            return out

        def theta(lay, w):
            out = np.full(w.shape[:2] + (m, q), np.nan)
            for l in lay.unknown_steps:
                out[..., l - 1, : lay.theta_dim(l)] = w[..., lay.theta(l)]
            return out

        z = np.full((T, n, m), np.nan)
        alpha = np.full((T, n, m), np.nan)
        for g, sg in zip(self.closed.groups, sigs, strict=True):
            z[:, g.idx] = np.asarray(sg.z)
            alpha[:, g.idx] = np.asarray(sg.alpha)
        k = self._gather(pad_k)
        x = self.x
        xi = self._gather(lambda lay, w: w[..., lay.xi])
        u = alpha[..., m - 1]
        commanded = None
        if self.closed.commands:
            pair = actuation_on_grid(
                self.closed, jnp.asarray(self.ts), tuple(map(jnp.asarray, self.states))
            )
            commanded, u = (np.asarray(self.closed.scatter(p, axis=1)) for p in pair)
        dims3 = ("time", "agent", "step")
        data = {
            "x": (dims3, x),
            "xi": (dims3, xi),
            "z": (dims3, z),
            "alpha": (dims3, alpha),
            "k": (dims3, k),
            "nussbaum": (dims3, np.asarray(self.network.design.nussbaum(jnp.asarray(k)))),
            "zeta": (dims3, self._gather(lambda lay, w: w[..., lay.zeta])),
            "theta_hat": (dims3 + ("entry",), self._gather(theta)),
            "u": (("time", "agent"), u),
            **({} if commanded is None else {"u_c": (("time", "agent"), commanded)}),
            "y": (("time", "agent"), x[..., 0]),
            "xi_1": (("time", "agent"), xi[..., 0]),
            "spread": (("time",), self.spread),
        }
        if times is not None and times > T:
            data = {
                name: (dims, np.concatenate([v, np.full((times - T,) + v.shape[1:], np.nan)]))
                for name, (dims, v) in data.items()
            }
        data.update(self._static_variables(u, x))
        return data

    def _static_variables(self, u: np.ndarray, x: np.ndarray) -> dict[str, tuple]:
        """The variables without a time dimension: graph, plant data, `gamma`, peaks."""
        n, m = self.network.n, self.network.m
        g = np.stack([np.asarray(a.gains, dtype=float) for a in self.network.agents])
        theta = np.full((n, self.parameter_size), np.nan)
        for i, agent in enumerate(self.network.agents):
            theta[i, : agent.dim] = np.asarray(agent.theta, dtype=float)
        # the peaks over every accepted step and every output time (as `metrics` reports them)
        peak_u, peak_x = np.asarray(self.peak_u, float), np.asarray(self.peak_x, float)
        if u.shape[0]:
            with np.errstate(invalid="ignore"):
                peak_u = np.fmax(peak_u, np.nanmax(np.abs(u), axis=0, initial=-np.inf))
                peak_x = np.fmax(peak_x, np.nanmax(np.abs(x), axis=0, initial=-np.inf))
        data = {
            "adjacency": (("agent", "neighbour"), np.asarray(self.network.topology.adjacency)),
            "g": (("agent", "step"), g.reshape(n, m)),
            "theta": (("agent", "parameter"), theta),
            "gamma_i": (("agent",), np.asarray(self.gammas, dtype=float)),
            "peak_abs_u": (("agent",), peak_u),
            "peak_abs_x": (("agent", "step"), peak_x),
        }
        root = self.root
        if root is not None:
            data["gamma_root"] = ((), np.asarray(float(self.gammas[root - 1])))
        return data

    @property
    def root(self) -> int | None:
        """The root agent (1-based) in case C2, else `None`."""
        roots = self.network.topology.roots
        return int(roots[0]) if len(roots) == 1 else None

    @property
    def theta_size(self) -> int:
        """The length of the `entry` axis of `theta_hat`: the largest `theta_hat_{i,l}` (at
        least 1)."""
        return max(1, max(g.layout.max_theta_dim for g in self.closed.groups))

    @property
    def parameter_size(self) -> int:
        """The length of the `parameter` axis: the largest `dim(theta_i)` (at least 1)."""
        return max(1, max(a.dim for a in self.network.agents))

    def coords(self, ts: np.ndarray | None = None) -> dict[str, tuple]:
        """The coordinates `time` (`ts`, default this run's), `agent`, `step`, `entry`
        (of `theta_hat`), `neighbour` (of `adjacency`) and `parameter` (of `theta`) of
        `to_xarray`."""
        n, m = self.network.n, self.network.m
        index = {"units": "1"}
        return {
            "time": ("time", self.ts if ts is None else ts, {"units": "s", "long_name": "time"}),
            "agent": ("agent", np.arange(1, n + 1), {"long_name": "agent i", **index}),
            "step": ("step", np.arange(1, m + 1), {"long_name": "step l", **index}),
            "entry": (
                "entry",
                np.arange(1, self.theta_size + 1),
                {"long_name": "entry of theta_hat_{i,l}", **index},
            ),
            "neighbour": (
                "neighbour",
                np.arange(1, n + 1),
                {"long_name": "sending agent j of a_ij", **index},
            ),
            "parameter": (
                "parameter",
                np.arange(1, self.parameter_size + 1),
                {"long_name": "entry of theta_i", **index},
            ),
        }

    def to_xarray(self, *, scenario: Scenario | None = None) -> xr.Dataset:
        """Every signal on the output grid, the graph, the plant data and the peaks over every
        step as an `xarray.Dataset` with coordinates `time`, `agent` (1..n), `step` (1..m),
        `entry` (1..q), `neighbour` (1..n) and `parameter` (1..p), and CF-1.10 metadata
        (`long_name` on every variable, `units` where known).

        **Arguments:**

        - `scenario`: the [`mascot.Scenario`][] of the run, when known: its name, its
            description and the physical units of its agents (`kind = "norrbin_vessel"` and
            the paper's Example 1: rad, rad/s) go into the attributes.

        **Returns:** the Dataset.
        """
        import xarray as xr

        ds = xr.Dataset(self.variables(), coords=self.coords())
        ds.attrs.update({key: val for key, val in self.stats.items()})
        for name, table in self.options.items():
            for key, value in table.items():
                ds.attrs[f"{name}_{key}"] = value if not isinstance(value, list) else str(value)
        ds.attrs["controller"] = self.network.design.controller
        ds.attrs["complete"] = int(self.complete)
        ds.attrs["message"] = self.message
        ds.attrs["case"] = self.network.topology.case
        if self.root is not None:
            ds.attrs["root"] = self.root
        if self.diverged:
            ds.attrs["diverged_at_time"] = self.diverged["time"]
            if self.diverged["agent"] is not None:
                ds.attrs["diverged_agent"] = self.diverged["agent"]
                ds.attrs["diverged_signal"] = self.diverged["signal"]
        if scenario is None:
            describe(ds)
        else:
            ds.attrs["name"] = scenario.name
            describe(ds, name=scenario.name, spec=scenario.spec, description=scenario.description)
        return ds


def _locate(closed, flat: int) -> dict[str, Any]:
    """Agent (1-based) and signal name of a flat index over the concatenated group states."""
    if flat < 0:
        return {"agent": None, "signal": None}
    for g, names in zip(closed.groups, closed.state_names(), strict=True):
        size = g.idx.size * len(names)
        if flat < size:
            row, col = divmod(flat, len(names))
            return {"agent": int(g.idx[row]) + 1, "signal": names[col]}
        flat -= size
    return {"agent": None, "signal": None}
