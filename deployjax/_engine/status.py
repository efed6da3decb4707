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
    solver_failure = (
        "the ODE solver failed: it needed more than simulation.max_steps steps, or "
        "the model overflowed (a case value far outside any physical one, e.g. a "
        "line stiffness of 1e308 N)"
    )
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
    """The name (``"full_stretch"``, ``"stall"``, ...) of a scalar status value (a
    `Status`, or its integer code).

    Raises:
        TypeError: ``status`` is neither; ValueError: a code that is no status, or a
            batch (use `status_names`).
    """
    code = _code(status)
    if code.shape != ():
        raise ValueError(
            f"status: expected one status, got shape {code.shape} (status_names "
            "names a batch)"
        )
    return STATUS_NAMES[int(code)]


def _code(status):
    """The integer code(s) of a `Status` or of integer codes, checked."""
    import numpy as np

    if isinstance(status, Status):
        return np.asarray(status_code(status))
    code = np.asarray(status)
    if code.dtype == bool or not np.issubdtype(code.dtype, np.integer):
        raise TypeError(
            f"status: expected a deployjax.Status or its integer code, got "
            f"{type(status).__name__}"
        )
    if np.any((code < 0) | (code >= len(STATUS_NAMES))):
        raise ValueError(
            f"status: {code.tolist()!r} is not a status code (0 to "
            f"{len(STATUS_NAMES) - 1}: {', '.join(STATUS_NAMES)})"
        )
    return code


def status_names(status) -> list[str]:
    """The names of a batch of status values (e.g. from a vmapped simulation), in
    batch order (flattened)."""

    return [STATUS_NAMES[int(i)] for i in _code(status).reshape(-1)]
