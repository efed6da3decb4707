"""Several processes (``jax.distributed``) configured from the environment.

``jax.distributed.initialize`` must run before anything initialises the XLA backend,
and importing deployjax does (its default settings are arrays), so deployjax calls
it at import time when ``DEPLOYJAX_COORDINATOR`` is set:

* ``DEPLOYJAX_COORDINATOR``: ``host:port`` of process 0;
* ``DEPLOYJAX_NUM_PROCESSES``: the number of processes;
* ``DEPLOYJAX_PROCESS_ID``: this process's index, 0 to N - 1.

On CPU the processes talk through the gloo collectives. (From Python, call
``jax.distributed.initialize`` yourself before ``import deployjax`` instead.)
"""

import contextlib
import os
import sys

import jax

ENVIRONMENT = (
    "DEPLOYJAX_COORDINATOR",
    "DEPLOYJAX_NUM_PROCESSES",
    "DEPLOYJAX_PROCESS_ID",
)


@contextlib.contextmanager
def stdout_to_stderr():
    """Send file descriptor 1 to stderr meanwhile: gloo prints its connection
    messages on stdout, which must stay clean for ``--json``."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def initialize_from_environment() -> None:
    """``jax.distributed.initialize`` from the ``DEPLOYJAX_*`` variables, if set."""
    address = os.environ.get("DEPLOYJAX_COORDINATOR")
    if not address:
        return
    try:
        count = int(os.environ["DEPLOYJAX_NUM_PROCESSES"])
        index = int(os.environ["DEPLOYJAX_PROCESS_ID"])
    except (KeyError, ValueError):
        raise ValueError(
            "DEPLOYJAX_COORDINATOR is set: DEPLOYJAX_NUM_PROCESSES and "
            "DEPLOYJAX_PROCESS_ID must be integers too"
        ) from None
    if not 0 <= index < count:
        raise ValueError(f"DEPLOYJAX_PROCESS_ID must be in [0, {count}), got {index}")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    with stdout_to_stderr():
        jax.distributed.initialize(
            coordinator_address=address, num_processes=count, process_id=index
        )
