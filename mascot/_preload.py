"""Importing modules while XLA compiles.

A cold ``mascot run`` or ``mascot reproduce`` spends seconds in XLA compiling the integration
loop, with the interpreter lock released, and then about 0.9 s importing what writes the
results (xarray, netCDF4, matplotlib, networkx). :class:`Preload` does those imports on a
thread during that compilation. It waits for JAX's event at the start of the loop's backend
compilation: importing during the tracing before it would slow the tracing down by as much as
it saves.
"""

from __future__ import annotations

import importlib
import threading

from ._solver._loop import advance

WRITER_MODULES = (
    "xarray",
    "netCDF4",
    "matplotlib.figure",
    "matplotlib.backends.backend_agg",
    "matplotlib.patches",
    "networkx",
)
# JAX's name of the compiled integration loop (``eqx.filter_jit(advance)``)
LOOP_COMPILE = f"jit({advance.__name__})"
_COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"
_waiting: list[threading.Event] = []


def _on_scalar_event(event: str, value: float, **kwargs) -> None:
    # JAX records the start of every backend compilation as a scalar event of this name
    if event == _COMPILE_EVENT and kwargs.get("fun_name") == LOOP_COMPILE:
        for go in _waiting:
            go.set()


class Preload:
    """Import ``modules`` on a background thread once the integration loop's compilation has
    started, or at :meth:`join`, whichever comes first (a loop found in the compilation cache
    is not compiled). A failed import is left for the real import in the main thread to
    report."""

    _listening = False
    _import = staticmethod(importlib.import_module)

    def __init__(self, modules: tuple[str, ...] = WRITER_MODULES):
        import jax.monitoring

        register = getattr(jax.monitoring, "register_scalar_listener", None)
        if not Preload._listening and register is not None:  # older JAX: imports at join()
            register(_on_scalar_event)
            Preload._listening = True
        self.go = threading.Event()
        _waiting.append(self.go)
        self.thread = threading.Thread(
            target=self._load, args=(modules,), name="mascot-preload", daemon=True
        )
        self.thread.start()

    def _load(self, modules: tuple[str, ...]) -> None:
        self.go.wait()
        for name in modules:
            try:
                self._import(name)
            except Exception:
                continue

    def join(self) -> None:
        """Start the imports if they have not started, and wait for them."""
        self.go.set()
        if self.go in _waiting:
            _waiting.remove(self.go)
        self.thread.join()
