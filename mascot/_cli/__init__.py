"""The `mascot` command line: a thin layer over the public API.

Commands: `reproduce` and `run` (simulate and write an output folder), `check` and `init` (a
scenario file), `ensemble` (many members of one scenario file), `docs` (the installed
documents).

Exit codes: 0 success; 1 an assumption of the paper fails (`check`); 2 invalid input;
3 the simulation diverged (partial results written, marked `complete = false`); 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import sys

from . import _docs, _ensemble, _run, _scenario_file
from ._common import EXIT_INPUT, EXIT_INTERRUPTED

__all__ = ["entry", "main"]

# commands that run no JAX program and so need no compilation cache
_WITHOUT_JAX = ("init", "docs")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mascot",
        description="Distributed adaptive consensus of uncertain nonlinear agents "
        "(Wang, Wang, Ding & Ji): simulate the paper's cases or your own scenario files.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (_run, _scenario_file, _ensemble, _docs):
        module.add_parsers(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run one `mascot` command.

    **Arguments:**

    - `argv`: the arguments after `mascot`; by default `sys.argv[1:]`.

    **Returns:** the exit code. Invalid input (a [`mascot.MascotError`][]) prints one line
    `mascot: error: ...` on stderr and returns 2.
    """
    args = _parser().parse_args(argv)
    from .._errors import MascotError

    if args.command not in _WITHOUT_JAX:
        from .._runtime._cache import enable_compilation_cache

        enable_compilation_cache()
    try:
        return args.handler(args)
    except MascotError as err:
        print(f"mascot: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print(
            "mascot: interrupted; results written so far are complete, nothing half-written",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED


def entry() -> None:
    """The `mascot` command: `main`, then, once every result is written and the output streams
    are flushed, an exit that skips the interpreter's teardown (freeing JAX's backends and
    compiled programs and matplotlib's state, which nothing needs after the last write). An
    exception that escapes `main` takes the ordinary way out, with its traceback."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
