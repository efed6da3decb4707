"""The failure modes of a deployment, each as a rule and its smoothed counterpart.

A mode's *shortfall* is how far a run misses its requirement (> 0: missed):

* ``slack``: ``constraints.min_tension`` - min T_V (N): the lines went slack;
* ``stall``: the total length - the deployed length (m): the run stopped short;
* ``late``: the time of full stretch - ``constraints.max_deployment_time`` (s).

The rules ([`MonteCarloResult.failures`][deployjax.MonteCarloResult.failures])
count a sample as failed by its shortfall and its status; the smoothed indicators
([`failure_sensitivity`][deployjax.failure_sensitivity]) replace each step by a
smooth function of the same shortfall, so that the probability they estimate has a
derivative. Both are written here, beside each other, for NumPy (the counts) and
JAX (the smoothed estimate) alike.
"""

from ._status import Status, status_code

#: The failure modes a sample is counted under (a sample may fail in several):
#: ``any`` (one of the others, or a solver failure) first.
FAILURE_MODES: tuple[str, ...] = ("any", "slack", "stall", "late")

#: Default widths of the smoothed failure indicators: tension (N), missing length
#: (m), lateness (s).
SMOOTHING: dict[str, float] = {"slack": 20.0, "stall": 0.5, "late": 0.02}


def slack_shortfall(min_tension, required_tension):
    """``constraints.min_tension`` - min T_V (N)."""
    return required_tension - min_tension


def stall_shortfall(deployed_length, total_length):
    """The total length - the deployed length (m)."""
    return total_length - deployed_length


def late_shortfall(deployment_time, max_deployment_time):
    """The time of full stretch (or of the run's end) - the allowed time (s)."""
    return deployment_time - max_deployment_time


def failure_rules(status, slack, late) -> dict:
    """Per-sample failures (booleans) from the status codes ``status`` and the
    ``slack`` and ``late`` shortfalls (NumPy or JAX): slack lines (a positive
    slack shortfall), ``stall`` (the run's status), ``late`` (the time limit, or
    full stretch after the allowed time) and ``any`` (one of those, or a solver
    failure)."""
    stalled = status == int(status_code(Status.stall))
    time_limit = status == int(status_code(Status.time_limit))
    solver = status == int(status_code(Status.solver_failure))
    reached = status == int(status_code(Status.full_stretch))
    slack_lines = slack > 0
    too_late = time_limit | (reached & (late > 0))
    return {
        "any": slack_lines | stalled | too_late | solver,
        "slack": slack_lines,
        "stall": stalled,
        "late": too_late,
    }


def smoothed_failures(slack, stall, late, widths: dict) -> dict:
    """Smoothed counterparts of `failure_rules` (JAX), in [0, 1], from the three
    shortfalls: logistic in the ``slack`` and ``late`` shortfalls,
    ``1 - exp(-(missing length / width)^2)`` for ``stall`` (exactly 0 at full
    stretch, whatever ended a run short), and the union ``1 - prod(1 - s)`` for
    ``any``; ``widths`` by mode (N, m, s)."""
    import jax
    import jax.numpy as jnp

    slack_lines = jax.nn.sigmoid(slack / widths["slack"])
    missing = jnp.maximum(stall, 0.0)
    stalled = -jnp.expm1(-((missing / widths["stall"]) ** 2))
    too_late = jax.nn.sigmoid(late / widths["late"])
    union = 1.0 - (1.0 - slack_lines) * (1.0 - stalled) * (1.0 - too_late)
    return {"any": union, "slack": slack_lines, "stall": stalled, "late": too_late}
