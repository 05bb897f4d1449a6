"""Sweeps over scenario keys on Dask distributed (docs/sweep.md). Dask is imported only when a
sweep runs."""

from ._run import sweep as sweep
from ._spec import SweepSpec as SweepSpec
from ._spec import load_sweep as load_sweep

__all__ = ["sweep", "load_sweep", "SweepSpec"]
