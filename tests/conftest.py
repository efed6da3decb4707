import copy
import tomllib
from pathlib import Path

import jax
import pytest

jax.config.update("jax_enable_x64", True)

DEFAULT_CASE = (
    Path(__file__).resolve().parents[1] / "deployjax" / "cases" / "default.toml"
)


@pytest.fixture
def default_dict():
    """The built-in default case as a plain dict (a fresh copy per test)."""
    return copy.deepcopy(_default_dict())


def _default_dict():
    if not hasattr(_default_dict, "cache"):
        _default_dict.cache = tomllib.loads(DEFAULT_CASE.read_text())
    return _default_dict.cache
