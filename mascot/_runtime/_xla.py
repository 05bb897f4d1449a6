"""XLA settings that mascot's compiled loops depend on for their speed (the reasons are in
docs/design.md).

`configure` runs when mascot is imported, before JAX has created its backends:

- it switches XLA's CPU fusion emitters off (`--xla_cpu_use_fusion_emitters=false`): the closed
  loop is many small array operations inside one long `while` loop, which the newer emitters
  compile more slowly and run no faster;
- it switches XLA's YNNPACK library fusions off (`--xla_cpu_experimental_ynn_fusion_type=`),
  which replace the reductions of batched shapes by library calls that cost more than the
  loops for mascot's small arrays;
- it runs the CPU client's kernels on one thread (`PJRT_NPROC=1`, `ENV_DEFAULTS`) unless the
  user set `PJRT_NPROC` or `NPROC`.

A choice the user made in `XLA_FLAGS` always wins, and `MASCOT_XLA_DEFAULTS=off` leaves
`XLA_FLAGS` and `PJRT_NPROC` alone. GPU compilation is not affected. Each flag is added only
for a jaxlib that knows it (an unknown flag in `XLA_FLAGS` aborts the process): `CPU_FLAGS`
holds the first version of each.
"""

from __future__ import annotations

import os
import re

# (flag, the first jaxlib that knows it)
CPU_FLAGS = (
    ("--xla_cpu_use_fusion_emitters=false", (0, 5, 3)),
    ("--xla_cpu_experimental_ynn_fusion_type=", (0, 8, 1)),
)

# One thread for the CPU client's task runner. XLA's CPU runtime runs a sequence of kernels
# that touches any buffer over 512 bytes as a dataflow graph on that runner, handing small
# kernels between threads; mascot's loops (many kernels of microseconds each) run faster in
# order on one thread. Read by the client when it is created.
ENV_DEFAULTS = {"PJRT_NPROC": "1"}
# other names for the same setting: a user's value of any of them wins
_ENV_ALIASES = {"PJRT_NPROC": ("PJRT_NPROC", "NPROC")}


def _jaxlib_version() -> tuple[int, ...]:
    """The installed jaxlib's version as numbers (`0.10.2` -> `(0, 10, 2)`; a pre-release
    one below its release, `0.8.1rc1` -> `(0, 8, 0)`), `(0,)` when it cannot be read
    (then no flag is added)."""
    from importlib import metadata

    try:
        text = metadata.version("jaxlib")
    except metadata.PackageNotFoundError:
        return (0,)
    found = re.match(r"(\d+)\.(\d+)(?:\.(\d+))?(.*)", text)
    if not found:
        return (0,)
    numbers = [int(g) for g in found.groups()[:3] if g is not None]
    if re.match(r"[.-]?(dev|rc|a|b|alpha|beta)", found.group(4)):
        numbers[-1] -= 1  # a pre-release comes before its release: 0.8.1rc1 < 0.8.1
    return tuple(numbers)


def _backends_started() -> bool:
    try:
        from jax._src import xla_bridge

        return bool(getattr(xla_bridge, "_backends", {}))
    except Exception:  # a JAX without this detail: assume the flags can still take effect
        return False


def configure() -> list[str]:
    """Add `CPU_FLAGS` to `XLA_FLAGS` and set `ENV_DEFAULTS` where the user has
    not set them; return what was added (empty when too late, switched off, or already
    chosen)."""
    if os.environ.get("MASCOT_XLA_DEFAULTS", "").strip().lower() in ("off", "0", "false", "no"):
        return []
    if _backends_started():
        return []
    current = os.environ.get("XLA_FLAGS", "")
    version = _jaxlib_version()
    added = [
        flag for flag, first in CPU_FLAGS if version >= first and flag.split("=")[0] not in current
    ]
    if added:
        os.environ["XLA_FLAGS"] = " ".join([current, *added]).strip()
    for name, value in ENV_DEFAULTS.items():
        if not any(alias in os.environ for alias in _ENV_ALIASES.get(name, (name,))):
            os.environ[name] = value
            added.append(f"{name}={value}")
            _DEFAULTED.add(name)
    return added


_DEFAULTED: set[str] = set()  # the ENV_DEFAULTS that configure() set (not the user)


def use_every_core() -> bool:
    """Let the CPU client run calls on every core, for a process that runs an ensemble (its
    workers run at once only on a client with a thread for each): undo the one-thread
    default where `configure` set it and no backend has started yet. Returns whether it
    did."""
    if "PJRT_NPROC" not in _DEFAULTED or _backends_started():
        return False
    os.environ["PJRT_NPROC"] = str(cores())
    _DEFAULTED.discard("PJRT_NPROC")
    return True


def cores() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def client_threads() -> int:
    """The threads the CPU client runs compiled calls on: `PJRT_NPROC` (or `NPROC`) where
    set, else every core (JAX's default)."""
    for name in _ENV_ALIASES["PJRT_NPROC"]:
        value = os.environ.get(name, "").strip()
        if value.isdigit() and int(value) > 0:
            return int(value)
    return cores()
