"""JAX's persistent compilation cache, on by default for the command line.

Compiling the simulation costs seconds on a CPU; the persistent cache keeps compiled
executables on disk so the next process skips it. The directory is
``$DEPLOYJAX_CACHE_DIR``, else ``$XDG_CACHE_HOME/deployjax/jax``, else
``~/.cache/deployjax/jax``. Set ``DEPLOYJAX_NO_CACHE=1`` to turn it off.
"""

import os
from pathlib import Path

import jax


def compilation_cache_dir() -> Path:
    """Where compiled executables are kept."""
    if "DEPLOYJAX_CACHE_DIR" in os.environ:
        return Path(os.environ["DEPLOYJAX_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "deployjax" / "jax"


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Turn on JAX's persistent compilation cache; returns its directory, or None if
    ``DEPLOYJAX_NO_CACHE`` is set or the directory cannot be created."""
    if os.environ.get("DEPLOYJAX_NO_CACHE", "") not in ("", "0"):
        return None
    directory = Path(path) if path is not None else compilation_cache_dir()
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(directory))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return directory
