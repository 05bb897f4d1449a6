"""Run a measurement in a fresh Python process and read back the JSON line it prints."""

from __future__ import annotations

import json
import subprocess
import sys


def run_child(code: str, *args: object, timeout: float | None = None) -> dict:
    """``python -c code args...``; the child prints one line ``RESULT {json}``."""
    proc = subprocess.run(
        [sys.executable, "-c", code, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[len("RESULT ") :])
    raise RuntimeError(f"the measurement {args} failed:\n{proc.stderr[-2000:]}")
