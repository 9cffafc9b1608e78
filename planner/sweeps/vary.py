"""One ``--vary FIELD=SPEC``: a field path and the values it takes."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from planner.sweeps.errors import VaryError
from planner.sweeps.fields import FieldError, FieldPath, current_value, parse_field
from planner.sweeps.spec import SPEC_FORMS, SpecError, parse_spec

__all__ = ["Vary", "as_vary", "check_against", "parse_vary"]


@dataclass(frozen=True)
class Vary:
    """A varied field and its values.

    Attributes:
        text: How it was given (``robot.R2.base_xyz[1]=linspace(1.3, 1.5, 3)``), for messages.
        field: The field path.
        values: The values, in order (numbers, strings or vectors as lists).
        source: ``"--vary"`` or the sweep file it came from.
    """

    text: str
    field: FieldPath
    values: tuple[Any, ...]
    source: str = "--vary"

    def error(self, message: str) -> VaryError:
        """A :class:`VaryError` naming this ``--vary``."""
        return VaryError(self.text, message, field=self.field.text, source=self.source)


def parse_vary(text: str, source: str = "--vary") -> Vary:
    """Parse ``FIELD=SPEC``.

    Raises:
        VaryError: No ``=``, a bad field path or a bad SPEC (the message names the text).
    """
    fld, sep, spec = text.partition("=")
    if not sep or not fld.strip() or not spec.strip():
        raise VaryError(text, f"expected FIELD=SPEC, e.g. robot.R2.base_xyz[1]=[1.3, 1.4]; "
                        f"SPEC is one of {', '.join(SPEC_FORMS)}", source=source)
    try:
        path = parse_field(fld)
    except FieldError as exc:
        raise VaryError(text, str(exc), source=source) from exc
    try:
        values = parse_spec(spec)
    except SpecError as exc:
        raise VaryError(text, str(exc), field=path.text, source=source) from exc
    return Vary(text, path, values, source)


def as_vary(item: object, source: str = "--vary") -> Vary:
    """A :class:`Vary` from ``"FIELD=SPEC"``, ``(field, values)`` or a :class:`Vary`.

    Raises:
        VaryError: The item is none of these, or invalid.
    """
    if isinstance(item, Vary):
        return item
    if isinstance(item, str):
        return parse_vary(item, source)
    if isinstance(item, tuple | list) and len(item) == 2 and isinstance(item[0], str):
        fld, values = item
        text = f"{fld}={values!r}"
        try:
            path = parse_field(fld)
        except FieldError as exc:
            raise VaryError(text, str(exc), source=source) from exc
        if isinstance(values, str):
            return parse_vary(f"{fld}={values}", source)
        if not isinstance(values, Sequence) or not values:
            raise VaryError(text, "the values must be a non-empty list", field=fld,
                            source=source)
        return Vary(text, path, tuple(_plain(v) for v in values), source)
    raise VaryError(repr(item), "expected 'FIELD=SPEC' or a (field, values) pair",
                    source=source)


def _plain(v: Any) -> Any:
    """A value as TOML data (numpy scalars and arrays to Python numbers and lists)."""
    if hasattr(v, "tolist"):
        return v.tolist()
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


def _kind(v: Any) -> str:
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, int | float):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return f"a vector of {len(v)}"
    return f"a {type(v).__name__}"


def check_against(vary: Vary, data: dict[str, Any]) -> None:
    """Check the field exists in ``data`` (as far as names go) and the values' types.

    The value's type must match the scenario's current value where it has one
    (a vector for a vector, a number for a number, a string for a string); the
    loader then checks each variant in full.

    Raises:
        VaryError: Naming the ``--vary``, the field and what is valid.
    """
    try:
        base = current_value(data, vary.field)
    except FieldError as exc:
        raise vary.error(str(exc)) from exc
    if base is None:
        return
    want = _kind(base)
    for v in vary.values:
        got = _kind(v)
        if got == want or (want.startswith("a vector") and got.startswith("a vector")):
            continue
        hint = ""
        if want.startswith("a vector") and not got.startswith("a vector"):
            n = len(base)
            hint = (f"; give whole vectors ([[...], [...]]), grid(...) over its {n} components, "
                    f"or vary one component ({vary.field.text}[i], i in 0..{n - 1})")
        raise vary.error(f"{vary.field.text} is {want} in the scenario ({base!r}), but the "
                         f"SPEC gives {got} ({v!r}){hint}")
