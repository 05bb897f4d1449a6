"""A catalogue of bad scenario files (tests/bad_scenarios/): each is refused with a one-line
error naming the file, the key path and the problem; the CLI exits with code 2, prints no
traceback and writes nothing. Files whose only fault is a failing assumption of the paper make
``mascot check`` exit with code 1 instead."""

import json
import os
import re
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
    # Numbers out of range are refused before any conversion.
    "huge_int_t1": ("t1", "must be at most 1.798e+308 in magnitude, got an integer of about 401"),
    "huge_int_seed": ("seed", "must be at most 2**63 - 1 in magnitude"),
    "huge_int_gain": ("design.c[0]", "must be at most 1.798e+308 in magnitude"),
    "huge_int_edge_end": ("graph.edges[2][1]", "must be at most 2**63 - 1 in magnitude"),
    "huge_int_negative_edge_end": ("graph.edges[2][1]", "an integer of about 401 digits"),
    "huge_int_weight": ("graph.edges[2][2]", "must be at most 1.798e+308 in magnitude"),
    "huge_int_n": ("graph.n", "must be at most 2**63 - 1 in magnitude"),
    "huge_int_points": ("output.points", "must be at most 2**63 - 1 in magnitude"),
    "huge_int_times": ("output.times[1]", "must be at most 1.798e+308 in magnitude"),
    "huge_int_constant": ("constants.a", "must be at most 1.798e+308 in magnitude"),
    "huge_int_lambda": ("design.lambda[1]", "must be at most 1.798e+308 in magnitude"),
    "huge_int_root_gamma": ("design.root_gamma", "must be at most 1.798e+308 in magnitude"),
    "huge_int_x0": ("initial.x0[0][0]", "must be at most 1.798e+308 in magnitude"),
    "huge_int_plant_gain": ("agents.gains[0]", "must be at most 1.798e+308 in magnitude"),
    "huge_int_theta": ("agents.theta[0]", "must be at most 1.798e+308 in magnitude"),
    "huge_int_random_seed": ("graph.seed", "must be at most 2**63 - 1 in magnitude"),
    "huge_int_centre": ("graph.centre", "must be at most 2**63 - 1 in magnitude"),
    "huge_int_adjacency": ("graph.adjacency[1][2]", "must be at most 1.798e+308 in magnitude"),
    "huge_int_override_index": ("agents.override[0].index", "must be at most 2**63 - 1"),
    "huge_int_epsilon_rate": ("design.epsilon.rate", "must be at most 1.798e+308 in magnitude"),
    "huge_int_rtol": ("solver.rtol", "must be at most 1.798e+308 in magnitude"),
    "integer_too_long_for_toml": ("invalid TOML", "an integer of more than 4300 digits (line 2)"),
    # Derived values are checked to be finite; tolerances to be attainable.
    "t1_default_grid_overflow": ("output (default", "gives inf output times"),
    "t1_subnormal": ("t1", "must be >= 1e-09 s, the shortest horizon the integrator resolves"),
    "x0_uniform_width_overflow": ("initial.x0.uniform", "the width high - low overflows"),
    "xi0_uniform_width_overflow": ("initial.xi0.uniform", "the width high - low overflows"),
    "in_degree_overflow": ("graph.edges", "the in-degree d_1 (the sum of the weights agent 1"),
    "adjacency_in_degree_overflow": ("graph.adjacency", "the in-degree d_1"),
    "weight_range_in_degree_overflow": ("graph.weight_range", "the in-degree d_1"),
    "phi_constant_overflow": ("agents.phi[0][0]", "a part without variables evaluates to inf"),
    "tau_constant_part_overflow": ("agents.tau[0]", "a part without variables evaluates to inf"),
    "epsilon_expression_overflow": ("design.epsilon", "a part without variables evaluates to"),
    "max_steps_above_limit": ("solver.max_steps", "must be <= 1000000000"),
    "rtol_unattainable": ("solver.rtol", "must be >= 2.2e-14 (100 times the float64 epsilon"),
    "atol_unattainable": ("solver.atol", "must be >= 1e-30"),
    # A list or table where a kind (a string) is expected.
    "generator_list": ("graph.generator", "must be a generator name (a string), got array"),
    "agents_kind_list": ("agents.kind", "must be an agent kind name (a string), got array"),
    "nussbaum_kind_list": ("design.nussbaum.kind", "must be a kind name (a string), got array"),
    "epsilon_kind_table": ("design.epsilon.kind", "must be a kind name (a string), got table"),
    "solver_explicit_list": ("solver.explicit", "is ['DOP853']; one of DOPRI5, DOP853"),
    "solver_method_list": ("solver.method", "is ['auto']; one of auto"),
    "solver_jacobian_list": ("solver.jacobian", "is ['autodiff']; one of autodiff"),
    "solver_coupling_table": ("solver.coupling", "is {'exact': True}; one of auto"),
    # Identifiers are ASCII; text from the file is shown escaped.
    "fullwidth_identifier": ("agents.phi[1][0]", "non-ASCII character 'ｘ' (U+FF58)"),
    "fullwidth_constant_expression": ("constants.a", "non-ASCII character '２' (U+FF12)"),
    "key_with_newline": ("t2\\nmascot: error: forged", "unknown key"),
    "parameter_name_with_escape": ("agents.parameters.a\\x1b[31m", "is not a valid name"),
    "name_with_control_character": ("name", "holds the control character U+001B"),
    # Bounded work: limits the file may raise in [limits].
    "order_above_limit": ("agents", "order m = 5 exceeds the limit of 4"),
    "work_above_limit": ("limits.max_work", "more than the limit of 1e+03; shorten t1"),
    "limits_unknown_key": ("limits.max_agents", "unknown key; allowed here: max_order"),
    "limits_wrong_type": ("limits.max_order", "must be an integer, got string 'many'"),
    # The practical conditions: a sampled controller, a channel, an actuator.
    "control_zero_period": ("control.period", "must be > 0, got 0.0"),
    "control_negative_period": ("control.period", "must be > 0, got -0.01"),
    "control_period_not_a_number": ("control.period", "must be a number, got string 'fast'"),
    "control_missing_period": ("control.period", "missing: give the sampling period"),
    "control_unknown_discretisation": ("control.discretisation", "unknown kind 'tustin'"),
    "control_discretisation_list": ("control.discretisation", "must be a kind name (a string)"),
    "control_negative_noise": ("control.noise", "must be >= 0.0, got -0.001"),
    "control_unknown_key": ("control.hold", "unknown key; allowed here: period, discretisation"),
    "control_not_a_table": ("control", "must be a table, got float 0.01"),
    "control_period_longer_than_t1": ("control.period", "longer than the run (t1 = 1 s)"),
    "control_too_many_samples": ("control.period", "1e+08 sampling instants, more than the"),
    "channel_loss_above_one": ("channel.loss", "must be in [0, 1)"),
    "channel_loss_one": ("channel.loss", "loses every message carries nothing, got 1.0"),
    "channel_negative_loss": ("channel.loss", "must be >= 0.0, got -0.1"),
    "channel_delay_without_period": ("channel.period", "missing: delay needs messages"),
    "channel_loss_without_period": ("channel.period", "missing: loss needs messages"),
    "channel_noise_without_period": ("channel.period", "missing: noise needs messages"),
    "channel_empty": ("channel.period", "missing: a channel needs messages"),
    "channel_negative_delay": ("channel.delay", "must be >= 0.0, got -0.05"),
    "channel_negative_quantum": ("channel.quantum", "must be >= 0.0, got -0.01"),
    "channel_edge_delay_not_an_edge": ("channel.edge_delays[1]", "1 -> 3 is not an edge"),
    "channel_edge_delay_malformed": ("channel.edge_delays[0]", "must be [j, i, delay]"),
    "channel_edge_delay_duplicate": ("channel.edge_delays[2]", "edge 1 -> 2 given twice"),
    "channel_edge_delay_negative": ("channel.edge_delays[0][2]", "must be >= 0.0, got -0.1"),
    "channel_edge_delays_not_a_list": ("channel.edge_delays", "must be a list of [j, i, delay]"),
    "channel_unknown_key": ("channel.drop", "unknown key; allowed here: period, delay"),
    "channel_period_longer_than_t1": ("channel.period", "each agent would send once"),
    "channel_too_many_messages": ("channel.period", "1e+09 sending instants, more than the"),
    "actuator_zero_limit": ("actuator.limit", "must be > 0, got 0.0"),
    "actuator_anti_windup_without_limit": ("actuator.anti_windup", "needs limit"),
    "actuator_anti_windup_not_a_boolean": ("actuator.anti_windup", "must be true or false"),
    "actuator_negative_limit": ("actuator.limit", "must be > 0, got -2.0"),
    "actuator_zero_rate": ("actuator.rate", "must be > 0, got 0"),
    "actuator_rate_without_time_constant": ("actuator.rate", "needs time_constant"),
    "actuator_negative_time_constant": ("actuator.time_constant", "must be > 0, got -0.1"),
    "actuator_limit_not_a_number": ("actuator.limit", "must be a number, got string 'big'"),
    "actuator_unknown_key": (
        "actuator.deadband",
        "unknown key; allowed here: limit, rate, time_constant, anti_windup",
    ),
    "actuator_empty": ("actuator", "is empty: give limit, rate (with time_constant)"),
    "actuator_multirate": ("solver.method", "is 'multirate', which runs the ideal loop only"),
    # The controller of [design] (the known-gain baseline).
    "controller_not_string": ("design.controller", "is 1; one of nussbaum, known_gains"),
    "controller_unknown": ("design.controller", "is 'pid'; one of nussbaum, known_gains"),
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
    assert len(files) >= 100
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


def _special_files(tmp_path):
    """Inputs that are no regular file, or one too large, made here rather than kept in the
    repository: (name, path, a fragment of the message)."""
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    large = tmp_path / "large.toml"
    with open(large, "wb") as file:
        file.truncate(16 * 1024**2 + 1)
    cases = [
        ("fifo", fifo, "not a regular file (a FIFO)"),
        ("directory", folder, "not a regular file (a directory)"),
        ("large", large, "an input file may have at most 16777216 (16 MiB)"),
    ]
    if os.path.exists("/dev/zero"):
        cases.append(("device", "/dev/zero", "not a regular file (a character device)"))
    return cases


@pytest.mark.parametrize("command", ["check", "run"])
def test_special_and_huge_files_are_refused_without_blocking(command, tmp_path, capsys):
    import threading

    out = tmp_path / "out"
    for name, path, fragment in _special_files(tmp_path):
        result = {}
        argv = [command, path] + (["--out", out] if command == "run" else [])

        def call(argv=argv, result=result):
            result["code"] = run_cli(argv, capsys)

        worker = threading.Thread(target=call, daemon=True)
        worker.start()
        worker.join(timeout=30)
        if worker.is_alive() and name == "fifo":
            with open(path, "w"):  # unblock the reader before failing
                pass
        assert not worker.is_alive(), f"{command} {name} blocked"
        code, stdout, stderr = result["code"]
        lines = stderr.strip().splitlines()
        assert code == 2, (name, stdout, stderr)
        assert len(lines) == 1 and lines[0].startswith("mascot: error: "), (name, stderr)
        assert fragment in lines[0], (name, lines[0])
        assert stdout == "" and not out.exists()


def test_the_loader_refuses_special_files(tmp_path):
    for _name, path, fragment in _special_files(tmp_path):
        with pytest.raises(mascot.ScenarioError, match=re.escape(fragment)):
            load_scenario(path)
