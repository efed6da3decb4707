"""Parameter paths: the numeric leaves of a case named as in the case file.

The leaf ``case.parachute.sections[0].length`` has the path
``parachute.sections[0].length``. Paths are what the command line, the optimizer's
design variables, Monte-Carlo dispersions and gradient reports use to name a
parameter; `set_parameter` changes one without changing the pytree structure,
so a jitted function is not recompiled.
"""

from __future__ import annotations

import dataclasses
import difflib
import re
import reprlib
from collections.abc import Mapping
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._casefile.errors import CaseError
from .case import Case, require_case
from .leaf import as_leaf
from .systems import SYSTEMS

__all__ = [
    "ParameterPathError",
    "get_parameter",
    "gradient_by_path",
    "parameter_paths",
    "set_parameter",
    "set_parameters",
]


class ParameterPathError(CaseError, KeyError):
    """A path that names no numeric parameter of the case (a
    [`CaseError`][deployjax.CaseError] and a `KeyError`)."""

    __str__ = CaseError.__str__


# A path is a chain of tokens: a field name (str) or a tuple index (int).
_TOKEN = re.compile(r"(?:^|\.)([A-Za-z_]\w*)|\[(\d+)\]")


def _tokens(path: str) -> tuple[str | int, ...] | None:
    """``"parachute.sections[0].length"`` -> ``("parachute", "sections", 0,
    "length")``, or ``None`` if ``path`` is not a well-formed path."""
    tokens: list[str | int] = []
    end = 0
    for match in _TOKEN.finditer(path):
        if match.start() != end:
            return None
        name, index = match.groups()
        tokens.append(name if name is not None else int(index))
        end = match.end()
    if end != len(path) or not tokens or not isinstance(tokens[0], str):
        return None
    return tuple(tokens)


def _resolve(tree: Any, tokens: tuple[str | int, ...]) -> Any:
    for token in tokens:
        tree = tree[token] if isinstance(token, int) else getattr(tree, token)
    return tree


def _is_numeric_leaf(value: Any) -> bool:
    return isinstance(value, jax.Array | np.ndarray | np.generic) and jnp.issubdtype(
        value.dtype, jnp.number
    )


def _walk(node: Any, path: str, out: dict[str, Any]) -> None:
    """Every numeric array leaf under ``node`` into ``out``, by ``path`` and its JAX
    key path (``.field``, ``[index]``), in field order; static fields are not leaves."""
    for keys, leaf in jax.tree_util.tree_flatten_with_path(node)[0]:
        if _is_numeric_leaf(leaf):
            out[path + jax.tree_util.keystr(keys)] = leaf


def _tables(case: Case, system: str | None) -> list[str]:
    """The top-level fields of ``case`` whose leaves ``parameter_paths`` lists."""
    if system is None:
        system = case.deployment.system
    elif system != "all":
        if system not in SYSTEMS:
            raise ValueError(
                f"system must be None, 'all' or one of {sorted(SYSTEMS)}, got {system!r}"
            )
        if getattr(case, system) is None:
            raise CaseError(system, "the case has no such table")
    return [
        field.name
        for field in dataclasses.fields(case)
        if not field.metadata.get("static", False)
        and (field.name not in SYSTEMS or system in ("all", field.name))
    ]


def parameter_paths(case: Case, *, system: str | None = None) -> dict[str, jax.Array]:
    """Every numeric leaf of ``case`` by its path, in case-file order.

    Args:
        case: a case (or a pytree shaped like one, e.g. its gradient).
        system: ``None``: only the active system's table (``case.deployment.system``);
            ``"all"``: every system table present; ``"mortar"``, ``"drogue"`` or
            ``"rocket"``: only that system's table (which must be present). Static
            fields (names, the solver's tolerances) and absent tables are left out.

    Returns:
        ``{"planet.gravity": Array(9.80665), "atmosphere.density": ..., ...,
        "parachute.sections[0].length": ..., "mortar.ejection_velocity": ...}``.
    """
    out: dict[str, jax.Array] = {}
    for name in _tables(case, system):
        value = getattr(case, name)
        if value is not None:
            _walk(value, name, out)
    return out


def _error(case: Case, path: Any) -> ParameterPathError:
    """Why ``path`` names no numeric parameter of ``case``, with close matches."""
    known = parameter_paths(case, system="all")
    if not isinstance(path, str):
        return ParameterPathError(
            repr(path), f"a parameter path is a string, got {type(path).__name__}"
        )
    tokens = _tokens(path)
    problem = "unknown parameter path"
    if tokens is not None:
        try:
            node = _resolve(case, tokens)
        except (AttributeError, IndexError, TypeError):
            if tokens[0] in SYSTEMS and getattr(case, str(tokens[0]), 0) is None:
                problem = (
                    f"unknown parameter path (the case has no [{tokens[0]}] table)"
                )
        else:
            inside = [p for p in known if p.startswith((path + ".", path + "["))]
            if inside:
                return ParameterPathError(
                    path,
                    "is a table, not a parameter; its parameters are "
                    + ", ".join(inside),
                )
            problem = (
                "is not a numeric parameter (a static setting, "
                f"{reprlib.repr(node)}; changing it changes the pytree structure)"
            )
    close = difflib.get_close_matches(path, list(known), n=5, cutoff=0.6)
    if close:
        problem += "; close matches: " + ", ".join(close)
    return ParameterPathError(path, problem)


def get_parameter(case: Case, path: str) -> jax.Array:
    """The leaf of ``case`` at ``path``, e.g. ``"parachute.sections[1].mass"``.

    Raises:
        ParameterPathError: ``path`` names no numeric parameter (also a ``KeyError``
            and a [`CaseError`][deployjax.CaseError]).
    """
    known = parameter_paths(case, system="all")
    if path not in known:
        raise _error(case, path)
    return known[path]


def set_parameters(case: Case, values: Mapping[str, Any]) -> Case:
    """``case`` with the parameters at the given paths replaced.

    Each value is converted to a float array (a JAX tracer is fine: this works
    inside ``jit``, ``grad`` and ``vmap``). The pytree structure is unchanged, so a
    function jitted for ``case`` runs on the result without recompiling.

    A concrete value (not a tracer) is checked as the case file checks it: finite
    and in the parameter's physical range (elementwise for an array of values).
    A traced value cannot be checked; the simulation's status reports what it
    leads to.

    Raises:
        ParameterPathError: a path names no numeric parameter.
        CaseError: a value that is not finite or outside the parameter's range,
            naming its path.
    """
    if not values:
        return case
    known = parameter_paths(case, system="all")
    tokens = []
    for path, value in values.items():
        if path not in known:
            raise _error(case, path)
        _check_concrete(case, path, value)
        path_tokens = _tokens(path)
        assert path_tokens is not None  # a known path is well-formed
        tokens.append(path_tokens)
    return eqx.tree_at(
        lambda c: tuple(_resolve(c, t) for t in tokens),
        case,
        tuple(as_leaf(v) for v in values.values()),
    )


def _check_concrete(case: Case, path: str, value: Any) -> None:
    """A concrete value for ``path`` checked against the case file's rule for it."""
    if isinstance(value, jax.core.Tracer):
        return
    from .._casefile.validate import parameter_range  # the case file's one rule

    if isinstance(value, str | bytes):  # NumPy would read "5" as 5.0
        raise CaseError(path, f"expected a number, got {reprlib.repr(value)}")
    try:
        numbers = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise CaseError(path, f"expected a number, got {reprlib.repr(value)}") from None
    if isinstance(value, bool | np.bool_) or np.asarray(value).dtype == bool:
        raise CaseError(path, f"expected a number, got {reprlib.repr(value)}")
    allowed = parameter_range(case, path)
    for number in numbers:
        if not np.isfinite(number):
            raise CaseError(path, f"must be finite, got {float(number)!r}")
        if float(number) not in allowed:
            raise CaseError(path, f"must be {allowed}, got {float(number)!r}")


def set_parameter(case: Case, path: str, value: Any) -> Case:
    """``case`` with the parameter at ``path`` replaced by ``value``.

    See [`set_parameters`][deployjax.set_parameters].
    """
    return set_parameters(case, {path: value})


def gradient_by_path(
    gradient_case: Any, case: Case, system: str | None = None
) -> dict[str, float]:
    """A gradient with respect to a case, by parameter path.

    Args:
        gradient_case: a pytree shaped like ``case``, e.g. ``jax.grad(f)(case)`` or
            ``eqx.filter_grad(f)(case)`` (whose ``None`` leaves count as zero).
        case: the case the gradient was taken at; gives the paths.
        system: as for [`parameter_paths`][deployjax.parameter_paths].

    Returns:
        ``{path: derivative}`` for every path of ``parameter_paths(case, system=...)``.
    """
    require_case(case)
    if gradient_case is None:
        raise ValueError(
            "gradient_case: None is not shaped like the case (pass jax.grad(f)(case))"
        )
    out: dict[str, float] = {}
    for path in parameter_paths(case, system=system):
        value = gradient_case
        path_tokens = _tokens(path)
        assert path_tokens is not None  # a known path is well-formed
        for token in path_tokens:
            if value is None:  # a subtree filtered out of the gradient
                break
            try:
                value = (
                    value[token] if isinstance(token, int) else getattr(value, token)
                )
            except (AttributeError, IndexError, TypeError):
                raise ValueError(
                    f"{path}: the gradient is not shaped like the case"
                ) from None
        if value is None:
            out[path] = 0.0
            continue
        value = np.asarray(value)
        if value.size != 1:
            raise ValueError(
                f"{path}: the gradient has shape {value.shape}, not a scalar (a "
                "batched case? take the gradient of one case)"
            )
        out[path] = float(value.reshape(()))
    return out
