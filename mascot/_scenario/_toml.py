"""Scenario files as text: reading (UTF-8 TOML, one-line errors) and writing a resolved
scenario description back (arrays inline, the top-level keys in the order of the reference).
"""

from __future__ import annotations

import os
import re
import stat
import sys
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from .._errors import ScenarioError
from .._keypath import escape

# The top-level keys of a scenario file (docs/scenario.md), in the order they are written.
TOP_LEVEL = (
    "name",
    "description",
    "t1",
    "seed",
    "constants",
    "output",
    "solver",
    "graph",
    "agents",
    "design",
    "initial",
    "control",
    "channel",
    "actuator",
    "limits",
)


# The largest input file read (documented in docs/scenario.md).
MAX_FILE_BYTES = 16 * 1024**2
# How many digits of an integer Python converts from text (`sys.get_int_max_str_digits`).
_LONG_INTEGER = re.compile(r"[0-9][0-9_]{4000,}")


def read_bytes(path: str | Path, source: str) -> bytes:
    """The bytes of the input file `path`, read only if it is a regular file of at most
    `MAX_FILE_BYTES`: a FIFO, a device or a directory is refused without blocking.

    **Arguments:**

    - `path`: the file.
    - `source`: its name in messages.

    **Returns:** the file's content; ScenarioError (one line) if it is no such file.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise ScenarioError(f"{escape(source)}: not a regular file ({_file_kind(info)})")
        if info.st_size > MAX_FILE_BYTES:
            raise ScenarioError(_too_large(source, info.st_size))
        fd = os.open(path, flags)
        with os.fdopen(fd, "rb") as file:
            if not stat.S_ISREG(os.fstat(file.fileno()).st_mode):
                raise ScenarioError(f"{escape(source)}: not a regular file")
            raw = file.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise ScenarioError(f"{escape(source)}: cannot read: {err.strerror}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(_too_large(source, len(raw)))
    return raw


def _file_kind(info: os.stat_result) -> str:
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(info.st_mode):
            return name
    return "not a file"


def _too_large(source: str, size: int) -> str:
    return (
        f"{escape(source)}: the file has {size} bytes; an input file may have at most "
        f"{MAX_FILE_BYTES} ({MAX_FILE_BYTES // 1024**2} MiB)"
    )


def read_document(path: str | Path) -> tuple[dict[str, Any], str]:
    """The parsed TOML of a scenario file and its text; ScenarioError if unreadable (see
    `read_bytes`)."""
    path = Path(path)
    source = str(path)
    raw = read_bytes(path, source)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError(
            f"{escape(source)}: not UTF-8 text (byte {err.start} is 0x{raw[err.start]:02x}); "
            "save it as UTF-8"
        ) from None
    return parse_text(text, source=source), text


def parse_text(text: str, *, source: str = "<scenario>") -> dict[str, Any]:
    """The parsed TOML of a scenario's text; ScenarioError if it is empty or not TOML."""
    source = escape(source)
    if text.startswith("\ufeff"):
        text = text[1:]
    if not text.strip():
        raise ScenarioError(
            f"{source}: the file is empty; a scenario needs t1, [graph], [agents], [design] "
            "and [initial] (mascot init writes a template)"
        )
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{source}: invalid TOML: {escape(str(err).splitlines()[0])}") from None
    except ValueError:  # an integer longer than Python converts from text
        match = _LONG_INTEGER.search(text)
        where = f" (line {text.count(chr(10), 0, match.start()) + 1})" if match else ""
        raise ScenarioError(
            f"{source}: invalid TOML: an integer of more than "
            f"{sys.get_int_max_str_digits()} digits{where}; numbers must be within the float64 "
            "range"
        ) from None
    except RecursionError:
        raise ScenarioError(
            f"{source}: invalid TOML: arrays or tables nested too deeply to read"
        ) from None


def spec_to_toml(spec: Mapping[str, Any]) -> str:
    """TOML text of a resolved scenario description (`Scenario.spec`), arrays written inline."""
    ordered = {k: spec[k] for k in TOP_LEVEL if k in spec}
    ordered.update({k: v for k, v in spec.items() if k not in ordered})
    text = _emit_table(_plain(ordered), [])
    tomllib.loads(text)  # the writer's own check: what we write must read back
    return text


def _emit_value(value) -> str:
    """A value as inline TOML."""
    if isinstance(value, dict):
        inner = ", ".join(f"{_key(k)} = {_emit_value(v)}" for k, v in value.items())
        return "{ " + inner + " }" if inner else "{}"
    if isinstance(value, list):
        return "[" + ", ".join(_emit_value(v) for v in value) + "]"
    return tomli_w.dumps({"v": value})[4:].strip()


def _key(k: str) -> str:
    """A key, quoted when it is not a bare TOML key."""
    return (
        k
        if k and k.replace("_", "").replace("-", "").isalnum() and k.isascii()
        else tomli_w.dumps({k: 0}).split(" = ")[0]
    )


def _emit_table(table: Mapping[str, Any], path: list[str]) -> str:
    """A table: its plain keys, then its sub-tables and arrays of tables as sections."""
    plain = {k: v for k, v in table.items() if not _is_section(v)}
    sections = {k: v for k, v in table.items() if _is_section(v)}
    lines = [f"{_key(k)} = {_emit_value(v)}" for k, v in plain.items()]
    out = "\n".join(lines) + ("\n" if lines else "")
    for k, v in sections.items():
        sub = path + [k]
        name = ".".join(_key(p) for p in sub)
        if isinstance(v, list):
            for item in v:
                out += f"\n[[{name}]]\n" + _emit_table(item, sub)
        else:
            out += f"\n[{name}]\n" + _emit_table(v, sub)
    return out


def _is_section(value) -> bool:
    """Whether `value` is written as a section (a table, or an array of tables)."""
    if isinstance(value, dict):
        return True
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _plain(value):
    """`value` with None entries dropped and NumPy scalars as Python numbers."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
