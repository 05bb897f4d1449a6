"""The command line against hostile arguments and output places: one-line argument errors,
range-checked numbers, escaped echoes, the output folder's rules (writable before the run, no
clobbering, `--force` only on mascot's folders and never on the input, leftovers removed,
umask modes), SIGTERM, and errors on helper threads that end the command instead of hanging."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from helpers import run_cli

import mascot
from mascot._io import MARKER
from mascot._version import __version__

TINY = """\
name = "tiny"
t1 = 0.2

[graph]
generator = "ring"
n = 2

[agents]
phi = [["x1"]]
gains = ["1.0"]
theta = ["0.3"]

[design]
c = 2.0
mu = 1.0
rho = 1.0
lambda = [1.0]

[initial]
x0 = [[1.0], [-1.0]]
"""

# Runs `mascot ARGS` after an injection chosen by its first argument.
WRAPPER = """\
import os, signal, sys, time
from pathlib import Path

mode, flag = sys.argv[1], Path(sys.argv[2])
if mode == "compile-ahead":
    from mascot._runtime import _compile

    init = _compile.CompileAhead.__init__

    def failing(self, call, kind, *, lead=False):
        def boom():
            raise RuntimeError("injected failure of the compile-ahead thread")

        init(self, boom, kind, lead=lead)

    _compile.CompileAhead.__init__ = failing
elif mode == "preload":
    from mascot._runtime import _preload

    def boom(name):
        raise RuntimeError("injected failure of the preload thread")

    _preload.Preload._import = staticmethod(boom)
elif mode == "hold-while-writing":
    from mascot import _io

    def held(*args, **kwargs):
        flag.write_text("writing")
        time.sleep(120)

    _io._write_dataset = held
sys.argv = ["mascot", *sys.argv[3:]]
from mascot._cli import entry

entry()
"""


def scenario(tmp_path: Path, text: str = TINY, name: str = "tiny.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mascot: error: ") and "Traceback" not in err
    return lines[0]


def hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def mascot_command(tmp_path: Path, mode: str, *args) -> list[str]:
    wrapper = tmp_path / "wrapper.py"
    wrapper.write_text(WRAPPER, encoding="utf-8")
    return [sys.executable, str(wrapper), mode, str(tmp_path / "flag"), *map(str, args)]


# -- argument errors and numbers --------------------------------------------------------------


def test_version(capsys):
    code, out, err = run_cli(["--version"], capsys)
    assert code == 0 and out == f"mascot {__version__}\n" and err == ""


@pytest.mark.parametrize(
    "argv, needle",
    [
        ([], "required: COMMAND"),
        (["bogus"], "invalid choice"),
        (["run"], "required"),
        (["run", "{s}", "--out", "{o}", "--no-such-option"], "unrecognized"),
        (["ensemble", "{s}", "--out", "{o}", "--members", "0"], "--members"),
        (["ensemble", "{s}", "--out", "{o}", "--members", "1000001"], "1,000,000"),
        (["ensemble", "{s}", "--out", "{o}", "--members", "2.5"], "--members"),
        (["ensemble", "{s}", "--out", "{o}", "--members", "2", "--seed", str(2**70)], "--seed"),
        (["ensemble", "{s}", "--out", "{o}", "--members", "2", "--seed", "-1"], "--seed"),
        (["ensemble", "{s}", "--out", "{o}", "--members", "9" * 5000], "--members"),
        (["run", "{s}", "--out", "{o}", "--seed", str(2**63)], "--seed"),
        (["run", "{s}", "--out", "{o}", "--t1", "inf"], "--t1"),
        (["run", "{s}", "--out", "{o}", "--t1", "1e400"], "--t1"),
        (["reproduce", "--out", "{o}", "--t1", "-1"], "--t1"),
        (["reproduce", "--out", "{o}", "--t1", "nan"], "--t1"),
        (["reproduce", "--out", "{o}", "--rtol", "1e-300"], "at least"),
        (["reproduce", "--out", "{o}", "--rtol", "0"], "--rtol"),
        (["reproduce", "--out", "{o}", "--atol", "-1e-9"], "--atol"),
    ],
)
def test_argument_errors_are_one_line_and_exit_2(tmp_path, capsys, argv, needle):
    path, out = scenario(tmp_path), tmp_path / "out"
    argv = [a.format(s=path, o=out) for a in argv]
    code, stdout, err = run_cli(argv, capsys)
    assert code == 2 and stdout == ""
    assert needle in one_line(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.toml"]


def test_the_numbers_in_range_are_accepted():
    from mascot._cli import _common

    assert _common.seed(str(2**63 - 1)) == 2**63 - 1 and _common.members("1") == 1
    assert _common.positive_float("1e-3") == 1e-3
    assert _common.relative_tolerance("1e-12") == 1e-12
    assert _common.absolute_tolerance("1e-20") == 1e-20


# -- escaped echoes, no markup ----------------------------------------------------------------


def test_a_file_name_with_control_characters_is_echoed_escaped(tmp_path, capsys):
    path = scenario(tmp_path, "t1 = [", name="a\nb\x1b[31mc.toml")
    code, _, err = run_cli(["check", path], capsys)
    assert code == 2
    line = one_line(err)
    assert "\x1b" not in err and "\\n" in line and "\\x1b[31m" in line


def test_a_name_with_a_line_break_is_one_escaped_line(tmp_path, capsys):
    path = scenario(tmp_path, TINY.replace('"tiny"', '"a\\nmascot: error: forged\\u001b[31m"'))
    code, _, err = run_cli(["run", path, "--out", tmp_path / "out", "--quiet"], capsys)
    assert code == 2 and "\x1b" not in err
    one_line(err)
    assert not (tmp_path / "out").exists()


def test_check_shows_a_description_with_escape_sequences_escaped(tmp_path, capsys):
    text = TINY.replace('"tiny"', '"tiny"\ndescription = "bell\\u0007 red\\u001b[31m"')
    code, stdout, err = run_cli(["check", scenario(tmp_path, text)], capsys)
    assert code == 0, err
    assert "\x1b" not in stdout and "\x07" not in stdout
    assert "bell\\x07 red\\x1b[31m" in stdout


def test_a_name_is_never_read_as_markup(tmp_path, capsys):
    name = "[/] [bold]x[/bold] :smile: {task.total}"
    path = scenario(tmp_path, TINY.replace('"tiny"', f'"{name}"'))
    out = tmp_path / "out"
    code, stdout, err = run_cli(["run", path, "--out", out], capsys)
    assert code == 0, err
    assert name in stdout and name in err and "Traceback" not in err
    assert mascot.read_results(out)[1]["name"] == name


def test_the_console_and_the_progress_bar_show_text_as_it_is(capsys):
    from mascot._cli._common import Progress, console

    text = "[/] [red]x\x1b[31m :smile: {task.total}\nnext"
    shown = "[/] [red]x\\x1b[31m :smile: {task.total}\\nnext"
    console().print(text)
    assert capsys.readouterr().err == shown + "\n"
    progress = Progress(text, 1.0, quiet=False)
    try:
        label = progress.bar.columns[0].render(progress.bar.tasks[0])
    finally:
        progress.close()
    assert label.plain == shown


# -- the output folder ------------------------------------------------------------------------


def read_only_folder(tmp_path: Path) -> Path:
    """A folder this user cannot create folders in (root may write in any other)."""
    if os.geteuid() != 0:
        folder = tmp_path / "ro"
        folder.mkdir()
        folder.chmod(0o555)
        return folder
    try:
        os.rmdir(tempfile.mkdtemp(dir="/sys"))
    except OSError:
        return Path("/sys")
    pytest.skip("no folder this user cannot write to")


def test_a_read_only_parent_fails_before_the_simulation(tmp_path, capsys, monkeypatch):
    def never(self, **kwargs):
        raise AssertionError("simulated although the output cannot be written")

    monkeypatch.setattr(mascot.Scenario, "simulate", never)
    parent = read_only_folder(tmp_path)
    try:
        code, _, err = run_cli(
            ["run", scenario(tmp_path), "--out", parent / "out", "--quiet"], capsys
        )
    finally:
        if parent != Path("/sys"):
            parent.chmod(0o755)
    assert code == 2 and "cannot be written" in one_line(err)
    assert not (parent / "out").exists()


def test_force_never_replaces_the_input_nor_a_folder_mascot_did_not_write(tmp_path, capsys):
    path = scenario(tmp_path)
    code, _, err = run_cli(["run", path, "--out", tmp_path, "--quiet", "--force"], capsys)
    assert code == 2 and "contains the input" in one_line(err)
    own = tmp_path / "mine"
    own.mkdir()
    inner = scenario(own)
    (own / MARKER).write_text("")  # even a folder mascot wrote, once it holds the input
    code, _, err = run_cli(["run", inner, "--out", own, "--quiet", "--force"], capsys)
    assert code == 2 and "contains the input" in one_line(err)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    code, _, err = run_cli(["run", path, "--out", other, "--quiet", "--force"], capsys)
    assert code == 2 and "not written by mascot" in one_line(err)
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]
    assert sorted(p.name for p in own.iterdir()) == [MARKER, "tiny.toml"]
    assert hidden(tmp_path) == []


@pytest.mark.parametrize("umask, folder, file", [(0o022, 0o755, 0o644), (0o027, 0o750, 0o640)])
def test_the_modes_follow_the_umask(tmp_path, capsys, umask, folder, file):
    previous = os.umask(umask)
    try:
        code, _, err = run_cli(
            ["run", scenario(tmp_path), "--out", tmp_path / "out", "--quiet"], capsys
        )
    finally:
        os.umask(previous)
    assert code == 0, err
    out = tmp_path / "out"
    assert out.stat().st_mode & 0o777 == folder
    files = list(out.iterdir())
    assert MARKER in {p.name for p in files}
    assert {p.name: p.stat().st_mode & 0o777 for p in files} == {p.name: file for p in files}


def test_leftovers_of_a_killed_run_are_removed_by_the_next(tmp_path, capsys):
    dead = subprocess.Popen([sys.executable, "-c", ""])
    dead.wait()
    for stale in (f".out.tmp-{dead.pid}-abcd1234", f".out.old-{dead.pid}-ef567890"):
        (tmp_path / stale).mkdir()
        (tmp_path / stale / "trajectory.nc").write_text("half")
    live = tmp_path / ".out.tmp-1-inuse123"  # process 1 is alive: its folder is in use
    live.mkdir()
    code, _, err = run_cli(["run", scenario(tmp_path), "--out", tmp_path / "out"], capsys)
    assert code == 0, err
    assert hidden(tmp_path) == [live.name]


def test_two_concurrent_runs_to_one_empty_folder(tmp_path):
    """Both start with an empty `--out`; one writes it, the other exits 2 and says why."""
    path, out = scenario(tmp_path), tmp_path / "out"
    out.mkdir()
    command = [sys.executable, "-m", "mascot._cli", "run", str(path), "--out", str(out)]
    procs = [
        subprocess.Popen(command + ["--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        for _ in range(2)
    ]
    results = [(p.wait(timeout=180), p.stderr.read().decode()) for p in procs]
    for p in procs:
        p.stdout.close()
        p.stderr.close()
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    loser = next(err for code, err in results if code == 2)
    line = one_line(loser)
    assert "another process" in line or "not empty" in line
    assert mascot.read_results(out)[1]["complete"] is True
    assert hidden(tmp_path) == []


# -- SIGTERM ----------------------------------------------------------------------------------


def test_sigterm_while_writing_removes_the_temporary_folder(tmp_path, capsys, monkeypatch):
    """In the process: SIGTERM is handled as SIGINT is, and `main` returns 143."""

    def terminated(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(30)  # the handler interrupts the sleep

    monkeypatch.setattr("mascot._io._write_dataset", terminated)
    before = signal.getsignal(signal.SIGTERM)
    started = time.monotonic()
    code, _, err = run_cli(["run", scenario(tmp_path), "--out", tmp_path / "out"], capsys)
    assert code == 143 and "terminated" in err and "Traceback" not in err
    assert time.monotonic() - started < 25
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.toml"]
    assert signal.getsignal(signal.SIGTERM) is before  # restored when `main` returns


def test_sigterm_from_outside_during_a_run(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        mascot_command(tmp_path, "hold-while-writing", "run", scenario(tmp_path), "--out", out),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 120
    while not (tmp_path / "flag").exists() and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.1)
    assert [p.name for p in tmp_path.glob(".out.tmp-*")]  # it is writing now
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 143
    err = proc.stderr.read().decode()
    proc.stderr.close()
    assert "terminated" in err and "Traceback" not in err
    assert not out.exists() and hidden(tmp_path) == []


# -- errors on helper threads -----------------------------------------------------------------


@pytest.mark.parametrize(
    "mode, needle",
    [
        ("compile-ahead", "failure of the compile-ahead thread"),
        ("preload", "failure of the preload thread"),
    ],
)
def test_an_error_on_a_helper_thread_ends_the_command(tmp_path, mode, needle):
    out = tmp_path / "out"
    command = mascot_command(tmp_path, mode, "run", scenario(tmp_path), "--out", out, "--quiet")
    proc = subprocess.run(command, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, proc.stderr
    assert needle in one_line(proc.stderr)
    assert not out.exists() and hidden(tmp_path) == []
