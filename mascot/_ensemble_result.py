"""The outcome of an ensemble: one `SimulationResult` per member, per-member success
flags and metrics, a summary over members and a Dataset with a `member` dimension."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from ._cf import describe
from ._metrics import settling_time
from ._result import SimulationResult

if TYPE_CHECKING:  # xarray loads on the first conversion
    import xarray as xr

    from ._scenario._scenario import Scenario

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


def _quantiles(values: np.ndarray, qs) -> dict[str, float | None]:
    ok = values[np.isfinite(values)]
    return {f"q{round(100 * q):02d}": (float(np.quantile(ok, q)) if ok.size else None) for q in qs}


@dataclasses.dataclass(frozen=True)
class EnsembleResult:
    """`members[b]` is member `b + 1`'s full `SimulationResult`; the arrays below are
    indexed by member. A member's trajectory ends (NaN afterwards) where it stopped."""

    members: tuple[SimulationResult, ...]
    wall_time: float

    @property
    def size(self) -> int:
        return len(self.members)

    @property
    def ts(self) -> np.ndarray:
        """The output grid (the longest any member reached)."""
        return max((r.ts for r in self.members), key=lambda a: a.size)

    @property
    def complete(self) -> np.ndarray:
        """`(B,)` True where the member reached `t1`."""
        return np.array([r.complete for r in self.members])

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.complete))

    def _padded(self, per_member) -> np.ndarray:
        T = self.ts.size
        arrays = [per_member(r) for r in self.members]
        out = np.full((self.size, T) + arrays[0].shape[1:], np.nan)
        for b, a in enumerate(arrays):
            out[b, : a.shape[0]] = a
        return out

    @property
    def spread(self) -> np.ndarray:
        """`(B, T)`: `max_ij |y_i - y_j|` of each member on the output grid."""
        return self._padded(lambda r: r.spread)

    @property
    def final_spread(self) -> np.ndarray:
        """`(B,)`: the spread at the last output time each member reached (NaN if none)."""
        return np.array([r.spread[-1] if r.ts.size else np.nan for r in self.members])

    @property
    def peak_abs_u(self) -> np.ndarray:
        """`(B,)`: `max_i |u_i|` over every accepted step of each member."""
        return np.array([float(np.max(r.peak_u)) for r in self.members])

    @property
    def steps(self) -> np.ndarray:
        return np.array([r.stats["accepted_steps"] for r in self.members])

    def settling_times(self, rel_band: float = 0.01) -> np.ndarray:
        """`(B,)`: when each member's spread stays below `rel_band` of its initial value
        (NaN when it never does)."""
        out = []
        for r in self.members:
            st = settling_time(r.ts, r.spread, rel_band * r.spread[0]) if r.ts.size else None
            out.append(np.nan if st is None else st)
        return np.array(out)

    def summary(self, quantiles=QUANTILES) -> dict[str, Any]:
        """Success rate and quantiles over members of final spread, settling time, peak
        `|u|` and steps (quantiles over the members that completed)."""
        ok = self.complete
        failed = [
            {"member": b + 1, "message": r.message}
            for b, r in enumerate(self.members)
            if not r.complete
        ]
        return {
            "members": self.size,
            "completed": int(ok.sum()),
            "success_rate": self.success_rate,
            "final_spread": _quantiles(self.final_spread[ok], quantiles),
            "settling_time": _quantiles(self.settling_times()[ok], quantiles),
            "peak_abs_u": _quantiles(self.peak_abs_u[ok], quantiles),
            "accepted_steps": _quantiles(self.steps[ok].astype(float), quantiles),
            "wall_time_s": self.wall_time,
            "failed": failed,
        }

    def to_xarray(self, *, scenario: Scenario | None = None) -> xr.Dataset:
        """Every member's `SimulationResult.to_xarray` stacked along a `member`
        dimension (1..B), with per-member `complete`, `t_final`, `steps`,
        `final_spread`, `settling_time`, `peak_abs_u_max` and the draws `x0`, `xi0` and,
        in case C2, `gamma_root`.

        **Arguments:**

        - `scenario`: the [`mascot.Scenario`][] of the members, when known (names and
            units, as in [`mascot.SimulationResult.to_xarray`][]).

        **Returns:** the Dataset.
        """
        import xarray as xr

        T = self.ts.size
        # each member's arrays, padded to T output times, stacked (one Dataset, not one per
        # member and their concatenation)
        per = [r.variables(T) for r in self.members]
        data = xr.Dataset(
            {
                name: (("member",) + dims, np.stack([p[name][1] for p in per]))
                for name, (dims, _) in per[0].items()
                if name != "spread"
            },
            coords=self.members[0].coords(self.ts),
        )
        data = data.assign_coords(
            member=("member", np.arange(1, self.size + 1), {"long_name": "member", "units": "1"})
        )
        data["spread"] = (("member", "time"), self.spread)
        first = self.members[0]
        per_member = {
            "complete": self.complete.astype(np.int8),
            "t_final": np.array([r.t_final for r in self.members]),
            "steps": self.steps,
            "final_spread": self.final_spread,
            "settling_time": self.settling_times(),
            "peak_abs_u_max": self.peak_abs_u,
        }
        for name, values in per_member.items():
            data[name] = (("member",), values)
        data["x0"] = (("member", "agent", "step"), np.stack([r.x0 for r in self.members]))
        data["xi0"] = (
            ("member", "agent", "step"),
            np.stack([np.asarray(r.xi0, dtype=float) for r in self.members]),
        )
        if scenario is None:
            describe(data)
        else:
            data.attrs["name"] = scenario.name
            describe(data, name=scenario.name, spec=scenario.spec, description=scenario.description)
        for name, text in _MEMBER_DESCRIPTIONS.items():
            if name in data:
                data[name].attrs["long_name"] = text
        data["t_final"].attrs["units"] = "s"
        data["settling_time"].attrs["units"] = "s"
        for name in ("final_spread", "x0", "xi0"):
            for key in ("units", "step_units"):
                source = {"final_spread": "spread", "x0": "x", "xi0": "xi"}[name]
                if key in data[source].attrs:
                    data[name].attrs[key] = data[source].attrs[key]
        if "units" in data["u"].attrs:
            data["peak_abs_u_max"].attrs["units"] = data["u"].attrs["units"]
        data.attrs.update(
            {
                "members": self.size,
                "success_rate": self.success_rate,
                "wall_time_s": self.wall_time,
                "solver": first.stats["solver"],
                "rtol": first.stats["rtol"],
                "atol": first.stats["atol"],
                "case": first.network.topology.case,
            }
        )
        if first.root is not None:
            data.attrs["root"] = first.root
        return data


_MEMBER_DESCRIPTIONS = {
    "complete": "1 where the member reached t1",
    "t_final": "the time the member reached",
    "steps": "accepted solver steps of the member",
    "final_spread": "max_ij |y_i - y_j| at the member's last output time",
    "settling_time": "when the member's spread stays below 1 % of its initial value",
    "peak_abs_u_max": "max_i |u_i| over every accepted step of the member",
    "x0": "the member's initial plant state x_{i,l}(0)",
    "xi0": "the member's initial reference-generator state xi_{i,l}(0)",
    "gamma_root": "the root's constant gamma drawn for the member (case C2)",
}


__all__ = ["EnsembleResult"]
