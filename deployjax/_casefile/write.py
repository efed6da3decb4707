"""Case files out: a `Case` as a dictionary, as TOML text, or as a file.

The inverse of `_casefile`: ``loads_case(dumps_case(case))`` is ``case``. The TOML is
written by ``tomli_w``.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import equinox as eqx
import numpy as np
import tomli_w

from .._model.case import Case

__all__ = ["case_to_dict", "dumps_case", "save_case"]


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
                out[field.name] = _plain(
                    item, f"{path}.{field.name}" if path else field.name
                )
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


def dumps_case(case: Case) -> str:
    """A case as the text of a case file (without comments).

    Tables are written as ``[table]``; an array of tables as ``[[table]]`` entries,
    or inline (``variables = [{ parameter = ..., low = ..., high = ... }, ...]``,
    one entry a line) where every entry fits on a line of 100 characters: the same
    TOML to a reader."""
    return tomli_w.dumps(case_to_dict(case))


def save_case(case: Case, path: str | os.PathLike) -> None:
    """Write a case to a case file; [`load_case`][deployjax.load_case] reads it back."""
    Path(path).write_text(dumps_case(case), encoding="utf-8")
