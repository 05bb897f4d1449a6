"""Result files of the benchmarks: written whole or not at all."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


def write_json(path: Path | str, data: Any, *, indent: int = 2, strip: Path | None = None) -> None:
    """Write `data` as JSON to `path`, replacing it atomically (an interrupted write leaves
    the file as it was). `strip`: a folder whose paths are written relative to it, so that
    the file names no machine."""
    path = Path(path)
    text = json.dumps(data, indent=indent, default=float) + "\n"
    if strip is not None:
        text = text.replace(json.dumps(str(strip) + "/")[1:-1], "")
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
