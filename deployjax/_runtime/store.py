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
lock file in the store (at most `LOCK_WAIT`), then load it.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import pickle
import re
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import equinox as eqx
import jax

from . import cache as _cache
from .checks import checks_as_nan

__all__ = ["BoundCalls", "StoredFunction", "store_statistics", "stored_jit"]

#: Version of the file layout (part of every key).
_FORMAT = 3
#: The JAX stack whose versions are part of every key.
_STACK = ("jax", "jaxlib", "equinox", "diffrax", "optimistix", "lineax", "optax")
#: A static part whose text holds a memory address differs in every process.
_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")
#: Host callbacks refer to Python objects of this process: a program with one is
#: compiled and used in memory, never stored.
_HOST_CALLBACK = re.compile(r"custom_call @\w*callback")
#: LAPACK's kernels are bound to the process when a program using them is lowered;
#: a stored program that calls them needs that done first (`_bind_lapack`).
_LAPACK = re.compile(r"custom_call @lapack_")

#: XLA's options for the programs compiled for a CPU, unless a function asks for
#: others (``cpu_options``). XLA's newer "fusion emitters" (its MLIR code
#: generation for fused loops) take 35-45% of the compile time of the simulation
#: and of its tangent on a 2-core CPU; with the classic emitters the simulation
#: runs at the same speed and the tangent 0.2-0.4 ms slower (docs/performance.md,
#: "XLA's classic emitters for the single-case programs"). The simulation's
#: results are the same bit for bit; derivatives move in their last bits (up to
#: 3e-15 relative), the rounding of another fusion. The Monte-Carlo batches and
#: the ground-test fit keep XLA's default (their modules say why).
CPU_COMPILER_OPTIONS: dict[str, Any] = {"xla_cpu_use_fusion_emitters": False}
#: ``cpu_options`` of a function that compiles with XLA's own defaults on a CPU too.
XLA_DEFAULTS: dict[str, Any] = {}

_statistics = {"loaded": 0, "stored": 0, "traced": 0}
_lock = threading.Lock()


def store_statistics() -> dict[str, int]:
    """How this process's stored functions got their executables so far:
    ``loaded`` from the store, ``stored`` (traced, compiled and written), ``traced``
    without the store (it was off, or the call or the program could not use it)."""
    return dict(_statistics)


def _count(what: str) -> None:
    with _lock:
        _statistics[what] += 1


_compile_thread = threading.local()
_listening = False


def _on_monitoring_event(event: str, **kwargs) -> None:
    if event == "/jax/compilation_cache/cache_hits":
        _compile_thread.hits = getattr(_compile_thread, "hits", 0) + 1


def _persistent_cache_hits() -> int:
    """Hits of JAX's persistent compilation cache in this thread so far.

    An executable that JAX loaded from its persistent cache does not serialize
    completely on a CPU (XLA leaves out kernels, and the stored copy fails in a
    new process with "Function ... not found"); such a compile is kept in memory
    only, never written to the store.
    """
    global _listening
    with _lock:
        if not _listening:
            jax.monitoring.register_event_listener(_on_monitoring_event)
            _listening = True
    return getattr(_compile_thread, "hits", 0)


@functools.cache
def _bind_lapack() -> None:
    """Bind LAPACK's kernels in this process, as lowering any LAPACK call does
    (a stored program that calls LAPACK would crash without them)."""
    import jax.numpy as jnp

    jax.jit(jnp.linalg.qr).lower(jnp.zeros((1, 1)))


class _Slot:
    """Where the i-th array output goes in a stored output skeleton."""

    def __init__(self, index: int):
        self.index = index


def _is_slot(x) -> bool:
    return isinstance(x, _Slot)


@functools.cache
def _package_digest(package: str) -> str:
    """sha256 of the source files of ``package`` (names and contents)."""
    spec = importlib.util.find_spec(package)
    digest = hashlib.sha256(package.encode())
    for location in (spec.submodule_search_locations or []) if spec else []:
        for path in sorted(Path(location).rglob("*.py")):
            digest.update(str(path.relative_to(location)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _processor() -> str:
    """The CPU's model and instruction-set flags (Linux), which compiled CPU code
    depends on; empty where unknown."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        import platform

        return platform.processor()
    fields: dict[str, str] = {}
    for line in text.splitlines():
        name, _, value = line.partition(":")
        fields.setdefault(name.strip(), value.strip())
    return f"{fields.get('model name', '')}|{fields.get('flags', '')}"


@functools.cache
def _environment_text() -> str:
    from importlib.metadata import PackageNotFoundError, version

    versions = []
    for name in _STACK:
        try:
            versions.append(f"{name}={version(name)}")
        except PackageNotFoundError:
            versions.append(f"{name}=-")
    device = jax.local_devices()[0]
    return ";".join(
        [
            f"format={_FORMAT}",
            *versions,
            f"device={device.platform}:{device.device_kind}",
            f"client={device.client.platform_version}",
            f"processor={_processor() if device.platform == 'cpu' else ''}",
            f"x64={jax.config.jax_enable_x64}",  # type: ignore[attr-defined]
            f"xla_flags={os.environ.get('XLA_FLAGS', '')}",
        ]
    )


def compiler_options(cpu_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """The XLA options a stored function compiles with on the default backend:
    ``cpu_options`` (default `CPU_COMPILER_OPTIONS`) on a CPU, none elsewhere."""
    if jax.default_backend() != "cpu":
        return {}
    return dict(CPU_COMPILER_OPTIONS if cpu_options is None else cpu_options)


def _stable_repr(leaf) -> str:
    """A static leaf as text that is the same in every process: a function or class
    by its qualified name (``repr`` would hold its address)."""
    import types

    if isinstance(leaf, types.FunctionType | types.BuiltinFunctionType | type):
        return f"<{type(leaf).__name__} {leaf.__module__}.{leaf.__qualname__}>"
    return repr(leaf)


def _abstract(leaf) -> tuple:
    return (tuple(leaf.shape), str(leaf.dtype), bool(getattr(leaf, "weak_type", False)))


def _process_text() -> str:
    """The device a process of a ``jax.distributed`` job runs on, for the key.

    Each process of such a job (`deployjax montecarlo --processes`) runs the stored
    programs on its one local device, whose id is its own (process 1's CPU is
    device 1), and an executable loads only onto the device id it was compiled for:
    each process keeps its own programs, which its successors in the next job load.
    Empty in a single process."""
    if jax.process_count() == 1:
        return ""
    return f"process device {jax.local_devices()[0].id} of {jax.device_count()}"


def _single_device(leaf) -> bool:
    if isinstance(leaf, jax.core.Tracer):
        return False
    sharding = getattr(leaf, "sharding", None)
    return sharding is None or len(sharding.device_set) == 1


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
    another transformation the outermost jit's options apply)."""

    def __init__(
        self,
        fn: Callable,
        name: str | None = None,
        cpu_options: dict[str, Any] | None = None,
    ):
        self.fn = fn
        self.name = name or f"{fn.__module__}.{fn.__qualname__}"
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
        without finding the program again (about 3.7 ms a call on a 2-core CPU:
        partitioning, flattening and hashing the arguments), for the many calls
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
                    lowered = self._lower(key, treedef, static, leaves)
                    if lowered is None or not lowered[2]:  # nothing will be stored
                        _unlock(lock)
                        lock = None
                    if lowered is None:
                        program = None
                    elif background:
                        future = _background().submit(
                            self._compile, directory, key, *lowered, lock=lock
                        )
                        lock = None  # released by the compilation when it ends
                        program = _Pending(future)
                    else:
                        program = self._compile(directory, key, *lowered)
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

    def _compile(self, directory, key, lowered, skeleton, storable, lapack, lock=None):
        """Compile a lowered program and store it (when it can be); None if
        compiling fails. ``lock`` (`_compile_lock`) is released at the end."""
        try:
            return self._compile_and_store(
                directory, key, lowered, skeleton, storable, lapack
            )
        finally:
            _unlock(lock)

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


#: Longest wait (s) for another process's lock on a program (`_compile_lock`): a
#: holder stopped for longer (suspended, in a debugger) is not waited for.
LOCK_WAIT = 600.0


def _compile_lock(path: Path, wait: float | None = None) -> int | None:
    """Wait for, then hold, an exclusive lock on ``path`` (a program's lock file in
    the store) while this process traces and compiles that program: another
    process that needs the same program meanwhile (commands run side by side, the
    test suite's workers) waits for it to be stored and loads it instead of
    compiling it a second time. A lock (``fcntl.flock``) ends with its process,
    however that ends. Returns the open file, for `_unlock`; None where there are
    no such locks, the folder cannot be written or the lock was not free within
    ``wait`` seconds (default `LOCK_WAIT`): the program is then compiled without
    one."""
    import time

    try:
        import fcntl

        path.parent.mkdir(parents=True, exist_ok=True)
        descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except (ImportError, OSError):
        return None
    deadline = time.monotonic() + (LOCK_WAIT if wait is None else wait)
    try:
        while True:
            try:
                fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return descriptor
            except BlockingIOError:  # held by another process
                if time.monotonic() > deadline:
                    break
                time.sleep(0.05)
    except OSError:  # a file system without locks
        pass
    except BaseException:  # Ctrl-C while waiting
        os.close(descriptor)
        raise
    os.close(descriptor)
    return None


def _unlock(descriptor: int | None) -> None:
    """Release a `_compile_lock` (closing its file releases it)."""
    if descriptor is not None:
        os.close(descriptor)


def _write(path: Path, payload: bytes) -> None:
    """Write ``payload`` atomically (a reader never sees half a file); failures are
    ignored (the next process traces the program again)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        temporary.write_bytes(payload)
        os.replace(temporary, path)
    except OSError:
        pass


def stored_jit(
    fn: Callable | None = None,
    *,
    name: str | None = None,
    cpu_options: dict[str, Any] | None = None,
):
    """Decorator: [`StoredFunction`][deployjax.StoredFunction] of ``fn``."""
    if fn is None:
        return functools.partial(stored_jit, name=name, cpu_options=cpu_options)
    return StoredFunction(fn, name, cpu_options)
