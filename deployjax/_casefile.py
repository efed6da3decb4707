"""Case files: TOML in, a validated `Case` out (and back).

A case file has one table per module of the case, its keys the module's field names
(see ``cases/default.toml``, the built-in default). Everything is checked before a
case is built: unknown keys, missing keys, types (a boolean is not a number), finite
numbers and physical ranges. Every problem is a `CaseError` whose message
names the offending key by its path, e.g.
``parachute.sections[1].mass: must be > 0, got -2.0``.

The rules are the declarative tables ``TABLES``, ``SECTION_KEYS`` and
``ATMOSPHERE_MODELS`` below: to add a parameter, add its field to the module and one
line here.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import os
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import equinox as eqx
import numpy as np

from ._atmosphere import ATMOSPHERES
from ._case import (
    ATOL_RANGE,
    MAX_STEPS_RANGE,
    RTOL_RANGE,
    Case,
    Constraints,
    Deployment,
    Simulation,
)
from ._design import DesignVariable, OptimizeSettings
from ._dispersion import DISPERSIONS
from ._parachute import Bag, Parachute, Section
from ._systems import SYSTEMS, Drogue, Mortar, Rocket
from ._vehicle import Flight, Planet, Vehicle
from ._weights import MortarWeightModel

__all__ = [
    "DEFAULT_CASE_FILE",
    "CaseError",
    "case_from_dict",
    "case_to_dict",
    "default_case",
    "default_case_text",
    "dumps_case",
    "load_case",
    "loads_case",
    "save_case",
]


class CaseError(ValueError):
    """A case file (or case dictionary) that is not a valid case.

    Attributes:
        path: the offending key's path, e.g. ``"parachute.sections[1].mass"``, or the
            table holding an unknown or missing key (``""`` at the top level).
        problem: what is wrong with it.
        source: the file the case came from, or ``None``.
    """

    def __init__(self, path: str, problem: str, source: str | None = None):
        super().__init__(path, problem, source)
        self.path = path
        self.problem = problem
        self.source = source

    def __str__(self) -> str:
        parts = [p for p in (self.source, self.path) if p]
        return ": ".join([*parts, self.problem])


# --------------------------------------------------------------------------------------
# The rules.
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Range:
    """An interval ``low .. high``; either bound may be ``None`` (unbounded) or open."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False

    def __contains__(self, x: float) -> bool:
        if self.low is not None and (x <= self.low if self.low_open else x < self.low):
            return False
        if self.high is not None and (
            x >= self.high if self.high_open else x > self.high
        ):
            return False
        return True

    def closed(self) -> tuple[float, float]:
        """The interval as closed float bounds: an unbounded end is -+inf, an open
        end is nudged inward (to the next float; a 0 to 1e-300)."""
        low = -math.inf if self.low is None else float(self.low)
        high = math.inf if self.high is None else float(self.high)
        if self.low_open:
            low = float(np.nextafter(low, math.inf)) if low != 0.0 else 1e-300
        if self.high_open:
            high = float(np.nextafter(high, -math.inf))
        return low, high

    def __str__(self) -> str:
        if self.high is None:
            return f"{'>' if self.low_open else '>='} {self.low:g}"
        if self.low is None:
            return f"{'<' if self.high_open else '<='} {self.high:g}"
        left = "(" if self.low_open else "["
        right = ")" if self.high_open else "]"
        return f"in {left}{self.low:g}, {self.high:g}{right}"


POSITIVE = Range(0.0, low_open=True)
NON_NEGATIVE = Range(0.0)
WAKE_FACTOR = Range(0.0, 1.5)


@dataclasses.dataclass(frozen=True)
class Key:
    """The rule for one key of a table.

    Attributes:
        type: ``"number"`` (an int or a float, not a bool; finite), ``"integer"`` or
            ``"string"``.
        range: the values allowed (numbers), or ``None`` for any finite value.
        required: whether the key must be present. A missing optional key takes the
            default of the module's field.
        choices: the values allowed (strings), or ``None`` for any string.
    """

    type: str
    range: Range | None = None
    required: bool = True
    choices: tuple[str, ...] | None = None


def number(range: Range | None = None, *, required: bool = True) -> Key:
    return Key("number", range, required)


def integer(range: Range | None = None, *, required: bool = True) -> Key:
    return Key("integer", range, required)


def string(choices=None, *, required: bool = True) -> Key:
    return Key("string", None, required, None if choices is None else tuple(choices))


@dataclasses.dataclass(frozen=True)
class Table:
    """The rules for one table: the module it builds and the rule of each key."""

    module: type[eqx.Module]
    keys: dict[str, Key]
    required: bool = True
    #: An absent table is ``None`` in the case (not its module's defaults).
    absent_is_none: bool = False


@dataclasses.dataclass(frozen=True)
class AtmosphereModel:
    """The keys of ``[atmosphere]`` for one model (besides ``model``), and the range
    of ``flight.altitude`` the model covers (``None``: any finite altitude)."""

    keys: dict[str, Key]
    altitude: Range | None = None


#: The plain tables: name -> the module it builds and its keys. The system tables are
#: optional here; the one ``deployment.system`` names is then required.
TABLES: dict[str, Table] = {
    "planet": Table(Planet, {"gravity": number(NON_NEGATIVE, required=False)}, False),
    "flight": Table(
        Flight,
        {
            "velocity": number(POSITIVE),
            "altitude": number(),
            "flight_path_angle": number(Range(-90.0, 90.0), required=False),
        },
    ),
    "vehicle": Table(
        Vehicle, {"mass": number(POSITIVE), "drag_area": number(NON_NEGATIVE)}
    ),
    "bag": Table(
        Bag,
        {
            "mass": number(POSITIVE),
            "drag_area": number(NON_NEGATIVE),
            "area": number(NON_NEGATIVE),
            "wake_factor": number(WAKE_FACTOR),
        },
    ),
    "deployment": Table(Deployment, {"system": string(SYSTEMS)}),
    "mortar": Table(
        Mortar,
        {
            "ejection_velocity": number(NON_NEGATIVE),
            "stroke": number(POSITIVE),
            "bore_area": number(POSITIVE),
        },
        False,
    ),
    "drogue": Table(
        Drogue,
        {
            "drag_area": number(NON_NEGATIVE),
            "wake_factor": number(WAKE_FACTOR),
            "mass": number(POSITIVE),
            "initial_rate": number(NON_NEGATIVE),
            "stroke": number(POSITIVE, required=False),
        },
        False,
    ),
    "rocket": Table(
        Rocket,
        {
            "total_impulse": number(POSITIVE),
            "thrust": number(POSITIVE),
            "specific_impulse": number(POSITIVE),
            "mass_fraction": number(Range(0.0, 1.0, low_open=True)),
            "drag_area": number(NON_NEGATIVE),
            "wake_factor": number(WAKE_FACTOR),
            "initial_rate": number(NON_NEGATIVE),
        },
        False,
    ),
    "mortar_weight": Table(
        MortarWeightModel,
        {
            "intercept": number(required=False),
            "slope": number(NON_NEGATIVE, required=False),
        },
        False,
        absent_is_none=True,
    ),
    "constraints": Table(
        Constraints,
        {
            "min_tension": number(required=False),
            "max_deployment_time": number(POSITIVE, required=False),
            "max_reaction_load": number(POSITIVE, required=False),
        },
        False,
    ),
    "simulation": Table(
        Simulation,
        {
            "time_limit": number(POSITIVE, required=False),
            "rtol": number(Range(*RTOL_RANGE), required=False),
            "atol": number(Range(*ATOL_RANGE, low_open=True), required=False),
            "max_steps": integer(Range(*map(float, MAX_STEPS_RANGE)), required=False),
        },
        False,
    ),
}

#: The keys of each ``[[parachute.sections]]`` entry. A missing name is
#: ``"section {i}"``, i its index in the list.
SECTION_KEYS: dict[str, Key] = {
    "name": string(required=False),
    "length": number(POSITIVE),
    "mass": number(POSITIVE),
    "friction": number(NON_NEGATIVE),
    "pressure_parameter": number(NON_NEGATIVE),
}

#: The plain keys of ``[optimize]`` (``variables`` has its own rules).
OPTIMIZE_KEYS: dict[str, Key] = {
    "structure_weight_per_reaction_load": number(NON_NEGATIVE, required=False),
}

#: The keys of each ``[[optimize.variables]]`` entry.
VARIABLE_KEYS: dict[str, Key] = {
    "parameter": string(),
    "low": number(),
    "high": number(),
}

#: Tables whose parameters cannot be design variables: requirements, solver settings,
#: the weight model and the optimizer's own settings.
NOT_DESIGN_VARIABLES: tuple[str, ...] = (
    "constraints",
    "simulation",
    "mortar_weight",
    "optimize",
    "dispersions",
)

#: The keys of a ``[[dispersions]]`` entry for each ``distribution`` (besides
#: ``parameter`` and ``distribution``). ``normal`` and ``truncated_normal`` take
#: exactly one of ``std`` and ``relative_std``.
DISPERSION_KEYS: dict[str, dict[str, Key]] = {
    "normal": {
        "std": number(POSITIVE, required=False),
        "relative_std": number(POSITIVE, required=False),
    },
    "uniform": {"low": number(), "high": number()},
    "lognormal": {"relative_std": number(POSITIVE)},
    "truncated_normal": {
        "std": number(POSITIVE, required=False),
        "relative_std": number(POSITIVE, required=False),
        "low": number(),
        "high": number(),
    },
}

#: ``[atmosphere] model = ...`` -> the other keys of ``[atmosphere]`` for that model.
ATMOSPHERE_MODELS: dict[str, AtmosphereModel] = {
    "constant": AtmosphereModel(
        {"density": number(NON_NEGATIVE), "pressure": number(NON_NEGATIVE)}
    ),
    "us1976": AtmosphereModel({}, altitude=Range(0.0, 86000.0)),
    "mars": AtmosphereModel({}),
}

#: The top-level keys, in case-file order.
TOP_LEVEL_KEYS: tuple[str, ...] = (
    "name",
    "planet",
    "atmosphere",
    "flight",
    "vehicle",
    "parachute",
    "bag",
    "deployment",
    "mortar",
    "drogue",
    "rocket",
    "mortar_weight",
    "constraints",
    "simulation",
    "optimize",
    "dispersions",
)

#: The tables every case file has ([atmosphere] and [parachute] have their own rules).
REQUIRED_TABLES: tuple[str, ...] = tuple(
    key
    for key in TOP_LEVEL_KEYS
    if key in ("atmosphere", "parachute") or (key in TABLES and TABLES[key].required)
)


# --------------------------------------------------------------------------------------
# Checking values.
# --------------------------------------------------------------------------------------


def _describe(value: Any) -> str:
    """A value as an error message shows it: ``string "fast"``, ``boolean true``."""
    if isinstance(value, bool | np.bool_):
        return f"boolean {str(bool(value)).lower()}"
    if isinstance(value, str):
        return f"string {_quote(value)}"
    if isinstance(value, numbers.Real):
        return f"number {value!r}"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list | tuple):
        return "an array"
    return f"{type(value).__name__} {value!s}"


def _quote(text: str) -> str:
    """A TOML basic string."""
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


def _suggest(key: str, candidates) -> str:
    close = difflib.get_close_matches(key, list(candidates), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _check_value(path: str, rule: Key, value: Any) -> Any:
    """``value`` as the module field takes it, or a `CaseError`."""
    if rule.type == "string":
        if not isinstance(value, str):
            raise CaseError(path, f"expected a string, got {_describe(value)}")
        if rule.choices is not None and value not in rule.choices:
            allowed = ", ".join(_quote(c) for c in rule.choices)
            raise CaseError(path, f"must be one of {allowed}, got {_quote(value)}")
        return value
    is_bool = isinstance(value, bool | np.bool_)
    if rule.type == "integer":
        if is_bool or not isinstance(value, numbers.Integral):
            raise CaseError(path, f"expected an integer, got {_describe(value)}")
        value = int(value)
    else:
        if is_bool or not isinstance(value, numbers.Real):
            raise CaseError(path, f"expected a number, got {_describe(value)}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond float range
            value = math.inf if value > 0 else -math.inf
        if not math.isfinite(value):
            raise CaseError(path, f"must be finite, got {value!r}")
    if rule.range is not None and value not in rule.range:
        raise CaseError(path, f"must be {rule.range}, got {value!r}")
    return value


def _check_table(path: str, value: Any, keys: dict[str, Key], *, extra=()) -> dict:
    """The checked keys of a table, by name; ``extra`` keys are left for the caller.

    Missing optional keys are left out (the module's defaults apply)."""
    if not isinstance(value, Mapping):
        raise CaseError(path, f"expected a table, got {_describe(value)}")
    for key in value:
        if key not in keys and key not in extra:
            raise CaseError(
                path, f"unknown key {key!r}" + _suggest(str(key), [*keys, *extra])
            )
    checked = {}
    for key, rule in keys.items():
        if key in value:
            checked[key] = _check_value(_join(path, key), rule, value[key])
        elif rule.required:
            raise CaseError(path, f"missing required key {key!r}")
    return checked


def _check_atmosphere(value: Any) -> tuple[str, dict]:
    path = "atmosphere"
    other_keys = {k for m in ATMOSPHERE_MODELS.values() for k in m.keys}
    model_rule = string(ATMOSPHERE_MODELS)
    (model,) = _check_table(
        path, value, {"model": model_rule}, extra=other_keys
    ).values()
    keys = ATMOSPHERE_MODELS[model].keys
    for key in value:
        if key != "model" and key not in keys:
            users = [m for m, spec in ATMOSPHERE_MODELS.items() if key in spec.keys]
            raise CaseError(
                path,
                f"key {key!r} is not used by model {_quote(model)} (only by "
                f"{', '.join(_quote(m) for m in users)})",
            )
    return model, _check_table(path, value, keys, extra={"model"})


def _check_array_of_tables(path: str, value: Any) -> None:
    if not isinstance(value, list | tuple) or not all(
        isinstance(s, Mapping) for s in value
    ):
        raise CaseError(
            path, f"expected an array of tables ([[{path}]]), got {_describe(value)}"
        )


def _check_sections(value: Any) -> list[dict]:
    path = "parachute.sections"
    _check_array_of_tables(path, value)
    if len(value) == 0:
        raise CaseError(path, "a parachute needs at least one section")
    sections = []
    first_with_name: dict[str, int] = {}
    for i, entry in enumerate(value):
        section = _check_table(f"{path}[{i}]", entry, SECTION_KEYS)
        section.setdefault("name", f"section {i}")
        name = section["name"]
        if name in first_with_name:
            raise CaseError(
                f"{path}[{i}].name",
                f"duplicate section name {_quote(name)} (also "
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


def _check_optimize(value: Any, case: Case) -> OptimizeSettings:
    """The ``[optimize]`` table; design variables must name parameters of ``case``
    with bounds inside the parameter's own range."""
    from ._paths import parameter_paths  # _paths imports this module

    path = "optimize"
    checked = _check_table(path, value, OPTIMIZE_KEYS, extra={"variables"})
    entries = value.get("variables", [])
    _check_array_of_tables(f"{path}.variables", entries)
    known = parameter_paths(case, system="all")
    variables = []
    first_with_parameter: dict[str, int] = {}
    for i, entry in enumerate(entries):
        where = f"{path}.variables[{i}]"
        variable = _check_table(where, entry, VARIABLE_KEYS)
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
                f"duplicate design variable {_quote(parameter)} (also "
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
    from ._paths import parameter_paths  # _paths imports this module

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
    """The range of values the case file allows for the parameter at ``path``."""
    rule = _rule_for(path, model)
    return Range() if rule is None or rule.range is None else rule.range


def _check_parameter_path(where: str, parameter: str, known, what: str) -> None:
    if parameter not in known:
        close = difflib.get_close_matches(parameter, list(known), n=3, cutoff=0.6)
        hint = f"; close matches: {', '.join(close)}" if close else ""
        raise CaseError(
            where, f"{_quote(parameter)} is not a numeric parameter of this case{hint}"
        )
    if parameter.split(".")[0].split("[")[0] in NOT_DESIGN_VARIABLES:
        raise CaseError(
            where,
            f"{_quote(parameter)} cannot be {what} (the tables "
            f"{', '.join(f'[{t}]' for t in NOT_DESIGN_VARIABLES)} are settings, "
            "not design)",
        )


def _check_dispersions(value: Any, case: Case, model: str) -> tuple:
    """The ``[[dispersions]]`` entries as dispersion modules."""
    from ._paths import parameter_paths  # _paths imports this module

    path = "dispersions"
    _check_array_of_tables(path, value)
    known = parameter_paths(case, system="all")
    out = []
    first: dict[str, int] = {}
    for i, entry in enumerate(value):
        where = f"{path}[{i}]"
        head = _check_table(
            where,
            {k: v for k, v in entry.items() if k in ("parameter", "distribution")},
            {"parameter": string(), "distribution": string(DISPERSIONS)},
        )
        parameter, distribution = head["parameter"], head["distribution"]
        _check_parameter_path(f"{where}.parameter", parameter, known, "dispersed")
        if parameter in first:
            raise CaseError(
                f"{where}.parameter",
                f"{_quote(parameter)} is already dispersed by {path}[{first[parameter]}]",
            )
        first[parameter] = i
        keys = DISPERSION_KEYS[distribution]
        rest = {
            k: v for k, v in entry.items() if k not in ("parameter", "distribution")
        }
        for key in rest:
            if key not in keys:
                users = [d for d, k in DISPERSION_KEYS.items() if key in k]
                used = f" (only by {', '.join(map(_quote, users))})" if users else ""
                raise CaseError(
                    where,
                    f"key {key!r} is not used by distribution {_quote(distribution)}"
                    f"{used}",
                )
        settings = _check_table(where, rest, keys)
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


def _default_name(source: str) -> str:
    if source.startswith("<") and source.endswith(">"):
        return "case"
    return Path(source).stem


def _display_source(source: str | None) -> str | None:
    """The prefix of error messages: none for placeholders like ``<string>``."""
    if source is None or (source.startswith("<") and source.endswith(">")):
        return None
    return source


# --------------------------------------------------------------------------------------
# Loading.
# --------------------------------------------------------------------------------------


def case_from_dict(
    data: Mapping[str, Any], *, system: str | None = None, source: str = "<dict>"
) -> Case:
    """A case from a dictionary shaped like a case file (e.g. ``tomllib``'s result).

    Args:
        data: the case file's tables.
        system: run this extraction system instead of ``deployment.system``; its
            table must be present.
        source: where the data came from; prefixes error messages (unless it is a
            placeholder like ``"<dict>"``) and gives the default ``name`` (the file
            name's stem).

    Raises:
        CaseError: the data is not a valid case.
    """
    try:
        return _build_case(data, system, source)
    except CaseError as error:
        if error.source is None:
            error.source = _display_source(source)
        raise


def _build_case(data: Any, system: str | None, source: str) -> Case:
    if not isinstance(data, Mapping):
        raise CaseError("", f"a case must be a table, got {_describe(data)}")
    for key in data:
        if key not in TOP_LEVEL_KEYS:
            raise CaseError(
                "",
                f"unknown top-level key {key!r}" + _suggest(str(key), TOP_LEVEL_KEYS),
            )
    for key in REQUIRED_TABLES:
        if key not in data:
            raise CaseError(key, "missing required table")

    if system is not None and system not in SYSTEMS:
        raise CaseError(
            "deployment.system",
            f"must be one of {', '.join(_quote(s) for s in SYSTEMS)}, got "
            f"{_describe(system)} (the system argument)",
        )

    parts: dict[str, Any] = {}
    name = data.get("name", _default_name(source))
    parts["name"] = _check_value("name", string(), name)
    model, atmosphere = _check_atmosphere(data["atmosphere"])
    parts["atmosphere"] = ATMOSPHERES[model](**atmosphere)
    _check_table("parachute", data["parachute"], {}, extra={"sections"})
    if "sections" not in data["parachute"]:
        raise CaseError("parachute", "missing required key 'sections'")
    sections = _check_sections(data["parachute"]["sections"])
    parts["parachute"] = Parachute(tuple(Section(**s) for s in sections))

    selected = None
    for key, table in TABLES.items():
        if key not in data and (key in SYSTEMS or table.absent_is_none):
            # An absent system table (unless it is selected) or [mortar_weight] is
            # None.
            continue
        # An absent optional table is an empty one: its module's defaults.
        checked = _check_table(key, data.get(key, {}), table.keys)
        if key == "deployment":
            selected = system if system is not None else checked["system"]
            checked["system"] = selected
        parts[key] = table.module(**checked)

    assert selected is not None  # [deployment] is required
    if selected not in data:
        why = (
            f"the system argument selects {_quote(selected)}"
            if system is not None
            else f"deployment.system is {_quote(selected)}"
        )
        raise CaseError(selected, f"missing required table ({why})")

    altitude_range = ATMOSPHERE_MODELS[model].altitude
    altitude = float(parts["flight"].altitude)
    if altitude_range is not None and altitude not in altitude_range:
        raise CaseError(
            "flight.altitude",
            f"must be {altitude_range} for atmosphere model {_quote(model)}, got "
            f"{data['flight']['altitude']!r}",
        )

    try:
        case = Case(**parts)
    except ValueError as error:  # the modules' own checks; the rules above come first
        raise CaseError("", str(error)) from error
    if "optimize" in data:
        settings = _check_optimize(data["optimize"], case)
        case = eqx.tree_at(lambda c: c.optimize, case, settings)
    if "dispersions" in data:
        dispersions = _check_dispersions(data["dispersions"], case, model)
        case = Case(**parts, optimize=case.optimize, dispersions=dispersions)
    return case


def loads_case(
    text: str, *, system: str | None = None, source: str = "<string>"
) -> Case:
    """A case from the text of a case file. See
    [`case_from_dict`][deployjax.case_from_dict].

    Raises:
        CaseError: the text is not valid TOML, or not a valid case.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise CaseError(
            "", f"not valid TOML: {error}", _display_source(source)
        ) from None
    return case_from_dict(data, system=system, source=source)


def load_case(path: str | os.PathLike, *, system: str | None = None) -> Case:
    """A case from a case file. See [`case_from_dict`][deployjax.case_from_dict].

    Raises:
        CaseError: the file cannot be read, is not valid TOML, or is not a valid case;
            the message starts with the file name.
    """
    source = os.fspath(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CaseError("", "no such case file", source) from None
    except IsADirectoryError:
        raise CaseError("", "is a directory, not a case file", source) from None
    except UnicodeDecodeError as error:
        raise CaseError("", f"not a UTF-8 text file ({error})", source) from None
    except OSError as error:
        raise CaseError("", f"cannot read the case file: {error}", source) from None
    return loads_case(text, system=system, source=source)


#: The built-in default case file (a `importlib.resources.abc.Traversable`).
DEFAULT_CASE_FILE = resources.files(__package__).joinpath("cases", "default.toml")


def default_case_text() -> str:
    """The text of the built-in default case file, ``cases/default.toml``."""
    return DEFAULT_CASE_FILE.read_text(encoding="utf-8")


def default_case(system: str | None = None) -> Case:
    """The built-in default case (``cases/default.toml``), optionally with another
    extraction system (``"mortar"``, ``"drogue"`` or ``"rocket"``)."""
    return loads_case(default_case_text(), system=system, source="default.toml")


# --------------------------------------------------------------------------------------
# Saving.
# --------------------------------------------------------------------------------------


def _plain(value: Any, path: str) -> Any:
    if isinstance(value, eqx.Module):
        out = {}
        for key in ("model", "distribution"):  # an atmosphere's or a dispersion's
            kind = getattr(type(value), key, None)  # key is a class variable
            if isinstance(kind, str):
                out[key] = kind
        for field in dataclasses.fields(value):
            if not field.init:  # not a case-file key
                continue
            item = getattr(value, field.name)
            if item is not None and not (isinstance(item, tuple) and not item):
                out[field.name] = _plain(item, _join(path, field.name))
        return out
    if isinstance(value, tuple | list):
        return [_plain(v, f"{path}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, str | bool | int | float):
        return value
    array = np.asarray(value)
    if array.ndim != 0:
        raise ValueError(
            f"{path}: only a case of scalar parameters can be written to a case file, "
            f"this one has shape {array.shape}"
        )
    return array.item()


def case_to_dict(case: Case) -> dict[str, Any]:
    """A case as a dictionary shaped like a case file; the inverse of
    [`case_from_dict`][deployjax.case_from_dict]. Tables that are ``None`` are left
    out."""
    return _plain(case, "")


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return _quote(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)  # 'inf', 'nan' and '1e-08' are TOML too
    raise TypeError(f"cannot write {value!r} to TOML")


def _toml_table(lines: list[str], path: str, table: Mapping, header: str) -> None:
    scalars = {k: v for k, v in table.items() if not isinstance(v, Mapping | list)}
    if header and (scalars or not table):
        lines.append(header)
    lines.extend(f"{key} = {_toml_value(v)}" for key, v in scalars.items())
    for key, value in table.items():
        sub = _join(path, key)
        if isinstance(value, Mapping):
            _toml_table(lines, sub, value, f"[{sub}]")
        elif isinstance(value, list):
            for entry in value:
                _toml_table(lines, sub, entry, f"[[{sub}]]")


def dumps_case(case: Case) -> str:
    """A case as the text of a case file (without comments)."""
    lines: list[str] = []
    _toml_table(lines, "", case_to_dict(case), "")
    return "\n".join(lines) + "\n"


def save_case(case: Case, path: str | os.PathLike) -> None:
    """Write a case to a case file; [`load_case`][deployjax.load_case] reads it back."""
    Path(path).write_text(dumps_case(case), encoding="utf-8")
