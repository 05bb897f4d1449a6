"""Writes ``reference_trajectories.npz``: every signal of the shipped scenarios, run at a short
horizon, as computed by a revision whose numbers are the reference. ``test_reference_values``
holds the current code to them.

    python tests/data/make_reference_trajectories.py

Run it only when a change of the numbers is intended, and say so in the commit.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

import mascot

HERE = Path(__file__).resolve().parent
SCENARIOS = HERE.parent.parent / "scenarios"
# scenario file stem -> horizon of the stored run
HORIZONS = {
    "example1_s1": 4.0,
    "example1_s2": 4.0,
    "example2": 4.0,
    "third_order": 2.0,
    "random_network": 1.0,
    "leader_star": 2.0,
}
SIGNALS = ("x", "xi", "k", "zeta", "theta_hat", "z", "alpha", "u")


def short_run(stem: str):
    """The scenario file ``scenarios/<stem>.toml`` with its horizon cut to ``HORIZONS[stem]``
    and 41 output times, simulated; returns its dataset."""
    data = tomllib.loads((SCENARIOS / f"{stem}.toml").read_text(encoding="utf-8"))
    data["t1"] = HORIZONS[stem]
    data["output"] = {"points": 41}
    scenario = mascot.scenario_from_dict(data, source=f"{stem}.toml")
    return scenario.simulate().to_xarray()


def main() -> None:
    arrays = {}
    for stem in HORIZONS:
        ds = short_run(stem)
        for name in SIGNALS:
            arrays[f"{stem}/{name}"] = ds[name].values
        print(stem, ds.attrs["accepted_steps"], "steps")
    np.savez_compressed(HERE / "reference_trajectories.npz", **arrays)


if __name__ == "__main__":
    main()
