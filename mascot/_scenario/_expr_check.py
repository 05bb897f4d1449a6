"""The allow-list of expressions: a syntax tree is walked, without recursion, and anything
outside the allowed constructs is refused with an `ExpressionError` naming the column.
"""

from __future__ import annotations

import ast
import math
import numbers
import re
from collections.abc import Mapping
from typing import Any, NoReturn

from .._errors import ScenarioError
from ._expr_program import BINARY, FUNCTIONS

MAX_NODES = 500
MAX_DEPTH = 100  # note that a sum of n terms nests n levels deep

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
ALLOWED = "allowed: numbers, names, + - * / **, unary + -, parentheses, calls of " + ", ".join(
    FUNCTIONS
)
NEWLINE = re.compile(r"\r\n|\r|\n")


def finite(value: float) -> bool:
    try:
        return math.isfinite(value)
    except OverflowError:  # an int too large for a float
        return False


def is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def show(text: str, limit: int = 80) -> str:
    return repr(text if len(text) <= limit else text[: limit - 3] + "...")


def repr_short(value: Any, limit: int = 60) -> str:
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
        message += "" if text is None else f" in {show(text)}"
        message += "" if column is None else f" (column {column})"
        super().__init__(message + (f"; {allowed}" if allowed else ""))


class Checker:
    """Walks a syntax tree without recursion and refuses anything outside the allow-list."""

    def __init__(self, text: str, body: str, slots: Mapping[str, tuple[Any, ...]]):
        self.text, self.body, self.slots = text, body, slots
        self.starts = [0] + [m.end() for m in NEWLINE.finditer(body)]

    def column(self, line: int | None, offset: int | None, in_bytes: bool = True) -> int | None:
        """Character offset in `text` of a (1-based line, offset in that line) position."""
        if line is None or offset is None or not 1 <= line <= len(self.starts):
            return None
        start = self.starts[line - 1]
        if in_bytes:  # syntax-tree offsets count UTF-8 bytes
            head = self.body[start:].encode()[: max(offset, 0)]
            offset = len(head.decode(errors="ignore"))
        return len(self.text) - len(self.body) + start + max(offset, 0)

    def refuse(self, problem: str, node: Any, allowed: str = ALLOWED, symbol: str = "") -> NoReturn:
        column = self.column(getattr(node, "lineno", None), getattr(node, "col_offset", None))
        if symbol and column is not None:  # no position is stored for a binary operator
            end = self.column(node.left.end_lineno, node.left.end_col_offset)
            found = self.text.find(symbol, column if end is None else end)
            column = column if found < 0 else found
        raise ExpressionError(problem, self.text, column=column, allowed=allowed)

    def snippet(self, node: ast.AST) -> str:
        return show(ast.get_source_segment(self.body, node) or type(node).__name__, 40)

    def children(self, node: ast.AST) -> list[ast.AST]:
        """The operands of an allowed node; raises `ExpressionError` for any other node."""
        if isinstance(node, ast.Constant):
            value = node.value
            if isinstance(value, bool) or not isinstance(value, int | float):
                kind = {bool: "boolean", str: "string", bytes: "bytes", complex: "complex"}
                name = kind.get(type(value), repr(value))
                self.refuse(f"{name} literal {self.snippet(node)} is not allowed", node)
            if not finite(value):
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
            if op not in BINARY and op not in (ast.UAdd, ast.USub):
                symbol = _REFUSED_OPERATORS.get(op, op.__name__)
                allowed = "use ** for powers; " + ALLOWED if op is ast.BitXor else ALLOWED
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
