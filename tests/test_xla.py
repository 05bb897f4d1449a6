"""mascot's XLA defaults: added where the user chose nothing, never over a user's choice."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from mascot._runtime import _xla

FLAG = "--xla_cpu_use_fusion_emitters"
YNN = "--xla_cpu_experimental_ynn_fusion_type"


@pytest.fixture
def fresh(monkeypatch):
    """As if JAX had not created its backends yet, with no XLA_FLAGS of the user's."""
    monkeypatch.setattr(_xla, "_backends_started", lambda: False)
    monkeypatch.setattr(_xla, "_jaxlib_version", lambda: (0, 10, 2))
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.delenv("MASCOT_XLA_DEFAULTS", raising=False)
    for name in ("PJRT_NPROC", "NPROC"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(_xla, "_DEFAULTED", set())
    return monkeypatch


def test_flags_are_added_when_the_user_set_none(fresh):
    assert _xla.configure() == [f"{FLAG}=false", f"{YNN}=", "PJRT_NPROC=1"]
    assert os.environ["XLA_FLAGS"] == f"{FLAG}=false {YNN}="
    assert os.environ["PJRT_NPROC"] == "1"


@pytest.mark.parametrize("name", ["PJRT_NPROC", "NPROC"])
def test_a_user_thread_count_wins(fresh, name):
    fresh.setenv(name, "4")
    assert _xla.configure() == [f"{FLAG}=false", f"{YNN}="]
    assert os.environ[name] == "4"
    assert name == "PJRT_NPROC" or "PJRT_NPROC" not in os.environ


def test_an_ensemble_process_takes_every_core_unless_the_user_chose(fresh):
    cores = len(os.sched_getaffinity(0))
    _xla.configure()
    assert _xla.use_every_core() and os.environ["PJRT_NPROC"] == str(cores)
    assert not _xla.use_every_core()  # once
    fresh.setattr(_xla, "_DEFAULTED", set())
    fresh.setenv("PJRT_NPROC", "1")  # the user's own choice
    _xla.configure()
    assert not _xla.use_every_core() and os.environ["PJRT_NPROC"] == "1"


def test_client_threads_follow_the_thread_settings(fresh):
    assert _xla.client_threads() == len(os.sched_getaffinity(0))  # JAX's default: every core
    fresh.setenv("NPROC", "5")
    assert _xla.client_threads() == 5
    fresh.setenv("PJRT_NPROC", "3")
    assert _xla.client_threads() == 3


def test_too_late_for_every_core_once_a_backend_runs(fresh):
    _xla.configure()
    fresh.setattr(_xla, "_backends_started", lambda: True)
    assert not _xla.use_every_core() and os.environ["PJRT_NPROC"] == "1"


def test_other_user_flags_are_kept(fresh):
    fresh.setenv("XLA_FLAGS", "--xla_cpu_enable_fast_math=false")
    _xla.configure()
    assert os.environ["XLA_FLAGS"].split() == [
        "--xla_cpu_enable_fast_math=false",
        f"{FLAG}=false",
        f"{YNN}=",
    ]


def test_a_user_choice_of_the_same_flag_wins(fresh):
    fresh.setenv("XLA_FLAGS", f"{FLAG}=true {YNN}=individual_dot")
    assert _xla.configure() == ["PJRT_NPROC=1"]
    assert os.environ["XLA_FLAGS"] == f"{FLAG}=true {YNN}=individual_dot"


@pytest.mark.parametrize(
    ("version", "flags"),
    [
        ((0, 4, 30), []),
        ((0, 5, 1), []),
        ((0, 5, 3), [f"{FLAG}=false"]),
        ((0, 8, 0), [f"{FLAG}=false"]),
        ((0, 8, 1), [f"{FLAG}=false", f"{YNN}="]),
        ((0,), []),
    ],
)
def test_only_flags_the_installed_jaxlib_knows(fresh, version, flags):
    """An unknown flag in XLA_FLAGS aborts the process: jaxlib 0.5.1 does not know the fusion
    emitters flag, 0.8.0 not the YNNPACK one (checked by installing each version)."""
    fresh.setattr(_xla, "_jaxlib_version", lambda: version)
    assert _xla.configure() == [*flags, "PJRT_NPROC=1"]
    assert os.environ.get("XLA_FLAGS", "") == " ".join(flags)


def test_the_installed_jaxlib_version_is_read():
    import jaxlib

    assert _xla._jaxlib_version()[:2] == tuple(int(p) for p in jaxlib.__version__.split(".")[:2])


@pytest.mark.parametrize(
    ("text", "version"),
    [
        ("0.10.2", (0, 10, 2)),
        ("0.9.0.1", (0, 9, 0)),
        ("0.8.1rc1", (0, 8, 0)),
        ("0.5.3.dev20250101", (0, 5, 2)),
        ("0.7.0+cuda12", (0, 7, 0)),
        ("0.6", (0, 6)),
        ("nightly", (0,)),
    ],
)
def test_versions_are_parsed_with_pre_releases_before_their_release(monkeypatch, text, version):
    from importlib import metadata

    monkeypatch.setattr(metadata, "version", lambda name: text)
    assert _xla._jaxlib_version() == version


@pytest.mark.parametrize("off", ["off", "0", "false", "NO"])
def test_switched_off(fresh, off):
    fresh.setenv("MASCOT_XLA_DEFAULTS", off)
    assert _xla.configure() == []
    assert "XLA_FLAGS" not in os.environ
    assert "PJRT_NPROC" not in os.environ


def test_too_late_once_the_backends_exist(monkeypatch):
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.delenv("MASCOT_XLA_DEFAULTS", raising=False)
    monkeypatch.setattr(_xla, "_backends_started", lambda: True)
    assert _xla.configure() == []
    assert "XLA_FLAGS" not in os.environ


def test_importing_mascot_first_sets_the_flag_in_a_new_process():
    skip = ("XLA_FLAGS", "MASCOT_XLA_DEFAULTS", "PJRT_NPROC", "NPROC")
    env = {k: v for k, v in os.environ.items() if k not in skip}
    code = (
        "import os, mascot, jax; jax.numpy.ones(1).block_until_ready();"
        " print(os.environ['XLA_FLAGS'], os.environ['PJRT_NPROC'])"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    known = [flag for flag, first in _xla.CPU_FLAGS if _xla._jaxlib_version() >= first]
    assert out.stdout.split() == [*known, "1"]
