"""Overrides of a scenario document by key path (`--set` and the sweeps)."""

import pytest

from mascot._errors import ScenarioError
from mascot._scenario._overrides import apply_overrides, parse_assignment, split_path

DOC = {"t1": 30.0, "design": {"c": [5.0, 5.0]}, "initial": {"x0": [[1.0, 2.0], [3.0, 4.0]]}}


def test_paths_split_into_keys_and_positions():
    assert split_path("agents.override[1].index") == ["agents", "override", 1, "index"]
    assert split_path("initial.x0[0][1]") == ["initial", "x0", 0, 1]
    for bad in ("", "design..c", "design.c[x]", "1design", "design.c[0", "a b"):
        with pytest.raises(ScenarioError):
            split_path(bad)


def test_values_are_read_as_toml_or_as_a_bare_word():
    assert parse_assignment("design.c=3") == ("design.c", 3)
    assert parse_assignment("design.c = [4.0, 2]") == ("design.c", [4.0, 2])
    assert parse_assignment("graph.generator=ring") == ("graph.generator", "ring")
    assert parse_assignment('name="a b"') == ("name", "a b")
    assert parse_assignment("initial.x0={uniform = [0, 1]}") == (
        "initial.x0",
        {"uniform": [0, 1]},
    )
    for bad in ("design.c", "=3", "design.c=", "design.c=[1,", "x=a b"):
        with pytest.raises(ScenarioError):
            parse_assignment(bad)


def test_overrides_set_keys_and_positions_and_leave_the_document_alone():
    out = apply_overrides(DOC, {"t1": 5.0, "design.c[1]": 7.0, "initial.x0[1][0]": -1.0})
    assert out["t1"] == 5.0 and out["design"]["c"] == [5.0, 7.0]
    assert out["initial"]["x0"] == [[1.0, 2.0], [-1.0, 4.0]]
    assert DOC["t1"] == 30.0 and DOC["design"]["c"] == [5.0, 5.0]
    assert apply_overrides(DOC, [("channel.delay", 0.02)])["channel"] == {"delay": 0.02}


@pytest.mark.parametrize(
    ("path", "message"),
    [
        ("t1.x", "t1 is not a table, so it has no key 'x'"),
        ("design.c[2]", "design.c is a list of 2; no position [2]"),
        ("design[0]", "design is not a list; no position [0]"),
    ],
)
def test_a_path_through_a_value_is_refused_with_the_path(path, message):
    with pytest.raises(ScenarioError) as err:
        apply_overrides(DOC, {path: 1.0})
    assert str(err.value) == f"{path}: {message}"
