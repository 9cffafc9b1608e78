"""Field paths into a scenario: ``robot.R2.base_xyz``, ``robot.R2.base_rpy[2]``, ...

A path names one value of the scenario's TOML data:

* ``robot.NAME.KEY`` and ``obstacle.NAME.KEY``: a key of the ``[[robot]]`` or
  ``[[obstacle]]`` table whose ``name`` is NAME (``robot.R1.arm``,
  ``obstacle.block.center``);
* ``grid.KEY`` and ``planner.KEY``: a key of ``[grid]`` or ``[planner]``
  (``grid.resolution``, ``planner.clearance``);
* any of these with ``[i]``: one component of a vector (``base_rpy[2]``).

:func:`set_field` writes a value into a copy of the data. Whether the key
exists and the value has the right type is then decided by the scenario
loader itself (:meth:`planner.world.scenario.Scenario.from_dict`), so a
variant gets the same checks and messages as a scenario file.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass
from typing import Any

__all__ = [
    "FIELD_FORMS",
    "FieldError",
    "FieldPath",
    "current_value",
    "loader_field",
    "parse_field",
    "set_field",
]

#: The forms of a field path, for messages.
FIELD_FORMS = ("robot.NAME.KEY", "obstacle.NAME.KEY", "grid.KEY", "planner.KEY",
               "any of them with [i] for one component of a vector")

_NAMED = ("robot", "obstacle")
_TABLES = ("grid", "planner")
_PART = re.compile(r"^(?P<key>[A-Za-z_][A-Za-z0-9_]*)(?:\[(?P<index>-?\d+)\])?$")


class FieldError(ValueError):
    """A field path that does not parse or names nothing (the caller names the ``--vary``)."""


@dataclass(frozen=True)
class FieldPath:
    """One value of a scenario's TOML data.

    Attributes:
        text: The path as written (``robot.R2.base_rpy[2]``).
        table: ``"robot"``, ``"obstacle"``, ``"grid"`` or ``"planner"``.
        name: The robot's or obstacle's name, or None for ``grid``/``planner``.
        key: The key in that table (``base_rpy``).
        index: The vector component, or None for the whole value.
    """

    text: str
    table: str
    name: str | None
    key: str
    index: int | None = None

    def covers(self, other: FieldPath) -> bool:
        """Whether the two paths set overlapping values (the same key, whole or a component)."""
        same = (self.table, self.name, self.key) == (other.table, other.name, other.key)
        return same and (self.index is None or other.index is None or self.index == other.index)


def parse_field(text: str) -> FieldPath:
    """Parse a field path (see the module docstring).

    Raises:
        FieldError: It does not have one of the forms of :data:`FIELD_FORMS`.
    """
    parts = text.strip().split(".")
    forms = "; ".join(FIELD_FORMS)
    if parts[0] in _NAMED:
        if len(parts) != 3 or not parts[1]:
            raise FieldError(f"{text!r}: a {parts[0]} field is {parts[0]}.NAME.KEY ({forms})")
        table, name, last = parts[0], parts[1], parts[2]
    elif parts[0] in _TABLES:
        if len(parts) != 2:
            raise FieldError(f"{text!r}: a {parts[0]} field is {parts[0]}.KEY ({forms})")
        table, name, last = parts[0], None, parts[1]
    else:
        raise FieldError(f"{text!r}: unknown field path; valid forms: {forms}")
    m = _PART.match(last)
    if m is None:
        raise FieldError(f"{text!r}: {last!r} is not KEY or KEY[i] ({forms})")
    key = m["key"]
    if key == "name":
        raise FieldError(f"{text!r}: names cannot be varied (they identify the "
                         f"{table} in every variant and in the table's columns)")
    if table == "obstacle" and key == "shape":
        raise FieldError(f"{text!r}: an obstacle's shape cannot be varied (its other "
                         f"fields depend on it); vary its dimensions instead")
    index = None if m["index"] is None else int(m["index"])
    if index is not None and index < 0:  # one value, one name: [-1] would hide a duplicate
        raise FieldError(f"{text!r}: component indices count from 0 ([0], [1], ...), "
                         f"got [{index}]")
    return FieldPath(text.strip(), table, name, key, index)


def loader_field(data: dict[str, Any], path: FieldPath) -> str:
    """The field name the scenario loader uses in its messages (``robot[1].base_xyz``)."""
    if path.name is None:
        return f"{path.table}.{path.key}"
    return f"{path.table}[{_entry_index(data, path)}].{path.key}"


def current_value(data: dict[str, Any], path: FieldPath) -> Any:
    """The value the path names in ``data`` (None when the key is absent)."""
    if path.name is None:
        table = data.get(path.table)
        table = table if isinstance(table, dict) else {}
    else:
        table = data[path.table][_entry_index(data, path)]
    value = table.get(path.key)
    if path.index is None or value is None:
        return value
    return value[path.index] if isinstance(value, list) and -len(value) <= path.index \
        < len(value) else None


def set_field(data: dict[str, Any], path: FieldPath, value: Any) -> dict[str, Any]:
    """A deep copy of ``data`` with the path's value replaced.

    Args:
        data: Parsed scenario TOML (not modified).
        path: Where to write.
        value: The new value (TOML types: number, string, list of numbers).

    Returns:
        The new data.

    Raises:
        FieldError: The robot or obstacle does not exist (the valid names are
            listed), or a component is indexed in a value that is not a vector
            or out of its range.
    """
    out = copy.deepcopy(data)
    table = _table(out, path)
    if path.index is None:
        table[path.key] = copy.deepcopy(value)
        return out
    vec = table.get(path.key)
    if not isinstance(vec, list):
        what = "absent" if vec is None else f"{vec!r}, not a vector"
        raise FieldError(f"{path.text!r}: {path.key} is {what} in the scenario, so it has no "
                         f"component [{path.index}]; vary the whole {path.key} instead")
    if not -len(vec) <= path.index < len(vec):
        raise FieldError(f"{path.text!r}: {path.key} has {len(vec)} components, so [{path.index}] "
                         f"is out of range (valid: 0..{len(vec) - 1})")
    vec[path.index] = copy.deepcopy(value)
    return out


def _entry_index(data: dict[str, Any], path: FieldPath) -> int:
    entries = data.get(path.table)
    entries = entries if isinstance(entries, list) else []
    names = [e.get("name") for e in entries if isinstance(e, dict)]
    for i, e in enumerate(entries):
        if isinstance(e, dict) and e.get("name") == path.name:
            return i
    listed = ", ".join(repr(n) for n in names) or "none"
    raise FieldError(f"{path.text!r}: the scenario has no {path.table} named {path.name!r} "
                     f"(its {path.table}s: {listed})")


def _table(data: dict[str, Any], path: FieldPath) -> dict[str, Any]:
    if path.name is not None:
        return data[path.table][_entry_index(data, path)]
    table = data.setdefault(path.table, {})
    if not isinstance(table, dict):
        raise FieldError(f"{path.text!r}: [{path.table}] is not a table in the scenario")
    return table
