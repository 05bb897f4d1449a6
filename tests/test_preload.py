"""The CLI imports its writers on a thread while XLA compiles the integration loop."""

import threading

import jax
import pytest

from mascot._runtime import _compile, _preload


@pytest.fixture
def imported(monkeypatch):
    names = []
    monkeypatch.setattr(_preload.Preload, "_import", staticmethod(names.append))
    return names


def test_imports_wait_for_the_loop_compilation(imported):
    """Not any compilation starts the imports, only the loop's; ``join`` never waits for it."""
    pre = _preload.Preload(("json",))
    _compile._on_scalar_event(_compile._COMPILE_EVENT, 0.0, fun_name="jit(f)")
    assert not pre.go.wait(0.2) and imported == []
    _compile._on_scalar_event(_compile._COMPILE_EVENT, 0.0, fun_name=_compile.LOOP_COMPILE)
    pre.join()
    assert imported == ["json"] and _compile._waiting == []
    idle = _preload.Preload(("json",))  # no compilation at all (a cached program): join loads
    idle.join()
    assert imported == ["json", "json"]


def test_jax_reports_the_start_of_the_loop_compilation(imported):
    """The event the preload listens for is the one this JAX records, under the loop's name."""
    pre = _preload.Preload(("json",))

    def advance(x):
        return x * 3.0 + 1.0

    assert _compile.LOOP_COMPILE == "jit(advance)"
    jax.jit(advance).lower(jax.numpy.zeros(17)).compile()
    assert pre.go.is_set()
    pre.join()


def test_a_failed_import_does_not_stop_the_others(monkeypatch):
    names = []

    def load(name):
        if name == "missing":
            raise ImportError(name)
        names.append(name)

    monkeypatch.setattr(_preload.Preload, "_import", staticmethod(load))
    pre = _preload.Preload(("missing", "json"))
    pre.join()
    assert names == ["json"]


def test_imports_wait_for_the_second_loop_to_be_traced(imported):
    """While the other kind's loop waits to be traced or is being traced on its thread (it
    holds the interpreter lock), the imports wait, even after the first loop's compilation
    has started; ``join`` does not wait for it."""
    quiet = _compile.tracing_done()
    quiet.clear()
    try:
        pre = _preload.Preload(("json",))
        _compile._on_scalar_event(_compile._COMPILE_EVENT, 0.0, fun_name=_compile.LOOP_COMPILE)
        assert pre.go.is_set()
        pre.thread.join(0.2)
        assert pre.thread.is_alive() and imported == []
        quiet.set()
        pre.thread.join(2.0)
        assert imported == ["json"]
        pre.join()
        quiet.clear()
        forced = _preload.Preload(("json",))
        forced.join()  # returns although the tracing never ends
        assert imported == ["json", "json"]
    finally:
        quiet.set()


def test_an_error_on_the_thread_other_than_an_import_is_raised_by_join(monkeypatch):
    def broken(name):
        raise RuntimeError("broken " + name)

    monkeypatch.setattr(_preload.Preload, "_import", staticmethod(broken))
    pre = _preload.Preload(("json",))
    assert pre.thread.daemon
    with pytest.raises(RuntimeError, match="broken json"):
        pre.join()
    pre.join()  # raised once


def test_a_compile_ahead_error_reaches_the_caller_without_a_join():
    def fail():
        raise ValueError("no loop")

    ahead = _compile.CompileAhead(fail, "stiff", lead=True)
    ahead.start()  # returns although the thread never reached a compilation
    assert ahead.daemon
    threading.Thread.join(ahead, 5.0)  # the thread ends; its error waits for the caller
    with pytest.raises(ValueError, match="no loop"):
        ahead.raise_error()
    ahead.raise_error()  # raised once
    assert _compile.tracing_done().is_set() and ahead.first not in _compile._waiting


def test_a_cancelled_compile_ahead_stops_waiting_and_compiles_nothing():
    calls = []
    ahead = _compile.CompileAhead(lambda: calls.append(1), "explicit")  # waits for the caller
    ahead.start()
    assert ahead.is_alive()
    ahead.cancel()  # the caller's run failed before its loop compiled
    ahead.join(5.0)
    assert not ahead.is_alive() and calls == []
    assert _compile.tracing_done().is_set() and ahead.first not in _compile._waiting


def test_a_warm_up_drops_its_error_and_never_keeps_the_process():
    """The signals' warm-up (`reraise=False`): a daemon thread whose error the real call
    repeats and reports."""

    def fail():
        raise RuntimeError("warm-up failed")

    warm = _compile.Background("mascot-compile-signals", fail, reraise=False)
    warm.start()
    assert warm.daemon
    warm.join(5.0)
    assert not warm.is_alive()
