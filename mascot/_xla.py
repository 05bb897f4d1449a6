"""XLA settings that mascot's compiled loops depend on for their speed.

The closed loop is many small array operations inside one long ``while`` loop. XLA's newer
CPU fusion emitters compile such a loop about 1.5 times slower and run it no faster (Example 1:
2.9 s instead of 4.2 s of compilation, the third-order network 11 s instead of 17 s and 25 %
faster steps; see the README's Performance section), so mascot switches them off for the CPU
when it is imported before JAX has created its backends. A choice the user made in
``XLA_FLAGS`` always wins, and ``MASCOT_XLA_DEFAULTS=off`` leaves ``XLA_FLAGS`` alone.
GPU compilation is not affected. Runs dominated by arithmetic rather than by the number of
operations (ensembles, networks of thousands of agents) are about 12 % faster with the default
emitters: ``MASCOT_XLA_DEFAULTS=off`` before the import restores them.
"""

from __future__ import annotations

import os

CPU_FLAGS = ("--xla_cpu_use_fusion_emitters=false",)


def _backends_started() -> bool:
    try:
        from jax._src import xla_bridge

        return bool(getattr(xla_bridge, "_backends", {}))
    except Exception:  # a JAX without this detail: assume the flags can still take effect
        return False


def configure() -> list[str]:
    """Add :data:`CPU_FLAGS` to ``XLA_FLAGS`` where the user has not set them; return the
    flags added (empty when too late, switched off, or already chosen)."""
    if os.environ.get("MASCOT_XLA_DEFAULTS", "").strip().lower() in ("off", "0", "false", "no"):
        return []
    if _backends_started():
        return []
    current = os.environ.get("XLA_FLAGS", "")
    added = [f for f in CPU_FLAGS if f.split("=")[0] not in current]
    if added:
        os.environ["XLA_FLAGS"] = " ".join([current, *added]).strip()
    return added
