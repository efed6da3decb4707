"""Robust (chance-constrained) design: optimize_design(failure_probability=...).

The reported design is checked against an independent root of the smoothed failure
probability (scipy brentq on deployjax.failure_sensitivity over the same draws), its
failure probability against the independent scipy model of tests/reference.py (with
the failure rules written again there), its verification against a separate
Monte-Carlo run, and the command line's handling of the options and of bad input."""

import json

import numpy as np
import pytest
from scipy.optimize import brentq

import deployjax as dj
from deployjax.internal import main
from optimize import (
    ROBUST_CONSTRAINTS,
    ChanceConstraint,
    optimize_design,
    trade_study,
)

DISPERSED = dj.load_case(
    __import__("pathlib").Path(dj.__file__).parent / "cases" / "dispersed.toml"
)
VELOCITY = "mortar.ejection_velocity"
#: Small sizes: a 10 % requirement resolved by 128 draws (the uncertainty notebook's
#: surrogate size: one compiled program for both) and 2048 fresh samples.
CHANCE = ChanceConstraint(0.1, draws=128, verification_samples=2048)


def _strong(case):
    """A vehicle that takes the mortar's reaction load (the default's 20 kN does
    not), so that the failure probability is the binding constraint."""
    return dj.set_parameter(case, "constraints.max_reaction_load", 60000.0)


#: (samples done, samples) reported during the design's verification runs.
VERIFICATION_PROGRESS: list[tuple[int, int]] = []


@pytest.fixture(scope="module")
def design():
    return optimize_design(
        _strong(DISPERSED),
        system="mortar",
        failure_probability=CHANCE,
        verification_callback=lambda *p: VERIFICATION_PROGRESS.append(p),
    )


def _smoothed(case, velocity, draws):
    changed = dj.set_parameter(case, VELOCITY, velocity)
    out = dj.failure_sensitivity(
        changed, [VELOCITY], draws, seed=CHANCE.seed, chunk_size=draws, modes=("any",)
    )
    return out["smoothed"]["any"]


def test_design_is_the_root_of_the_smoothed_probability(design):
    robust = design.robust
    target = robust["surrogate_target"]
    assert 0 < target <= 3 * CHANCE.failure_probability
    case = _strong(DISPERSED)
    velocity = design.design[VELOCITY]
    # The weight grows with the ejection velocity (eq. (9) structure) and the
    # smoothed probability falls with it: the lightest design meeting the target is
    # the root, found here independently by bracketing.
    root = brentq(
        lambda v: _smoothed(case, v, CHANCE.draws) - target,
        velocity - 3.0,
        velocity + 3.0,
        xtol=1e-10,
    )
    np.testing.assert_allclose(velocity, root, rtol=1e-6)
    np.testing.assert_allclose(robust["surrogate"], target, rtol=1e-5)
    lighter = dj.set_parameter(case, VELOCITY, velocity * (1 - 1e-3))
    assert dj.reaction_load(lighter) < design.reaction_load
    # ... and a lighter design misses the target: the constraint is active.
    assert _smoothed(case, velocity * (1 - 1e-3), CHANCE.draws) > target
    assert design.feasible and design.active == ("failure_probability",)
    assert set(design.margins) == set(ROBUST_CONSTRAINTS)
    assert design.margins["failure_probability"] >= 0


def test_verification_is_an_independent_monte_carlo(design):
    check = design.robust["verification"]
    assert check["samples"] == 2048
    assert check["seed"] != CHANCE.seed
    again = dj.monte_carlo(design.case, check["samples"], seed=check["seed"])
    probability = again.failure_probability()["any"]
    assert probability["estimate"] == check["estimate"]
    low, high = check["ci95"]
    assert low <= check["estimate"] <= high
    expected = (
        "confirmed"
        if high <= CHANCE.failure_probability
        else ("not confirmed" if low > CHANCE.failure_probability else "inconclusive")
    )
    assert check["verdict"] == expected
    # The result the optimizer aims for: confirmed, and not wastefully far below P.
    assert check["verdict"] == "confirmed"
    # Its progress was reported (a long phase: up to 10^7 samples), ending complete.
    assert VERIFICATION_PROGRESS and VERIFICATION_PROGRESS[-1] == (2048, 2048)
    assert all(0 < done <= total == 2048 for done, total in VERIFICATION_PROGRESS)
    assert check["estimate"] > 0.25 * CHANCE.failure_probability


def test_failure_probability_confirmed_by_the_independent_model(design):
    # The robust design's failure probability estimated by something it does not
    # contain: 2000 fresh draws (seed 12345, not the surrogate's nor the
    # verification's) through tests/reference.py's scipy model, failures counted by
    # the rule written again there, Wilson interval by scipy. Measured: 0.078
    # [0.069, 0.088] over 3000 draws; deployjax's own verification said 0.079.
    import tomllib

    from reference import reference_monte_carlo
    from scipy import stats

    case_dict = tomllib.loads(
        (
            __import__("pathlib").Path(dj.__file__).parent / "cases" / "dispersed.toml"
        ).read_text()
    )
    case_dict["constraints"]["max_reaction_load"] = 60000.0
    case_dict["mortar"]["ejection_velocity"] = design.design[VELOCITY]
    samples = 2000
    drawn = dj.draw_samples(design.case, np.arange(samples), seed=12345)
    failures = int(reference_monte_carlo(case_dict, drawn)["any"].sum())
    interval = stats.binomtest(failures, samples).proportion_ci(method="wilson")
    # Confirmed independently: the whole 95 % interval below P ...
    assert interval.high <= CHANCE.failure_probability, (failures, interval)
    # ... and not wastefully far below it (what the optimizer aims for).
    assert failures / samples > 0.25 * CHANCE.failure_probability
    # The two estimates agree within their intervals.
    check = design.robust["verification"]
    assert check["ci95"][0] <= interval.high and interval.low <= check["ci95"][1]


def test_a_coarse_verification_forces_a_correction():
    # 64 verification samples: at the first design (estimate about 0.08) the 95 %
    # interval reaches above P = 0.1 (inconclusive), so the surrogate's target is
    # lowered towards the estimate whose Wilson bound is P, 0.1 - 1.96
    # sqrt(0.09 / 64) = 0.0265, and the design re-optimized until confirmed. (The
    # former rule doubled the target instead and reported a design failing 81 % of
    # deployments, "not confirmed".)
    chance = ChanceConstraint(0.1, draws=CHANCE.draws, verification_samples=64)
    coarse = optimize_design(
        _strong(DISPERSED), system="mortar", failure_probability=chance
    )
    robust = coarse.robust
    assert robust["corrections"] >= 1
    assert robust["surrogate_target"] < CHANCE.failure_probability
    check = robust["verification"]
    assert check["samples"] == 64 and check["verdict"] == "confirmed"
    assert check["ci95"][1] <= CHANCE.failure_probability
    assert check["estimate"] <= 0.1 - 1.959963984540054 * np.sqrt(0.09 / 64)
    assert coarse.feasible and coarse.violated == ()
    # ... and so it is safer than the design verified with 2048 samples.
    assert coarse.design[VELOCITY] > 42.0


def test_a_design_the_verification_does_not_confirm_is_reported_infeasible(
    monkeypatch,
):
    # Forced: every verification puts the failure probability above P (as when the
    # surrogate's draws are unrepresentative). The target is lowered three times,
    # then the design is reported infeasible, with the verification's figures.
    from optimize.internal import RobustProblem

    calls = []

    def above_p(self, z, round_=0):
        calls.append(self.target)
        return {
            "samples": 2048,
            "seed": 99,
            "estimate": 0.2,
            "ci95": [0.18, 0.22],
            "modes": {},
            "verdict": "not confirmed",
        }

    monkeypatch.setattr(RobustProblem, "verify_by_monte_carlo", above_p)
    unconfirmed = optimize_design(
        _strong(DISPERSED), system="mortar", failure_probability=CHANCE
    )
    robust = unconfirmed.robust
    assert robust["corrections"] == 3 and len(calls) == 4
    # the target only falls
    assert all(b < a for a, b in zip(calls, calls[1:], strict=False))
    assert robust["verification"]["verdict"] == "not confirmed"
    assert not unconfirmed.feasible
    assert unconfirmed.violated[0] == "failure_probability"
    assert unconfirmed.to_json()["feasible"] is False


def test_too_few_verification_samples_are_refused(capsys):
    # With 34 samples or fewer even 0 failures leave the interval above P = 0.1.
    with pytest.raises(ValueError, match="at least 35 are needed"):
        ChanceConstraint(0.1, verification_samples=34)
    ChanceConstraint(0.1, verification_samples=35)
    args = ["optimize", "--failure-probability", "0.1", "--verification-samples"]
    assert main([*args, "16"]) == 2
    assert "cannot confirm P = 0.1" in capsys.readouterr().err


def test_robust_design_needs_a_margin_over_the_nominal_minimum(design):
    # The nominal minimum (lines just taut at the nominal parameters, by bracketing
    # on the plain simulation) fails about half the dispersed deployments; the
    # robust design needs a margin above it.
    nominal = _strong(DISPERSED).without_study_settings()

    def tension(v):
        changed = dj.set_parameter(nominal, VELOCITY, v)
        return float(dj.simulate(changed, save_series=False).min_tension)

    minimum = brentq(tension, 30.0, 42.0, xtol=1e-8)
    assert design.design[VELOCITY] > minimum * 1.02


def test_cli_json_and_trade(design, capsys, tmp_path):
    path = tmp_path / "strong.toml"
    dj.save_case(_strong(DISPERSED), path)
    args = ["--failure-probability", "0.1", "--draws", str(CHANCE.draws)]
    args += ["--verification-samples", "2048", "--json"]
    assert main(["optimize", str(path), "--system", "mortar", *args]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["robust"]) >= {
        "failure_probability",
        "draws",
        "surrogate",
        "surrogate_target",
        "verification",
    }
    np.testing.assert_allclose(
        out["design"][VELOCITY], design.design[VELOCITY], rtol=1e-12
    )
    assert out["robust"]["verification"] == design.robust["verification"]
    study = trade_study(
        _strong(DISPERSED), systems=["mortar"], failure_probability=CHANCE
    )
    assert study.recommended == "mortar"
    rows = dict(study.rows())
    assert "confirmed" in rows["P(failure) verified"][0]
    assert "independent Monte Carlo" in study.reasons[1]


def test_bad_input(capsys, tmp_path):
    for bad in ("1.5", "0", "x"):
        with pytest.raises(SystemExit) as exit_info:
            main(["optimize", "--failure-probability", bad])
        assert exit_info.value.code == 2
    capsys.readouterr()
    nominal = tmp_path / "nominal.toml"
    nominal.write_text(dj.default_case_text())
    assert main(["optimize", str(nominal), "--failure-probability", "0.1"]) == 2
    assert "[[dispersions]]" in capsys.readouterr().err
    assert (
        main(["trade", "--failure-probability", "0.1", "--sweep", "deployment-time"])
        == 2
    )
    assert "--sweep" in capsys.readouterr().err
    for kwargs in (
        {"failure_probability": 1.0},
        {"failure_probability": 0.1, "draws": 0},
    ):
        with pytest.raises(ValueError, match="must be"):
            ChanceConstraint(**kwargs)
