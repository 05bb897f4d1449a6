"""Named agent models and the scenario files shipped with mascot.

A built-in agent kind (`kind = "norrbin_vessel"` in `[agents]`) is a named *expression
template*: the very model entry a user would write with `phi`, `gains`, `theta`, `tau`
and `parameters`. Keys given beside `kind` override the template's (`parameters` and
`constants` are merged name by name), so `kind = "norrbin_vessel"` with
`parameters = { W = 0.3 }` is a Norrbin vessel with another cubic damping.

The example scenarios (`mascot init --example NAME`) live in `examples/*.toml` beside this
module; the paper's cases of `mascot._cases` are read from there, so `mascot reproduce`
and `mascot run scenarios/example2.toml` build the same computation.
"""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Mapping
from importlib import resources
from typing import Any

from .._errors import ScenarioError

# Example 1 of the paper: the Norrbin course model T theta'' + theta' + W theta'^3 = M psi + rho,
# x1 = theta, x2 = theta', u = psi (docs/algorithm.md section 5).
NORRBIN_VESSEL: dict[str, Any] = {
    "parameters": {
        "W": "0.4 - 0.05*i",
        "M": "20 + 0.5*i",
        "T": "(-1)**i + 0.02*i",
        "rho": "0.2*i",
    },
    "phi": [[0, 0], ["x2", "x2**3"]],
    "gains": [1, "M/T"],
    "theta": ["-1/T", "-W/T"],
    "tau": [0, "rho*cos(t)/T"],
}

# Example 2 of the paper: mismatched uncertainties, unknown gains at both steps.
EXAMPLE2: dict[str, Any] = {
    "phi": [["cos(x1)"], ["x1*sin(x2)"]],
    "gains": ["1.1 - 0.1*i", "(-1)**i*(0.5 + 0.1*i)"],
    "theta": ["1 - 0.1*i"],
    "tau": ["(0.6 - 0.1*i)*sin(t)", "0.1*i*cos(t)"],
}

# A third-order agent in the spirit of Example 2 (not from the paper).
THIRD_ORDER: dict[str, Any] = {
    "phi": [["cos(x1)"], ["x1*sin(x2)"], ["x2*cos(x3)"]],
    "gains": ["1.1 - 0.1*i", "1 + 0.05*i", "(-1)**i*(0.5 + 0.1*i)"],
    "theta": ["1 - 0.1*i"],
    "tau": ["0.2*sin(t)", "0.1*cos(t)", "0.05*i*sin(t)"],
}

AGENT_TEMPLATES: dict[str, dict[str, Any]] = {
    "norrbin_vessel": NORRBIN_VESSEL,
    "example2": EXAMPLE2,
    "third_order": THIRD_ORDER,
}


def register_agent_template(kind: str, template: Mapping[str, Any]) -> None:
    """Makes `kind = "<kind>"` in the `[agents]` table of scenario files stand for a model
    entry of custom expressions; the keys given beside `kind` override the template's
    (`parameters` and `constants` are merged name by name).

    **Arguments:**

    - `kind`: the name (not `custom`).
    - `template`: the model entry, with the keys `phi`, `gains`, `theta`, `tau`,
      `parameters`, `constants` of `docs/scenario.md`; it is copied.
    """
    if not isinstance(kind, str) or not kind or kind == "custom":
        raise ScenarioError(f"register_agent_template: kind must be a name, got {kind!r}")
    AGENT_TEMPLATES[kind] = copy.deepcopy(dict(template))


def agent_template(kind: str) -> dict[str, Any]:
    """A copy of the model entry of a built-in kind."""
    return copy.deepcopy(AGENT_TEMPLATES[kind])


# -- shipped scenario files ------------------------------------------------------------------

EXAMPLES = (
    "example1_s1",
    "example1_s2",
    "example2",
    "third_order",
    "random_network",
    "leader_star",
    "example1_baseline",
    "example2_baseline",
    "example1_rudder",
    "example2_network",
)
DEFAULT_TEMPLATE = "custom"


def example_names() -> tuple[str, ...]:
    """The names accepted by `mascot init --example`."""
    return (DEFAULT_TEMPLATE, *EXAMPLES)


def example_text(name: str) -> str:
    """The text of a shipped scenario file (`custom`: the commented template)."""
    if name not in example_names():
        raise ScenarioError(f"unknown example {name!r}; one of {', '.join(example_names())}")
    return resources.files(__package__).joinpath("examples", f"{name}.toml").read_text("utf-8")


def example_spec(name: str) -> dict[str, Any]:
    """The parsed document of a shipped scenario file."""
    return tomllib.loads(example_text(name))
