"""Checking a case file's values against the rules of `deployjax._casefile.schema`.

Everything is checked before a case is built: unknown keys, missing keys, types (a
boolean is not a number), finite numbers and physical ranges. Every problem is a
`CaseError` whose message names the offending key by its path, e.g.
``parachute.sections[1].mass: must be > 0, got -2.0``. `_casefile` checks each table
here and builds the case from the checked values.
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

from .._model.case import Case
from .._model.design import DesignVariable, OptimizeSettings
from .._model.dispersion import DISPERSIONS
from .._model.paths import parameter_paths
from .errors import CaseError
from .schema import (
    ATMOSPHERE_MODELS,
    DISPERSION_KEYS,
    NOT_DESIGN_VARIABLES,
    OPTIMIZE_KEYS,
    SECTION_KEYS,
    TABLES,
    VARIABLE_KEYS,
    Key,
    Range,
    string,
)

__all__ = [
    "check_atmosphere",
    "check_design_variable",
    "check_dispersions",
    "check_optimize",
    "check_sections",
    "check_table",
    "check_value",
    "describe",
    "parameter_range",
    "physical_range",
    "quote",
    "suggest",
]


def describe(value: Any) -> str:
    """A value as an error message shows it: ``string "fast"``, ``boolean true``."""
    if isinstance(value, bool | np.bool_):
        return f"boolean {str(bool(value)).lower()}"
    if isinstance(value, str):
        return f"string {quote(value)}"
    if isinstance(value, numbers.Real):
        return f"number {value!r}"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list | tuple):
        return "an array"
    return f"{type(value).__name__} {value!s}"


def quote(text: str) -> str:
    """A string as the messages show it: a TOML basic string."""
    out = ['"']
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def suggest(key: str, candidates) -> str:
    close = difflib.get_close_matches(key, list(candidates), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_value(path: str, rule: Key, value: Any) -> Any:
    """``value`` as the module field takes it, or a `CaseError`."""
    if rule.type == "string":
        if not isinstance(value, str):
            raise CaseError(path, f"expected a string, got {describe(value)}")
        if rule.choices is not None and value not in rule.choices:
            allowed = ", ".join(quote(c) for c in rule.choices)
            raise CaseError(path, f"must be one of {allowed}, got {quote(value)}")
        return value
    is_bool = isinstance(value, bool | np.bool_)
    if rule.type == "boolean":
        if not is_bool:
            raise CaseError(path, f"expected true or false, got {describe(value)}")
        return bool(value)
    if rule.type == "integer":
        if is_bool or not isinstance(value, numbers.Integral):
            raise CaseError(path, f"expected an integer, got {describe(value)}")
        value = int(value)
    else:
        if is_bool or not isinstance(value, numbers.Real):
            raise CaseError(path, f"expected a number, got {describe(value)}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond float range
            value = math.inf if value > 0 else -math.inf
        if not math.isfinite(value):
            raise CaseError(path, f"must be finite, got {value!r}")
    if rule.range is not None and value not in rule.range:
        raise CaseError(path, f"must be {rule.range}, got {value!r}")
    return value


def check_table(path: str, value: Any, keys: dict[str, Key], *, extra=()) -> dict:
    """The checked keys of a table, by name; ``extra`` keys are left for the caller.

    Missing optional keys are left out (the module's defaults apply)."""
    if not isinstance(value, Mapping):
        raise CaseError(path, f"expected a table, got {describe(value)}")
    for key in value:
        if key not in keys and key not in extra:
            raise CaseError(
                path, f"unknown key {key!r}" + suggest(str(key), [*keys, *extra])
            )
    checked = {}
    for key, rule in keys.items():
        if key in value:
            checked[key] = check_value(_join(path, key), rule, value[key])
        elif rule.required:
            raise CaseError(path, f"missing required key {key!r}")
    return checked


def check_atmosphere(value: Any) -> tuple[str, dict]:
    path = "atmosphere"
    other_keys = {k for m in ATMOSPHERE_MODELS.values() for k in m.keys}
    model_rule = string(ATMOSPHERE_MODELS)
    (model,) = check_table(
        path, value, {"model": model_rule}, extra=other_keys
    ).values()
    keys = ATMOSPHERE_MODELS[model].keys
    for key in value:
        if key != "model" and key not in keys:
            users = [m for m, spec in ATMOSPHERE_MODELS.items() if key in spec.keys]
            raise CaseError(
                path,
                f"key {key!r} is not used by model {quote(model)} (only by "
                f"{', '.join(quote(m) for m in users)})",
            )
    return model, check_table(path, value, keys, extra={"model"})


def _check_array_of_tables(path: str, value: Any) -> None:
    if not isinstance(value, list | tuple) or not all(
        isinstance(s, Mapping) for s in value
    ):
        raise CaseError(
            path, f"expected an array of tables ([[{path}]]), got {describe(value)}"
        )


def check_sections(value: Any) -> list[dict]:
    path = "parachute.sections"
    _check_array_of_tables(path, value)
    if len(value) == 0:
        raise CaseError(path, "a parachute needs at least one section")
    sections = []
    first_with_name: dict[str, int] = {}
    for i, entry in enumerate(value):
        section = check_table(f"{path}[{i}]", entry, SECTION_KEYS)
        section.setdefault("name", f"section {i}")
        name = section["name"]
        if name in first_with_name:
            raise CaseError(
                f"{path}[{i}].name",
                f"duplicate section name {quote(name)} (also "
                f"{path}[{first_with_name[name]}])",
            )
        first_with_name[name] = i
        sections.append(section)
    return sections


def _rule_for(path: str, model: str) -> Key | None:
    """The case-file rule of the parameter at ``path`` (``None`` if it has none)."""
    head, _, key = path.rpartition(".")
    if head.startswith("parachute.sections["):
        return SECTION_KEYS.get(key)
    if head == "atmosphere":
        return ATMOSPHERE_MODELS[model].keys.get(key)
    table = TABLES.get(head)
    return None if table is None else table.keys.get(key)


def check_optimize(value: Any, case: Case) -> OptimizeSettings:
    """The ``[optimize]`` table; design variables must name parameters of ``case``
    with bounds inside the parameter's own range."""
    path = "optimize"
    checked = check_table(path, value, OPTIMIZE_KEYS, extra={"variables"})
    entries = value.get("variables", [])
    _check_array_of_tables(f"{path}.variables", entries)
    known = parameter_paths(case, system="all")
    variables = []
    first_with_parameter: dict[str, int] = {}
    for i, entry in enumerate(entries):
        where = f"{path}.variables[{i}]"
        variable = check_table(where, entry, VARIABLE_KEYS)
        check_design_variable(
            case,
            variable["parameter"],
            variable["low"],
            variable["high"],
            where=where,
            known=known,
        )
        parameter = variable["parameter"]
        if parameter in first_with_parameter:
            raise CaseError(
                f"{where}.parameter",
                f"duplicate design variable {quote(parameter)} (also "
                f"{path}.variables[{first_with_parameter[parameter]}])",
            )
        first_with_parameter[parameter] = i
        variables.append(DesignVariable(**variable))
    return OptimizeSettings(**checked, variables=tuple(variables))


def check_design_variable(
    case: Case,
    parameter: str,
    low: float | None = None,
    high: float | None = None,
    *,
    where: str = "variable",
    known=None,
) -> None:
    """Check that ``parameter`` can be a design variable of ``case`` within
    ``low .. high``: the rule of ``[[optimize.variables]]``, for every caller.

    The path must name a numeric parameter of the case (any system's table) outside
    the settings tables (`NOT_DESIGN_VARIABLES`); ``low < high`` when both are
    given, and each bound given must lie in the parameter's physical range.

    Raises:
        CaseError: naming ``where.parameter``, ``where.low`` or ``where.high``.
    """
    if known is None:
        known = parameter_paths(case, system="all")
    _check_parameter_path(f"{where}.parameter", parameter, known, "a design variable")
    for name, bound in (("low", low), ("high", high)):
        if bound is not None and not math.isfinite(bound):
            raise CaseError(
                f"{where}.{name}", f"must be a finite number, got {bound!r}"
            )
    if low is not None and high is not None and not low < high:
        raise CaseError(f"{where}.high", f"must be > low ({low!r}), got {high!r}")
    allowed = physical_range(parameter, type(case.atmosphere).model)
    for name, bound in (("low", low), ("high", high)):
        if bound is not None and bound not in allowed:
            raise CaseError(
                f"{where}.{name}",
                f"must be {allowed} (the range of {parameter}), got {bound!r}",
            )


def physical_range(path: str, model: str) -> Range:
    """The range of values the case file allows for the parameter at ``path``: the
    key's own, and for ``flight.altitude`` the atmosphere model's (the US 1976
    standard atmosphere covers 0 to 86 km). Every door uses it: the case file,
    `set_parameter`, design-variable bounds and the truncation of Monte-Carlo
    draws."""
    altitudes = ATMOSPHERE_MODELS[model].altitude
    if path == "flight.altitude" and altitudes is not None:
        return altitudes
    rule = _rule_for(path, model)
    return Range() if rule is None or rule.range is None else rule.range


def parameter_range(case: Case, path: str) -> Range:
    """The range of values the case file allows for the parameter of ``case`` at
    ``path``: `physical_range`, and for a dispersion's settings those of its
    distribution (``std`` > 0, ...; ``low`` and ``high`` in the dispersed
    parameter's own range)."""
    model = type(case.atmosphere).model
    if path.startswith("dispersions["):
        index = int(path[len("dispersions[") : path.index("]")])
        key = path.rpartition(".")[2]
        dispersion = case.dispersions[index]
        if key in ("low", "high"):
            return physical_range(dispersion.parameter, model)
        rule = DISPERSION_KEYS[dispersion.distribution].get(key)
        return Range() if rule is None or rule.range is None else rule.range
    return physical_range(path, model)


def _check_parameter_path(where: str, parameter: str, known, what: str) -> None:
    if parameter not in known:
        close = difflib.get_close_matches(parameter, list(known), n=3, cutoff=0.6)
        hint = f"; close matches: {', '.join(close)}" if close else ""
        raise CaseError(
            where, f"{quote(parameter)} is not a numeric parameter of this case{hint}"
        )
    if parameter.split(".")[0].split("[")[0] in NOT_DESIGN_VARIABLES:
        raise CaseError(
            where,
            f"{quote(parameter)} cannot be {what} (the tables "
            f"{', '.join(f'[{t}]' for t in NOT_DESIGN_VARIABLES)} are settings, "
            "not design)",
        )


def check_dispersions(value: Any, case: Case, model: str) -> tuple:
    """The ``[[dispersions]]`` entries as dispersion modules."""
    path = "dispersions"
    _check_array_of_tables(path, value)
    known = parameter_paths(case, system="all")
    out = []
    first: dict[str, int] = {}
    for i, entry in enumerate(value):
        where = f"{path}[{i}]"
        head = check_table(
            where,
            {k: v for k, v in entry.items() if k in ("parameter", "distribution")},
            {"parameter": string(), "distribution": string(DISPERSIONS)},
        )
        parameter, distribution = head["parameter"], head["distribution"]
        _check_parameter_path(f"{where}.parameter", parameter, known, "dispersed")
        if parameter in first:
            raise CaseError(
                f"{where}.parameter",
                f"{quote(parameter)} is already dispersed by {path}[{first[parameter]}]",
            )
        first[parameter] = i
        keys = DISPERSION_KEYS[distribution]
        rest = {
            k: v for k, v in entry.items() if k not in ("parameter", "distribution")
        }
        for key in rest:
            if key not in keys:
                users = [d for d, k in DISPERSION_KEYS.items() if key in k]
                used = f" (only by {', '.join(map(quote, users))})" if users else ""
                raise CaseError(
                    where,
                    f"key {key!r} is not used by distribution {quote(distribution)}"
                    f"{used}",
                )
        settings = check_table(where, rest, keys)
        nominal = float(known[parameter])
        allowed = physical_range(parameter, model)
        if "std" in keys:
            if ("std" in settings) == ("relative_std" in settings):
                raise CaseError(where, "give exactly one of 'std' and 'relative_std'")
            if "relative_std" in settings:
                if nominal == 0.0:
                    raise CaseError(
                        f"{where}.relative_std",
                        f"the nominal value of {parameter} is 0; give 'std'",
                    )
                settings["std"] = settings.pop("relative_std") * abs(nominal)
        if distribution == "lognormal" and not nominal > 0:
            raise CaseError(
                f"{where}.distribution",
                f"a lognormal needs a nominal value > 0, {parameter} is {nominal!r}",
            )
        if "low" in keys:
            if not settings["low"] < settings["high"]:
                raise CaseError(
                    f"{where}.high",
                    f"must be > low ({settings['low']!r}), got {settings['high']!r}",
                )
            bounds = ("low", "high") if distribution == "uniform" else ()
            for bound in bounds:
                if settings[bound] not in allowed:
                    raise CaseError(
                        f"{where}.{bound}",
                        f"must be {allowed} (the range of {parameter}), got "
                        f"{settings[bound]!r}",
                    )
            if distribution == "truncated_normal" and not (
                settings["low"] in allowed or settings["high"] in allowed
            ):
                raise CaseError(
                    where,
                    f"[low, high] does not overlap the range of {parameter} ({allowed})",
                )
        out.append(DISPERSIONS[distribution](parameter=parameter, **settings))
    return tuple(out)
