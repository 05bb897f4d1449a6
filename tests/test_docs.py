"""Every code block of README.md and docs/*.md runs.

Each fenced block carries a language, which decides what happens to it:

- `python`: run as written, in a new interpreter, in a temporary folder that holds a copy of
  the repository's `scenarios/`;
- `bash`, `sh`: run command by command (`bash -c`) in such a folder, with this interpreter's
  `mascot` and `python` first on the `PATH`. Every command must exit 0, or the code its comment
  names (`# exit code 3`). Changed before running, so that the suite stays short:
  - `pip install ...` is skipped (the package is installed), and so is `python -m pytest ...`
    (the Quick start's test command is this suite itself);
  - `mascot reproduce` without `--t1` gets `--t1 1`;
  - `mascot run FILE` and `mascot ensemble FILE` take the horizon from the file: its
    `t1 = ...` line is set to `t1 = 0.5` (in the temporary copy), and `--members N` becomes at
    most 4;
  - `python benchmarks/SCRIPT.py ...` runs as `python benchmarks/SCRIPT.py --help`: a
    measurement takes minutes to hours, so the test checks that the script starts;
- `toml`: parsed with `tomllib`; a complete scenario (one with `t1` and `[graph]`) is also
  validated with `mascot.scenario_from_text`;
- `text`: output samples and formulas, not run.

A block without a language, with another language, or indented instead of fenced, fails.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

PYTHON = {"python"}
SHELL = {"bash", "sh"}
TOML = {"toml"}
NOT_CODE = {"text"}
LANGUAGES = PYTHON | SHELL | TOML | NOT_CODE

SHORT_T1 = "1"  # mascot reproduce --t1
FILE_T1 = "0.5"  # t1 of a scenario file that mascot run / ensemble is given
MAX_MEMBERS = 4
TIMEOUT = 300  # seconds per command


@dataclass(frozen=True)
class Block:
    path: Path
    line: int  # 1-based line of the opening fence
    language: str
    text: str

    @property
    def name(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def blocks(path: Path) -> list[Block]:
    """The fenced blocks of a Markdown file."""
    out, lines = [], path.read_text().splitlines()
    k = 0
    while k < len(lines):
        line = lines[k]
        if line.startswith("```"):
            language, start, body = line[3:].strip(), k + 1, []
            k += 1
            while k < len(lines) and not lines[k].startswith("```"):
                body.append(lines[k])
                k += 1
            if k == len(lines):
                raise AssertionError(f"{path.name}:{start}: code block not closed")
            out.append(Block(path, start, language, "\n".join(body) + "\n"))
        k += 1
    return out


def indented_blocks(path: Path) -> list[int]:
    """Lines that open an indented code block (four spaces after a blank line, outside fences
    and lists)."""
    found, fenced, previous = [], False, ""
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and line.startswith("    ") and line.strip() and not previous.strip():
            found.append(number)
        previous = line
    return found


ALL = [b for path in DOCS for b in blocks(path)]


def _of(languages):
    return [pytest.param(b, id=b.name) for b in ALL if b.language in languages]


@pytest.fixture
def workdir(tmp_path):
    shutil.copytree(ROOT / "scenarios", tmp_path / "scenarios")
    bench = tmp_path / "benchmarks"
    bench.mkdir()
    for script in (ROOT / "benchmarks").glob("*.py"):
        shutil.copy(script, bench / script.name)
    return tmp_path


@pytest.fixture(scope="module")
def environment(tmp_path_factory):
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env["MASCOT_CACHE_DIR"] = str(tmp_path_factory.mktemp("compile_cache"))
    env["MPLBACKEND"] = "Agg"
    return env


# -- the blocks themselves -----------------------------------------------------------------


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_block_has_a_known_language(path):
    for b in blocks(path):
        assert b.language in LANGUAGES, (
            f"{b.name}: code block language {b.language!r}; use one of {sorted(LANGUAGES)}"
        )
    assert not indented_blocks(path), (
        f"{path.name}: indented code block at lines {indented_blocks(path)}; fence it instead"
    )


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_docs_name_no_machine_paths(path):
    text = path.read_text()
    for marker in ("/work/", "/home/", "/tmp/", "/Users/", "C:\\"):
        assert marker not in text, f"{path.name} names a path of some machine: {marker}"


@pytest.mark.parametrize("block", _of(PYTHON))
def test_python_block_runs(block, workdir, environment):
    script = workdir / "block.py"
    script.write_text(block.text)
    done = subprocess.run(
        [sys.executable, str(script)],
        cwd=workdir,
        env=environment,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    assert done.returncode == 0, f"{block.name} failed:\n{done.stdout}\n{done.stderr}"


@pytest.mark.parametrize("block", _of(TOML))
def test_toml_block_parses(block):
    data = tomllib.loads(block.text)
    if "t1" in data and "graph" in data:
        import mascot

        mascot.scenario_from_text(block.text, source=block.name)


# -- shell blocks --------------------------------------------------------------------------


def _split_comment(line: str) -> tuple[str, str]:
    """`(command, comment)`: the line cut at the first `#` outside quotes that starts a word."""
    quote = None
    for k, ch in enumerate(line):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (k == 0 or line[k - 1].isspace()):
            return line[:k].strip(), line[k + 1 :].strip()
    return line.strip(), ""


def commands(text: str) -> list[tuple[str, int]]:
    """`(command, expected exit code)` for each command of a shell block: continuation lines
    joined, comments dropped (`# exit code N` sets the expected code)."""
    joined: list[str] = []
    for line in text.splitlines():
        if joined and joined[-1].endswith("\\"):
            joined[-1] = joined[-1][:-1] + " " + line.strip()
        else:
            joined.append(line.strip())
    out = []
    for line in joined:
        command, comment = _split_comment(line)
        if command:
            code = re.search(r"exit code (\d+)", comment)
            out.append((command, int(code.group(1)) if code else 0))
    return out


def _shortened_file(words: list[str], workdir: Path) -> None:
    """Set `t1` of the scenario file a `mascot run` / `mascot ensemble` command names."""
    files = [w for w in words[2:] if w.endswith(".toml")]
    for name in files[:1]:
        path = workdir / name
        if path.exists():
            text = re.sub(r"(?m)^t1\s*=.*$", f"t1 = {FILE_T1}", path.read_text())
            path.write_text(text)


def prepared(part: str, workdir: Path) -> str | None:
    """The command to run for one part of a `&&` chain; None to skip it (see the module
    docstring)."""
    words = shlex.split(part)
    if not words:
        return None
    if words[0] == "pip" or words[:3] == ["python", "-m", "pip"]:
        return None
    if words[:3] == ["python", "-m", "pytest"]:
        return None
    if words[0] == "python" and len(words) > 1 and words[1].startswith("benchmarks/"):
        return shlex.join([*words[:2], "--help"])
    if words[0] == "mascot" and len(words) > 1:
        if words[1] == "reproduce" and "--t1" not in words:
            words += ["--t1", SHORT_T1]
        if words[1] in ("run", "ensemble") and "--t1" not in words:
            _shortened_file(words, workdir)
        if "--members" in words:
            k = words.index("--members") + 1
            words[k] = str(min(int(words[k]), MAX_MEMBERS))
    return shlex.join(words)


@pytest.mark.parametrize("block", _of(SHELL))
def test_shell_block_runs(block, workdir, environment):
    for command, expected in commands(block.text):
        parts = [p.strip() for p in command.split("&&")]
        for k, part in enumerate(parts):
            # prepared just before it runs: an earlier command may have written the file it names
            run = prepared(part, workdir)
            if run is None:
                continue
            want = expected if k == len(parts) - 1 else 0
            done = subprocess.run(
                ["bash", "-c", run],
                cwd=workdir,
                env=environment,
                capture_output=True,
                text=True,
                timeout=TIMEOUT,
            )
            assert done.returncode == want, (
                f"{block.name}: `{run}` exited {done.returncode}, expected {want}:\n"
                f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
            )
