"""Runtime machinery: XLA settings (`_xla`), 64-bit floats, values that XLA computes once
(`_once`), compiling a second loop on a thread (`_compile`), importing while XLA compiles
(`_preload`) and the persistent compilation cache (`_cache`)."""

from __future__ import annotations

from . import _xla

_configured = False


def configure() -> None:
    """Set mascot's XLA defaults (`_xla.configure`) and switch on 64-bit floats; the first
    call does it, later calls do nothing. `mascot/__init__.py` calls it on import."""
    global _configured
    if _configured:
        return
    _xla.configure()
    import jax

    jax.config.update("jax_enable_x64", True)
    _configured = True


__all__ = ["configure"]
