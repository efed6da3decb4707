"""The session's runtime checks of annotations (conftest.py's import hook) are on: a
call against a public function's annotations fails, and `without_type_checks` turns
them off around a call."""

import os

import jaxtyping
import pytest
from helpers import without_type_checks

import deployjax as dj
import optimize

pytestmark = pytest.mark.skipif(
    os.environ.get("DEPLOYJAX_TYPECHECK", "1").strip().lower()
    in ("", "0", "off", "no", "false", "warn"),
    reason="runtime type checks off, or listed only (DEPLOYJAX_TYPECHECK)",
)


def test_the_packages_are_checked():
    # The hook decorated them as they were imported (nothing imported them before).
    for function in (dj.get_parameter, dj.simulate, optimize.minimum_design):
        assert function.__module__.split(".")[0] in ("deployjax", "optimize")
        assert hasattr(function, "__wrapped__"), function


def test_a_call_against_the_annotations_fails():
    case = dj.default_case()
    with pytest.raises(jaxtyping.TypeCheckError, match="path"):
        dj.get_parameter(case, 3)  # path: str
    with pytest.raises(jaxtyping.TypeCheckError, match="case"):
        dj.get_parameter({"vehicle": {"mass": 1.0}}, "vehicle.mass")  # case: Case
    assert float(dj.get_parameter(case, "vehicle.mass")) > 0


def test_without_type_checks_the_function_itself_answers():
    with without_type_checks():
        with pytest.raises(dj.ParameterPathError):
            dj.get_parameter(dj.default_case(), 3)
    with pytest.raises(jaxtyping.TypeCheckError):  # on again after the block
        dj.get_parameter(dj.default_case(), 3)
