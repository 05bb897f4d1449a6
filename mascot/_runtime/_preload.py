"""Importing the modules that write the results while XLA compiles.

A cold run spends seconds in XLA compiling the integration loop, with the interpreter lock
released, and then imports what writes the results (xarray, netCDF4, matplotlib). `Preload`
does those imports on a thread during that compilation. It waits for JAX's event at the start
of the loop's backend compilation, and for the second loop of a switching run to be traced
(`_compile`): importing during a tracing would slow the tracing down by as much as it saves.
"""

from __future__ import annotations

import importlib
import threading

from ._compile import forget, loop_compile_started, tracing_done

WRITER_MODULES = (
    "xarray",
    "netCDF4",
    "matplotlib.figure",
    "matplotlib.backends.backend_agg",
    "matplotlib.patches",
)


class Preload:
    """Import `modules` on a background thread once the integration loop's compilation has
    started, or at `join`, whichever comes first (a loop found in the compilation cache is not
    compiled). A failed import (an `ImportError`) is left for the real import in the main
    thread to report; any other error on the thread ends the imports and is raised by `join`.

    **Arguments:**

    - `modules`: the module names, imported in this order.
    """

    _import = staticmethod(importlib.import_module)

    def __init__(self, modules: tuple[str, ...] = WRITER_MODULES):
        self.go = loop_compile_started()  # an older JAX reports no compilation: at join()
        self.now = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(
            target=self._load, args=(modules,), name="mascot-preload", daemon=True
        )
        self.thread.start()

    def _load(self, modules: tuple[str, ...]) -> None:
        try:
            self.go.wait()
            quiet = tracing_done()
            while not (self.now.is_set() or quiet.wait(0.02)):
                pass
            for name in modules:
                try:
                    self._import(name)
                except ImportError:
                    continue
        except BaseException as err:  # handed to the caller's thread by join()
            self.error = err

    def join(self) -> None:
        """Start the imports if they have not started, and wait for them; raises what the
        thread raised, other than a failed import."""
        self.now.set()
        self.go.set()
        forget(self.go)
        self.thread.join()
        if self.error is not None:
            err, self.error = self.error, None
            raise err
