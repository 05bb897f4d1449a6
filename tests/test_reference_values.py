"""The shipped scenarios give the stored trajectories of the reference revision to 1e-12 in every
signal (relative to the signal's scale), so that restructuring the code cannot move the user's
numbers unnoticed. ``tests/data/make_reference_trajectories.py`` writes the stored values."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parent / "data"
_spec = importlib.util.spec_from_file_location(
    "make_reference_trajectories", DATA / "make_reference_trajectories.py"
)
make = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make)
STORED = np.load(DATA / "reference_trajectories.npz")


@pytest.mark.parametrize("stem", list(make.HORIZONS))
def test_trajectories_match_the_stored_values(stem):
    ds = make.short_run(stem)
    for name in make.SIGNALS:
        want = STORED[f"{stem}/{name}"]
        got = ds[name].values
        assert got.shape == want.shape, name
        assert np.array_equal(np.isnan(got), np.isnan(want)), name
        scale = np.maximum(1.0, np.abs(np.nan_to_num(want)))
        err = np.abs(np.nan_to_num(got) - np.nan_to_num(want)) / scale
        assert err.max() <= 1e-12, f"{stem}/{name}: {err.max():.3g}"
