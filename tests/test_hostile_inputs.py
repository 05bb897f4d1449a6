"""Random hostile scenario files through the command line, in this process: a valid document
mutated at random places with wrong types, extreme numbers (huge integers, 1e308, 5e-324,
negative zero, nan, inf) and odd strings (control characters, escape sequences, non-ASCII
lookalikes, very long text), and keys with such names added. Whatever the file, `mascot check`
and `mascot run` exit with 0, 1, 2 or 3, never print a traceback, and an exit code of 2 comes
with exactly one line on stderr and nothing written."""

import contextlib
import copy
import tempfile
import tomllib
from pathlib import Path

import tomli_w
from helpers import BAD_SCENARIOS, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

BASE = tomllib.loads((BAD_SCENARIOS / "valid_base.toml.txt").read_text(encoding="utf-8"))
# Simulations are few and short: a run with a horizon of 1 ms, at most this many per session
# (each compiles the controller once).
MAX_SIMULATIONS = 2
_simulations = [0]

ODD_TEXT = [
    "",
    " ",
    "a\nmascot: error: forged",
    "\x1b[31mred\x1b[0m",
    "\x00",
    "\u202eevil",
    "[/]",
    "[bold]x[/bold]",
    "ｘ１",
    "x\u2028y",
    "9**9**9**9",
    "1e308*1e308",
    "x1" * 3000,
    "é",
    "ring",
    "custom",
    "exponential",
    "auto",
]
EXTREME_NUMBERS = [
    10**400,
    -(10**400),
    2**63,
    2**64,
    -(2**63),
    1e308,
    -1e308,
    5e-324,
    -0.0,
    0,
    -1,
    float("nan"),
    float("inf"),
    float("-inf"),
    10**30,
]

scalars = st.one_of(
    st.sampled_from(EXTREME_NUMBERS),
    st.sampled_from(ODD_TEXT),
    st.integers(-(10**30), 10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=20),
)
values = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(st.sampled_from(["kind", "uniform", "a", "x1"]), inner, max_size=3)
    ),
    max_leaves=8,
)
keys = st.one_of(st.sampled_from(ODD_TEXT[:10]), st.text(min_size=1, max_size=12))


def _places(doc, path=()):
    """Every (container, key) of the document, tables and arrays alike."""
    items = doc.items() if isinstance(doc, dict) else enumerate(doc)
    for key, value in items:
        yield path + (key,)
        if isinstance(value, dict | list):
            yield from _places(value, path + (key,))


PLACES = sorted(_places(BASE), key=repr)


def _at(doc, path):
    for key in path:
        doc = doc[key]
    return doc


TABLE_PATHS = [()] + [p for p in PLACES if isinstance(_at(BASE, p), dict)]

mutations = st.lists(
    st.one_of(
        st.tuples(st.just("set"), st.sampled_from(PLACES), values),
        st.tuples(st.just("add"), st.sampled_from(TABLE_PATHS), st.tuples(keys, values)),
        st.tuples(st.just("delete"), st.sampled_from(PLACES), st.none()),
        st.tuples(
            st.just("add"),
            st.just(()),
            st.tuples(st.sampled_from(["solver", "output", "limits", "seed", "t1"]), values),
        ),
    ),
    min_size=1,
    max_size=3,
)


def mutate(plan):
    doc = copy.deepcopy(BASE)
    for action, path, arg in plan:
        try:
            container = _at(doc, path[:-1]) if action != "add" else _at(doc, path)
        except (KeyError, IndexError, TypeError):
            continue
        if action == "set" and isinstance(container, dict | list):
            with contextlib.suppress(IndexError, TypeError):
                container[path[-1]] = arg
        elif action == "delete" and isinstance(container, dict):
            container.pop(path[-1], None)
        elif action == "add" and isinstance(container, dict):
            container[arg[0]] = arg[1]
    return doc


def _write(doc, folder: Path) -> Path | None:
    try:
        text = tomli_w.dumps(doc)
    except (TypeError, ValueError):  # e.g. an array of mixed tables and values
        return None
    path = folder / "hostile.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _assert_clean(code, stdout, stderr, argv):
    assert code in (0, 1, 2, 3), (argv, code, stderr)
    assert "Traceback" not in stderr + stdout, stderr
    if code == 2:
        lines = stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("mascot: error: "), stderr


@settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(mutations, st.integers(0, 9))
def test_hostile_documents_exit_cleanly(capsys, plan, dice):
    doc = mutate(plan)
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        path = _write(doc, folder)
        if path is None:
            return
        code, stdout, stderr = run_cli(["check", path], capsys)
        _assert_clean(code, stdout, stderr, "check")
        out = folder / "out"
        if code == 2:
            # Refused by check: run refuses it the same way, before simulating, writing nothing.
            code, stdout, stderr = run_cli(["run", path, "--out", out], capsys)
            _assert_clean(code, stdout, stderr, "run")
            assert code == 2 and not out.exists()
        elif dice == 0 and _simulations[0] < MAX_SIMULATIONS and isinstance(doc, dict):
            doc["t1"] = 1e-3
            doc["output"] = {"points": 2}
            path = _write(doc, folder)
            if path is not None:
                _simulations[0] += 1
                code, stdout, stderr = run_cli(["run", path, "--out", out], capsys)
                _assert_clean(code, stdout, stderr, "run")
                if code == 2:
                    assert not out.exists()
