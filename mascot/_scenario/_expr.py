"""Safe arithmetic expressions for scenario files.

Scenario files write regressors such as `"x1*sin(x2)"` and disturbances such as
`"(0.6 - 0.1*i)*sin(t)"` as strings. A string is parsed with `ast.parse(..., mode="eval")`, which
builds a syntax tree and runs nothing, checked against an explicit allow-list, and turned into a
small stack program evaluated with `jax.numpy` (or, for the checks and per-agent constants
of building a scenario, with NumPy: `Expression.numpy`). No text is ever given to `eval`,
`exec` or a bytecode compiler.

Allowed: int and float literals; the names of variables, parameters and constants, and `pi`, `e`;
binary `+ - * / **`; unary `+ -`; parentheses; calls of the functions in `FUNCTIONS` with
positional arguments. Precedence is Python's: `-x**2` is `-(x**2)` and `2**-1` is `0.5`.
Everything else is refused with an `ExpressionError`. Work is bounded: at most `MAX_LENGTH`
characters (checked before parsing), `MAX_NODES` syntax nodes and `MAX_DEPTH` nesting levels.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import keyword
import numbers
import re
import types
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ._expr_check import (
    ALLOWED,
    MAX_DEPTH,
    MAX_NODES,
    Checker,
    ExpressionError,
    finite,
    is_number,
    repr_short,
)
from ._expr_program import (
    BUILTIN_CONSTANTS,
    FUNCTIONS,
    JAX_FUNCTIONS,
    JAX_OPERATORS,
    NUMPY_FUNCTIONS,
    NUMPY_OPERATORS,
    emit,
    nonfinite_constant,
    run,
)

__all__ = [
    "BUILTIN_CONSTANTS",
    "FUNCTIONS",
    "MAX_DEPTH",
    "MAX_LENGTH",
    "MAX_NODES",
    "Expression",
    "ExpressionError",
    "compile_expression",
]

MAX_LENGTH = 4000
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_EMPTY: Mapping[str, float] = types.MappingProxyType({})


@jax.tree_util.register_static
@dataclasses.dataclass(frozen=True)
class Expression:
    """A compiled expression; build one with `compile_expression`.

    `expr(values, params)` takes `values`, an array of shape `(len(variables),)` (a scalar is
    accepted when there is exactly one variable), and `params`, an array of shape
    `(len(parameters),)` (may be left out when there are no parameters); it returns a JAX scalar
    of their floating dtype. It works under `jax.jit`, `jax.vmap` and `jax.grad`, and is a pytree
    without leaves, so it may be passed as an argument of a jitted function. Equality and hashing
    use `(text, variables, parameters, constants)`. `names_used` holds the variable, parameter
    and constant names that the text refers to (function names are not included).
    """

    text: str
    variables: tuple[str, ...]
    parameters: tuple[str, ...]
    constants: tuple[tuple[str, float], ...]
    names_used: frozenset[str] = dataclasses.field(compare=False, repr=False)
    program: tuple[tuple[Any, ...], ...] = dataclasses.field(compare=False, repr=False)

    def _vector(self, x: Any, names: tuple[str, ...], what: str) -> jax.Array:
        if x is None and names:
            raise ExpressionError(f"{what} missing for {list(names)}", self.text)
        x = jnp.zeros((0,)) if x is None else jnp.asarray(x)
        x = x[None] if x.ndim == 0 and len(names) == 1 else x
        if x.shape != (len(names),):
            problem = f"{what} have shape {x.shape}, expected ({len(names)},) for {list(names)}"
            raise ExpressionError(problem, self.text)
        return x if jnp.issubdtype(x.dtype, jnp.inexact) else x.astype(float)

    def __call__(self, values: Any = None, params: Any = None) -> jax.Array:
        values = self._vector(values, self.variables, "values")
        params = self._vector(params, self.parameters, "params")
        result = run(
            self.program,
            values.__getitem__,
            params.__getitem__,
            JAX_OPERATORS,
            JAX_FUNCTIONS,
        )
        dtype = jnp.result_type(*[x for x in (values, params) if x.size] or [values])
        return jnp.asarray(result, dtype=dtype).reshape(())

    def numpy(self, values: Any = None, params: Any = None) -> np.ndarray:
        """The expression in float64 NumPy, broadcast over leading axes: `values` of shape
        `(..., len(variables))`, `params` of shape `(..., len(parameters))`; the result
        has their broadcast leading shape. For evaluating many points at once outside the
        compiled program (no JAX dispatch); invalid operations give NaN or inf silently."""
        v = np.zeros((0,)) if values is None else np.asarray(values, dtype=np.float64)
        p = np.zeros((0,)) if params is None else np.asarray(params, dtype=np.float64)
        v = v[None] if v.ndim == 0 and len(self.variables) == 1 else v
        for x, names, what in ((v, self.variables, "values"), (p, self.parameters, "params")):
            if names and (x.ndim == 0 or x.shape[-1] != len(names)):
                problem = f"{what} have shape {x.shape}, expected (..., {len(names)}) for {names}"
                raise ExpressionError(problem, self.text)
        shape = np.broadcast_shapes(v.shape[:-1] if v.ndim else (), p.shape[:-1] if p.ndim else ())
        with np.errstate(all="ignore"):
            result = run(
                self.program,
                lambda k: v[..., k],
                lambda k: p[..., k],
                NUMPY_OPERATORS,
                NUMPY_FUNCTIONS,
            )
        return np.broadcast_to(np.asarray(result, dtype=np.float64), shape).copy()


@functools.lru_cache(maxsize=4096)
def _compile(
    text: str,
    variables: tuple[str, ...],
    parameters: tuple[str, ...],
    constants: tuple[tuple[str, float], ...],
) -> Expression:
    slots: dict[str, tuple[Any, ...]] = {n: ("var", k) for k, n in enumerate(variables)}
    slots |= {n: ("param", k) for k, n in enumerate(parameters)}
    slots |= {n: ("const", v) for n, v in (*constants, *BUILTIN_CONSTANTS.items())}
    if len(text) > MAX_LENGTH:
        problem = f"expression is {len(text)} characters long"
        raise ExpressionError(problem, text, allowed=f"at most {MAX_LENGTH}")
    body = text.lstrip()
    if not body:
        raise ExpressionError("empty expression", text, allowed="write e.g. '0' or 'sin(t)'")
    if "\x00" in text:
        raise ExpressionError("null byte", text, column=text.index("\x00"), allowed=ALLOWED)
    try:
        text.encode()
    except UnicodeEncodeError as err:
        raise ExpressionError("invalid character", text, column=err.start) from None
    if not text.isascii():
        column, char = next((k, c) for k, c in enumerate(text) if not c.isascii())
        problem = f"non-ASCII character {char!r} (U+{ord(char):04X})"
        allowed = "expressions are ASCII; write names such as x1 in ASCII letters and digits"
        raise ExpressionError(problem, text, column=column, allowed=allowed)
    checker = Checker(text, body, slots)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            root = ast.parse(body, mode="eval").body
    except SyntaxError as err:
        at_end = not err.offset or err.offset < 1
        column = len(text) if at_end else checker.column(err.lineno, err.offset - 1, False)
        problem = f"syntax error ({err.msg})"
        raise ExpressionError(problem, text, column=column, allowed=ALLOWED) from None
    except (RecursionError, MemoryError):
        problem, allowed = "expression is nested too deeply to parse", f"at most {MAX_DEPTH} levels"
        raise ExpressionError(problem, text, allowed=allowed) from None
    except (ValueError, OverflowError) as err:  # not expected once null bytes are refused
        raise ExpressionError(f"cannot parse ({err})", text, allowed=ALLOWED) from None
    names = checker.check(root)
    program = emit(root, slots)
    value = nonfinite_constant(program)
    if value is not None:
        problem = f"a part without variables evaluates to {value!r}"
        raise ExpressionError(problem, text, allowed="every constant part must be finite")
    return Expression(text, variables, parameters, constants, names, program)


def _names(value: Any, what: str) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise ExpressionError(f"{what} must be a sequence of names, got {repr_short(value)}")
    return tuple(value)


def compile_expression(
    text: str | int | float,
    *,
    variables: Sequence[str],
    constants: Mapping[str, float] = _EMPTY,
    parameters: Sequence[str] = (),
    where: str = "",
) -> Expression:
    """Compiles `text` into an `Expression` of `variables` (its inputs, e.g. `("x1", "x2")` or
    `("t",)`) and `parameters` (values given at call time, e.g. `("i", "W")`, so that agents that
    differ only in them share one function and can be vectorised), with `constants` and `pi`, `e`
    baked in. An int or float `text` (a number written in TOML without quotes) is accepted as a
    constant expression. The same arguments return the same cached object. `where` (e.g.
    `"agents[2].phi[1]"`) is put in front of every error message."""
    try:
        if is_number(text):
            if not finite(text):
                raise ExpressionError(
                    f"number {repr_short(text)} is not finite", allowed="give a finite one"
                )
            text = repr(int(text) if isinstance(text, numbers.Integral) else float(text))
        if not isinstance(text, str):
            kind = type(text).__name__
            raise ExpressionError(
                f"expected an expression string or a number, got {kind} {repr_short(text)}"
            )
        variables, parameters = _names(variables, "variables"), _names(parameters, "parameters")
        if not isinstance(constants, Mapping):
            raise ExpressionError(
                f"constants must map names to numbers, got {repr_short(constants)}"
            )
        items = []
        for name, value in sorted(constants.items(), key=lambda item: str(item[0])):
            if not is_number(value):
                raise ExpressionError(
                    f"constant {repr_short(name)} must be a number, got {repr_short(value)}"
                )
            if not finite(value):
                raise ExpressionError(
                    f"constant {repr_short(name)} must be finite, got {repr_short(value)}"
                )
            items.append((name, float(value)))
        seen: set[str] = set()
        for name in (*variables, *parameters, *(name for name, _ in items)):
            if not isinstance(name, str) or not _NAME.match(name) or keyword.iskeyword(name):
                problem = f"name {repr_short(name)} is not a valid identifier"
            elif name.startswith("__") or name in FUNCTIONS or name in BUILTIN_CONSTANTS:
                problem = f"name {repr_short(name)} is reserved (a dunder, a function, 'pi' or 'e')"
            elif name in seen:
                problem = f"name {repr_short(name)} is given twice"
            else:
                seen.add(name)
                continue
            allowed = "names are unique ASCII identifiers"
            raise ExpressionError(
                f"{problem} among variables, parameters, constants", allowed=allowed
            )
        return _compile(text, variables, parameters, tuple(items))
    except ExpressionError as err:
        if not where:
            raise
        args = err.problem, err.text
        raise ExpressionError(*args, column=err.column, allowed=err.allowed, where=where) from None
