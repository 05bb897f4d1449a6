"""XLA settings that mascot's compiled loops depend on for their speed.

The closed loop is many small array operations inside one long ``while`` loop. XLA's newer
CPU fusion emitters compile such a loop about 1.5 times slower and run it no faster (Example 1:
2.9 s instead of 4.2 s of compilation, the third-order network 11 s instead of 17 s and 25 %
faster steps; see the README's Performance section), so mascot switches them off for the CPU
when it is imported before JAX has created its backends. A choice the user made in
``XLA_FLAGS`` always wins, and ``MASCOT_XLA_DEFAULTS=off`` leaves ``XLA_FLAGS`` (and
``PJRT_NPROC``, below) alone.
GPU compilation is not affected. It also runs the CPU client's kernels on one thread
(``PJRT_NPROC=1``, see :data:`ENV_DEFAULTS`) unless the user set ``PJRT_NPROC`` or ``NPROC``:
networks of thousands of agents run faster on all cores (10^4 agents on 2 cores: 1.4 s
instead of 2.1 s, with ``PJRT_NPROC=2``). Runs dominated by arithmetic rather than by the number of
operations (ensembles, networks of thousands of agents) are about 12 % faster with the default
emitters: ``MASCOT_XLA_DEFAULTS=off`` before the import restores them.

With jaxlib 0.8.1 and later it also switches off XLA's YNNPACK library fusions
(``--xla_cpu_experimental_ynn_fusion_type=``), which XLA uses for the reductions of batched
shapes: for mascot's small arrays the library calls cost more than the loops they replace
(Example 2, 16 ensemble members to t1 = 30: 10.2 s instead of 9.05 s; 10^4 agents: 1.2 s
instead of 1.4 s for the first 0.1 s). A single run's program contains none of them, and its
compiled program is the same with the flag. Each flag is added only for a jaxlib that knows it
(an unknown flag in ``XLA_FLAGS`` aborts the process): :data:`CPU_FLAGS` holds the first
version of each.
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
# kernels between threads; for mascot's loops (many kernels of microseconds each) running
# them in order on one thread is faster: Example 2 0.56 -> 0.46 s, and an explicit step of
# Example 1 that reads the output times 47 -> 24 us. Read by the client when it is created.
ENV_DEFAULTS = {"PJRT_NPROC": "1"}
# other names for the same setting: a user's value of any of them wins
_ENV_ALIASES = {"PJRT_NPROC": ("PJRT_NPROC", "NPROC")}


def _jaxlib_version() -> tuple[int, ...]:
    """The installed jaxlib's version as numbers (``0.10.2`` -> ``(0, 10, 2)``; a pre-release
    one below its release, ``0.8.1rc1`` -> ``(0, 8, 0)``), ``(0,)`` when it cannot be read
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
    """Add :data:`CPU_FLAGS` to ``XLA_FLAGS`` and set :data:`ENV_DEFAULTS` where the user has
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
    default where :func:`configure` set it and no backend has started yet. Returns whether it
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
    """The threads the CPU client runs compiled calls on: ``PJRT_NPROC`` (or ``NPROC``) where
    set, else every core (JAX's default)."""
    for name in _ENV_ALIASES["PJRT_NPROC"]:
        value = os.environ.get(name, "").strip()
        if value.isdigit() and int(value) > 0:
            return int(value)
    return cores()
