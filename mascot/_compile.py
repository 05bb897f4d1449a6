"""When the integration loop compiles, and compiling the second loop of a switching run on a
thread of its own.

An :class:`AutoSwitch` run uses two compiled loops, one of explicit and one of implicit steps
(``_solver._loop.advance``, ``kind``). XLA compiles with the interpreter lock released, so
:class:`CompileAhead` compiles the loop a run does not start with on a thread while the first
one compiles and runs (Example 2, a new process: 8.5 -> 8.0 s; the compilation for order
m = 4, with the larger blocks inverted by LAPACK, 33.1 -> 26.8 s). Tracing holds the lock, so
the two loops are traced one after the other, the one with the longer compilation first: the
other waits for the start of its backend compilation (JAX's scalar event below). Runs start
with explicit steps; up to order m = 2 the explicit loop, with its stages unrolled, is the
longer compilation (Example 2, first call: 6.6 -> 6.3 s with it first), from m = 3 on the
implicit one (the third-order network: 16.8 s cold with the explicit loop first, 15.9 s with
the implicit one).
"""

from __future__ import annotations

import threading

import equinox as eqx
import jax

from ._solver._loop import KINDS, advance, explicit_unrolled

compiled_advance = eqx.filter_jit(advance)
# JAX's name of the compiled integration loop (``eqx.filter_jit(advance)``)
LOOP_COMPILE = f"jit({advance.__name__})"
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
    the caller: with an older JAX, which does not report it, it is never set otherwise).
    :func:`forget` it when done."""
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
    if started in _waiting:
        _waiting.remove(started)


class Background(threading.Thread):
    """``fn(*args)`` on a thread of its own; :meth:`join` re-raises what it raised (with
    ``reraise=False``, drops it: a warm-up whose real call repeats the work and reports)."""

    def __init__(self, name: str, fn, *args, reraise: bool = True):
        super().__init__(name=name)
        self.fn, self.args, self.reraise, self.error = fn, args, reraise, None

    def run(self) -> None:
        try:
            jax.block_until_ready(self.fn(*self.args))
        except BaseException as err:  # handed to the caller's thread by join()
            self.error = err
        finally:
            self.finished()

    def finished(self) -> None:
        """Called on the thread when ``fn`` has returned or raised."""

    def join(self, timeout: float | None = None) -> None:
        super().join(timeout)
        if self.error is not None:
            err, self.error = self.error, None
            if self.reraise:
                raise err


class CompileAhead(Background):
    """Compile, by a call of the loop that takes no step, the loop of the ``kind`` of step a
    switching run does not start with. With ``lead`` the thread traces at once and
    :meth:`start` returns once its backend compilation has begun (the caller traces its own
    loop then); without, the thread traces once the caller's loop has begun to compile, or at
    :meth:`go`. A program compiled before is not compiled again; :meth:`join` re-raises what
    the call raised."""

    def __init__(self, closed, solver, state, t_end, kind: str, *, lead: bool = False):
        super().__init__(
            f"mascot-compile-{kind}",
            lambda: compiled_advance(closed, solver, state, t_end, state.steps, kind),
        )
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

    def finished(self) -> None:
        self.first.set()
        _quiet.set()


def tracing_done() -> threading.Event:
    """Set while no :class:`CompileAhead` is waiting to trace or tracing its loop (work that
    needs the interpreter lock, such as imports, should wait for it)."""
    return _quiet


def compile_other_kind(closed, solver, state, t_end) -> CompileAhead | None:
    """For a switching ``solver``, a started :class:`CompileAhead` of the loop of the kind of
    step that ``state`` does not start with; None for a solver of one kind. Call its
    :meth:`~CompileAhead.go` once the first call of the run's own loop has returned."""
    if solver.implicit is solver:
        return None
    kind = KINDS[1 - int(state.stiff)]
    # the loop with the longer compilation is traced first
    explicit_longer = explicit_unrolled(solver, closed.layouts)
    ahead = CompileAhead(
        closed, solver, state, t_end, kind, lead=explicit_longer == (kind == "explicit")
    )
    ahead.start()
    return ahead
