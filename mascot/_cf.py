"""The CF-1.10 metadata of a simulation or ensemble dataset: every variable's long name, the
physical units where mascot knows them (the paper's Norrbin vessels), and the global
attributes."""

from __future__ import annotations

import datetime
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # xarray loads on the first conversion
    import xarray as xr

DESCRIPTIONS = {
    "x": "plant state x_{i,l} (eq. (1))",
    "xi": "reference-generator state xi_{i,l} (eq. (2))",
    "z": "error z_{i,l} (eq. (3))",
    "alpha": "virtual control alpha_{i,l}; alpha_{i,m} = u_i (eqs. (5), (10))",
    "k": "Nussbaum argument k_{i,l} (NaN at known-gain steps)",
    "nussbaum": "Nussbaum gain N(k_{i,l})",
    "zeta": "robust-term estimate zeta_{i,l}",
    "theta_hat": "parameter estimate theta_hat_{i,l}, NaN-padded",
    "u": "control input u_i applied to the plant",
    "u_c": "control input u_i commanded by the controller (before the actuator)",
    "y": "output y_i = x_{i,1}",
    "xi_1": "reference output xi_{i,1} (eq. (2))",
    "spread": "max_ij |y_i - y_j|",
    "adjacency": "edge weight a_ij: agent i (row) hears agent j (column)",
    "g": "high-frequency gain g_{i,l} of the plant (eq. (1))",
    "theta": "unknown plant parameters theta_i (eq. (1)), NaN-padded",
    "gamma_i": "gamma_i = lambda_{i,1}/d_i of eq. (2); the root's constant gamma at its index",
    "gamma_root": "the root's constant gamma, the value every output converges to (case C2)",
    "peak_abs_u": "max |u_i| over every accepted solver step and every output time",
    "peak_abs_x": "max |x_{i,l}| over every accepted solver step and every output time",
}

# variables whose units are those of the plant states, per step
_STEP_UNITS = ("x", "xi", "z", "peak_abs_x")
# variables in the units of the output y = x_1
_OUTPUT_UNITS = ("y", "xi_1", "spread", "gamma_root")
# variables in the units of the input u
_INPUT_UNITS = ("u", "u_c", "peak_abs_u")
_DIMENSIONLESS = ("adjacency",)

# Example 1 of the paper: the Norrbin course model, x1 = course, x2 = yaw rate, u = rudder angle
_NORRBIN = {
    "step_labels": ["course ϑ_i", "yaw rate ϑ'_i"],
    "step_units": ["rad", "rad/s"],
    "input_label": "rudder angle ψ_i",
    "input_units": "rad",
}
_PAPER_TITLES = {
    "example1_s1": "Example 1, S1",
    "example1_s2": "Example 1, S2",
    "example2": "Example 2",
    "example1_baseline": "Example 1, S1, known-gain baseline",
    "example2_baseline": "Example 2, known-gain baseline",
    "example1_rudder": "Example 1, S1, with rudder limits",
    "example2_network": "Example 2 over a sampled, lossy, delayed network",
}
_PAPER_PHYSICS = {
    name: _NORRBIN
    for name in ("example1_s1", "example1_s2", "example1_baseline", "example1_rudder")
}
REFERENCE = (
    "Wang, Wang, Ding & Ji, Distributed Consensus of Nonlinear Multi-Agent Systems With "
    "Mismatched Uncertainties and Unknown High-Frequency Gains"
)


def paper_title(name: str | None) -> str | None:
    """The paper's name of a case (`example1_s2` -> "Example 1, S2"), else `None`."""
    return _PAPER_TITLES.get(name) if isinstance(name, str) else None


def physics(name: str | None, spec: Any = None) -> dict[str, Any] | None:
    """The state labels and units of a scenario when they are known: the paper's Example 1
    (keyed by the case name) or a scenario whose every agent is `kind = "norrbin_vessel"`.

    **Arguments:**

    - `name`: the scenario's name.
    - `spec`: the scenario document (a mapping) or its TOML text.

    **Returns:** `{"step_labels", "step_units", "input_label", "input_units"}`, or `None`.
    """
    if isinstance(name, str) and name in _PAPER_PHYSICS:
        return dict(_PAPER_PHYSICS[name])
    if isinstance(spec, str):
        import tomllib

        try:
            spec = tomllib.loads(spec)
        except tomllib.TOMLDecodeError:
            return None
    if not isinstance(spec, Mapping):
        return None
    agents = spec.get("agents")
    tables = agents if isinstance(agents, list) else [agents]
    if tables and all(isinstance(t, Mapping) and t.get("kind") == "norrbin_vessel" for t in tables):
        overrides = [] if isinstance(agents, list) else agents.get("override", [])
        if all(isinstance(o, Mapping) and "phi" not in o for o in overrides or []):
            return dict(_NORRBIN)
    return None


def describe(
    ds: xr.Dataset,
    *,
    name: str | None = None,
    spec: Any = None,
    description: str | None = None,
) -> None:
    """Give `ds` its CF-1.10 metadata, in place: every variable's `long_name`
    (`DESCRIPTIONS`), `units` where known (`s` for time, `1` for dimensionless, the physical
    units of `physics(name, spec)`; for a variable over `step` with different units per
    step, `units` is left out and `step_units` lists them), and the global attributes
    `Conventions`, `title`, `source`, `history` and `references`.

    **Arguments:**

    - `ds`: a simulation or ensemble Dataset.
    - `name`, `spec`, `description`: the scenario's name, document and description.
    """
    from ._version import __version__

    for var, text in DESCRIPTIONS.items():
        if var in ds:
            ds[var].attrs["long_name"] = text
    for var in _DIMENSIONLESS:
        if var in ds:
            ds[var].attrs["units"] = "1"
    phys = physics(name, spec)
    if phys is not None and "step" in ds.dims and ds.sizes["step"] == len(phys["step_units"]):
        step_units = phys["step_units"]
        for var in _STEP_UNITS:
            if var in ds:
                if len(set(step_units)) == 1:
                    ds[var].attrs["units"] = step_units[0]
                else:
                    ds[var].attrs["step_units"] = list(step_units)
        for var in _OUTPUT_UNITS:
            if var in ds:
                ds[var].attrs["units"] = step_units[0]
        for var in _INPUT_UNITS:
            if var in ds:
                ds[var].attrs["units"] = phys["input_units"]
        ds["x"].attrs["step_labels"] = list(phys["step_labels"])
        if "u" in ds:
            ds["u"].attrs["label"] = phys["input_label"]
    title = paper_title(name) or name
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    ds.attrs.update(
        {
            "Conventions": "CF-1.10",
            "title": title or "mascot simulation",
            "source": f"mascot {__version__}",
            "history": f"{stamp}: simulated with mascot {__version__}",
            "references": REFERENCE,
        }
    )
    if description:
        ds.attrs["comment"] = description


__all__ = ["DESCRIPTIONS", "REFERENCE", "describe", "paper_title", "physics"]
