"""The store of compiled programs (deployjax.stored_jit): the same results as the
plain jit, bit for bit, and a later process that loads instead of tracing."""

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import ROOT, run_python, without_inflation

import deployjax as dj
from deployjax import canonical_case
from deployjax.internal import (
    CPU_COMPILER_OPTIONS,
    ResultTangent,
    compile_lock,
    compiler_options,
    result_tangent,
)
from deployjax.internal import simulate_jit as _simulate_jit


def _leaves_equal(a, b) -> bool:
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return len(la) == len(lb) and all(
        np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
        for x, y in zip(la, lb, strict=True)
    )


def _same_jit(function):
    """``equinox.filter_jit`` of a stored function's traced function, compiled with
    the options its programs compile with (``plain`` has XLA's defaults, for use
    inside other transformations)."""
    return eqx.filter_jit(function._traceable, compiler_options=compiler_options())


def test_stored_results_equal_the_plain_jit():
    # The rocket: the most segments (burnout) and the most parameters (its
    # [inflation] left out: the store's mechanics at half the compile).
    data = without_inflation(dj.case_to_dict(dj.default_case(system="rocket")))
    case = canonical_case(dj.case_from_dict(data))
    stored = _simulate_jit(case, save_series=True)
    plain = _same_jit(_simulate_jit)(case, save_series=True)
    assert _leaves_equal(stored, plain)
    assert stored.status == plain.status  # the enumeration survives the store
    tangent = ResultTangent(case)
    direction = np.zeros(len(tangent.paths))
    direction[tangent.index("rocket.total_impulse")] = 1.0
    values, direction = jnp.asarray(tangent.values), jnp.asarray(direction)
    arguments = (values, direction, tangent.case, tangent.paths)
    expected = _same_jit(result_tangent)(*arguments)
    assert _leaves_equal(result_tangent(*arguments), expected)
    # Bound to the case, the program gives the call's results for other values
    # and directions (the evaluators' many calls reuse it so).
    bound = result_tangent.bind(2, *arguments)
    assert bound is not None
    other = (values * 1.01, direction[::-1])
    assert _leaves_equal(
        bound(*other), result_tangent(*other, tangent.case, tangent.paths)
    )


def test_inside_a_transformation_the_plain_jit_is_used():
    case = canonical_case(dj.default_case())
    outside = dj.simulate(case, save_series=False).deployment_time
    # Under jit the arguments are tracers: the stored function traces as usual.
    inside = jax.jit(lambda c: dj.simulate(c, save_series=False).deployment_time)(case)
    assert float(inside) == float(outside)


def test_compiler_options_key_the_program_and_apply_without_the_store(monkeypatch):
    def triple(x):
        return {"y": 3.0 * x}

    default = dj.stored_jit(triple, name="tests.triple")
    xla_default = dj.stored_jit(triple, name="tests.triple", cpu_options={})
    x = jnp.arange(3.0)
    assert float(default(x)["y"][2]) == float(xla_default(x)["y"][2]) == 6.0
    # On a CPU the two compile with other options: other programs, other files.
    if jax.default_backend() == "cpu":
        assert compiler_options() == dict(CPU_COMPILER_OPTIONS) != {}
        assert set(default._programs).isdisjoint(xla_default._programs)
    else:  # no options elsewhere
        assert set(default._programs) == set(xla_default._programs)
    # With the store off the program is compiled the same way, in memory only.
    monkeypatch.setenv("DEPLOYJAX_NO_CACHE", "1")
    in_memory = dj.stored_jit(triple, name="tests.triple")
    before = dj.store_statistics()
    assert float(in_memory(x)["y"][1]) == 3.0
    after = dj.store_statistics()
    assert after["traced"] == before["traced"] + 1
    assert after["stored"] == before["stored"]
    assert list(in_memory._programs) == list(default._programs)


def test_values_share_a_program_and_structures_do_not():
    double = dj.stored_jit(lambda x, scale: {"y": x * scale}, name="tests.double")
    double(jnp.arange(3.0), 2.0)
    double(jnp.arange(3.0) + 5.0, 2.0)  # other values: the same program
    assert len(double._programs) == 1
    double(jnp.arange(4.0), 2.0)  # another shape
    double(jnp.arange(3.0), 3.0)  # another static argument
    assert len(double._programs) == 3
    assert float(double(jnp.arange(3.0), 3.0)["y"][2]) == 6.0
    # bind: new values of the leading arrays, the rest fixed; None where the
    # leading arguments are not one array each.
    assert float(double.bind(1, jnp.arange(3.0), 3.0)(jnp.ones(3))["y"][0]) == 3.0
    assert double.bind(1, {"x": jnp.arange(3.0)}, 3.0) is None


_CHILD = """
import json, sys
import deployjax as dj
dj.enable_cache()
if sys.argv[1].startswith("small"):  # a small stored program: the store's mechanics
    import jax.numpy as jnp
    sys.path.insert(0, sys.argv[2])
    from small_program import small
    if sys.argv[1] == "small-after-ready":
        print("ready", flush=True)
    value = float(small(jnp.arange(4.0))["y"][-1])
    print(json.dumps({"statistics": dj.store_statistics(), "value": value}))
else:  # the default case's deployment (its [inflation] left out: half the compile)
    data = dj.case_to_dict(dj.default_case(system=sys.argv[1]))
    data.pop("inflation")
    data["constraints"].pop("max_opening_load")
    result = dj.simulate(dj.case_from_dict(data))
    print(json.dumps({"statistics": dj.store_statistics(),
                      "deployment_time": float(result.deployment_time),
                      "status": dj.status_name(result.status)}))
"""


#: The small stored function (in a module: the store keys a function by its
#: module's source).
_SMALL = """
import jax.numpy as jnp
import deployjax as dj

small = dj.stored_jit(lambda x: {"y": jnp.cumsum(x) ** 2}, name="tests.small")
"""


def _child(cache: Path, system: str = "drogue", **env) -> dict:
    """A fresh process that simulates the default case of ``system`` (or, for
    ``"small"``, calls a small stored function) with ``cache`` as its cache."""
    with tempfile.TemporaryDirectory(prefix="deployjax-test-module-") as module:
        (Path(module) / "small_program.py").write_text(_SMALL)
        done = run_python(
            "-c",
            _CHILD,
            system,
            module,
            env={"DEPLOYJAX_CACHE_DIR": str(cache), **env},
            cwd=ROOT,
        )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


@pytest.mark.slow  # four processes: `pytest -m slow`, run by CI
def test_a_later_process_loads_instead_of_tracing(tmp_path):
    first = _child(tmp_path)
    assert first["statistics"] == {"loaded": 0, "stored": 1, "traced": 0}
    stored = list((tmp_path / "exported").glob("deployjax.simulate-*.jaxexe"))
    assert len(stored) == 1
    second = _child(tmp_path)
    assert second["statistics"] == {"loaded": 1, "stored": 0, "traced": 0}
    assert second["deployment_time"] == first["deployment_time"]
    assert second["status"] == first["status"] == "full_stretch"
    # A damaged file is traced again, and compiled from JAX's persistent cache
    # (which the first process filled): that executable is used but not stored
    # (on a CPU it does not serialize completely). The answer does not change.
    stored[0].write_bytes(b"not a program")
    third = _child(tmp_path)
    assert third["statistics"] == {"loaded": 0, "stored": 0, "traced": 1}
    assert third["deployment_time"] == first["deployment_time"]
    # Without JAX's entry either, it is compiled afresh and stored again.
    for entry in tmp_path.glob("jit_deployjax_*"):
        entry.unlink()
    fourth = _child(tmp_path)
    assert fourth["statistics"] == {"loaded": 0, "stored": 1, "traced": 0}


def test_a_program_another_process_is_compiling_is_waited_for(tmp_path):
    # While a process traces and compiles a program it holds the program's lock
    # file: another process that needs the program waits, then loads what the first
    # stored, instead of compiling it too. Here the test holds the lock (as the
    # first process would) and stores the program while the child waits.
    import fcntl
    import time

    assert _child(tmp_path, "small")["statistics"]["stored"] == 1
    (stored,) = (tmp_path / "exported").glob("tests.small-*.jaxexe")
    (lock,) = (tmp_path / "exported").glob(".tests.small-*.lock")
    assert lock.name == f".{stored.stem}.lock"
    program = stored.read_bytes()
    stored.unlink()
    with (
        tempfile.TemporaryDirectory(prefix="deployjax-test-module-") as module,
        open(lock, "a") as held,
    ):
        (Path(module) / "small_program.py").write_text(_SMALL)
        fcntl.flock(held, fcntl.LOCK_EX)
        child = subprocess.Popen(
            [sys.executable, "-c", _CHILD, "small-after-ready", module],
            env={**os.environ, "DEPLOYJAX_CACHE_DIR": str(tmp_path)},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        assert child.stdout.readline().strip() == "ready"
        time.sleep(1.0)  # it would have compiled the small program by now
        assert child.poll() is None, child.communicate()
        stored.write_bytes(program)
        # A holder stopped for longer than the wait is not waited for.
        start = time.monotonic()
        assert compile_lock(lock, wait=0.3) is None
        assert time.monotonic() - start >= 0.3
    # The lock released (its file closed): the child loads the stored program.
    out, err = child.communicate(timeout=120)
    assert child.returncode == 0, err[-3000:]
    done = json.loads(out)
    assert done["statistics"] == {"loaded": 1, "stored": 0, "traced": 0}
    assert done["value"] == 36.0


def test_with_the_caches_off_nothing_is_loaded_or_written(tmp_path):
    # On a small stored program (the store's mechanics; the simulation's above).
    on = _child(tmp_path / "on", "small")
    assert on["statistics"] == {"loaded": 0, "stored": 1, "traced": 0}
    off = _child(tmp_path / "off", "small", DEPLOYJAX_NO_CACHE="1")
    assert off["statistics"] == {"loaded": 0, "stored": 0, "traced": 1}
    assert not (tmp_path / "off").exists()
    assert off["value"] == on["value"] == 36.0  # (0 + 1 + 2 + 3) ** 2


def test_an_unwritable_store_still_answers(tmp_path):
    blocked = tmp_path / "file"
    blocked.write_text("a file where the cache directory should be")
    out = _child(blocked, "small")
    assert out["statistics"]["loaded"] == 0
    assert out["value"] == 36.0


def test_failed_checks_are_nan_not_host_callbacks():
    # equinox's runtime checks (here lineax's on a tangent linear solve) are traced
    # in their NaN mode inside stored functions: no host callback is compiled in.
    import lineax as lx

    def solve(matrix, vector):
        return jax.jvp(
            lambda m: lx.linear_solve(lx.MatrixLinearOperator(m), vector).value,
            (matrix,),
            (jnp.ones_like(matrix),),
        )[1]

    stored = dj.stored_jit(solve, name="tests.solve")
    text = eqx.filter_jit(stored._traceable).lower(jnp.eye(2), jnp.ones(2)).as_text()
    assert "callback" not in text
    singular = stored(jnp.zeros((2, 2)), jnp.ones(2))
    assert np.all(np.isnan(np.asarray(singular)))


def test_a_users_derivative_of_the_simulation_has_no_host_callback():
    # simulate_case traces equinox's checks in their NaN mode, so that JAX's
    # persistent cache can keep a program a user writes around it (a host callback
    # makes JAX refuse it), and gives the caller's mode back after.
    import equinox._errors as errors

    case = canonical_case(dj.default_case())

    def deployment_time(velocity):
        c = dj.set_parameter(case, "mortar.ejection_velocity", velocity)
        return dj.simulate_case(
            c, save_series=False, adjoint=dj.FORWARD_MODE
        ).deployment_time

    mode = errors.EQX_ON_ERROR
    text = jax.jit(jax.jacfwd(deployment_time)).lower(38.0).as_text()
    assert "callback" not in text
    assert errors.EQX_ON_ERROR == mode


def test_a_prepared_simulation_is_the_program_simulate_runs(monkeypatch):
    # prepare_simulation (the trade report's designs, prepared during the trade)
    # must get ready the very program `simulate` then runs, not another one.
    from deployjax.internal import prepare_simulation

    keys = []
    find = _simulate_jit._find

    def recording(args, kwargs, background):
        found = find(args, kwargs, background)
        keys.append(None if found is None else found[0])
        return found

    monkeypatch.setattr(_simulate_jit, "_find", recording)
    case = dj.set_parameter(dj.default_case(), "mortar.ejection_velocity", 41.0)
    assert prepare_simulation(case)
    dj.simulate(case)
    assert len(keys) == 2 and keys[0] is not None and keys[0] == keys[1]


def test_the_suites_kept_cache_is_pruned_least_recently_used_first(tmp_path):
    # tests/conftest.py keeps the suite's cache between runs and prunes it when a
    # run starts above its limit: the least recently read or written executables
    # and stored programs go first, down to 3/4 of the limit; lock files and
    # mypy's folder stay.
    from conftest import _prune

    (tmp_path / "exported").mkdir()
    (tmp_path / "mypy").mkdir()
    files = {
        "old-cache": 1000,
        "exported/old.jaxexe": 1000,
        "read-recently-cache": 1000,
        "exported/new.jaxexe": 1000,
        "exported/.new.lock": 0,
        "mypy/module.data.json": 5000,
    }
    for age, (name, size) in enumerate(reversed(files.items())):
        path = tmp_path / name
        path.write_bytes(b"x" * size)
        os.utime(path, (1e9 - age * 1e6, 1e9 - age * 1e6))
    # Written long ago, read just now: not among the least recently used.
    os.utime(tmp_path / "read-recently-cache", (2e9, 1e8))
    _prune(tmp_path, limit=10_000)  # 4000 bytes counted: under the limit
    assert all((tmp_path / name).exists() for name in files)
    _prune(tmp_path, limit=3000)  # pruned to <= 2250: two of the four go
    left = {name for name in files if (tmp_path / name).exists()}
    assert left == {
        "read-recently-cache",
        "exported/new.jaxexe",
        "exported/.new.lock",
        "mypy/module.data.json",
    }
