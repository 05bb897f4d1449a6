"""The paper's three simulation cases (Section IV), as scenario descriptions (the shipped
scenario files `scenarios/example1_s1.toml`, `example1_s2.toml` and `example2.toml`).

The topology figures are missing from the paper; docs/algorithm.md section 6 fixes them (`j -> i`:
i hears j): S1 and Example 2 `1->2, 2->1, 2->3, 3->4, 4->5, 1->5`; S2 the same without
`2->1` so that vessel 1 is the root. The horizon defaults to 30 s. Random initial values are
drawn from `seed` and recorded.
"""

from __future__ import annotations

from typing import Any

from ._errors import MascotError
from ._scenario._load import scenario_from_dict
from ._scenario._scenario import Scenario
from ._scenario._templates import example_spec

PAPER_CASES = ("example1_s1", "example1_s2", "example2")


def paper_case_spec(name: str, *, t1: float = 30.0, seed: int = 0) -> dict[str, Any]:
    """The scenario document of one paper case: `example1_s1`, `example1_s2`, `example2`.

    It is the shipped scenario file `scenarios/<name>.toml` (written with custom expressions
    only) with `t1` and `seed` set, so `mascot reproduce` and `mascot run` on that file
    build the same computation."""
    if name not in PAPER_CASES:
        raise MascotError(f"unknown paper case {name!r}; one of {', '.join(PAPER_CASES)}")
    spec = example_spec(name)
    spec["t1"] = t1
    spec["seed"] = seed
    return spec


def third_order_spec(*, t1: float = 20.0) -> dict[str, Any]:
    """A third-order network of 4 agents on a ring (not from the paper; case C1): the agents of
    [`mascot.third_order_agent`][], `lambda` with a triple root at -1
    (`scenarios/third_order.toml`)."""
    spec = example_spec("third_order")
    spec["t1"] = t1
    return spec


def random_example2_spec(n: int, *, t1: float, seed: int = 0, points: int = 21) -> dict[str, Any]:
    """`n` Example-2 agents (`phi_1 = cos x1`, `phi_2 = x1 sin x2`) with per-agent gains,
    parameters and disturbances that vary with the index `i`, on a random digraph without a
    root (mean in-degree 2), random initial values: the network of the scale benchmark and of
    the coupling tests (not from the paper)."""
    return {
        "name": f"example2_agents_{n}",
        "t1": t1,
        "seed": seed,
        "graph": {"generator": "random", "n": n, "mean_in_degree": 2.0, "rooted": False},
        "agents": {
            "parameters": {
                "a": "0.6 + 0.4*sin(12.9898*i)**2",
                "b": "0.5 + 0.4*cos(78.233*i)**2",
                "th": "1 - 0.5*sin(37.719*i)",
            },
            "phi": [["cos(x1)"], ["x1*sin(x2)"]],
            "gains": ["a", "(-1)**i*b"],
            "theta": ["th"],
            "tau": ["0.3*sin(t + i)", "0.2*cos(t)"],
        },
        "design": {"c": [5.0, 5.0], "mu": [0.5, 0.5], "rho": [1.0, 1.0], "lambda": [1.0, 2.0]},
        "initial": {"x0": {"uniform": [[-3.0, 3.0], [-1.5, 1.5]]}},
        "output": {"points": points},
    }


def paper_scenario(
    name: str,
    *,
    t1: float = 30.0,
    seed: int = 0,
    rtol: float | None = None,
    atol: float | None = None,
) -> Scenario:
    """The [`mascot.Scenario`][] of one paper case (see [`mascot.paper_case_spec`][]); `rtol` and
    `atol` override the solver's default tolerances."""
    spec = paper_case_spec(name, t1=t1, seed=seed)
    solver = {k: v for k, v in (("rtol", rtol), ("atol", atol)) if v is not None}
    if solver:
        spec["solver"] = {**spec.get("solver", {}), **solver}
    return scenario_from_dict(spec, source=f"<paper case {name}>")
