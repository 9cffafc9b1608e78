"""Sweep files: the scenario and its ``[[vary]]`` tables in TOML, for repeatable runs.

::

    scenario = "example1"            # a shipped name, or a path relative to this file
    [[vary]]
    field = "robot.R2.base_xyz[1]"
    spec = "linspace(1.3, 1.6, 4)"   # any SPEC of --vary ...
    [[vary]]
    field = "robot.R2.base_rpy[2]"
    values = [3.0, 3.14159, 3.3]     # ... or the values as a TOML list

``ssvplan sweep FILE.toml`` reads it (``--vary`` options add to its tables).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner.sweeps.errors import VaryError
from planner.sweeps.vary import Vary, as_vary

__all__ = ["SweepFile", "is_sweep_file", "read_sweep_file"]

_TOP = {"scenario", "description", "vary"}
_VARY = {"field", "values", "spec"}


@dataclass(frozen=True)
class SweepFile:
    """A parsed sweep file.

    Attributes:
        path: The file.
        scenario: The scenario it names: a shipped name or a path (resolved
            against the file's folder when it exists there).
        varies: Its ``[[vary]]`` tables, in order.
    """

    path: Path
    scenario: str
    varies: tuple[Vary, ...]


def _read(path: Path) -> dict[str, Any] | None:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None


def is_sweep_file(ref: str | Path) -> bool:
    """Whether ``ref`` is a TOML file with ``[[vary]]`` tables (a scenario has none)."""
    path = Path(ref)
    if path.suffix != ".toml" or not path.is_file():
        return False
    data = _read(path)
    return isinstance(data, dict) and "vary" in data


def read_sweep_file(ref: str | Path) -> SweepFile:
    """Read and check a sweep file.

    Raises:
        VaryError: An unreadable file, unknown keys, no scenario, or a bad
            ``[[vary]]`` table (the message names the file and the table).
    """
    path = Path(ref)
    src = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise VaryError("", f"cannot be read ({exc})", source=src) from exc
    except tomllib.TOMLDecodeError as exc:
        raise VaryError("", f"not valid TOML ({exc})", source=src) from exc
    unknown = sorted(set(data) - _TOP)
    if unknown:
        raise VaryError(unknown[0], f"unknown key; valid keys: {', '.join(sorted(_TOP))}",
                        source=src)
    scenario = data.get("scenario")
    if not isinstance(scenario, str) or not scenario:
        raise VaryError("scenario", "missing: name the scenario (a shipped name or a TOML "
                        "path relative to this file)", source=src)
    local = path.resolve().parent / scenario
    if local.is_file():
        scenario = str(local)
    tables = data.get("vary")
    if not isinstance(tables, list) or not tables:
        raise VaryError("[[vary]]", "a sweep file needs at least one [[vary]] table",
                        source=src)
    varies = []
    for i, t in enumerate(tables):
        label = f"[[vary]] #{i + 1}"
        if not isinstance(t, dict):
            raise VaryError(label, "must be a table", source=src)
        bad = sorted(set(t) - _VARY)
        if bad:
            raise VaryError(label, f"unknown key {bad[0]!r}; valid keys: field, and one of "
                            f"values or spec", source=src)
        fld = t.get("field")
        if not isinstance(fld, str) or not fld:
            raise VaryError(label, "needs field = \"PATH\" (e.g. \"robot.R2.base_xyz\")",
                            source=src)
        if ("values" in t) == ("spec" in t):
            raise VaryError(f"{label} ({fld})", "give exactly one of values = [...] or "
                            "spec = \"...\"", source=src)
        if "spec" in t:
            if not isinstance(t["spec"], str):
                raise VaryError(f"{label} ({fld})", "spec must be a string such as "
                                "\"linspace(1.3, 1.6, 4)\"", source=src)
            varies.append(as_vary(f"{fld}={t['spec']}", source=f"{src} {label}:"))
        else:
            values = t["values"]
            if not isinstance(values, list) or not values:
                raise VaryError(f"{label} ({fld})", "values must be a non-empty list",
                                source=src)
            varies.append(as_vary((fld, values), source=f"{src} {label}:"))
    return SweepFile(path, scenario, tuple(varies))
