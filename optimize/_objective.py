"""The objective of the design problems: system weight plus the structure that
carries the reaction load."""

import jax

from deployjax import Case, FloatScalar, reaction_load, system_weight


def weight_breakdown(case: Case) -> dict[str, jax.Array]:
    """The weight the design problems minimize, by component (N, Earth weights).

    The hardware components of [`deployjax.system_weight`][deployjax.system_weight] for
    ``case.deployment.system`` (mortar; drogue and drogue mortar; rocket), plus
    ``"structure"``: ``optimize.structure_weight_per_reaction_load`` times the peak
    reaction load on the vehicle (eq. (9),
    [`deployjax.reaction_load`][deployjax.reaction_load]), the vehicle structure the
    system needs; and ``"total"``, their sum.
    """
    parts = system_weight(case)
    hardware = parts.pop("total")
    structure = case.optimize.structure_weight_per_reaction_load * reaction_load(case)
    return {**parts, "structure": structure, "total": hardware + structure}


def objective(case: Case) -> FloatScalar:
    """The objective (N): ``weight_breakdown(case)["total"]``. Differentiable with
    respect to every leaf of the case."""
    return weight_breakdown(case)["total"]
