"""The variants of a sweep: the product of the ``--vary`` values, each a checked scenario.

Every variant is the base scenario's TOML data with the varied values written
in (:func:`planner.sweeps.fields.set_field`), parsed again by the scenario
loader, so a variant is checked exactly as a scenario file is. Its id is a
SHA-256 of the base scenario's data, the varied values and the planning
options: the same variant of the same sweep has the same id in every run,
which is what lets an interrupted sweep resume.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner.errors import ScenarioError
from planner.sweeps.errors import VaryError
from planner.sweeps.fields import FieldError, loader_field, set_field
from planner.sweeps.options import SweepOptions
from planner.sweeps.vary import Vary, check_against
from planner.world.scenario import Scenario, builtin_scenarios, load_scenario

__all__ = ["BaseScenario", "Variant", "build_variants", "load_base", "value_text"]

#: Most variants one sweep may have.
MAX_VARIANTS = 1_000_000


@dataclass(frozen=True)
class BaseScenario:
    """The scenario a sweep varies.

    Attributes:
        source: Its file.
        base_dir: The folder relative URDF paths are read against.
        data: Its parsed TOML.
        digest: SHA-256 (hex) of its data as canonical JSON.
        scenario: The scenario, checked.
    """

    source: str
    base_dir: Path
    data: dict[str, Any]
    digest: str
    scenario: Scenario


@dataclass(frozen=True)
class Variant:
    """One variant of a sweep.

    Attributes:
        index: Its place in the product (the first ``--vary`` slowest).
        id: Stable id (16 hex digits of a SHA-256, see the module docstring).
        values: The varied values, field path -> value, in ``--vary`` order.
        data: Its scenario's TOML data.
        scenario: Its scenario, checked by the loader.
    """

    index: int
    id: str
    values: dict[str, Any]
    data: dict[str, Any]
    scenario: Scenario


def value_text(value: Any) -> str:
    """A varied value as table text (``1.4``, ``six_axis_arm``, ``[0.0, 1.4, 0.0]``)."""
    if isinstance(value, str):
        return value
    return json.dumps(value)


def load_base(ref: str | Path) -> BaseScenario:
    """Read the scenario a sweep varies (a shipped name or a scenario file).

    Raises:
        ScenarioError: It does not exist or is invalid (the loader's message).
    """
    scenario = load_scenario(ref)  # every check and message of a scenario file
    text = str(ref)
    shipped = builtin_scenarios()
    path = shipped[text] if text in shipped and not Path(text).exists() else Path(text)
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    digest = hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()
    return BaseScenario(str(path), path.resolve().parent, data, digest, scenario)


def variant_id(base: BaseScenario, values: dict[str, Any], options: SweepOptions,
               inputs: str = "") -> str:
    """The stable id of a variant (independent of the order the fields were given in).

    Args:
        base: The base scenario (its data's digest counts).
        values: The variant's values.
        options: The planning options.
        inputs: Digest of what else the plan reads (:func:`input_digest`).
    """
    key = {"base": base.digest, "values": sorted(values.items()), "options": options.to_json(),
           "inputs": inputs}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


@functools.lru_cache(maxsize=256)
def _file_digest(path: str, mtime_ns: int, size: int) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def input_digest(data: dict[str, Any], base_dir: Path) -> str:
    """SHA-256 of what a variant's plan reads besides its TOML.

    That is ssvplan's version and the bytes of every arm's URDF (and SRDF). A
    variant file written by another version, or before an arm's URDF was
    edited, therefore has another id and is planned again, never reused. An
    arm that does not resolve counts by its name (the plan then reports it).
    """
    from planner._version import __version__
    from robots.registry import resolve

    parts = [__version__]
    for entry in data.get("robot", []):
        arm = entry.get("arm") if isinstance(entry, dict) else None
        if not isinstance(arm, str):
            continue
        try:
            src = resolve(arm, relative_to=base_dir)
            for f in (src.urdf, getattr(src, "srdf", None)):
                if f is not None and Path(f).is_file():
                    st = Path(f).stat()
                    parts.append(_file_digest(str(f), st.st_mtime_ns, st.st_size))
        except Exception:  # noqa: BLE001 - an unknown arm is the plan's error to report
            parts.append(f"unresolved:{arm}")
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def build_variants(base: BaseScenario, varies: tuple[Vary, ...],
                   options: SweepOptions) -> tuple[Variant, ...]:
    """Every variant, each checked by the scenario loader.

    Raises:
        VaryError: No ``--vary``, two that set the same value, a value given
            twice, a field that
            names nothing, a value of the wrong type, or a variant the
            loader rejects (naming the ``--vary``, the value and the loader's
            message). Nothing is planned or written before this returns.
    """
    if not varies:
        raise VaryError("", "a sweep needs at least one --vary FIELD=SPEC (or [[vary]] table)")
    for i, a in enumerate(varies):
        for b in varies[:i]:
            if a.field.covers(b.field):
                raise a.error(f"sets the same value as {b.source} {b.text}; vary each value once")
        check_against(a, base.data)
        seen: set[str] = set()
        for value in a.values:
            text = json.dumps(value, sort_keys=True)
            if text in seen:
                raise a.error(f"gives the value {value_text(value)} more than once; each "
                              f"variant is planned once")
            seen.add(text)
    count = 1
    for v in varies:
        count *= len(v.values)
    if count > MAX_VARIANTS:
        raise varies[0].error(f"the --vary options give {count} variants (limit {MAX_VARIANTS})")
    out = []
    for index, combo in enumerate(itertools.product(*(v.values for v in varies))):
        data = base.data
        values: dict[str, Any] = {}
        for vary, value in zip(varies, combo, strict=True):
            try:
                data = set_field(data, vary.field, value)
            except FieldError as exc:
                raise vary.error(str(exc)) from exc
            values[vary.field.text] = value
        try:
            scenario = Scenario.from_dict(data, base.source, base.base_dir)
        except ScenarioError as exc:
            raise _blame(varies, base.data, values, exc) from exc
        out.append(Variant(index, variant_id(base, values, options,
                                             input_digest(data, base.base_dir)),
                           values, data, scenario))
    return tuple(out)


def _blame(varies: tuple[Vary, ...], data: dict[str, Any], values: dict[str, Any],
           exc: ScenarioError) -> VaryError:
    """The loader's error on a variant, as a VaryError naming the ``--vary`` it comes from."""
    bad = getattr(exc, "field", "")
    for vary in varies:
        fld = loader_field(data, vary.field)
        if bad == fld or bad.startswith(fld + ".") or bad.startswith(fld + "["):
            value = values[vary.field.text]
            return vary.error(f"the value {value_text(value)} is not valid for "
                              f"{vary.field.text}: {exc}")
    which = ", ".join(f"{k}={value_text(v)}" for k, v in values.items())
    return varies[-1].error(f"the variant {which} is not a valid scenario: {exc}")
