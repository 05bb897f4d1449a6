"""JAX's persistent compilation cache: compiled programs kept on disk between processes."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["enable_compilation_cache"]

_OFF = ("off", "0", "none", "")


def enable_compilation_cache() -> None:
    """Keep compiled programs on disk, so that later runs of the same kind of network skip
    JAX's compilation.

    The folder is `$MASCOT_CACHE_DIR`, by default `~/.cache/mascot/jax`; `MASCOT_CACHE_DIR=off`
    (or `0`, `none`, empty) disables the cache. A folder that cannot be created leaves the
    cache off. Programs that compile in under 0.5 s are not stored.
    """
    import jax

    where = os.environ.get("MASCOT_CACHE_DIR", os.path.join("~", ".cache", "mascot", "jax"))
    if where.lower() in _OFF:
        return
    try:
        path = Path(where).expanduser()
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
