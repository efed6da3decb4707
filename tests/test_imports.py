"""What importing deployjax and optimize, and calling them, changes in a process:
only what is documented (float64), never the compilation cache or equinox's
configuration; and the two private hooks into JAX and equinox are guarded."""

import importlib.metadata
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_PROBE = r"""
import json, os, sys
import jax, equinox._errors as errors
before = {"x64": bool(jax.config.jax_enable_x64),
          "cache": jax.config.jax_compilation_cache_dir,
          "eqx": errors.EQX_ON_ERROR}
import deployjax as dj, optimize
after_import = {"x64": bool(jax.config.jax_enable_x64),
                "cache": jax.config.jax_compilation_cache_dir,
                "eqx": errors.EQX_ON_ERROR,
                "cli": sorted(m for m in sys.modules
                              if m.startswith(("deployjax._cli", "optimize._cli")))}
result = dj.simulate(dj.default_case())
after_call = {"cache": jax.config.jax_compilation_cache_dir,
              "eqx": errors.EQX_ON_ERROR,
              "stored": dj.store_statistics()["stored"],
              "cache_files": os.listdir(os.environ["DEPLOYJAX_CACHE_DIR"])}
print(json.dumps({"before": before, "import": after_import, "call": after_call}))
"""


def test_import_and_a_library_call_change_only_the_documented_float64(tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    done = subprocess.run(
        [sys.executable, "-c", _PROBE],
        env={"PATH": "", "HOME": str(tmp_path), "DEPLOYJAX_CACHE_DIR": str(cache)},
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    seen = json.loads(done.stdout)
    assert seen["before"]["x64"] is False
    # Documented in deployjax/__init__.py: the report's dynamics need float64.
    assert seen["import"]["x64"] is True
    assert seen["import"]["cache"] == seen["before"]["cache"] is None
    assert seen["import"]["eqx"] == seen["before"]["eqx"]
    assert seen["import"]["cli"] == []  # no command-line code
    # A simulation compiles in memory: nothing written, JAX's cache still off,
    # equinox's mode restored.
    assert seen["call"]["cache"] is None
    assert seen["call"]["eqx"] == seen["before"]["eqx"]
    assert seen["call"]["stored"] == 0 and seen["call"]["cache_files"] == []


_LATE_JAX_PROBE = r"""
import json, os, sys
import deployjax as dj, optimize
loaded = sorted({m.split(".")[0] for m in sys.modules}
                & {"jax", "jaxlib", "equinox", "diffrax", "numpy"})
import jax.numpy as jnp
first = str(jnp.asarray(0.1).dtype)  # an array made before any deployjax name is used
print(json.dumps({"loaded": loaded, "env": os.environ.get("JAX_ENABLE_X64"),
                  "dtype": first, "version": dj.__version__,
                  "missing": [n for n in dj.__all__ + optimize.__all__
                              if n not in dir(dj) + dir(optimize)],
                  "all": len(dj.__all__) + len(optimize.__all__)}))
"""


def test_import_before_jax_loads_nothing_and_still_gives_float64(tmp_path):
    # deployjax's names are loaded when first used: `import deployjax` (and
    # optimize) loads no JAX, and an array the user makes with JAX imported after it
    # is float64 all the same.
    done = subprocess.run(
        [sys.executable, "-c", _LATE_JAX_PROBE],
        env={"PATH": "", "HOME": str(tmp_path)},
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    seen = json.loads(done.stdout)
    assert seen["loaded"] == []
    assert seen["env"] == "1" and seen["dtype"] == "float64"
    assert seen["missing"] == [] and seen["all"] > 100
    assert seen["version"] == importlib.metadata.version("deployjax")


def test_every_public_name_loads():
    # The stubs' list (what type checkers and the API reference read) is what the
    # packages load: every name resolves to an object of the module it is listed
    # under.
    import deployjax
    import optimize

    for package in (deployjax, optimize):
        for name in package.__all__:
            assert getattr(package, name) is not None, f"{package.__name__}.{name}"
        stub = (ROOT / package.__name__ / "__init__.pyi").read_text()
        assert sorted(re.findall(r"\b(\w+) as \1\b", stub)) == sorted(package.__all__)


def test_the_jax_cache_wrapper_is_checked_against_the_pinned_jax():
    # deployjax._runtime.cache wraps a private JAX function on one JAX version
    # only. When pyproject's pin moves, this fails: check the wrapper against the
    # new JAX (jax._src.compilation_cache.get_executable_and_time, its arguments
    # and its failure on a damaged entry), then move PATCHED_JAX_VERSION.
    import jax

    from deployjax.internal import PATCHED_JAX_VERSION

    pinned = next(
        line.split("==")[1].strip().strip('",')
        for line in (ROOT / "pyproject.toml").read_text().splitlines()
        if line.strip().startswith('"jax==')
    )
    assert PATCHED_JAX_VERSION == pinned == jax.__version__
    from jax._src import compilation_cache

    assert callable(compilation_cache.get_executable_and_time)


def test_equinox_still_reads_its_check_mode_where_deployjax_sets_it():
    # deployjax._runtime.checks sets equinox's check mode by its module global while
    # deployjax traces (equinox reads EQX_ON_ERROR once, at import, and offers no
    # scoped setting). If equinox moves it, the checks would silently stay in
    # "raise" mode and programs would get host callbacks again.
    import equinox._errors as errors

    assert errors.EQX_ON_ERROR in ("raise", "breakpoint", "nan")
    from deployjax.internal import checks_as_nan

    saved = errors.EQX_ON_ERROR
    with checks_as_nan():
        assert errors.EQX_ON_ERROR == "nan"
    assert errors.EQX_ON_ERROR == saved
