"""The design constraints of a deployment system, as margins (>= 0: satisfied)."""

import jax
import jax.numpy as jnp

from deployjax import Case, Status, reaction_load, simulate_case

#: The constraints, in the order they are reported.
CONSTRAINTS: tuple[str, ...] = (
    "min_tension",
    "full_stretch",
    "deployment_time",
    "reaction_load",
)


def constraint_margins(case: Case) -> dict[str, jax.Array]:
    """Margins of the case's ``[constraints]`` for its ``deployment.system``.

    Each margin is >= 0 when its constraint holds, and continuous in the design
    variables (so that a root finder can locate where it changes sign):

    * ``min_tension``: min T_V - ``constraints.min_tension`` (N), T_V of eq. (4) over
      the whole run.
    * ``full_stretch``: the rate at full stretch (m/s) when the run reaches it;
      otherwise the deployed length minus the total length (m, negative). At the
      threshold the run just reaches full stretch with zero rate, so both branches
      meet at 0.
    * ``deployment_time``: ``constraints.max_deployment_time`` - the time of full
      stretch (s).
    * ``reaction_load``: ``constraints.max_reaction_load`` - the peak reaction load
      on the vehicle, eq. (9) (N).
    """
    result = simulate_case(case, save_series=False)
    constraints = case.constraints
    reached = result.status == Status.full_stretch
    total_length = case.parachute.total_length
    return {
        "min_tension": result.min_tension - constraints.min_tension,
        "full_stretch": jnp.where(
            reached, result.rate_at_end, result.deployed_length - total_length
        ),
        "deployment_time": constraints.max_deployment_time - result.deployment_time,
        "reaction_load": constraints.max_reaction_load - reaction_load(case),
    }
