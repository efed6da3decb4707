"""The ``deployjax`` command line: the parser, the subcommands that other packages add, and ``main`` (exit statuses, interrupts, warnings as one line). Each command is a module of its own."""

import argparse
import os
import sys
import warnings

from .common import (
    _EXIT_BAD_INPUT,
    MAX_SEED,
    _add_case_arguments,
    _BadInput,
    _check_outputs,
    _load,
    _write_outputs,
    integer_option,
    json_text,
    system_list,
)
from .flight_velocity import _add_flight_velocity
from .ground_test import _add_fit, _add_ground_test
from .montecarlo import _add_montecarlo
from .sensitivities import _add_sensitivities
from .simulate import _add_simulate


def _parser() -> argparse.ArgumentParser:
    from .. import __version__

    parser = argparse.ArgumentParser(
        prog="deployjax",
        description=(
            "Differentiable analysis of parachute deployment by mortar, drogue or "
            "rocket (NASA TN D-5619)."
        ),
    )
    parser.add_argument(
        "--version", action="version", version=f"deployjax {__version__}"
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    for add in (
        _add_simulate,
        _add_sensitivities,
        _add_flight_velocity,
        _add_ground_test,
        _add_fit,
        _add_montecarlo,
    ):
        add(commands)
    _add_plugin_commands(commands, _add_case_arguments)
    return parser


class PluginContext:
    """What a plugin's ``register(commands, context)`` gets from the command line:
    ``add_case_arguments(parser, system=True)`` adds ``CASE``, ``--system`` (unless
    ``system`` is False) and ``--json``; ``system_list`` is an argparse type for a
    comma-separated list of systems;
    ``load_case(args)`` loads the case those name (a bad case exits 2);
    ``BadInput`` is the exception to raise for a one-line user error (exit 2);
    ``integer_option(low, high)`` is an argparse type for a bounded integer and
    ``max_seed`` the largest seed;
    ``check_outputs(files, inputs=..., plots=..., directories=...)`` checks output
    options before the work (a problem exits 2) and ``write_outputs(command,
    writers)`` writes them after the result is printed (a failure is one line and
    exit 1); ``json_text(document, indent=None, warn=True)`` is a result as strict JSON
    (non-finite numbers null, listed under ``"non_finite"`` with the reason);
    ``say(text)`` writes one "deployjax: ..." line on stderr (above any progress
    bar)."""

    def __init__(self, add_case_arguments):
        self.add_case_arguments = add_case_arguments
        self.system_list = system_list
        self.load_case = _load
        self.BadInput = _BadInput
        self.integer_option = integer_option
        self.max_seed = MAX_SEED
        self.check_outputs = _check_outputs
        self.write_outputs = _write_outputs
        self.json_text = json_text
        from .feedback import say

        self.say = say


def _add_plugin_commands(commands, add_case_arguments) -> None:
    """Subcommands registered by other packages under the ``deployjax.commands``
    entry-point group (e.g. ``optimize``'s ``minimum``). deployjax does not import
    them itself."""
    from importlib.metadata import entry_points

    context = PluginContext(add_case_arguments)
    for entry_point in entry_points(group="deployjax.commands"):
        entry_point.load()(commands, context)


def _one_line_warning(command: str):
    """``warnings.showwarning`` for the command line: deployjax's own warnings as
    one line on stderr (once, from process 0 of a multi-process run); others as
    Python shows them."""
    default = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        from .._runtime.cache import DAMAGED_ENTRY_WARNING
        from .._studies.montecarlo import DispersionWarning

        if str(message).startswith(DAMAGED_ENTRY_WARNING):
            message = (
                "a damaged entry of the compilation cache was removed and is being "
                f"rebuilt ({str(message).splitlines()[0][:200]})"
            )
        elif not issubclass(category, DispersionWarning):
            return default(message, category, filename, lineno, file, line)
        import jax

        if jax.process_index() == 0:
            print(f"deployjax {command}: warning: {message}", file=sys.stderr)

    return show


#: Exit status of a command interrupted by Ctrl-C (128 + SIGINT, as shells report).
_EXIT_INTERRUPTED = 130


def _deliver_swallowed_interrupts(previous):
    """An ``unraisablehook`` for the run of a command: a Ctrl-C that Python raised
    inside a callback it cannot propagate from (JAX's garbage-collection callback)
    is only reported as "Exception ignored", and the command would go on. Such an
    interrupt is sent again a moment later, outside the callback, so that it
    reaches `main` as the one-line interruption; anything else goes to
    ``previous``."""
    import signal
    import threading

    def hook(unraisable):
        if unraisable.exc_type is not None and issubclass(
            unraisable.exc_type, KeyboardInterrupt
        ):
            again = threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT))
            again.daemon = True
            again.start()
            return
        previous(unraisable)

    return hook


#: The environment variables that choose JAX's devices: named when JAX cannot start.
JAX_ENVIRONMENT = (
    "JAX_PLATFORMS",
    "JAX_PLATFORM_NAME",
    "CUDA_VISIBLE_DEVICES",
    "JAX_ENABLE_X64",
)


def _start_jax() -> None:
    """Start JAX's backend (its devices) before any work, so that a machine or an
    environment JAX cannot run on is one line naming the variables, not a traceback
    from inside the first computation. (A malformed ``XLA_FLAGS`` ends the process
    from XLA's C++ before Python can answer; nothing here can catch it.)"""
    import jax

    try:
        jax.devices()
    except Exception as error:  # RuntimeError, or a bare AssertionError (no CUDA)
        set_ = [
            f"{name}={os.environ[name]!r}"
            for name in JAX_ENVIRONMENT
            if name in os.environ
        ]
        where = ", ".join(set_) if set_ else "no JAX_* variable is set"
        detail = " ".join(str(error).split())[:300] or type(error).__name__
        raise _BadInput(
            f"environment: JAX could not start its devices ({where}): {detail}; "
            "unset the variable or choose a platform this machine has (cpu)"
        ) from None


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``deployjax`` console script."""
    command = "deployjax"
    previous_hook = sys.unraisablehook
    sys.unraisablehook = _deliver_swallowed_interrupts(previous_hook)
    try:
        parser = _parser()
        args = parser.parse_args(argv)
        command = f"deployjax {args.command}"
        args.argv = list(sys.argv[1:] if argv is None else argv)
        from .._runtime.distributed import initialize_distributed

        try:
            initialize_distributed()  # a DEPLOYJAX_* job: before any JAX work
        except ValueError as error:
            raise _BadInput(f"environment: {error}") from None
        _start_jax()
        from .._runtime.cache import enable_cache
        from .._runtime.monitoring import add_compile_listener
        from .feedback import compile_notice

        enable_cache()
        remove_listener = add_compile_listener(compile_notice)
        try:
            with warnings.catch_warnings():
                warnings.showwarning = _one_line_warning(args.command)
                return args.func(args)
        finally:
            remove_listener()
    except KeyboardInterrupt:  # Ctrl-C: one line; no output was left half written
        print(f"\n{command}: interrupted", file=sys.stderr)
        return _EXIT_INTERRUPTED
    except BrokenPipeError:  # e.g. `deployjax sensitivities | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except _BadInput as error:
        print(f"{command}: error: {error}", file=sys.stderr)
        return _EXIT_BAD_INPUT
    finally:
        sys.unraisablehook = previous_hook


if __name__ == "__main__":
    sys.exit(main())
