"""The strategy options of the solvers, as typed literals.

| option | value | meaning |
| --- | --- | --- |
| `explicit` | `"DOPRI5"` | Dormand & Prince's 5(4) pair: 6 evaluations a step |
| | `"DOP853"` | Dormand & Prince's 8(5,3) pair: 12 evaluations a step (default) |
| `jacobian` | `"autodiff"` | exact blocks `df_i/dw_i`, forward mode (default) |
| | `"finite_difference"` | one-sided differences, an agent's `W + 1` calls batched |
| `coupling` | `"exact"` | the coupling in the solves: dense LU of the capacitance system |
| | `"krylov"` | the same system by GMRES, sparse products (`O(edges)` each) |
| | `"none"` | the coupling dropped: block-diagonal solves |
| | `"auto"` | `"exact"` up to `EXACT_COUPLING_MAX_AGENTS` agents, else `"krylov"` |
| `kind` | `"explicit"`, `"implicit"` | the steps of one compiled loop of `AutoSwitch` |

The capacitance system is the `n x n` system `(I - diag(q) A) z = b` that the neighbour
coupling adds to the block solves (`RosenbrockW.attempt`); with it the Jacobian is exact.
Validation reads the values with `typing.get_args`.
"""

from __future__ import annotations

from typing import Literal, get_args

from .._errors import MascotError

ExplicitPair = Literal["DOPRI5", "DOP853"]
JacobianMethod = Literal["autodiff", "finite_difference"]
Coupling = Literal["auto", "exact", "krylov", "none"]
StepKind = Literal["explicit", "implicit"]

EXACT_COUPLING_MAX_AGENTS = 100


def choices(alias) -> tuple[str, ...]:
    """The values of a literal `alias`."""
    return get_args(alias)


def listed(values: tuple[str, ...]) -> str:
    """`'a' or 'b'`, `'a', 'b' or 'c'`: the values quoted, for a message."""
    quoted = [repr(v) for v in values]
    return quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} or {quoted[-1]}"


def check_choice(name: str, value, alias) -> str:
    """`value` if it is one of the values of `alias`, else a `MascotError` that names them."""
    if value not in choices(alias):
        raise MascotError(f"{name} must be {listed(choices(alias))}, got {value!r}")
    return value


__all__ = ["Coupling", "ExplicitPair", "JacobianMethod", "StepKind", "check_choice", "choices"]
