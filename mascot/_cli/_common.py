"""What every command shares: the exit codes, the message console, the progress bar and the
checked types of the command-line numbers."""

from __future__ import annotations

import argparse
import functools
import math
import time
from collections.abc import Callable

from .._keypath import escape

EXIT_OK, EXIT_ASSUMPTION, EXIT_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_FAILED = 1  # an unexpected error (a helper thread's included): one line, no traceback
EXIT_TERMINATED = 143  # SIGTERM, handled as SIGINT is (128 + 15)

SEED_MAX = 2**63 - 1  # a seed is stored as a signed 64-bit netCDF attribute
MEMBERS_MAX = 1_000_000


@functools.cache
def _plain_console_class():
    from rich.console import Console

    class PlainConsole(Console):
        def print(self, *objects, **kwargs):
            objects = tuple(escape(o) if isinstance(o, str) else o for o in objects)
            super().print(*objects, **kwargs)

    return PlainConsole


def console():
    """A `rich` console on stderr that prints each message on one line, as plain text: a
    string is shown with its control characters escaped (`escape`) and is never read as
    markup or emoji codes."""
    return _plain_console_class()(
        stderr=True, highlight=False, soft_wrap=True, markup=False, emoji=False
    )


class Progress:
    """A progress bar over simulated time on stderr (silent when `quiet` or not a terminal).

    **Arguments:**

    - `label`: the text before the bar, shown escaped and never read as markup.
    - `t1`: the final time of the run.
    - `quiet`: draw nothing.

    Called as `progress(t, t1)` by the simulation; `close()` stops the bar.
    """

    def __init__(self, label: str, t1: float, quiet: bool):
        self.quiet = quiet
        self.start = time.perf_counter()
        if quiet:
            return
        from rich.progress import BarColumn, TextColumn, TimeElapsedColumn
        from rich.progress import Progress as Bar

        self.bar = Bar(
            # the label is the task's description: a value put into the format, not a format
            TextColumn("{task.description}", style="bold", markup=False),
            BarColumn(),
            TextColumn("t = {task.completed:.2f} / {task.total:g} s", markup=False),
            TimeElapsedColumn(),
            console=console(),
            transient=False,
        )
        self.task = self.bar.add_task(escape(label), total=t1)
        self.bar.start()

    def __call__(self, t: float, t1: float) -> None:
        if not self.quiet:
            self.bar.update(self.task, completed=t)

    def close(self) -> None:
        if not self.quiet:
            self.bar.stop()


def _shown(text: str) -> str:
    return escape(text if len(text) <= 40 else text[:37] + "...")


def count(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse type: an integer from `lo` to `hi`, given in decimal digits."""

    def parse(text: str) -> int:
        digits = text.strip().lstrip("+-")
        if not digits.isascii() or not digits.isdigit() or len(digits) > 30:
            raise argparse.ArgumentTypeError(
                f"must be an integer from {lo:,} to {hi:,}, got {_shown(text)!r}"
            )
        value = int(text)
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(
                f"must be an integer from {lo:,} to {hi:,}, got {_shown(text)}"
            )
        return value

    parse.__name__ = "integer"
    return parse


seed = count(0, SEED_MAX)
seed.__doc__ = "An argparse type: a seed, an integer from 0 to 2**63 - 1."
members = count(1, MEMBERS_MAX)
members.__doc__ = "An argparse type: a number of ensemble members, 1 to 1,000,000."


def positive_float(text: str, *, minimum: float = 0.0) -> float:
    """An argparse type: a finite number > 0 (and >= `minimum` when that is > 0)."""
    try:
        value = float(text) if len(text) <= 40 else math.nan
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {_shown(text)!r}")
    if value < minimum:
        raise argparse.ArgumentTypeError(
            f"must be at least {minimum:g} (float64 cannot deliver less), got {_shown(text)}"
        )
    return value


def tolerance(text: str) -> float:
    """An argparse type: a solver tolerance, a finite number > 0."""
    return positive_float(text)


def relative_tolerance(text: str) -> float:
    """An argparse type: a relative tolerance, finite and at least the smallest a float64
    solution can deliver (`rtol` of `mascot._solver._table.MIN_TOLERANCE`)."""
    from .._solver._table import MIN_TOLERANCE

    return positive_float(text, minimum=MIN_TOLERANCE["rtol"])


def absolute_tolerance(text: str) -> float:
    """An argparse type: an absolute tolerance, finite and at least `atol` of
    `mascot._solver._table.MIN_TOLERANCE`."""
    from .._solver._table import MIN_TOLERANCE

    return positive_float(text, minimum=MIN_TOLERANCE["atol"])
