"""Calls on threads of their own while the main thread goes on: `Background` (any call, its
error handed to the caller) and `CompileAhead` (the first call, which compiles it, of a
switching run's second integration loop).

XLA compiles with the interpreter lock released, so a loop compiles on a thread while the run's
first loop compiles and runs. Tracing holds the lock, so the two loops are traced one after
the other, the one with the longer compilation first; the other waits for the start of its
backend compilation, which JAX reports as a scalar event.

The threads are daemon threads and every event a caller may wait on is set when the call
ends, whether it returned or raised: an error on a thread reaches the caller (at `join`, or
as soon as the caller looks with `raise_error`), and never leaves a process waiting.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable

import jax

# JAX's name of the compiled integration loop (`eqx.filter_jit(advance)` in `_solver._loop`)
LOOP_COMPILE = "jit(advance)"
_COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"
_waiting: list[threading.Event] = []
_listening = False
_quiet = threading.Event()  # no loop is being traced on a thread (see tracing_done)
_quiet.set()


def _on_scalar_event(event: str, value: float, **kwargs) -> None:
    # JAX records the start of every backend compilation as a scalar event of this name
    if event == _COMPILE_EVENT and kwargs.get("fun_name") == LOOP_COMPILE:
        for started in tuple(_waiting):
            started.set()
        if isinstance(threading.current_thread(), CompileAhead):
            _quiet.set()  # its tracing is over


def loop_compile_started() -> threading.Event:
    """An event set at the next start of the integration loop's backend compilation (or by
    the caller: with a JAX that does not report it, it is never set otherwise). `forget` it
    when done."""
    global _listening
    import jax.monitoring

    register = getattr(jax.monitoring, "register_scalar_listener", None)
    if not _listening and register is not None:
        register(_on_scalar_event)
        _listening = True
    started = threading.Event()
    _waiting.append(started)
    return started


def forget(started: threading.Event) -> None:
    """Stop setting `started` (an event of `loop_compile_started`)."""
    with contextlib.suppress(ValueError):  # forgotten already
        _waiting.remove(started)


class Background(threading.Thread):
    """`fn(*args)` on a thread of its own, waited for with `jax.block_until_ready`.

    **Arguments:**

    - `name`: the thread's name.
    - `fn`, `*args`: the call.
    - `reraise`: whether `join` raises what the call raised (False drops it: a warm-up whose
      real call repeats the work and reports its errors).

    A daemon thread: a process whose main thread ends does not wait for it.
    """

    def __init__(self, name: str, fn, *args, reraise: bool = True):
        super().__init__(name=name, daemon=True)
        self.fn, self.args, self.reraise, self.error = fn, args, reraise, None
        self.cancelled = False

    def run(self) -> None:
        try:
            if not self.cancelled:
                jax.block_until_ready(self.fn(*self.args))
        except BaseException as err:  # handed to the caller's thread by join()
            self.error = err
        finally:
            self.finished()

    def cancel(self) -> None:
        """Skip the call if it has not begun (the caller gave up: its run failed)."""
        self.cancelled = True

    def raise_error(self) -> None:
        """Raise what the call raised, if it has raised (and `reraise`), without waiting."""
        if self.error is not None and self.reraise:
            err, self.error = self.error, None
            raise err

    def finished(self) -> None:
        """Called on the thread when `fn` has returned or raised."""

    def join(self, timeout: float | None = None) -> None:
        super().join(timeout)
        if self.error is not None:
            err, self.error = self.error, None
            if self.reraise:
                raise err


class CompileAhead(Background):
    """Compile a run's loop of the `kind` of step it does not start with, by `call()` (a call
    of the loop that takes no step).

    With `lead` the thread traces at once and `start` returns once its backend compilation
    has begun (the caller traces its own loop then); without, the thread traces once the
    caller's loop has begun to compile, or at `go`. A program compiled before is not compiled
    again; `join` raises what the call raised.
    """

    def __init__(self, call: Callable[[], object], kind: str, *, lead: bool = False):
        super().__init__(f"mascot-compile-{kind}", call)
        self.kind, self.lead = kind, lead
        self.first = loop_compile_started()  # lead: this thread's compilation, else the caller's
        _quiet.clear()

    def start(self) -> None:
        super().start()
        if self.lead:
            self.first.wait()
            forget(self.first)

    def run(self) -> None:
        if not self.lead:
            self.first.wait()
            forget(self.first)
        super().run()

    def go(self) -> None:
        """The caller's loop is compiled (or was found compiled): trace now if not yet."""
        self.first.set()

    def cancel(self) -> None:
        """Skip the compilation if it has not begun, and stop waiting for the caller."""
        super().cancel()
        self.first.set()

    def finished(self) -> None:
        self.first.set()
        forget(self.first)
        _quiet.set()


def tracing_done() -> threading.Event:
    """An event set while no `CompileAhead` is waiting to trace or tracing its loop (work that
    needs the interpreter lock, such as imports, waits for it)."""
    return _quiet


__all__ = ["Background", "CompileAhead", "LOOP_COMPILE", "loop_compile_started", "tracing_done"]
