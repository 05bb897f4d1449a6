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
import math
import numbers
import re
import types
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NoReturn

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ScenarioError

MAX_LENGTH = 4000
MAX_NODES = 500
MAX_DEPTH = 100  # note that a sum of n terms nests n levels deep
_MAX_INTEGER_POWER = 1024  # `x**n` with a literal integer |n| up to this is an exact integer power


_UNARY_NAMES = "sin cos tan sinh cosh tanh arcsin arccos arctan exp log log10 sqrt abs sign"
_ALIASES = {"asin": "arcsin", "acos": "arccos", "atan": "arctan"}


def _function_table(xp) -> dict[str, Callable[..., Any]]:
    """The functions of expressions in the array namespace ``xp`` (``jax.numpy`` or NumPy)."""
    table = {name: getattr(xp, name) for name in _UNARY_NAMES.split()}
    table |= {alias: getattr(xp, name) for alias, name in _ALIASES.items()}
    table |= {"arctan2": xp.arctan2, "atan2": xp.arctan2}
    table["min"] = lambda *args: functools.reduce(xp.minimum, args)
    table["max"] = lambda *args: functools.reduce(xp.maximum, args)
    return table


_JAX_FUNCTIONS, _NUMPY_FUNCTIONS = _function_table(jnp), _function_table(np)
_ARITY = {"arctan2": 2, "atan2": 2, "min": -2, "max": -2}
# name -> (function, number of arguments); -2 means "two or more".
FUNCTIONS: Mapping[str, tuple[Callable[..., Any], int]] = types.MappingProxyType(
    {name: (f, _ARITY.get(name, 1)) for name, f in _JAX_FUNCTIONS.items()}
)
BUILTIN_CONSTANTS: Mapping[str, float] = types.MappingProxyType({"pi": math.pi, "e": math.e})
_BINARY = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}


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


_JAX_OPERATORS = _operators(jnp, jax.lax.integer_pow)


def _numpy_integer_pow(x, n: int):
    """``x**n`` by the same squarings and products as ``jax.lax.integer_pow`` (so that a
    check in NumPy sees the compiled field's values: ``x**3 - x**2*x`` is exactly 0 in both)."""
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


_NUMPY_OPERATORS = _operators(np, _numpy_integer_pow)


def _run(program, var, param, operators, functions):
    """Evaluate a stack program; ``var(k)`` and ``param(k)`` give the k-th variable and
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


# fmt: off
_REFUSED_OPERATORS = {
    ast.BitXor: "^", ast.BitAnd: "&", ast.BitOr: "|", ast.LShift: "<<", ast.RShift: ">>",
    ast.FloorDiv: "//", ast.Mod: "%", ast.MatMult: "@", ast.Not: "not", ast.Invert: "~",
}
_CONSTRUCTS = {
    ast.Attribute: "attribute access", ast.Subscript: "subscript", ast.Slice: "slice",
    ast.Lambda: "lambda", ast.ListComp: "list comprehension", ast.SetComp: "set comprehension",
    ast.DictComp: "dict comprehension", ast.GeneratorExp: "generator expression",
    ast.JoinedStr: "f-string", ast.FormattedValue: "f-string field",
    ast.NamedExpr: "assignment expression (:=)", ast.IfExp: "conditional expression (if/else)",
    ast.Compare: "comparison", ast.Starred: "starred expression", ast.Tuple: "tuple",
    ast.List: "list", ast.Set: "set", ast.Dict: "dict", ast.Await: "await", ast.Yield: "yield",
    ast.YieldFrom: "yield from",
}
# fmt: on
_ALLOWED = "allowed: numbers, names, + - * / **, unary + -, parentheses, calls of " + ", ".join(
    FUNCTIONS
)
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_NEWLINE = re.compile(r"\r\n|\r|\n")
_EMPTY: Mapping[str, float] = types.MappingProxyType({})


def _finite(value: float) -> bool:
    try:
        return math.isfinite(value)
    except OverflowError:  # an int too large for a float
        return False


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _show(text: str, limit: int = 80) -> str:
    return repr(text if len(text) <= limit else text[: limit - 3] + "...")


def _repr(value: Any, limit: int = 60) -> str:
    try:
        text = repr(value)
    except ValueError:  # an int with too many digits to print
        text = f"<{type(value).__name__} too large to print>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


class ExpressionError(ScenarioError):
    """An expression is refused. The one-line message reads
    `"{where}: {problem} in '{text}' (column {column}); {allowed}"`; the column is the 0-based
    character offset of the offending construct, and the text is shortened when long."""

    def __init__(
        self,
        problem: str,
        text: str | None = None,
        *,
        column: int | None = None,
        allowed: str = "",
        where: str = "",
    ):
        self.problem, self.text, self.column = problem, text, column
        self.allowed, self.where = allowed, where
        message = f"{where}: {problem}" if where else problem
        message += "" if text is None else f" in {_show(text)}"
        message += "" if column is None else f" (column {column})"
        super().__init__(message + (f"; {allowed}" if allowed else ""))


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
        result = _run(
            self.program,
            values.__getitem__,
            params.__getitem__,
            _JAX_OPERATORS,
            _JAX_FUNCTIONS,
        )
        dtype = jnp.result_type(*[x for x in (values, params) if x.size] or [values])
        return jnp.asarray(result, dtype=dtype).reshape(())

    def numpy(self, values: Any = None, params: Any = None) -> np.ndarray:
        """The expression in float64 NumPy, broadcast over leading axes: ``values`` of shape
        ``(..., len(variables))``, ``params`` of shape ``(..., len(parameters))``; the result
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
            result = _run(
                self.program,
                lambda k: v[..., k],
                lambda k: p[..., k],
                _NUMPY_OPERATORS,
                _NUMPY_FUNCTIONS,
            )
        return np.broadcast_to(np.asarray(result, dtype=np.float64), shape).copy()


class _Checker:
    """Walks a syntax tree without recursion and refuses anything outside the allow-list."""

    def __init__(self, text: str, body: str, slots: Mapping[str, tuple[Any, ...]]):
        self.text, self.body, self.slots = text, body, slots
        self.starts = [0] + [m.end() for m in _NEWLINE.finditer(body)]

    def column(self, line: int | None, offset: int | None, in_bytes: bool = True) -> int | None:
        """Character offset in `text` of a (1-based line, offset in that line) position."""
        if line is None or offset is None or not 1 <= line <= len(self.starts):
            return None
        start = self.starts[line - 1]
        if in_bytes:  # syntax-tree offsets count UTF-8 bytes
            head = self.body[start:].encode()[: max(offset, 0)]
            offset = len(head.decode(errors="ignore"))
        return len(self.text) - len(self.body) + start + max(offset, 0)

    def refuse(
        self, problem: str, node: Any, allowed: str = _ALLOWED, symbol: str = ""
    ) -> NoReturn:
        column = self.column(getattr(node, "lineno", None), getattr(node, "col_offset", None))
        if symbol and column is not None:  # no position is stored for a binary operator
            end = self.column(node.left.end_lineno, node.left.end_col_offset)
            found = self.text.find(symbol, column if end is None else end)
            column = column if found < 0 else found
        raise ExpressionError(problem, self.text, column=column, allowed=allowed)

    def snippet(self, node: ast.AST) -> str:
        return _show(ast.get_source_segment(self.body, node) or type(node).__name__, 40)

    def children(self, node: ast.AST) -> list[ast.AST]:
        """The operands of an allowed node; raises `ExpressionError` for any other node."""
        if isinstance(node, ast.Constant):
            value = node.value
            if isinstance(value, bool) or not isinstance(value, int | float):
                kind = {bool: "boolean", str: "string", bytes: "bytes", complex: "complex"}
                name = kind.get(type(value), repr(value))
                self.refuse(f"{name} literal {self.snippet(node)} is not allowed", node)
            if not _finite(value):
                self.refuse(f"literal {self.snippet(node)} is not finite", node, "")
            return []
        if isinstance(node, ast.Name | ast.Call):
            name = node.id if isinstance(node, ast.Name) else getattr(node.func, "id", None)
            if name is None:  # a call of something that is not a plain name
                construct = _CONSTRUCTS.get(type(node.func))
                if construct is not None:
                    self.refuse(f"{construct} {self.snippet(node.func)} is not allowed", node.func)
                self.refuse(
                    f"call of {self.snippet(node.func)}", node, "only functions can be called"
                )
            if name.startswith("__") or name.endswith("__"):
                self.refuse(f"dunder name {name!r} is not allowed", node)
        if isinstance(node, ast.Name):
            if node.id in FUNCTIONS:
                self.refuse(
                    f"function {node.id!r} used without a call", node, f"write {node.id}(...)"
                )
            if node.id not in self.slots:
                self.refuse(
                    f"unknown name {node.id!r}", node, "allowed names: " + ", ".join(self.slots)
                )
            return []
        if isinstance(node, ast.Call):
            name = node.func.id
            if name not in FUNCTIONS:
                value = name in self.slots
                problem = f"{name!r} is not a function" if value else f"unknown function {name!r}"
                self.refuse(problem, node)
            if node.keywords:
                what, arg = node.keywords[0].arg or "**", node.keywords[0]
                allowed = "functions take positional arguments only"
                self.refuse(f"keyword argument {what!r} in call of {name!r}", arg, allowed)
            arity, count = FUNCTIONS[name][1], len(node.args)
            if count != arity and not (arity == -2 and count >= 2):
                want = "2 or more" if arity == -2 else str(arity)
                self.refuse(f"{name}() takes {want} argument(s), got {count}", node, "")
            return list(node.args)
        if isinstance(node, ast.BinOp | ast.UnaryOp):
            op = type(node.op)
            if op not in _BINARY and op not in (ast.UAdd, ast.USub):
                symbol = _REFUSED_OPERATORS.get(op, op.__name__)
                allowed = "use ** for powers; " + _ALLOWED if op is ast.BitXor else _ALLOWED
                binary = symbol if isinstance(node, ast.BinOp) else ""
                self.refuse(f"operator {symbol!r} is not allowed", node, allowed, binary)
            return [node.operand] if isinstance(node, ast.UnaryOp) else [node.left, node.right]
        if isinstance(node, ast.BoolOp):
            word = "and" if isinstance(node.op, ast.And) else "or"
            self.refuse(f"boolean operator {word!r} is not allowed", node)
        construct = _CONSTRUCTS.get(type(node), type(node).__name__)
        self.refuse(f"{construct} {self.snippet(node)} is not allowed", node)

    def check(self, root: ast.AST) -> frozenset[str]:
        """Checks every node, within `MAX_NODES` and `MAX_DEPTH`; returns the names used."""
        names: set[str] = set()
        stack, count = [(root, 1)], 0
        while stack:
            node, depth = stack.pop()
            count += 1
            if count > MAX_NODES:
                self.refuse(f"expression has more than {MAX_NODES} syntax nodes", None, "")
            if depth > MAX_DEPTH:
                self.refuse(f"expression nests deeper than {MAX_DEPTH} levels", node, "")
            stack.extend((child, depth + 1) for child in reversed(self.children(node)))
            names |= {node.id} if isinstance(node, ast.Name) else set()
        return frozenset(names)


def _integer_exponent(node: ast.AST) -> int | None:
    sign = 1
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        sign, node = (-1 if isinstance(node.op, ast.USub) else 1), node.operand
    if isinstance(node, ast.Constant) and abs(node.value) <= _MAX_INTEGER_POWER:
        return sign * int(node.value) if float(node.value).is_integer() else None
    return None


def _emit(root: ast.AST, slots: Mapping[str, tuple[Any, ...]]) -> tuple[tuple[Any, ...], ...]:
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
            program.append((_BINARY[type(node.op)],) if exponent is None else ("ipow", exponent))
        elif isinstance(node, ast.UnaryOp):
            program += [("neg",)] if isinstance(node.op, ast.USub) else []
        else:
            program.append(("call", node.func.id, len(node.args)))
    return tuple(program)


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
        raise ExpressionError("null byte", text, column=text.index("\x00"), allowed=_ALLOWED)
    try:
        text.encode()
    except UnicodeEncodeError as err:
        raise ExpressionError("invalid character", text, column=err.start) from None
    checker = _Checker(text, body, slots)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            root = ast.parse(body, mode="eval").body
    except SyntaxError as err:
        at_end = not err.offset or err.offset < 1
        column = len(text) if at_end else checker.column(err.lineno, err.offset - 1, False)
        problem = f"syntax error ({err.msg})"
        raise ExpressionError(problem, text, column=column, allowed=_ALLOWED) from None
    except (RecursionError, MemoryError):
        problem, allowed = "expression is nested too deeply to parse", f"at most {MAX_DEPTH} levels"
        raise ExpressionError(problem, text, allowed=allowed) from None
    except (ValueError, OverflowError) as err:  # not expected once null bytes are refused
        raise ExpressionError(f"cannot parse ({err})", text, allowed=_ALLOWED) from None
    names = checker.check(root)
    return Expression(text, variables, parameters, constants, names, _emit(root, slots))


def _names(value: Any, what: str) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise ExpressionError(f"{what} must be a sequence of names, got {_repr(value)}")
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
        if _is_number(text):
            if not _finite(text):
                raise ExpressionError(
                    f"number {_repr(text)} is not finite", allowed="give a finite one"
                )
            text = repr(int(text) if isinstance(text, numbers.Integral) else float(text))
        if not isinstance(text, str):
            kind = type(text).__name__
            raise ExpressionError(
                f"expected an expression string or a number, got {kind} {_repr(text)}"
            )
        variables, parameters = _names(variables, "variables"), _names(parameters, "parameters")
        if not isinstance(constants, Mapping):
            raise ExpressionError(f"constants must map names to numbers, got {_repr(constants)}")
        items = []
        for name, value in sorted(constants.items(), key=lambda item: str(item[0])):
            if not _is_number(value):
                raise ExpressionError(
                    f"constant {_repr(name)} must be a number, got {_repr(value)}"
                )
            if not _finite(value):
                raise ExpressionError(f"constant {_repr(name)} must be finite, got {_repr(value)}")
            items.append((name, float(value)))
        seen: set[str] = set()
        for name in (*variables, *parameters, *(name for name, _ in items)):
            if not isinstance(name, str) or not _NAME.match(name) or keyword.iskeyword(name):
                problem = f"name {_repr(name)} is not a valid identifier"
            elif name.startswith("__") or name in FUNCTIONS or name in BUILTIN_CONSTANTS:
                problem = f"name {_repr(name)} is reserved (a dunder, a function, 'pi' or 'e')"
            elif name in seen:
                problem = f"name {_repr(name)} is given twice"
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
