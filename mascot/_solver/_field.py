"""The closed-loop field as one traced function.

Every call of :func:`field` with the same problem structure and shapes reuses one trace (and
one lowering) of ``problem.rhs_and_control``: the controller's nested derivatives are traced
once however many stages of a compiled step evaluate the field. XLA inlines the calls, so
the compiled program is the one that calling the field directly would give.
"""

from __future__ import annotations

import equinox as eqx


@eqx.filter_jit
def field(problem, t, y):
    """``(f(t, y), u)``: the vector field and every agent's control, per group."""
    return problem.rhs_and_control(t, y)
