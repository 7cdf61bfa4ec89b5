"""Objective and constraint expressions: linear combinations of metric names.

``"0.5*soc_final - soc_initial + 1"`` is parsed with :mod:`ast` into
``const + sum(coef * metric)``; nothing is evaluated, so a study file cannot run code.
A constraint is ``<expression> >= <expression>`` or ``<=``; its *margin* is an
expression that is ``>= 0`` exactly when it holds.
"""

from __future__ import annotations

import ast
from collections.abc import Mapping
from dataclasses import dataclass

from fchv_dae.errors import StudyError


@dataclass(frozen=True)
class Linear:
    """``const + sum(coef * metric)``; ``coefs`` sorted by name, zero terms dropped.

    >>> e = parse("2*soc_final - soc_initial + 1")
    >>> e.metrics, e.evaluate({"soc_final": 0.75, "soc_initial": 0.5})
    (('soc_final', 'soc_initial'), 2.0)
    """

    coefs: tuple[tuple[str, float], ...] = ()
    const: float = 0.0

    @property
    def metrics(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.coefs)

    def evaluate(self, metrics: Mapping[str, float]) -> float:
        return self.const + sum(c * float(metrics[n]) for n, c in self.coefs)

    def __add__(self, other: Linear) -> Linear:
        merged = dict(self.coefs)
        for n, c in other.coefs:
            merged[n] = merged.get(n, 0.0) + c
        return Linear(tuple(sorted((n, c) for n, c in merged.items() if c != 0.0)),
                      self.const + other.const)

    def scaled(self, f: float) -> Linear:
        return Linear(tuple((n, c * f) for n, c in self.coefs if c * f != 0.0), self.const * f)


def _node(node: ast.AST, text: str, where: str) -> Linear:
    if isinstance(node, ast.Constant) and type(node.value) in (int, float):
        return Linear((), float(node.value))
    if isinstance(node, ast.Name):
        return Linear(((node.id, 1.0),))
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        return _node(node.operand, text, where).scaled(-1.0 if isinstance(node.op, ast.USub)
                                                       else 1.0)
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add | ast.Sub | ast.Mult | ast.Div):
        a, b = _node(node.left, text, where), _node(node.right, text, where)
        if isinstance(node.op, ast.Add | ast.Sub):
            return a + b.scaled(1.0 if isinstance(node.op, ast.Add) else -1.0)
        if isinstance(node.op, ast.Mult) and not (a.coefs and b.coefs):
            return b.scaled(a.const) if not a.coefs else a.scaled(b.const)
        if isinstance(node.op, ast.Div) and not b.coefs and b.const != 0.0:
            return a.scaled(1.0 / b.const)
        raise StudyError(f"{where}: {text!r} is not linear; multiply or divide metrics only "
                         f"by non-zero numbers")
    seg = ast.get_source_segment(text, node) or type(node).__name__
    raise StudyError(f"{where}: {seg!r} is not allowed in {text!r}; write a linear "
                     f"combination of metric names and numbers with + - * /")


def _ast(text: str, where: str) -> ast.AST:
    try:
        return ast.parse(text.strip(), mode="eval").body
    except SyntaxError as exc:
        raise StudyError(f"{where}: cannot parse {text!r} ({exc.msg}); fix the syntax") from None


def parse(text: str, where: str = "expression") -> Linear:
    """Parse a linear expression.

    >>> parse("(h2_consumed_g - 10) / 2")
    Linear(coefs=(('h2_consumed_g', 0.5),), const=-5.0)
    >>> parse("__import__('os')")
    Traceback (most recent call last):
    fchv_dae.errors.StudyError: expression: "__import__('os')" is not allowed in ...
    """
    e = _node(_ast(text, where), text.strip(), where)
    if not e.metrics:
        raise StudyError(f"{where}: {text!r} names no metric; use a metric such as "
                         f"h2_consumed_g")
    return e


def parse_constraint(text: str, where: str = "constraint") -> Linear:
    """The margin of ``a >= b`` (``a - b``) or ``a <= b`` (``b - a``).

    >>> parse_constraint("soc_final - soc_initial >= -0.01").evaluate(
    ...     {"soc_final": 0.695, "soc_initial": 0.7}) > 0
    True
    """
    node = _ast(text, where)
    if not (isinstance(node, ast.Compare) and len(node.ops) == 1
            and isinstance(node.ops[0], ast.GtE | ast.LtE)):
        raise StudyError(f"{where}: {text!r} is not one comparison; write "
                         f"'<expression> >= <number>' or '<expression> <= <number>'")
    a = _node(node.left, text.strip(), where)
    b = _node(node.comparators[0], text.strip(), where)
    margin = a + b.scaled(-1.0) if isinstance(node.ops[0], ast.GtE) else b + a.scaled(-1.0)
    if not margin.metrics:
        raise StudyError(f"{where}: {text!r} names no metric; constrain a metric expression")
    return margin
