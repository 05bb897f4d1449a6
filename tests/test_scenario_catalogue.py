"""A catalogue of bad scenario files (tests/bad_scenarios/): each is refused with a one-line
error naming the file, the key path and the problem; the CLI exits with code 2, prints no
traceback and writes nothing. Files whose only fault is a failing assumption of the paper make
``mascot check`` exit with code 1 instead."""

import json
import os
import subprocess
import sys

import pytest
from helpers import BAD_SCENARIOS, ROOT, run_cli

import mascot
from mascot._scenario._load import load_scenario

# file stem -> (key path, a fragment of the message)
CASES = {
    "broken_toml": ("invalid TOML", "line 2"),
    "empty": ("the file is empty", "mascot init"),
    "not_utf8": ("not UTF-8 text", "byte 11 is 0xe9"),
    "unknown_key": ("tt1", "unknown key; allowed here: name, description, t1"),
    "unknown_key_design": ("design.cc", "unknown key"),
    "wrong_type_t1": ("t1", "must be a number, got string 'ten'"),
    "wrong_type_edges": ("graph.edges", "must be a list of [j, i] or [j, i, weight]"),
    "wrong_type_agents": ("agents", "must be a table [agents] or an array of tables"),
    "missing_t1": ("t1", "missing (required)"),
    "x0_rows": ("initial.x0", "must be a list of 3 rows (one per agent)"),
    "x0_columns": ("initial.x0[1]", "must have 2 entries, got 3"),
    "phi_widths": ("agents.phi[1]", "has 2 entries but agents.phi[0] has 1"),
    "gains_length": ("agents.gains", "must be a list of 2 entries"),
    "lambda_length": ("design.lambda", "must have 2 entries, got 1"),
    "agents_count": ("agents.count", "is 4 but the graph has n = 3 agents"),
    "solver_method": ("solver.method", "is 'lsoda'; one of auto, rosenbrock, multirate"),
    "solver_explicit": ("solver.explicit", "is 'RK45'; one of DOPRI5, DOP853"),
    "solver_fraction": ("solver.fraction", "applies to method = 'multirate' only, not 'auto'"),
    "solver_shares": ("solver", "need 0 < fraction < capacity <= 1, got fraction = 0.3"),
    "nan_gain": ("design.c[0]", "must be finite, got nan"),
    "inf_initial": ("initial.x0[0][0]", "must be finite, got inf"),
    "zero_c": ("design.c[0]", "must be > 0, got 0.0"),
    "negative_mu": ("design.mu[0]", "must be > 0, got -0.5"),
    "t1_zero": ("t1", "must be > 0, got 0.0"),
    "t1_negative": ("t1", "must be > 0, got -2.0"),
    "no_spanning_tree": ("graph", "no directed spanning tree, which Theorem 1 requires"),
    "two_roots": ("graph", "agents 1, 2 have no neighbour"),
    "self_loop": ("graph.edges[3]", "[2, 2] is a self-loop"),
    "zero_weight": ("graph.edges[0][2]", "weight 0.0 of edge 1 -> 2"),
    "negative_weight": ("graph.edges[1][2]", "weight -1.5 of edge 2 -> 3"),
    "duplicate_edge": ("graph.edges[3]", "duplicate edge 2 -> 3: also graph.edges[1]"),
    "edge_out_of_range": ("graph.edges[2][1]", "agent 7 is out of range; agents are numbered 1..3"),
    "override_out_of_range": ("agents.override[0].index", "agent 9 is out of range"),
    "adjacency_diagonal": ("graph.adjacency[1][1]", "a self-loop"),
    "unknown_generator": ("graph.generator", "unknown generator 'tree'"),
    "lambda_complex": ("design.lambda", "got -1-2j, -1+2j"),
    "lambda_positive_root": ("design.lambda", "s^2 + 2 s - 1 must all be negative real"),
    "zero_gain": ("agents.gains[0]", "g_1 is 0 for agent 1"),
    "zero_gain_expression": ("agents.gains[1]", "g_2 = 'i - 2' is 0 for agent 2"),
    "known_gain_mismatch": ("design.known_gains[0]", "a known gain must be the plant's gain"),
    "unbounded_disturbance": ("agents.tau[1]", "is inf at t = 0.5 for agent 1"),
    "epsilon_not_positive": ("design.epsilon", "must be positive and finite"),
    "unknown_name": ("agents.phi[1][0]", "unknown name 'foo'"),
    "attribute_access": ("agents.phi[1][0]", "attribute access 'x1.real' is not allowed"),
    "attribute_dunder": ("agents.phi[1][0]", "attribute access 'x1.__class__' is not allowed"),
    "subscript": ("agents.phi[1][0]", "subscript 'x1[0]' is not allowed"),
    "call_not_allowed": ("agents.phi[1][0]", "unknown function 'open'"),
    "dunder_import": ("agents.phi[1][0]", "dunder name '__import__' is not allowed"),
    "dunder_name": ("agents.phi[1][0]", "dunder name '__builtins__' is not allowed"),
    "lambda_expression": ("agents.phi[1][0]", "lambda 'lambda: x1' is not allowed"),
    "comprehension": ("agents.phi[1][0]", "list comprehension"),
    "fstring": ("agents.phi[1][0]", "f-string"),
    "walrus": ("agents.phi[1][0]", "assignment expression (:=)"),
    "keyword_argument": ("agents.phi[1][0]", "keyword argument 'x' in call of 'sin'"),
    "huge_expression": ("agents.phi[1][0]", "characters long"),
    "deep_nesting": ("agents.phi[1][0]", "nests deeper than 100 levels"),
    "strict_feedback": ("agents.phi[0][0]", "phi_1 may depend on x1..x1 only"),
    "regressor_uses_time": ("agents.phi[1][0]", "uses t, but a regressor phi_2"),
    "parameter_reserved": ("agents.parameters.x1", "is reserved"),
    "unknown_kind": ("agents.kind", "unknown agent kind 'pendulum'"),
    "random_without_seed": ("initial.x0", "a random value needs a seed"),
    "output_too_large": ("output.points", "GiB"),
}
# Files whose only fault is an assumption of the paper: mascot check reports it (exit 1).
ASSUMPTION_CASES = {
    "no_spanning_tree": "Theorem 1 (spanning tree)",
    "two_roots": "Theorem 1 (spanning tree)",
    "lambda_complex": "eq. (2) (roots of the lambda polynomial)",
    "lambda_positive_root": "eq. (2) (roots of the lambda polynomial)",
    "zero_gain": "Assumption 1",
    "zero_gain_expression": "Assumption 1",
    "unbounded_disturbance": "Assumption 1",
    "epsilon_not_positive": "epsilon (after eq. (5))",
}
# A representative handful also goes through a separate `mascot` process.
SUBPROCESS_CASES = ("broken_toml", "dunder_import", "no_spanning_tree")


def test_the_catalogue_is_complete():
    files = sorted(p.stem for p in BAD_SCENARIOS.glob("*.toml"))
    assert files == sorted(CASES)
    assert len(files) >= 30
    assert set(ASSUMPTION_CASES) <= set(CASES)


def test_the_base_of_the_catalogue_is_valid():
    text = (BAD_SCENARIOS / "valid_base.toml.txt").read_text(encoding="utf-8")
    assert mascot.scenario_from_text(text, source="base").network.n == 3


@pytest.mark.parametrize("name", sorted(CASES))
def test_loader_refuses(name):
    path = BAD_SCENARIOS / f"{name}.toml"
    key, fragment = CASES[name]
    with pytest.raises(mascot.ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: {key}"), message
    assert fragment in message, message


@pytest.mark.parametrize("name", sorted(CASES))
def test_cli_run_refuses_with_one_line_and_writes_nothing(name, tmp_path, capsys):
    out = tmp_path / "out"
    code, stdout, stderr = run_cli(["run", BAD_SCENARIOS / f"{name}.toml", "--out", out], capsys)
    assert code == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mascot: error: "), stderr
    assert CASES[name][1] in lines[0]
    assert "Traceback" not in stderr + stdout
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", sorted(CASES))
def test_cli_check(name, capsys):
    code, stdout, stderr = run_cli(["check", BAD_SCENARIOS / f"{name}.toml"], capsys)
    if name in ASSUMPTION_CASES:
        assert code == 1, stdout + stderr
        assert f"[FAIL] {ASSUMPTION_CASES[name]}: {CASES[name][0]}" in stdout
        assert "result: 1 failed" in stdout or "failed:" in stdout
        assert stderr == ""
    else:
        assert code == 2, stdout + stderr
        assert len(stderr.strip().splitlines()) == 1 and stdout == ""


def test_expressions_never_execute_anything(tmp_path, capsys, monkeypatch):
    """An expression that would run a command if evaluated is refused, and nothing runs."""
    monkeypatch.chdir(tmp_path)
    marker = tmp_path / "pwned"
    base = (BAD_SCENARIOS / "valid_base.toml.txt").read_text(encoding="utf-8")
    attacks = [
        f"__import__('os').system('touch {marker}')",
        f"open('{marker}', 'w')",
        "().__class__.__base__.__subclasses__()",
        f"(lambda: __import__('os').system('touch {marker}'))()",
        "eval('1')",
        "exec('x = 1')",
        "compile('1', 'f', 'eval')",
        "globals()",
    ]
    for attack in attacks:
        text = base.replace('"x1*sin(x2)"', json.dumps(attack))
        path = tmp_path / "attack.toml"
        path.write_text(text, encoding="utf-8")
        code, stdout, stderr = run_cli(["check", path], capsys)
        assert code == 2 and "agents.phi[1][0]" in stderr, (attack, stderr)
    assert not marker.exists()


def _cli_env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["MASCOT_CACHE_DIR"] = "off"
    return env


def test_a_separate_mascot_process_exits_2_without_traceback(tmp_path):
    procs = {}
    for name in SUBPROCESS_CASES:
        out = tmp_path / name
        procs[name] = (
            out,
            subprocess.Popen(
                [sys.executable, "-m", "mascot._cli", "run", str(BAD_SCENARIOS / f"{name}.toml")]
                + ["--out", str(out)],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                env=_cli_env(),
                cwd=tmp_path,
            ),
        )
    for name, (out, proc) in procs.items():
        stdout, stderr = proc.communicate(timeout=300)
        assert proc.returncode == 2, (name, stderr)
        lines = stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("mascot: error: "), (name, stderr)
        assert CASES[name][1] in lines[0]
        assert "Traceback" not in stderr and stdout == ""
        assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []
