"""The paper's three simulation cases (Section IV), as scenario descriptions.

The topology figures are missing from the paper; ALGORITHM.md section 6 fixes them (``j -> i``:
i hears j): S1 and Example 2 ``1->2, 2->1, 2->3, 3->4, 4->5, 1->5``; S2 the same without
``2->1`` so that vessel 1 is the root. The horizon defaults to 30 s. Random initial values are
drawn from ``seed`` and recorded.
"""

from __future__ import annotations

import math
from typing import Any

from ._errors import MascotError
from ._scenario._scenario import Scenario
from ._scenario._spec import scenario_from_dict

PI = math.pi
S1_EDGES = [[1, 2], [2, 1], [2, 3], [3, 4], [4, 5], [1, 5]]
S2_EDGES = [[1, 2], [2, 3], [3, 4], [4, 5], [1, 5]]
HALF_PI = {"uniform": [-PI / 2, PI / 2]}

PAPER_CASES = ("example1_s1", "example1_s2", "example2")


def paper_case_spec(name: str, *, t1: float = 30.0, seed: int = 0) -> dict[str, Any]:
    """The scenario document of one paper case: ``example1_s1``, ``example1_s2``, ``example2``."""
    if name not in PAPER_CASES:
        raise MascotError(f"unknown paper case {name!r}; one of {', '.join(PAPER_CASES)}")
    if name.startswith("example1"):
        spec = {
            "name": name,
            "description": (
                "Example 1: five Norrbin vessels, "
                + (
                    "S1, every vessel hears another (case C1)"
                    if name == "example1_s1"
                    else "S2, vessel 1 hears nobody (case C2): courses converge to gamma_1"
                )
            ),
            "t1": t1,
            "seed": seed,
            "graph": {"n": 5, "edges": S1_EDGES if name == "example1_s1" else S2_EDGES},
            "agents": {"kind": "norrbin_vessel"},
            "design": {
                "c": [4.0, 4.0],
                "mu": [0.2, 0.2],
                "rho": [2.0, 2.0],
                "lambda": [1.0, 2.0],
                "known_gains": [1.0],
                "nussbaum": {"kind": "squared_cosine"},
                "epsilon": {"kind": "exponential", "rate": 0.05, "scale": 1.0},
            },
            "initial": {
                "x0": [
                    [PI / 2, 0.0],
                    [-PI / 4, 0.0],
                    [-PI / 3, 0.0],
                    [PI / 5, 0.0],
                    [-PI / 2, 0.0],
                ],
                "xi0": HALF_PI,
            },
        }
        if name == "example1_s2":
            spec["design"]["root_gamma"] = HALF_PI
        return spec
    return {
        "name": name,
        "description": "Example 2: five second-order agents with mismatched uncertainties and "
        "unknown gains at both steps (case C1)",
        "t1": t1,
        "seed": seed,
        "graph": {"n": 5, "edges": S1_EDGES},
        "agents": {"kind": "example2"},
        "design": {
            "c": [5.0, 5.0],
            "mu": [0.5, 0.5],
            "rho": [1.0, 1.0],
            "lambda": [1.0, 2.0],
            "nussbaum": {"kind": "squared_cosine"},
            "epsilon": {"kind": "exponential", "rate": 0.05, "scale": 1.0},
        },
        "initial": {
            "x0": [
                [PI, -PI / 2],
                [-PI / 5, -PI / 3],
                [-PI, PI / 4],
                [-PI / 2, PI / 5],
                [PI / 6, PI / 6],
            ],
            "xi0": "x0",
        },
    }


def third_order_spec(*, t1: float = 20.0) -> dict[str, Any]:
    """A third-order network of 4 agents on a ring (not from the paper; case C1): the agents of
    :func:`mascot.third_order_agent`, ``lambda`` with a triple root at -1."""
    return {
        "name": "third_order",
        "description": "four third-order agents on a directed ring (not from the paper)",
        "t1": t1,
        "graph": {"n": 4, "edges": [[1, 2], [2, 3], [3, 4], [4, 1]]},
        "agents": {"kind": "third_order"},
        "design": {
            "c": [3.0, 3.0, 3.0],
            "mu": [0.5, 0.5, 0.5],
            "rho": [1.0, 1.0, 1.0],
            "lambda": [1.0, 3.0, 3.0],
        },
        "initial": {
            "x0": [[1.0, 0.0, 0.0], [-0.5, 0.2, 0.0], [0.8, -0.3, 0.0], [-1.0, 0.0, 0.1]],
            "xi0": "x0",
        },
    }


def paper_scenario(name: str, *, t1: float = 30.0, seed: int = 0) -> Scenario:
    """The :class:`Scenario` of one paper case (see :func:`paper_case_spec`)."""
    return scenario_from_dict(
        paper_case_spec(name, t1=t1, seed=seed), source=f"<paper case {name}>"
    )
