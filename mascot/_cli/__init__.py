"""The `mascot` command line: a thin layer over the public API.

Commands: `reproduce` and `run` (simulate and write an output folder), `check` and `init` (a
scenario file), `ensemble` (many members of one scenario file), `docs` (the installed
documents).

Exit codes: 0 success; 1 an assumption of the paper fails (`check`); 2 invalid input;
3 the simulation diverged (partial results written, marked `complete = false`); 130 interrupted
(Ctrl-C, SIGINT); 143 terminated (SIGTERM, handled as SIGINT is: the temporary folder is
removed and the previous results stay untouched). An unexpected error, in a helper thread
included, prints one line and exits 1. Every message shows the text it takes from the input
escaped (control characters as `\\n`, `\\x1b`), and nothing from the input is read as markup.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading

from .._keypath import escape
from . import _compare, _docs, _ensemble, _export, _report, _run, _scenario_file, _sweep
from ._common import EXIT_FAILED, EXIT_INPUT, EXIT_INTERRUPTED, EXIT_TERMINATED

__all__ = ["entry", "main"]

# commands that run no JAX program and so need no compilation cache
_WITHOUT_JAX = ("init", "docs")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, `mascot: error: ...`, and exit 2."""

    def error(self, message: str):
        print(f"mascot: error: {escape(message)}", file=sys.stderr)
        sys.exit(EXIT_INPUT)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like the `KeyboardInterrupt` of SIGINT."""


def _on_sigterm(signum, frame):
    raise Terminated


def _parser() -> argparse.ArgumentParser:
    from .._version import __version__

    p = _Parser(
        prog="mascot",
        description="Distributed adaptive consensus of uncertain nonlinear agents "
        "(Wang, Wang, Ding & Ji): simulate the paper's cases or your own scenario files.",
    )
    p.add_argument("--version", action="version", version=f"mascot {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    for module in (_run, _scenario_file, _ensemble, _docs, _report, _sweep, _export, _compare):
        module.add_parsers(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run one `mascot` command.

    **Arguments:**

    - `argv`: the arguments after `mascot`; by default `sys.argv[1:]`.

    **Returns:** the exit code. Invalid input (a [`mascot.MascotError`][], or a bad argument)
    prints one line `mascot: error: ...` on stderr and returns 2; any other error prints one
    line and returns 1. On the main thread, SIGTERM is handled as SIGINT is for the time of the
    call (returns 143 instead of 130).
    """
    try:
        args = _parser().parse_args(argv)
    except SystemExit as stop:  # --help, --version and argument errors
        return stop.code if isinstance(stop.code, int) else EXIT_INPUT
    on_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if on_main else None
    try:
        return _handle(args)
    finally:
        if on_main:
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def _handle(args) -> int:
    from .._errors import MascotError

    try:
        if args.command not in _WITHOUT_JAX:
            from .._runtime._cache import enable_compilation_cache

            enable_compilation_cache()
        return args.handler(args)
    except MascotError as err:
        print(escape(f"mascot: error: {err}"), file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt as stop:
        terminated = isinstance(stop, Terminated)
        print(
            f"mascot: {'terminated' if terminated else 'interrupted'}; results written so far "
            "are complete, nothing half-written",
            file=sys.stderr,
        )
        return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED
    except Exception as err:  # a bug or a helper thread's error: one line, no traceback
        lines = [line for line in str(err).splitlines() if line.strip()]
        detail = f"{type(err).__name__}: {lines[0]}" if lines else type(err).__name__
        print(escape(f"mascot: error: unexpected {detail}"), file=sys.stderr)
        return EXIT_FAILED


def entry() -> None:
    """The `mascot` command: `main`, then, once every result is written and the output streams
    are flushed, an exit that skips the interpreter's teardown (freeing JAX's backends and
    compiled programs and matplotlib's state, which nothing needs after the last write). An
    exception that escapes `main` takes the ordinary way out, with its traceback."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
