"""The `[control]`, `[channel]` and `[actuator]` tables of a scenario file: read into the same
options as built in Python, written back beside the results and read again to the same
options, reported by `mascot check`, changed by `--set`, and refused by ensembles."""

import inspect
import math
import tomllib

import numpy as np
import pytest
from helpers import BAD_SCENARIOS, run_cli

import mascot
from mascot._cli._run import load_with_overrides
from mascot._errors import ScenarioError
from mascot._practice._options import Actuator, Channel, SampledControl
from mascot._scenario import _scenario as scenario_module
from mascot._scenario._check import check_document
from mascot._scenario._members import (
    draw_initial_values,
    scenario_members,
)

BASE = (BAD_SCENARIOS / "valid_base.toml.txt").read_text(encoding="utf-8")
TABLES = """
[control]
period = 0.01
discretisation = "euler"
noise = 0.001

[channel]
period = 0.02
delay = 0.05
edge_delays = [[1, 2, 0.1], [3, 1, 0.0]]
loss = 0.1
quantum = 0.01
noise = 0.002

[actuator]
limit = 2.0
rate = 5.0
time_constant = 0.1
"""
FULL = BASE + TABLES
CONTROL = SampledControl(0.01, "euler", 0.001)
CHANNEL = Channel(
    0.02, delay=0.05, edge_delays=[[1, 2, 0.1], [3, 1, 0.0]], loss=0.1, quantum=0.01, noise=0.002
)
ACTUATOR = Actuator(limit=2.0, rate=5.0, time_constant=0.1)


def write(tmp_path, text, name="scenario.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def options(scenario):
    return scenario.control, scenario.channel, scenario.actuator


def test_the_tables_load_into_the_options_built_in_python():
    scenario = mascot.scenario_from_text(FULL, source="full")
    assert options(scenario) == (CONTROL, CHANNEL, ACTUATOR)
    assert scenario.practical


def test_a_file_without_the_tables_is_the_ideal_loop():
    scenario = mascot.scenario_from_text(BASE, source="base")
    assert options(scenario) == (None, None, None)
    assert not scenario.practical
    assert not {"control", "channel", "actuator"} & set(tomllib.loads(scenario.to_toml()))


def test_defaults_fill_a_table_that_gives_only_the_period():
    text = BASE + "\n[control]\nperiod = 0.05\n\n[channel]\nperiod = 0.1\n\n[actuator]\nlimit = 1\n"
    scenario = mascot.scenario_from_text(text)
    assert options(scenario) == (SampledControl(0.05), Channel(0.1), Actuator(limit=1.0))
    assert scenario.control.discretisation == "hold" and scenario.control.noise == 0.0
    assert scenario.actuator.rate == math.inf and not scenario.actuator.servo
    written = tomllib.loads(scenario.to_toml())
    assert written["control"] == {"period": 0.05, "discretisation": "hold", "noise": 0.0}
    assert written["channel"] == {
        "period": 0.1,
        "delay": 0.0,
        "loss": 0.0,
        "quantum": 0.0,
        "noise": 0.0,
    }
    assert written["actuator"] == {"limit": 1.0}


def test_the_written_back_scenario_round_trips():
    first = mascot.scenario_from_text(FULL, source="full")
    text = first.to_toml()
    written = tomllib.loads(text)
    assert written["control"] == CONTROL.to_dict()
    assert written["channel"] == CHANNEL.to_dict()
    assert written["actuator"] == ACTUATOR.to_dict()
    again = mascot.scenario_from_text(text, source="written")
    assert options(again) == options(first)
    assert again.to_toml() == text  # a fixed point: writing the resolved scenario again


def test_the_tables_are_written_after_the_initial_values():
    text = mascot.scenario_from_text(FULL).to_toml()
    order = [text.index(f"\n[{t}]\n") for t in ("initial", "control", "channel", "actuator")]
    assert order == sorted(order)


def test_edge_delays_name_edges_of_the_graph():
    scenario = mascot.scenario_from_text(FULL)
    topo = scenario.network.topology
    delays = scenario.channel.delays(topo.senders, topo.receivers)
    by_edge = {(j, i): d for (j, i, _), d in zip(topo.edges(), delays, strict=True)}
    assert by_edge == {(1, 2): 0.1, (2, 3): 0.05, (3, 1): 0.0}


def test_a_period_of_exactly_t1_is_accepted():
    text = BASE + "\n[control]\nperiod = 1.0\n\n[channel]\nperiod = 1.0\n"
    scenario = mascot.scenario_from_text(text)
    assert scenario.control.period == scenario.channel.period == scenario.t1 == 1.0


def test_the_events_limit_may_be_raised():
    text = BASE + "\n[control]\nperiod = 1e-8\n"
    with pytest.raises(ScenarioError, match=r"control\.period: .* raise \[limits\] max_events"):
        mascot.scenario_from_text(text, source="s")
    raised = text + "\n[limits]\nmax_events = 1e9\n"
    assert mascot.scenario_from_text(raised).control.period == 1e-8


def test_the_events_are_counted_over_the_horizon():
    """t1 / period against max_events: 1e7 instants pass, one period shorter does not."""
    text = BASE.replace("t1 = 1.0", "t1 = 10.0") + "\n[channel]\nperiod = 1e-6\n"
    assert mascot.scenario_from_text(text).channel.period == 1e-6
    with pytest.raises(
        ScenarioError, match=r"channel\.period: 5e-07 s over t1 = 10 s gives 2e\+07"
    ):
        mascot.scenario_from_text(text.replace("1e-6", "5e-7"), source="s")


def test_check_reports_one_line_per_table(tmp_path, capsys):
    code, out, err = run_cli(["check", write(tmp_path, FULL)], capsys)
    assert code == 0 and err == "", out + err
    lines = out.splitlines()
    control = [line for line in lines if line.startswith("  control ")]
    channel = [line for line in lines if line.startswith("  channel ")]
    actuator = [line for line in lines if line.startswith("  actuator ")]
    assert len(control) == len(channel) == len(actuator) == 1
    assert "sampled every 0.01 s (zero-order hold)" in control[0]
    assert "one forward-Euler step per sample" in control[0]
    assert "measurement noise of standard deviation 0.001" in control[0]
    # 3 edges, each carrying one message at t = 0, 0.02, ..., 1: 3 x 51
    assert "every 0.02 s over 3 edges (about 153 messages in all)" in channel[0]
    assert "lost with probability 0.1" in channel[0]
    assert "rounded to multiples of 0.01" in channel[0]
    assert "delayed 0.05 s (edges 1 -> 2: 0.1 s, 3 -> 1: 0 s)" in channel[0]
    assert "receiver noise of standard deviation 0.002" in channel[0]
    assert "a receiver holds the last value that arrived" in channel[0]
    assert "servo u' = clip((clip(u_c, -2, 2) - u)/0.1, -5, 5), u(0) = 0" in actuator[0]
    assert "no anti-windup" in actuator[0]
    assert "result: all assumptions hold" in out


def test_check_describes_each_variant():
    def lines(tables):
        report = check_document(tomllib.loads(BASE + tables), source="s")
        return {line.split()[0]: line for line in report.lines if line.startswith("  ")}

    got = lines("\n[control]\nperiod = 0.1\n\n[channel]\nperiod = 0.5\n\n[actuator]\nlimit = 3\n")
    held = "controller states integrated continuously from the held samples (hold)"
    assert held in got["control"]
    assert "noise" not in got["control"]
    assert "no delay" in got["channel"] and "lost" not in got["channel"]
    assert "about 9 messages" in got["channel"]  # 3 edges x (t = 0, 0.5, 1)
    assert got["actuator"].endswith("u = clip(u_c, -3, 3) (no anti-windup)")
    servo = lines("\n[actuator]\ntime_constant = 0.2\n")["actuator"]
    assert "servo u' = (u_c - u)/0.2, u(0) = 0" in servo
    assert "control" not in lines("")


def test_simulate_is_given_the_options_and_the_seed(monkeypatch):
    calls = []

    def fake(network, t1, x0, **kwargs):
        calls.append(kwargs)
        return "result"

    monkeypatch.setattr(scenario_module, "simulate", fake)
    practical = mascot.scenario_from_text(FULL)
    assert practical.simulate() == "result"
    assert calls[-1]["control"] == CONTROL
    assert calls[-1]["channel"] == CHANNEL
    assert calls[-1]["actuator"] == ACTUATOR
    assert calls[-1]["seed"] == 0  # the file has no seed
    seeded = mascot.scenario_from_text(FULL.replace("t1 = 1.0", "t1 = 1.0\nseed = 7"))
    seeded.simulate()
    assert calls[-1]["seed"] == 7
    ideal = mascot.scenario_from_text(BASE)
    ideal.simulate()
    assert all(calls[-1].get(k) is None for k in ("control", "channel", "actuator"))


# -- --set ---------------------------------------------------------------------------------


def test_set_changes_a_table(tmp_path):
    path = write(tmp_path, FULL)
    scenario = load_with_overrides(
        str(path),
        [
            ("--set control.period=0.02", "control.period", 0.02),
            ("--set channel.loss=0.2", "channel.loss", 0.2),
            ("--set actuator.limit=4", "actuator.limit", 4),
        ],
    )
    assert scenario.control == SampledControl(0.02, "euler", 0.001)
    assert scenario.channel.loss == 0.2 and scenario.actuator.limit == 4.0
    assert tomllib.loads(scenario.to_toml())["control"]["period"] == 0.02


def test_set_adds_a_table_the_file_lacks(tmp_path):
    path = write(tmp_path, BASE)
    scenario = load_with_overrides(
        str(path), [("--set control.period=0.05", "control.period", 0.05)]
    )
    assert scenario.control == SampledControl(0.05)


@pytest.mark.parametrize(
    ("tables", "assignment", "fragment"),
    [
        ("", "control.period=0", "--set control.period=0: control.period: must be > 0, got 0"),
        (TABLES, "channel.loss=1", "--set channel.loss=1: channel.loss: must be in [0, 1)"),
        (TABLES, "control.period=5", "--set control.period=5: control.period: is 5 s, longer"),
        ("", "actuator.rate=2", "--set actuator.rate=2: actuator.rate: needs time_constant"),
        ("", "channel.delay=0.1", "--set channel.delay=0.1: channel.period: missing: delay"),
        (TABLES, "channel.edge_delays[0][1]=1", "channel.edge_delays[0]: 1 -> 1 is not an edge"),
    ],
)
def test_a_bad_set_is_refused_naming_it(tables, assignment, fragment, tmp_path, capsys):
    path = write(tmp_path, BASE + tables)
    out = tmp_path / "out"
    code, stdout, stderr = run_cli(["run", path, "--out", out, "--set", assignment], capsys)
    assert code == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mascot: error: "), stderr
    assert fragment in lines[0], lines[0]
    assert not out.exists()


# -- ensembles -----------------------------------------------------------------------------

RANDOM = FULL.replace("t1 = 1.0", "t1 = 1.0\nseed = 3").replace(
    "x0 = [[1.0, 0.0], [-1.0, 0.5], [0.5, -0.5]]", "x0 = { uniform = [-1.0, 1.0] }"
)


def test_an_ensemble_runs_every_member_under_the_tables(tmp_path, capsys):
    """`mascot ensemble` on a file with the three tables: each member is the run
    `mascot.simulate_ensemble` gives with the file's options and the command's seed."""
    folder = tmp_path / "in"
    folder.mkdir()
    path = write(folder, RANDOM)
    out = tmp_path / "out"
    code, stdout, stderr = run_cli(
        ["ensemble", path, "--members", "2", "--seed", "4", "--out", out, "--quiet"], capsys
    )
    assert code in (0, 3), stderr
    ds, _ = mascot.read_results(out)
    assert ds["u_c"].dims == ("member", "time", "agent")
    scenario, x0s, xi0s = scenario_members(path, members=2, seed=4)
    assert scenario.control is not None and scenario.channel is not None
    direct = mascot.simulate_ensemble(
        scenario.network,
        scenario.t1,
        x0s,
        xi0=xi0s,
        ts=scenario.ts,
        solver=scenario.solver,
        control=scenario.control,
        channel=scenario.channel,
        actuator=scenario.actuator,
        seed=4,
    )
    for b, run in enumerate(direct.members):
        got = ds["x"].isel(member=b).values[: run.ts.size]
        np.testing.assert_allclose(got, run.x, rtol=0, atol=1e-12)


def test_member_draws_keep_the_tables(tmp_path):
    data = tomllib.loads(RANDOM)
    scenario = mascot.scenario_from_dict(data)
    x0s, _ = draw_initial_values(data, scenario, [np.random.default_rng(1)], source="pt")
    assert x0s.shape == (1, 3, 2)
    assert scenario.actuator is not None


# -- a run (once mascot.simulate takes the options) ----------------------------------------

TAKES_OPTIONS = {"control", "channel", "actuator", "seed"} <= set(
    inspect.signature(mascot.simulate).parameters
)


@pytest.mark.skipif(not TAKES_OPTIONS, reason="mascot.simulate does not take the options yet")
def test_run_writes_the_tables_beside_the_results(tmp_path, capsys):
    text = FULL.replace("t1 = 1.0", "t1 = 0.2")
    path = write(tmp_path, text)
    out = tmp_path / "out"
    code, stdout, stderr = run_cli(["run", path, "--out", out, "--quiet"], capsys)
    assert code == 0, stderr
    written = tomllib.loads((out / "scenario.toml").read_text(encoding="utf-8"))
    assert [written[t] for t in ("control", "channel", "actuator")] == [
        CONTROL.to_dict(),
        CHANNEL.to_dict(),
        ACTUATOR.to_dict(),
    ]
    again = mascot.load_scenario(out / "scenario.toml")
    assert options(again) == (CONTROL, CHANNEL, ACTUATOR)
