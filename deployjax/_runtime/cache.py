"""Where compiled programs are kept between processes.

Two stores share one directory: JAX's persistent compilation cache (compiled XLA
executables of plain jits: a new process skips compiling them) and, in its
``exported/`` folder, deployjax's stored functions (`deployjax._runtime.store`: their compiled
executables, so that a new process skips tracing and compiling). The
directory is ``$DEPLOYJAX_CACHE_DIR``, else ``$XDG_CACHE_HOME/deployjax/jax``, else
``~/.cache/deployjax/jax``. Set ``DEPLOYJAX_NO_CACHE=1`` to turn both off.

The command line turns both on at start (`enable_cache`, in ``main``). From
Python nothing is kept on disk until ``deployjax.enable_cache()`` is called: a
library call never changes the process's JAX configuration by itself.

``_replace_damaged_entries`` wraps one private function of JAX
(``jax._src.compilation_cache.get_executable_and_time``) so that a damaged cache
entry is replaced instead of warned about in every later process. It is applied
only on the JAX version it was written and tested against (`PATCHED_JAX_VERSION`,
the version pinned in pyproject.toml); a test fails when the pinned version moves,
so that the wrapper is checked again before it is used with another JAX.
"""

import os
from pathlib import Path

import jax

#: Compilations shorter than this (s) are not written to the persistent cache.
MIN_COMPILE_TIME = 0.2
#: The JAX version whose private compilation-cache reader `_replace_damaged_entries`
#: wraps; on any other version it changes nothing.
PATCHED_JAX_VERSION = "0.10.2"

#: The directory `enable_cache` turned on in this process (None: not turned on).
_enabled: Path | None = None


def compilation_cache_dir() -> Path:
    """Where compiled executables are kept."""
    if "DEPLOYJAX_CACHE_DIR" in os.environ:
        return Path(os.environ["DEPLOYJAX_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "deployjax" / "jax"


def cache_disabled() -> bool:
    """Whether ``DEPLOYJAX_NO_CACHE`` turns the caches off."""
    return os.environ.get("DEPLOYJAX_NO_CACHE", "") not in ("", "0")


def enable_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Keep compiled programs on disk from now on in this process: turn on JAX's
    persistent compilation cache and deployjax's store of traced programs.

    The directory is ``path``, else ``$DEPLOYJAX_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/deployjax/jax``, else ``~/.cache/deployjax/jax``. This sets
    JAX's ``jax_compilation_cache_dir`` (and its two thresholds) for the whole
    process, which is why deployjax never calls it from a library function; the
    ``deployjax`` command line calls it at start.

    Returns:
        The directory, or None (nothing changed) if ``DEPLOYJAX_NO_CACHE`` is set or
        the directory cannot be created.
    """
    global _enabled
    if cache_disabled():
        return None
    directory = Path(path) if path is not None else compilation_cache_dir()
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(directory))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    _replace_damaged_entries()
    _enabled = directory
    return directory


#: The start of JAX's warning about an entry it cannot read (the command line shows
#: it as one line).
DAMAGED_ENTRY_WARNING = "Error reading persistent compilation cache entry"


def _replace_damaged_entries() -> None:
    """Make a damaged entry of JAX's compilation cache be replaced, once.

    JAX warns when it cannot read an entry (truncated by a full disk, written by
    another version...) and compiles anew, but never writes over an existing key
    (``LRUCache.put``), so the warning came back in every later process. Here an
    entry that fails to load is removed after the failure, so the compilation that
    follows writes a good one. (A wrapper of ``compilation_cache``'s reader, the one
    function ``compiler._cache_read`` calls; if a JAX version lacks it, nothing is
    changed.)"""
    if jax.__version__ != PATCHED_JAX_VERSION:
        return
    try:
        from jax._src import compilation_cache
    except ImportError:
        return
    read = getattr(compilation_cache, "get_executable_and_time", None)
    if read is None or getattr(read, "_replaces_damaged_entries", False):
        return

    def get_executable_and_time(cache_key, *args, **kwargs):
        try:
            return read(cache_key, *args, **kwargs)
        except Exception:
            # (jax.config's options are attributes it adds at run time.)
            directory = jax.config.jax_compilation_cache_dir  # type: ignore[attr-defined]
            if directory and "/" not in cache_key and cache_key:
                for suffix in ("-cache", "-atime"):
                    try:
                        (Path(directory) / f"{cache_key}{suffix}").unlink()
                    except OSError:
                        pass
            raise

    get_executable_and_time._replaces_damaged_entries = True  # type: ignore[attr-defined]
    compilation_cache.get_executable_and_time = get_executable_and_time


def store_directory() -> Path | None:
    """The folder of traced programs (`deployjax._runtime.store`), or None when
    `enable_cache` has not been called in this process or the caches are off."""
    if _enabled is None or cache_disabled():
        return None
    return _enabled / "exported"
