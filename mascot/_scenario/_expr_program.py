"""Compiled expressions as stack programs: the functions and operators an expression may use,
in `jax.numpy` and in NumPy, the walk of a checked syntax tree into a program, and the
evaluation of a program.
"""

from __future__ import annotations

import ast
import functools
import math
import types
from collections.abc import Callable, Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

_MAX_INTEGER_POWER = 1024  # `x**n` with a literal integer |n| up to this is an exact integer power

_UNARY_NAMES = "sin cos tan sinh cosh tanh arcsin arccos arctan exp log log10 sqrt abs sign"
_ALIASES = {"asin": "arcsin", "acos": "arccos", "atan": "arctan"}


def _function_table(xp) -> dict[str, Callable[..., Any]]:
    """The functions of expressions in the array namespace `xp` (`jax.numpy` or NumPy)."""
    table = {name: getattr(xp, name) for name in _UNARY_NAMES.split()}
    table |= {alias: getattr(xp, name) for alias, name in _ALIASES.items()}
    table |= {"arctan2": xp.arctan2, "atan2": xp.arctan2}
    table["min"] = lambda *args: functools.reduce(xp.minimum, args)
    table["max"] = lambda *args: functools.reduce(xp.maximum, args)
    return table


JAX_FUNCTIONS, NUMPY_FUNCTIONS = _function_table(jnp), _function_table(np)
_ARITY = {"arctan2": 2, "atan2": 2, "min": -2, "max": -2}
# name -> (function, number of arguments); -2 means "two or more".
FUNCTIONS: Mapping[str, tuple[Callable[..., Any], int]] = types.MappingProxyType(
    {name: (f, _ARITY.get(name, 1)) for name, f in JAX_FUNCTIONS.items()}
)
BUILTIN_CONSTANTS: Mapping[str, float] = types.MappingProxyType({"pi": math.pi, "e": math.e})
BINARY = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}


def _operators(xp, integer_pow) -> dict[str, Callable[..., Any]]:
    return {
        "+": xp.add,
        "-": xp.subtract,
        "*": xp.multiply,
        "/": xp.divide,
        "**": xp.power,
        "neg": xp.negative,
        "ipow": integer_pow,
    }


JAX_OPERATORS = _operators(jnp, jax.lax.integer_pow)


def _numpy_integer_pow(x, n: int):
    """`x**n` by the same squarings and products as `jax.lax.integer_pow` (so that a
    check in NumPy sees the compiled field's values: `x**3 - x**2*x` is exactly 0 in both)."""
    if n == 0:
        return np.ones_like(x, dtype=np.float64)
    k, base, acc = abs(n), np.asarray(x, dtype=np.float64), None
    while k > 0:
        if k & 1:
            acc = base if acc is None else acc * base
        k >>= 1
        if k > 0:
            base = base * base
    return 1.0 / acc if n < 0 else acc


NUMPY_OPERATORS = _operators(np, _numpy_integer_pow)


def run(program, var, param, operators, functions):
    """Evaluate a stack program; `var(k)` and `param(k)` give the k-th variable and
    parameter (scalars, or arrays that broadcast together)."""
    stack: list[Any] = []
    for kind, *args in program:
        if kind == "const":
            stack.append(args[0])
        elif kind == "var":
            stack.append(var(args[0]))
        elif kind == "param":
            stack.append(param(args[0]))
        elif kind == "neg":
            stack.append(operators["neg"](stack.pop()))
        elif kind == "ipow":
            stack.append(operators["ipow"](stack.pop(), args[0]))
        elif kind == "call":
            operands, stack[-args[1] :] = stack[-args[1] :], []
            stack.append(functions[args[0]](*operands))
        else:
            right = stack.pop()
            stack.append(operators[kind](stack.pop(), right))
    return stack.pop()


def _integer_exponent(node: ast.AST) -> int | None:
    sign = 1
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        sign, node = (-1 if isinstance(node.op, ast.USub) else 1), node.operand
    if isinstance(node, ast.Constant) and abs(node.value) <= _MAX_INTEGER_POWER:
        return sign * int(node.value) if float(node.value).is_integer() else None
    return None


def emit(root: ast.AST, slots: Mapping[str, tuple[Any, ...]]) -> tuple[tuple[Any, ...], ...]:
    """Post-order walk, without recursion, of a checked tree into a stack program."""
    program: list[tuple[Any, ...]] = []
    stack: list[tuple[Any, bool]] = [(root, False)]
    while stack:
        node, visited = stack.pop()
        if isinstance(node, ast.Constant):
            program.append(("const", float(node.value)))
        elif isinstance(node, ast.Name):
            program.append(slots[node.id])
        elif not visited:
            exponent = None
            if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
                exponent = _integer_exponent(node.right)
            if isinstance(node, ast.BinOp):
                children = [node.left] if exponent is not None else [node.left, node.right]
            else:
                children = [node.operand] if isinstance(node, ast.UnaryOp) else node.args
            stack += [(node, True), *((child, False) for child in reversed(children))]
        elif isinstance(node, ast.BinOp):
            exponent = _integer_exponent(node.right) if isinstance(node.op, ast.Pow) else None
            program.append((BINARY[type(node.op)],) if exponent is None else ("ipow", exponent))
        elif isinstance(node, ast.UnaryOp):
            program += [("neg",)] if isinstance(node.op, ast.USub) else []
        else:
            program.append(("call", node.func.id, len(node.args)))
    return tuple(program)


def nonfinite_constant(program) -> float | None:
    """The first non-finite value of a part of `program` that uses no variable or parameter
    (`9**9**9**9`, `1/0`, `log(0)`), evaluated in float64 NumPy; None if every constant part is
    finite."""
    stack: list[Any] = []
    for kind, *args in program:
        if kind == "const":
            stack.append(args[0])
            continue
        if kind in ("var", "param"):
            stack.append(None)
            continue
        count = 1 if kind in ("neg", "ipow") else args[1] if kind == "call" else 2
        operands, stack[-count:] = stack[-count:], []
        if any(x is None for x in operands):
            stack.append(None)
            continue
        with np.errstate(all="ignore"):
            if kind == "call":
                value = NUMPY_FUNCTIONS[args[0]](*operands)
            elif kind == "ipow":
                value = _numpy_integer_pow(operands[0], args[0])
            else:
                value = NUMPY_OPERATORS[kind](*operands)
        value = float(value)
        if not math.isfinite(value):
            return value
        stack.append(value)
    return None
