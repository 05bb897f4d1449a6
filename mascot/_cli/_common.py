"""What every command shares: the exit codes, the message console and the progress bar."""

from __future__ import annotations

import time

EXIT_OK, EXIT_ASSUMPTION, EXIT_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


def console():
    """A `rich` console on stderr that prints each message on one line."""
    from rich.console import Console

    return Console(stderr=True, highlight=False, soft_wrap=True)


class Progress:
    """A progress bar over simulated time on stderr (silent when `quiet` or not a terminal).

    **Arguments:**

    - `label`: the text before the bar.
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
            TextColumn(f"[bold]{label}[/]"),
            BarColumn(),
            TextColumn("t = {task.completed:.2f} / {task.total:g} s"),
            TimeElapsedColumn(),
            console=console(),
            transient=False,
        )
        self.task = self.bar.add_task(label, total=t1)
        self.bar.start()

    def __call__(self, t: float, t1: float) -> None:
        if not self.quiet:
            self.bar.update(self.task, completed=t)

    def close(self) -> None:
        if not self.quiet:
            self.bar.stop()
