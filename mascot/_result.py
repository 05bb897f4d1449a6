"""The outcome of a simulation: states on the output grid, solver statistics, peaks over every
accepted step, and the conversion to an xarray Dataset."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._network import ClosedLoop, Network
from ._solver._base import DONE, STATUS_TEXT

if TYPE_CHECKING:  # xarray loads on the first conversion
    import xarray as xr


@eqx.filter_jit
def signals_on_grid(closed: ClosedLoop, ts, states):
    """Every agent's `ControlSignals` (per group) at the times `ts` and states `states`."""
    return jax.vmap(closed.signals)(ts, states)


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

    @property
    def complete(self) -> bool:
        return self.status == DONE

    @classmethod
    def from_loop(cls, *, network, closed, state, status, gammas, x0, xi0, wall_time, solver):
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
        """Every signal of `to_xarray` as `(dims, values)`, on the output times
        reached, or on `times` output times with NaN after the last one reached (an
        ensemble stacks its members' variables)."""
        n, m, T = self.network.n, self.network.m, self.ts.size
        sigs = signals_on_grid(
            self.closed, jnp.asarray(self.ts), tuple(map(jnp.asarray, self.states))
        )
        q = self.theta_size

        def pad_k(lay, w):
            out = np.full(w.shape[:2] + (m,), np.nan)
            out[..., lay.known :] = w[..., lay.k]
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
        dims3 = ("time", "agent", "step")
        data = {
            "x": (dims3, self.x),
            "xi": (dims3, self._gather(lambda lay, w: w[..., lay.xi])),
            "z": (dims3, z),
            "alpha": (dims3, alpha),
            "k": (dims3, k),
            "nussbaum": (dims3, np.asarray(self.network.design.nussbaum(jnp.asarray(k)))),
            "zeta": (dims3, self._gather(lambda lay, w: w[..., lay.zeta])),
            "theta_hat": (dims3 + ("theta",), self._gather(theta)),
            "u": (("time", "agent"), alpha[..., m - 1]),
            "spread": (("time",), self.spread),
        }
        if times is not None and times > T:
            data = {
                name: (dims, np.concatenate([v, np.full((times - T,) + v.shape[1:], np.nan)]))
                for name, (dims, v) in data.items()
            }
        return data

    @property
    def theta_size(self) -> int:
        """The length of the `theta` axis: the largest `theta_hat_{i,l}` (at least 1)."""
        return max(1, max(g.layout.max_theta_dim for g in self.closed.groups))

    def coords(self, ts: np.ndarray | None = None) -> dict[str, tuple]:
        """The coordinates `time` (`ts`, default this run's), `agent`, `step`,
        `theta` of `to_xarray`."""
        n, m = self.network.n, self.network.m
        return {
            "time": ("time", self.ts if ts is None else ts, {"units": "s", "long_name": "time"}),
            "agent": ("agent", np.arange(1, n + 1)),
            "step": ("step", np.arange(1, m + 1)),
            "theta": ("theta", np.arange(1, self.theta_size + 1)),
        }

    def to_xarray(self) -> xr.Dataset:
        """Every signal on the output grid as an `xarray.Dataset` with coordinates
        `time`, `agent` (1..n), `step` (1..m) and `theta` (1..q)."""
        import xarray as xr

        ds = xr.Dataset(self.variables(), coords=self.coords())
        describe(ds)
        ds.attrs.update({key: val for key, val in self.stats.items()})
        ds.attrs["complete"] = int(self.complete)
        ds.attrs["message"] = self.message
        if self.diverged:
            ds.attrs["diverged_at_time"] = self.diverged["time"]
            if self.diverged["agent"] is not None:
                ds.attrs["diverged_agent"] = self.diverged["agent"]
                ds.attrs["diverged_signal"] = self.diverged["signal"]
        return ds


DESCRIPTIONS = {
    "x": "plant state x_{i,l} (eq. (1))",
    "xi": "reference-generator state xi_{i,l} (eq. (2))",
    "z": "error z_{i,l} (eq. (3))",
    "alpha": "virtual control alpha_{i,l}; alpha_{i,m} = u_i (eqs. (5), (10))",
    "k": "Nussbaum argument k_{i,l} (NaN at known-gain steps)",
    "nussbaum": "Nussbaum gain N(k_{i,l})",
    "zeta": "robust-term estimate zeta_{i,l}",
    "theta_hat": "parameter estimate theta_hat_{i,l}, NaN-padded",
    "u": "control input u_i",
    "spread": "max_ij |y_i - y_j|",
}


def describe(ds: xr.Dataset) -> None:
    """Give the signals of `ds` their `long_name` (`DESCRIPTIONS`), in place."""
    for name, text in DESCRIPTIONS.items():
        if name in ds:
            ds[name].attrs["long_name"] = text


def _locate(closed: ClosedLoop, flat: int) -> dict[str, Any]:
    """Agent (1-based) and signal name of a flat index over the concatenated group states."""
    if flat < 0:
        return {"agent": None, "signal": None}
    for g in closed.groups:
        size = g.idx.size * g.layout.size
        if flat < size:
            row, col = divmod(flat, g.layout.size)
            return {"agent": int(g.idx[row]) + 1, "signal": g.layout.names()[col]}
        flat -= size
    return {"agent": None, "signal": None}
