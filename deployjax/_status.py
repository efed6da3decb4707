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


#: Status names in index order: ``STATUS_NAMES[int(item._value)]``.
STATUS_NAMES: tuple[str, ...] = tuple(
    sorted(Status._name_to_item, key=lambda n: int(Status._name_to_item[n]._value))
)


def status_name(status) -> str:
    """The name (``"full_stretch"``, ``"stall"``, ...) of a scalar status value."""
    return STATUS_NAMES[int(status._value)]


def status_names(status) -> list[str]:
    """The names of a batch of status values (e.g. from a vmapped simulation), in
    batch order (flattened)."""
    import numpy as np

    return [STATUS_NAMES[int(i)] for i in np.asarray(status._value).reshape(-1)]
