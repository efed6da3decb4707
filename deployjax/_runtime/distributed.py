"""Several processes (``jax.distributed``) configured from the environment.

``jax.distributed.initialize`` must run before anything initialises the XLA backend
(the first JAX array or computation). Importing deployjax makes none; the command
line calls `initialize_distributed` first thing, which reads:

* ``DEPLOYJAX_COORDINATOR``: ``host:port`` of process 0;
* ``DEPLOYJAX_NUM_PROCESSES``: the number of processes;
* ``DEPLOYJAX_PROCESS_ID``: this process's index, 0 to N - 1;
* ``DEPLOYJAX_CPUS`` (optional): the CPUs this process may run on, e.g. ``0,1``.

``deployjax montecarlo --processes N`` starts such a job on one machine itself
(`run_local_processes`): one process per share of the CPUs, each pinned to
its share. On a CPU, XLA runs the thunks of one computation concurrently on a
thread pool as large as the process's CPUs, and for the simulation's small
per-step kernels the hand-offs between cores cost more than they gain (see
docs/performance-history.md); processes pinned to their own cores do not
share anything but the final gather.

On CPU the processes talk through the gloo collectives. From Python, call
`deployjax.initialize_distributed` (or ``jax.distributed.initialize``) before
any JAX computation.
"""

import contextlib
import os
import socket
import subprocess
import sys
import tempfile

import jax

ENVIRONMENT = (
    "DEPLOYJAX_COORDINATOR",
    "DEPLOYJAX_NUM_PROCESSES",
    "DEPLOYJAX_PROCESS_ID",
    "DEPLOYJAX_CPUS",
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


def initialize_distributed() -> bool:
    """Start ``jax.distributed`` from the ``DEPLOYJAX_*`` variables, if
    ``DEPLOYJAX_COORDINATOR`` is set (gloo collectives on CPU; pinned to
    ``DEPLOYJAX_CPUS`` when given). Call it before any JAX computation; the command
    line does. Returns whether it started a job.

    Raises:
        ValueError: a ``DEPLOYJAX_*`` variable that is missing or not valid, named.
    """
    address = os.environ.get("DEPLOYJAX_COORDINATOR")
    if not address:
        return False
    try:
        count = int(os.environ["DEPLOYJAX_NUM_PROCESSES"])
        index = int(os.environ["DEPLOYJAX_PROCESS_ID"])
    except (KeyError, ValueError):
        raise ValueError(
            "DEPLOYJAX_COORDINATOR is set: DEPLOYJAX_NUM_PROCESSES and "
            "DEPLOYJAX_PROCESS_ID must be integers too"
        ) from None
    if count < 1:
        raise ValueError(f"DEPLOYJAX_NUM_PROCESSES must be >= 1, got {count}")
    if not 0 <= index < count:
        raise ValueError(f"DEPLOYJAX_PROCESS_ID must be in [0, {count}), got {index}")
    cpus = os.environ.get("DEPLOYJAX_CPUS")
    if cpus:
        # Before the backend exists: XLA sizes its thread pool from the affinity.
        try:
            os.sched_setaffinity(0, {int(c) for c in cpus.split(",")})
        except (ValueError, OSError) as error:
            raise ValueError(
                f"DEPLOYJAX_CPUS must be CPUs of this machine, e.g. 0,1; got {cpus!r} "
                f"({error})"
            ) from None
    if ":" not in address:
        raise ValueError(f"DEPLOYJAX_COORDINATOR must be host:port, got {address!r}")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    with stdout_to_stderr():
        jax.distributed.initialize(
            coordinator_address=address, num_processes=count, process_id=index
        )
    return True


def cpu_shares(processes: int) -> list[list[int]]:
    """This process's CPUs split into ``processes`` contiguous shares."""
    cpus = sorted(os.sched_getaffinity(0))
    if not 1 <= processes <= len(cpus):
        raise ValueError(
            f"must be between 1 and {len(cpus)} (the CPUs available), got {processes}"
        )
    size, extra = divmod(len(cpus), processes)
    shares, start = [], 0
    for i in range(processes):
        end = start + size + (1 if i < extra else 0)
        shares.append(cpus[start:end])
        start = end
    return shares


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def local_environments(processes: int) -> list[dict[str, str]]:
    """The environments of a ``jax.distributed`` job of ``processes`` processes on
    this machine: this one's, with the ``DEPLOYJAX_*`` variables of each process
    (coordinator on a free local port, each pinned to a `cpu_shares` share)."""
    port = _free_port()
    return [
        dict(
            os.environ,
            DEPLOYJAX_COORDINATOR=f"127.0.0.1:{port}",
            DEPLOYJAX_NUM_PROCESSES=str(processes),
            DEPLOYJAX_PROCESS_ID=str(index),
            DEPLOYJAX_CPUS=",".join(map(str, share)),
        )
        for index, share in enumerate(cpu_shares(processes))
    ]


def run_local_processes(argv: list[str], processes: int) -> int:
    """Run ``python -m deployjax *argv`` as a ``jax.distributed`` job of
    ``processes`` processes on this machine, each pinned to its share of the CPUs
    (`cpu_shares`). Process 0 reports on this process's stdout and stderr;
    the others' output is shown only if they fail. Returns the first non-zero exit
    status, else 0."""
    logs, runs = [], []
    for index, env in enumerate(local_environments(processes)):
        log = None if index == 0 else tempfile.TemporaryFile(mode="w+")
        logs.append(log)
        runs.append(
            subprocess.Popen(
                [sys.executable, "-m", "deployjax", *argv],
                env=env,
                stdout=None if index == 0 else subprocess.DEVNULL,
                stderr=log,
            )
        )
    status = 0
    try:
        for run in runs:
            run.wait()
    except KeyboardInterrupt:
        for run in runs:
            run.kill()
        raise
    for index, (run, log) in enumerate(zip(runs, logs, strict=True)):
        if run.returncode and not status:
            status = run.returncode
        if log is not None:
            if run.returncode:
                log.seek(0)
                print(
                    f"process {index} failed (exit status {run.returncode}):\n"
                    + log.read()[-4000:],
                    file=sys.stderr,
                )
            log.close()
    return status
