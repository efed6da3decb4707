"""Compiled functions that a later process reuses without tracing them again.

JAX's persistent compilation cache lets a new process skip XLA's compilation, but
never the tracing: turning ``simulate_case`` into a program costs seconds per
function (nearly all of it inside ``diffrax.diffeqsolve``), in every process. A
`StoredFunction` is a filtered jit (array leaves of its arguments are traced,
everything else is static, as for ``equinox.filter_jit``) that also keeps the
compiled executable on disk, one file per input *structure*
(``jax.experimental.serialize_executable``). A later process with the same structure
loads the executable instead of tracing, lowering and compiling: the simulation's
first answer takes a fraction of a second instead of seconds.

The store is the folder ``exported/`` of the compilation cache directory
(`deployjax._runtime.cache`). A file's name is the function's and a hash of everything the
executable depends on:
the function, the static parts and the shapes and dtypes of its arguments, the
source of deployjax and of the function's own package, the versions of the JAX
stack, the platform, the device and (on a CPU) the processor's model and
instruction-set flags, ``XLA_FLAGS``, the compiler options and the float64 setting.
A change to any of them makes a new file, so a stale executable is never used.
Results are those of the function traced and compiled in this process, bit for bit
(the tests check it).

Programs compile with `compiler_options` (on a CPU, XLA's classic emitters, which
compile in about two thirds of the time, unless the function asks for
`XLA_DEFAULTS`). With ``DEPLOYJAX_NO_CACHE`` set they are
compiled the same way and kept in memory only. The function is traced as by
``equinox.filter_jit``, with XLA's default options, inside another transformation
(tracer arguments: the outermost jit compiles, with its own options) and for
arguments on several devices. Each process of a ``jax.distributed`` job keeps
programs of its own (`_process_text`). A program with a host
callback (an object of its process), or whose executable XLA took from JAX's
persistent cache (the store's file was deleted but not the cache's: on a CPU such an
executable does not serialize completely), is used in memory but not stored: clear
the whole cache directory, not only ``exported/``. Reading or writing the store
never fails a call: a file that cannot be read is traced again, one that cannot be
written is not kept. Processes that need the same storable program at the same time
compile it once: while one traces, compiles and stores it, the others wait on its
lock file in the store (at most `LOCK_WAIT`), then load it."""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import equinox as eqx
import jax

from . import cache as _cache
from .checks import checks_as_nan
from .files import _compile_lock, _unlock, _write
from .keys import (
    _LAPACK,
    _abstract,
    _bind_lapack,
    _environment_text,
    _package_digest,
    _process_text,
    _single_device,
    _stable_repr,
    compiler_options,
)
from .monitoring import _announce, _count, _persistent_cache_hits, store_statistics

__all__ = ["BoundCalls", "StoredFunction", "store_statistics", "stored_jit"]
#: A static part whose text holds a memory address differs in every process.
_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")
#: Host callbacks refer to Python objects of this process: a program with one is
#: compiled and used in memory, never stored.
_HOST_CALLBACK = re.compile(r"custom_call @\w*callback")


class _Slot:
    """Where the i-th array output goes in a stored output skeleton."""

    def __init__(self, index: int):
        self.index = index


def _is_slot(x) -> bool:
    return isinstance(x, _Slot)


class _Program:
    """A compiled executable over flat array inputs, and the skeleton of its
    outputs (non-array parts, with `_Slot` where the arrays go)."""

    def __init__(self, compiled, skeleton: Any):
        self.compiled = compiled
        self.skeleton = skeleton

    def __call__(self, leaves):
        outputs = self.compiled(list(leaves))
        return jax.tree.map(
            lambda x: outputs[x.index] if _is_slot(x) else x,
            self.skeleton,
            is_leaf=_is_slot,
        )


class _Pending:
    """A program being compiled in a background thread (`precompile`)."""

    def __init__(self, future):
        self.future = future


_executor = None


def _background():
    """The thread pool that compiles precompiled programs (XLA releases the GIL
    while it compiles, so compiling overlaps with tracing the next program)."""
    global _executor
    if _executor is None:
        from concurrent.futures import ThreadPoolExecutor

        _executor = ThreadPoolExecutor(max_workers=max(1, os.cpu_count() or 1))
    return _executor


class BoundCalls:
    """Calls of a stored function with its trailing arguments ``fixed``: the first
    call finds its program and binds it (`StoredFunction.bind`), the next ones
    reuse it; where it cannot be bound, every call goes through the function. The
    leading arguments must keep the shapes and dtypes of the first call."""

    def __init__(self, function: StoredFunction, *fixed):
        self.function = function
        self.fixed = fixed
        self._program: Callable | None = None
        self._bindable = True

    def __call__(self, *first):
        if self._program is None and self._bindable:
            self._program = self.function.bind(len(first), *first, *self.fixed)
            self._bindable = self._program is not None
        if self._program is not None:
            return self._program(*first)
        return self.function(*first, *self.fixed)


class StoredFunction:
    """A filtered jit of ``fn`` whose compiled executable is kept on disk per input
    structure (module docstring). Call it as ``fn``. Its programs compile with
    ``compiler_options(cpu_options)`` (`compiler_options`); ``plain`` is the
    ``equinox.filter_jit`` it falls back to (with XLA's default options: inside
    another transformation the outermost jit's options apply). ``label`` names the
    program in the command line's notice while it compiles ("compiling the
    simulation ..."); default: ``name``."""

    def __init__(
        self,
        fn: Callable,
        name: str | None = None,
        cpu_options: dict[str, Any] | None = None,
        label: str | None = None,
    ):
        self.fn = fn
        self.name = name or f"{fn.__module__}.{fn.__qualname__}"
        self.label = label or self.name
        self.cpu_options = cpu_options
        # Traced with equinox's checks as NaN: no host callback, so storable.
        self._traceable = checks_as_nan()(fn)
        self.plain = eqx.filter_jit(self._traceable)
        self._programs: dict[str, _Program | _Pending | None] = {}
        functools.update_wrapper(self, fn)

    def __call__(self, *args, **kwargs):
        found = self._find(args, kwargs, background=False)
        if found is None:
            return self._traced(args, kwargs)
        key, leaves = found
        program = self._programs[key]
        if isinstance(program, _Pending):
            program = self._programs[key] = program.future.result()
        if program is None:  # it could not be lowered: the plain jit reports why
            return self._traced(args, kwargs)
        return program(leaves)

    def bind(self, count: int, *args) -> Callable | None:
        """The program for these arguments as a function of new values of the
        first ``count`` of them (each one array, of the same shape and dtype), the
        others fixed: ``bind(2, a, b, case)(a2, b2)`` is ``self(a2, b2, case)``
        without finding the program again (no partitioning, flattening and hashing
        of the arguments at each call), for the many calls
        of a root finding or an optimizer. None when no program can be kept for
        these arguments (call the function itself then)."""
        if not all(eqx.is_array(args[i]) for i in range(count)):
            return None  # the first arguments are not one array each
        found = self._find(args, {}, background=False)
        if found is None:
            return None
        key, leaves = found
        if not all(leaves[i] is args[i] for i in range(count)):
            return None
        program = self._programs[key]
        if isinstance(program, _Pending):
            program = self._programs[key] = program.future.result()
        if program is None:
            return None
        fixed = leaves[count:]

        def call(*first):
            return program([*first, *fixed])

        return call

    def precompile(self, *args, wait: bool = False, **kwargs) -> bool:
        """Get the program for these arguments ready without calling it: load it
        from the store, or trace it now and compile it in a background thread (a
        later call waits for it; ``wait=True`` waits now). Tracing the next program
        while XLA compiles this one is how
        [`optimize.trade_study`][optimize.trade_study] prepares its three systems.
        Returns False when no program can be kept for these arguments (the first call
        then traces and compiles)."""
        found = self._find(args, kwargs, background=True)
        if found is None:
            return False
        program = self._programs[found[0]]
        if wait and isinstance(program, _Pending):
            program = self._programs[found[0]] = program.future.result()
        return program is not None

    def _find(self, args, kwargs, background: bool):
        """(key, array leaves) of the program for these arguments, after loading or
        compiling it into ``_programs``; None when the function must be traced by
        ``plain`` instead (module docstring)."""
        directory = _cache.store_directory()  # None: compiled in memory only
        dynamic, static = eqx.partition((args, kwargs), eqx.is_array)
        leaves, treedef = jax.tree_util.tree_flatten(dynamic)
        if not all(_single_device(leaf) for leaf in leaves):
            return None
        static_leaves, static_def = jax.tree_util.tree_flatten(static)
        text = "\n".join(
            [
                self.name,
                _environment_text(),
                _process_text(),
                repr(sorted(compiler_options(self.cpu_options).items())),
                _package_digest("deployjax"),
                _package_digest(self.fn.__module__.split(".")[0]),
                str(treedef),
                str(static_def),
                "[" + ", ".join(map(_stable_repr, static_leaves)) + "]",
                repr([_abstract(leaf) for leaf in leaves]),
            ]
        )
        if _ADDRESS.search(text):
            return None
        key = hashlib.sha256(text.encode()).hexdigest()[:40]
        if key not in self._programs:
            program: _Program | _Pending | None = None
            lock = None
            if directory is not None:
                program = self._load(directory, key)
                if program is None:
                    # Another process compiling this program: wait, and load it.
                    lock = _compile_lock(directory / f".{self.name}-{key}.lock")
                    program = self._load(directory, key)
            try:
                if program is None:
                    started = time.perf_counter()
                    _announce(self.label, None, directory is not None)
                    lowered = self._lower(key, treedef, static, leaves)
                    if lowered is None or not lowered[2]:  # nothing will be stored
                        _unlock(lock)
                        lock = None
                    if lowered is None:
                        program = None
                        _announce(self.label, time.perf_counter() - started, False)
                    elif background:
                        future = _background().submit(
                            self._compile, directory, key, *lowered, lock, started
                        )
                        lock = None  # released by the compilation when it ends
                        program = _Pending(future)
                    else:
                        traced, skeleton, storable, lapack = lowered
                        program = self._compile(
                            directory,
                            key,
                            traced,
                            skeleton,
                            storable,
                            lapack,
                            started=started,
                        )
            finally:
                _unlock(lock)
            self._programs[key] = program
        return key, leaves

    def _traced(self, args, kwargs):
        _count("traced")
        return self.plain(*args, **kwargs)

    def _load(self, directory: Path, key: str) -> _Program | None:
        from jax.experimental.serialize_executable import deserialize_and_load

        try:
            with open(directory / f"{self.name}-{key}.jaxexe", "rb") as file:
                serialized, in_tree, out_tree, skeleton, lapack = pickle.load(file)
            if lapack:
                _bind_lapack()
            compiled = deserialize_and_load(
                serialized, in_tree, out_tree, execution_devices=jax.local_devices()[:1]
            )
        except Exception:  # absent, unreadable or stale: trace again (and rewrite)
            return None
        _count("loaded")
        return _Program(compiled, skeleton)

    def _lower(self, key: str, treedef, static, leaves):
        """``(lowered program over flat array inputs, output skeleton, whether it
        can be stored, whether it calls LAPACK)``, or None when lowering fails (the
        plain jit traces it again then, and reports the error as usual)."""
        structure: dict[str, Any] = {}

        def flat(dynamic_leaves):
            args, kwargs = eqx.combine(
                jax.tree_util.tree_unflatten(treedef, dynamic_leaves), static
            )
            out = self._traceable(*args, **kwargs)
            arrays, rest = eqx.partition(out, eqx.is_array)
            out_leaves, out_def = jax.tree_util.tree_flatten(arrays)
            slots = [_Slot(i) for i in range(len(out_leaves))]
            structure["skeleton"] = eqx.combine(
                jax.tree_util.tree_unflatten(out_def, slots), rest, is_leaf=_is_slot
            )
            return out_leaves

        # The program's own name (JAX's persistent cache keys hash it): no other
        # program's executable can be taken for this one's (see _compile).
        flat.__name__ = flat.__qualname__ = f"deployjax_{key}"
        specs = [
            jax.ShapeDtypeStruct(shape, dtype, weak_type=weak)
            for shape, dtype, weak in map(_abstract, leaves)
        ]
        try:
            lowered = jax.jit(flat).trace(specs).lower()
            text = lowered.as_text()
        except Exception:
            return None
        storable = not _HOST_CALLBACK.search(text)
        return lowered, structure["skeleton"], storable, bool(_LAPACK.search(text))

    def _compile(
        self,
        directory,
        key,
        lowered,
        skeleton,
        storable,
        lapack,
        lock=None,
        started: float | None = None,
    ):
        """Compile a lowered program and store it (when it can be); None if
        compiling fails. ``lock`` (`_compile_lock`) is released at the end; the
        listeners hear how long it took since ``started`` (`time.perf_counter`)."""
        try:
            return self._compile_and_store(
                directory, key, lowered, skeleton, storable, lapack
            )
        finally:
            _unlock(lock)
            if started is not None:
                kept = directory is not None and storable
                _announce(self.label, time.perf_counter() - started, kept)

    def _compile_and_store(self, directory, key, lowered, skeleton, storable, lapack):
        from jax.experimental.serialize_executable import serialize

        try:
            hits = _persistent_cache_hits()
            options = compiler_options(self.cpu_options)
            compiled = lowered.compile(compiler_options=options)
            # An executable from JAX's persistent cache does not serialize
            # completely: keep it in memory only.
            if directory is None or not storable or _persistent_cache_hits() != hits:
                _count("traced")
                return _Program(compiled, skeleton)
            payload = pickle.dumps((*serialize(compiled), skeleton, lapack))
        except Exception:
            return None
        _write(directory / f"{self.name}-{key}.jaxexe", payload)
        _count("stored")
        return _Program(compiled, skeleton)


def stored_jit(
    fn: Callable | None = None,
    *,
    name: str | None = None,
    cpu_options: dict[str, Any] | None = None,
    label: str | None = None,
):
    """Decorator: [`StoredFunction`][deployjax.StoredFunction] of ``fn``."""
    if fn is None:
        return functools.partial(
            stored_jit, name=name, cpu_options=cpu_options, label=label
        )
    return StoredFunction(fn, name, cpu_options, label)
