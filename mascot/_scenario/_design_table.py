"""The `[design]` table of a scenario file: the constants of [`mascot.BacksteppingDesign`][]
(eqs. (3)-(11)), `lambda` and `root_gamma` of the reference generator (eq. (2)), the
`controller` (`"nussbaum"`, the paper's, or `"known_gains"`, the baseline given the plant's
gains) and the known-gain condition on the agents of the file.

Numbers may be expressions of the document's constants; they are evaluated here and the design
reads the numbers ([`mascot.BacksteppingDesign.from_dict`][]). A failing root condition on
`lambda` and an epsilon that is not integrable are recorded as findings, not raised.
"""

from __future__ import annotations

import math

import numpy as np

from .._design._constants import BacksteppingDesign
from .._design._known import find_known_step_violation
from .._epsilon import EPSILON_KINDS, AbstractEpsilon
from .._errors import DesignError, MascotError, ModelError
from .._keypath import key_path_of
from .._reference import check_lambda
from ._assumptions import EPSILON, Finding, lambda_finding
from ._context import _Ctx, _matrix, _show, _table, _unknown, _vector
from ._expr import compile_expression
from ._expression_models import ExpressionEpsilon
from ._models import ResolvedModels

_KEYS = (
    "c",
    "mu",
    "rho",
    "lambda",
    "known_gains",
    "nussbaum",
    "epsilon",
    "root_gamma",
    "controller",
)


def _epsilon(ctx, value, constants, t1, failures) -> AbstractEpsilon | dict | str | None:
    """`design.epsilon`: an `ExpressionEpsilon` for an expression (None, with a finding, when
    it is not positive or not integrable); a kind as given, for the design to read."""
    path = "design.epsilon"
    text = None
    if isinstance(value, str) and value not in EPSILON_KINDS:
        text = value
    elif isinstance(value, dict) and value.get("kind") == "expression":
        _unknown(ctx, value, ("kind", "expression"), path)
        if "expression" not in value:
            ctx.fail(f"{path}.expression", 'missing: an expression in t, e.g. "exp(-0.05*t)"')
        text = value["expression"]
        if not isinstance(text, str | int | float) or isinstance(text, bool):
            ctx.fail(f"{path}.expression", f"must be an expression string, got {_show(text)}")
        path = f"{path}.expression"
    if text is None:
        return value
    compile_expression(text, variables=("t",), constants=constants, where=path)
    try:
        eps = ExpressionEpsilon(text, constants=constants, horizon=t1, where=path)
    except MascotError as err:
        failures.append(Finding(EPSILON, path, str(err).partition(": ")[2] or str(err)))
        return None
    if not math.isfinite(eps.integral()):
        failures.append(
            Finding(
                EPSILON,
                path,
                f"{text!r} does not look integrable over [0, inf) (t epsilon(t) has not "
                "decayed by t = 1e6); epsilon must have a finite integral (after eq. (5))",
            )
        )
    return eps


def _lambda(ctx, value, n: int, m: int, constants, failures) -> np.ndarray:
    """`design.lambda`: one row for all agents or one per agent, `(n, m)`; the first row
    whose polynomial has a root that is not negative real is recorded as a finding."""
    if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
        lam = _matrix(ctx, value, "design.lambda", (n, m), constants, "of m values")
        rows = [(f"design.lambda[{i}]", row, f" of agent {i + 1}") for i, row in enumerate(lam)]
    else:
        row = np.asarray(_vector(ctx, value, "design.lambda", length=m, constants=constants))
        lam = np.broadcast_to(row, (n, m)).copy()
        rows = [("design.lambda", row, "")]
    for where, row, whose in rows:
        try:
            check_lambda(row, where=where)
        except MascotError:
            failures.append(lambda_finding(where, row, whose))
            break
    return lam


def read_design(ctx: _Ctx, data, m: int, n: int, constants, t1, failures):
    """The `[design]` table: the design, `lambda` `(n, m)` and the `root_gamma` entry as
    given (None when absent)."""
    d = _table(ctx, data, "design", "", required=True)
    _unknown(ctx, d, _KEYS, "design")
    for key in ("c", "mu", "rho", "lambda"):
        if key not in d:
            what = "a positive number or one per step" if key != "lambda" else "m numbers"
            ctx.fail(f"design.{key}", f"missing (required): {what}")
    table = {
        k: _vector(ctx, d[k], f"design.{k}", constants=constants)
        for k in ("c", "mu", "rho", "known_gains")
        if k in d
    }
    lam = _lambda(ctx, d["lambda"], n, m, constants, failures)
    epsilon = _epsilon(ctx, d.get("epsilon"), constants, t1, failures)
    if epsilon is not None:
        table["epsilon"] = epsilon
    for key in ("nussbaum", "controller"):
        if key in d:
            table[key] = d[key]
    try:
        design = BacksteppingDesign.from_dict(table, m=m)
    except DesignError as err:
        ctx.fail(*key_path_of(err, "design"))
    return design, lam, d.get("root_gamma")


def check_known_steps(ctx: _Ctx, models, design: BacksteppingDesign) -> None:
    """The known-gain condition (`mascot._design._known`) on the agents of custom models,
    with the key path of the value that breaks it."""
    if not design.known_gains:
        return
    for item in models:
        if not isinstance(item, ResolvedModels):
            continue  # a built agent is checked when the network is built
        try:
            agents = item.agents()
        except ModelError:
            continue  # a zero gain: Assumption 1 reports it
        v = find_known_step_violation(design.known_gains, agents)
        if v is None:
            continue
        l, k = v.step, v.agent - 1
        if v.what == "gain":
            g = design.known_gains[l - 1]
            ctx.fail(
                f"design.known_gains[{l - 1}]",
                f"is {g:g} but agent {int(item.indices[k])} has g_{l} = {v.gain:.6g} "
                f"({item.paths['gains']}[{l - 1}]); a known gain must be the plant's gain",
            )
        if v.what == "phi":
            expr = item.phi[l - 1][v.component]
            ctx.fail(
                f"{item.paths['phi']}[{l - 1}][{v.component}]",
                f"{expr.text!r} is not 0, but step {l} has a known gain "
                "(design.known_gains), which requires phi_l = 0 (no uncertainty)",
            )
        expr = item.tau[l - 1]
        ctx.fail(
            f"{item.paths['tau']}[{l - 1}]",
            f"{expr.text!r} is not 0, but step {l} has a known gain (design.known_gains), "
            "which requires tau_l = 0 (no uncertainty)",
        )
