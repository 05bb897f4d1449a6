"""Values of a scenario document replaced by key path: `design.c = 3`, `graph.n = 50`,
`initial.x0[0][1] = 0.5`. The command line's `--set` and the sweeps use it; the document is
validated as a whole afterwards, so an override gets the same checks and messages as the file.
"""

from __future__ import annotations

import copy
import re
import tomllib
from collections.abc import Iterable, Mapping
from typing import Any

from .._errors import ScenarioError
from .._keypath import show

__all__ = ["apply_overrides", "parse_assignment", "split_path"]

_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_-]*)((?:\[[0-9]+\])*)")
_INDEX = re.compile(r"\[([0-9]+)\]")


def split_path(path: str) -> list[str | int]:
    """The keys and list positions of a key path: `"agents.override[1].index"` ->
    `["agents", "override", 1, "index"]`. Raises `ScenarioError` for a malformed path."""
    if not isinstance(path, str) or not path:
        raise ScenarioError(f"{show(path)}: a key path is written table.key, e.g. design.c")
    parts: list[str | int] = []
    for segment in path.split("."):
        found = _SEGMENT.fullmatch(segment)
        if found is None:
            raise ScenarioError(
                f"{show(path)}: is not a key path (keys of letters, digits, _ and -, joined by "
                "'.', list positions as [k]), e.g. design.c or initial.x0[0][1]"
            )
        parts.append(found.group(1))
        parts.extend(int(k) for k in _INDEX.findall(found.group(2)))
    return parts


def parse_assignment(text: str) -> tuple[str, Any]:
    """`"design.c=3"` -> `("design.c", 3)`. The value is read as a TOML value (`3`, `0.5`,
    `true`, `[1, 2]`, `"ring"`, `{uniform = [0, 1]}`); a bare word that is no TOML value is
    taken as a string (`graph.generator=ring`)."""
    path, sep, value = text.partition("=")
    path, value = path.strip(), value.strip()
    if not sep or not path:
        raise ScenarioError(f"{show(text)}: write KEY=VALUE, e.g. design.c=3")
    split_path(path)
    if not value:
        raise ScenarioError(f"{path}: no value after '='")
    try:
        return path, tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.-]*", value):
            return path, value
        raise ScenarioError(
            f"{path}: {show(value)} is not a TOML value (a number, true/false, a quoted "
            "string, an array or an inline table)"
        ) from None


def apply_overrides(
    data: Mapping[str, Any], overrides: Mapping[str, Any] | Iterable[tuple[str, Any]]
) -> dict[str, Any]:
    """A copy of the scenario document `data` with each key path of `overrides` set to its
    value; tables on the way that the document lacks are created (the validation that follows
    refuses a key that does not exist).

    **Arguments:**

    - `data`: the parsed scenario document.
    - `overrides`: `{key path: value}` or `(key path, value)` pairs, applied in order.

    **Returns:** the new document; `data` is left as it is.

    **Raises:** `ScenarioError` `"{key path}: {problem}"` where a path runs through a value
    that is not a table or a list, or names a list position that does not exist.
    """
    out = copy.deepcopy(dict(data))
    items = overrides.items() if isinstance(overrides, Mapping) else overrides
    for path, value in items:
        parts = split_path(path)
        node: Any = out
        for depth, key in enumerate(parts[:-1]):
            node = _child(node, key, parts[depth + 1], path, parts[:depth])
        _set(node, parts[-1], copy.deepcopy(value), path, parts[:-1])
    return out


def _where(parts: list[str | int]) -> str:
    text = ""
    for p in parts:
        text += f"[{p}]" if isinstance(p, int) else (f".{p}" if text else p)
    return text or "(top level)"


def _child(node: Any, key: str | int, following: str | int, path: str, above: list) -> Any:
    if isinstance(key, int):
        if not isinstance(node, list) or not 0 <= key < len(node):
            size = f"a list of {len(node)}" if isinstance(node, list) else "not a list"
            raise ScenarioError(f"{path}: {_where(above)} is {size}; no position [{key}]")
        return node[key]
    if not isinstance(node, dict):
        raise ScenarioError(f"{path}: {_where(above)} is not a table, so it has no key {key!r}")
    if key not in node:
        node[key] = [] if isinstance(following, int) else {}
    return node[key]


def _set(node: Any, key: str | int, value: Any, path: str, above: list) -> None:
    if isinstance(key, int):
        if not isinstance(node, list) or not 0 <= key < len(node):
            size = f"a list of {len(node)}" if isinstance(node, list) else "not a list"
            raise ScenarioError(f"{path}: {_where(above)} is {size}; no position [{key}]")
        node[key] = value
        return
    if not isinstance(node, dict):
        raise ScenarioError(f"{path}: {_where(above)} is not a table, so it has no key {key!r}")
    node[key] = value
