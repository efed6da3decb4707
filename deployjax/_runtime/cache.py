"""Where compiled programs are kept between processes.

Two stores share one directory: JAX's persistent compilation cache (compiled XLA
executables of plain jits: a new process skips compiling them) and, in its
``exported/`` folder, deployjax's stored functions (`._store`: their compiled
executables, so that a new process skips tracing and compiling). The
directory is ``$DEPLOYJAX_CACHE_DIR``, else ``$XDG_CACHE_HOME/deployjax/jax``, else
``~/.cache/deployjax/jax``. Set ``DEPLOYJAX_NO_CACHE=1`` to turn both off.

The command line turns the cache on at start. From Python, the first call of a
stored function (e.g. `deployjax.simulate`) turns it on, unless
``DEPLOYJAX_NO_CACHE`` is set or JAX's compilation cache is already configured
(``jax_compilation_cache_dir``: then that one is used for executables).
"""

import os
from pathlib import Path

import jax

#: Compilations shorter than this (s) are not written to the persistent cache.
MIN_COMPILE_TIME = 0.2


def compilation_cache_dir() -> Path:
    """Where compiled executables are kept."""
    if "DEPLOYJAX_CACHE_DIR" in os.environ:
        return Path(os.environ["DEPLOYJAX_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "deployjax" / "jax"


def cache_disabled() -> bool:
    """Whether ``DEPLOYJAX_NO_CACHE`` turns the caches off."""
    return os.environ.get("DEPLOYJAX_NO_CACHE", "") not in ("", "0")


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Turn on JAX's persistent compilation cache; returns its directory, or None if
    ``DEPLOYJAX_NO_CACHE`` is set or the directory cannot be created."""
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
    """The folder of traced programs (`._store`), or None when the caches are
    off. Turns on the compilation cache first if nothing has configured one (a
    stored program without a compiled executable would still compile)."""
    if cache_disabled():
        return None
    if not jax.config.jax_compilation_cache_dir and enable_compilation_cache() is None:  # type: ignore[attr-defined]
        return None
    return compilation_cache_dir() / "exported"
