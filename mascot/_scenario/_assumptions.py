"""The paper's assumptions on a scenario, recorded as findings instead of raised.

`mascot check` names each condition by the paper's own label: Assumption 1 (nonzero
high-frequency gains, bounded disturbances), the spanning-tree condition of Theorem 1, the root
condition on `lambda` of eq. (2) and the conditions on `epsilon` stated after eq. (5).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._errors import MascotError
from .._reference import format_roots, polynomial_text
from ._models import ResolvedModels

# Labels of the paper's conditions, as `mascot check` names them, in the order of the paper.
ASSUMPTION_1 = "Assumption 1"
THEOREM_1 = "Theorem 1 (spanning tree)"
LAMBDA_ROOTS = "eq. (2) (roots of the lambda polynomial)"
EPSILON = "epsilon (after eq. (5))"
LABELS = (ASSUMPTION_1, THEOREM_1, LAMBDA_ROOTS, EPSILON)


@dataclasses.dataclass(frozen=True)
class Finding:
    """An assumption of the paper that does not hold: its `label` (e.g. `"Assumption 1"`),
    the key path it concerns and a one-line message."""

    label: str
    path: str
    message: str


def lambda_finding(where: str, row, whose: str) -> Finding:
    """The root condition of eq. (2) fails for the `lambda` row `row` at key path `where`."""
    return Finding(
        LAMBDA_ROOTS,
        where,
        f"lambda{whose} = {[float(v) for v in row]}: the roots of {polynomial_text(row)} must "
        f"all be negative real numbers (eq. (2)), got {format_roots(row)}",
    )


def spanning_tree(topology, failures: list[Finding]) -> None:
    """The spanning-tree condition of Theorem 1 on `topology`."""
    try:
        topology.check_spanning_tree()
    except MascotError as err:
        failures.append(Finding(THEOREM_1, "graph", str(err)))


def assumption_1(models, t1, failures: list[Finding], warnings: list[Finding]) -> None:
    """Nonzero gains; bounded disturbances (probed on `[0, 10 t1]`)."""
    early = np.linspace(0.0, t1, 401)
    late = np.linspace(t1, 10.0 * t1, 401)[1:]
    times = np.concatenate([early, late])
    for item in models:
        if not isinstance(item, ResolvedModels):
            continue  # a prebuilt Agent has nonzero gains by construction
        for _, _, message in item.zero_gains():
            path, _, rest = message.partition(": ")
            failures.append(Finding(ASSUMPTION_1, path, rest))
        for l, expr in enumerate(item.tau):
            if not expr.names_used:
                continue
            vals = expr.numpy(times[None, :, None], np.asarray(item.values)[:, None, :])
            path = f"{item.paths['tau']}[{l}]"
            bad = np.argwhere(~np.isfinite(vals))
            if bad.size:
                k, q = bad[0]
                failures.append(
                    Finding(
                        ASSUMPTION_1,
                        path,
                        f"tau_{l + 1} = {expr.text!r} is {float(vals[k, q])!r} at t = "
                        f"{float(times[q]):.4g} for agent {int(item.indices[k])}; Assumption 1 "
                        "requires bounded disturbances",
                    )
                )
                continue
            head = np.max(np.abs(vals[:, : early.size]))
            tail = np.max(np.abs(vals[:, early.size :]))
            if tail > 5.0 * head + 1e-12 and tail > 1e-6:
                warnings.append(
                    Finding(
                        ASSUMPTION_1,
                        path,
                        f"tau_{l + 1} = {expr.text!r} may be unbounded: max |tau| is {head:.3g} "
                        f"on [0, t1] but {tail:.3g} on [t1, 10 t1] (Assumption 1 requires "
                        "bounded disturbances)",
                    )
                )
