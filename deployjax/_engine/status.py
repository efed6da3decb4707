"""How a simulated deployment ended."""

import equinox as eqx


class Status(eqx.Enumeration):
    """The end of a deployment run, as a value (also per element of a vmapped batch).

    Compare with ``result.status == Status.full_stretch``; the name of an end is
    ``status_name(result.status)``.
    """

    full_stretch = "the parachute reached full stretch (x = total length)"
    stall = "the deployment rate fell to zero before full stretch"
    time_limit = "the run reached simulation.time_limit before full stretch or stall"
    solver_failure = "the ODE solver failed (e.g. simulation.max_steps was too small)"
    canopy_retained = (
        "the line tension at line stretch peaked below bag.canopy_release_load: the "
        "canopy stayed in the bag"
    )


# The only module that reads equinox's private fields of an enumeration item: the
# rest of deployjax, optimize and the tests use these functions.


def status_code(status):
    """The integer code of a status value (an array of them for a batch): its index
    in `STATUS_NAMES`. Traceable (inside jit and vmap)."""
    return status._value


def status_from_code(code) -> Status:
    """The status value whose code is ``code`` (a traced integer array: the solver
    loop carries statuses as codes, as diffrax carries ``RESULTS``)."""
    # mypy reads an eqx.Enumeration's items as the strings they are declared with.
    status = Status.where(True, Status.full_stretch, Status.full_stretch)  # type: ignore[arg-type]
    return eqx.tree_at(lambda s: s._value, status, code)


#: Status names in index order: ``STATUS_NAMES[int(status_code(status))]``.
STATUS_NAMES: tuple[str, ...] = tuple(
    sorted(Status._name_to_item, key=lambda n: int(Status._name_to_item[n]._value))
)


def status_name(status) -> str:
    """The name (``"full_stretch"``, ``"stall"``, ...) of a scalar status value."""
    return STATUS_NAMES[int(status_code(status))]


def status_names(status) -> list[str]:
    """The names of a batch of status values (e.g. from a vmapped simulation), in
    batch order (flattened)."""
    import numpy as np

    return [STATUS_NAMES[int(i)] for i in np.asarray(status_code(status)).reshape(-1)]
