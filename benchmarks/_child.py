"""Run a measurement in a fresh Python process and read back the JSON line it prints."""

from __future__ import annotations

import json
import os
import subprocess
import sys


def run_child(
    code: str, *args: object, timeout: float | None = None, env: dict[str, str] | None = None
) -> dict:
    """`python -c code args...` (`env`: variables to set in the child); the child prints
    one line `RESULT {json}`."""
    proc = subprocess.run(
        [sys.executable, "-c", code, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=None if env is None else {**os.environ, **env},
    )
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[len("RESULT ") :])
    raise RuntimeError(f"the measurement {args} failed:\n{proc.stderr[-2000:]}")
