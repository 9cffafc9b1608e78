"""The SPEC of ``--vary FIELD=SPEC``: which values a field takes.

A SPEC is one of:

* a list, ``[0.9, 1.0, 1.1]`` (numbers, strings such as arm names, or whole
  vectors: ``[[0, 1.4, 0], [0, 1.5, 0]]``);
* a range: ``linspace(START, STOP, N)`` (N values, both ends included) or
  ``arange(START, STOP, STEP)`` (STOP excluded, as numpy's);
* for a vector, a grid over its components: ``grid(C0, C1, C2)``, each
  component a number, a list or a range; the values are their product, last
  component fastest.

Numbers may be written as arithmetic on literals and ``pi``
(``linspace(-pi / 2, pi / 2, 5)``). The text is parsed with :mod:`ast` and only
these forms are evaluated: nothing else runs.
"""

from __future__ import annotations

import ast
import itertools
import math
import operator
from typing import Any

import numpy as np

__all__ = ["SPEC_FORMS", "SpecError", "parse_spec"]

#: The forms a SPEC may take, for messages.
SPEC_FORMS = ("[v1, v2, ...]", "linspace(start, stop, n)", "arange(start, stop, step)",
              "grid(c0, c1, ...)")

#: Most values one SPEC may give (a guard against a typo such as ``linspace(0, 1, 1e9)``).
MAX_VALUES = 100_000

#: Longest SPEC text [characters] (longer lists belong in a sweep file).
MAX_SPEC_CHARS = 10_000

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv}
_NAMES = {"pi": math.pi}


class SpecError(ValueError):
    """A SPEC that does not parse, or gives no values (the caller names the ``--vary``)."""


def parse_spec(text: str) -> tuple[Any, ...]:
    """The values a SPEC gives, in order.

    Args:
        text: The SPEC (the part of ``--vary`` after ``=``).

    Returns:
        The values: floats, ints, strings, or lists of numbers (vectors).

    Raises:
        SpecError: It does not parse, uses a form that is not allowed, or gives
            no values (an empty list or range).
    """
    if len(text) > MAX_SPEC_CHARS:
        raise SpecError(f"a SPEC of {len(text)} characters (limit {MAX_SPEC_CHARS}); use a "
                        "range or a sweep file")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise SpecError(f"cannot parse {text!r} ({exc.msg}); a SPEC is one of "
                        f"{', '.join(SPEC_FORMS)}") from exc
    except (RecursionError, MemoryError, ValueError) as exc:
        raise SpecError(f"cannot parse {text!r} ({type(exc).__name__})") from exc
    node = tree.body
    try:
        if isinstance(node, ast.Call):
            values = _call(node, top=True)
        elif isinstance(node, ast.List | ast.Tuple):
            values = [_value(e) for e in node.elts]
        else:
            raise SpecError(f"{text!r} is a single value; give a list ([{text.strip()}]) or "
                            f"a range: {', '.join(SPEC_FORMS)}")
    except (RecursionError, OverflowError, ValueError, TypeError) as exc:
        if isinstance(exc, SpecError):
            raise
        raise SpecError(f"{text!r}: {type(exc).__name__}: {exc}") from exc
    bad = [v for v in values if not _finite(v)]
    if bad:
        raise SpecError(f"{text!r} gives a value that is not a finite number: {bad[0]!r}")
    if not values:
        raise SpecError(f"{text!r} gives no values (an empty list or range)")
    if len(values) > MAX_VALUES:
        raise SpecError(f"{text!r} gives {len(values)} values (limit {MAX_VALUES})")
    return tuple(values)


def _finite(v: Any) -> bool:
    """Whether a value is a string or finite number(s)."""
    if isinstance(v, str):
        return True
    if isinstance(v, list):
        return all(_finite(x) for x in v)
    return isinstance(v, int) or math.isfinite(v)


def _value(node: ast.expr) -> Any:
    """A literal value: number, string, or a list of numbers (a vector)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.List | ast.Tuple):
        return [_number(e) for e in node.elts]
    return _number(node)


def _number(node: ast.expr) -> float | int:
    if isinstance(node, ast.Constant) and isinstance(node.value, int | float) \
            and not isinstance(node.value, bool):
        return node.value
    if isinstance(node, ast.Name) and node.id in _NAMES:
        return _NAMES[node.id]
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        v = _number(node.operand)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        try:
            return _BINOPS[type(node.op)](_number(node.left), _number(node.right))
        except ZeroDivisionError as exc:
            raise SpecError("division by zero") from exc
    raise SpecError(f"{ast.unparse(node)!r} is not a number (numbers, strings, lists, "
                    f"'pi' and + - * / are allowed)")


def _clean(x: float) -> float:
    """A computed float to 12 significant digits (``1.4``, not ``1.4000000000000001``)."""
    return float(f"{x:.12g}")


def _call(node: ast.Call, top: bool) -> list[Any]:
    name = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
    if node.keywords:
        raise SpecError(f"{name}(...) takes positional arguments only")
    if name == "linspace":
        start, stop, n = _args(node, name, 3)
        if not isinstance(n, int) or isinstance(n, bool):
            raise SpecError(f"linspace's third argument is a count, got {n!r}")
        if n < 0:
            raise SpecError(f"linspace's count must be >= 0, got {n}")
        if n > MAX_VALUES:
            raise SpecError(f"linspace(..., {n}) gives more than {MAX_VALUES} values")
        with np.errstate(all="ignore"):  # an inf or nan end is refused by the caller
            return [_clean(v) for v in np.linspace(start, stop, n)]
    if name == "arange":
        start, stop, step = _args(node, name, 3)
        if step == 0:
            raise SpecError("arange's step must not be 0")
        count = math.ceil((stop - start) / step - 1e-9)
        if count > MAX_VALUES:
            raise SpecError(f"arange gives {count} values (limit {MAX_VALUES})")
        return [_clean(start + i * step) for i in range(max(0, count))]
    if name == "grid" and top:
        comps = []
        for i, arg in enumerate(node.args):
            if isinstance(arg, ast.Call):
                vals = _call(arg, top=False)
            elif isinstance(arg, ast.List | ast.Tuple):
                vals = [_number(e) for e in arg.elts]
            else:
                vals = [_number(arg)]
            if not vals:
                raise SpecError(f"grid(...)'s component {i} gives no values")
            comps.append(vals)
        if not comps:
            raise SpecError("grid() needs one argument per vector component")
        return [list(v) for v in itertools.product(*comps)]
    valid = "linspace, arange, grid" if top else "linspace, arange"
    raise SpecError(f"unknown function {name!r} (valid here: {valid})")


def _args(node: ast.Call, name: str, n: int) -> list[float | int]:
    if len(node.args) != n:
        raise SpecError(f"{name} takes {n} arguments, got {len(node.args)}")
    return [_number(a) for a in node.args]
