"""deployjax: differentiable analysis of parachute deployment (NASA TN D-5619).

The public names are those of ``__init__.pyi``, loaded when first used (scientific
Python's SPEC 1, with lazy_loader): ``import deployjax`` loads neither JAX nor any
of deployjax's modules, so that the command line answers ``--help`` at once.
"""

import os
import sys

import lazy_loader

# The report's dynamics need float64 (deployment times to 1e-6 relative, gradients
# checked against finite differences): the one thing importing deployjax changes.
# With JAX loaded, on its configuration now; else through the environment variable
# that JAX reads when it is loaded (child processes inherit it). Importing deployjax
# makes no JAX array, so jax.distributed can still be started after it:
# deployjax.initialize_distributed() (the command line calls it).
if "jax" in sys.modules:
    sys.modules["jax"].config.update("jax_enable_x64", True)
else:
    os.environ["JAX_ENABLE_X64"] = "1"

_lazy_getattr, __dir__, __all__ = lazy_loader.attach_stub(__name__, __file__)


def __getattr__(name: str):
    if name == "__version__":
        # From the installed metadata (pyproject.toml's version).
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("deployjax")
        except PackageNotFoundError:  # a source tree on sys.path, not installed
            return "0+unknown"
    if name in ("FORWARD_MODE", "REVERSE_MODE"):
        # The diffrax adjoints, made when first asked for: a process that only loads
        # stored programs never imports diffrax.
        from ._engine import simulate as _simulate

        return getattr(_simulate, name)
    return _lazy_getattr(name)
