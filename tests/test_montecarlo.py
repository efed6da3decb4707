"""Monte-Carlo runs (deployjax.monte_carlo): per-sample results against single
simulations, invariance to chunking and to the number of devices, truncated draws
against scipy's distributions, a failure probability known independently (scipy
reference model), Wilson interval coverage, and the ``montecarlo`` command."""

import copy
import dataclasses
import json
import os
import re
import tomllib
from pathlib import Path

import jax
import numpy as np
import pytest
from helpers import (
    deployjax_json,
    parameter_difference,
    run_deployjax,
    run_python,
)
from reference import reference_monte_carlo, reference_simulate
from scipy import special, stats
from scipy.integrate import quad
from scipy.optimize import brentq

import deployjax as dj
from deployjax.internal import main

DISPERSED = Path(dj.__file__).parent / "cases" / "dispersed.toml"
N, CHUNK = 40, 16


@pytest.fixture(scope="module")
def dispersed():
    return dj.load_case(DISPERSED)


@pytest.fixture(scope="module")
def run16(dispersed):
    return dj.monte_carlo(dispersed, N, seed=3, chunk_size=CHUNK)


def _assert_same(a, b, rtol=1e-12):
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.values, b.values)
    for name in ("deployment_time", "min_tension", "rate_at_end"):
        np.testing.assert_allclose(
            getattr(a, name), getattr(b, name), rtol=rtol, atol=1e-12
        )


def test_samples_equal_single_simulations(dispersed, run16):
    indices = [0, 7, 23, 39]
    drawn = dj.draw_samples(dispersed, indices, seed=3)
    for k, i in enumerate(indices):
        values = {p: float(v[k]) for p, v in drawn.items()}
        np.testing.assert_array_equal(list(values.values()), run16.values[i])
        result = dj.simulate(dj.set_parameters(dispersed, values), save_series=False)
        assert int(dj.status_code(result.status)) == run16.status[i]
        assert float(result.deployment_time) == pytest.approx(
            run16.deployment_time[i], rel=1e-10
        )
        assert float(result.min_tension) == pytest.approx(
            run16.min_tension[i], rel=1e-9, abs=1e-9
        )
        assert float(result.rate_at_end) == pytest.approx(
            run16.rate_at_end[i], rel=1e-9, abs=1e-9
        )


def test_draws_do_not_depend_on_which_samples_are_asked_for(dispersed, run16):
    # draw_samples compiles one block of draws and pads the last: a sample's values
    # are the same asked for alone, in a long run or across a block's end.
    many = dj.draw_samples(dispersed, np.arange(3000), seed=3)
    some = dj.draw_samples(dispersed, [2999, 7, 1024, 1023], seed=3)
    for path, values in some.items():
        np.testing.assert_array_equal(values, many[path][[2999, 7, 1024, 1023]])
        np.testing.assert_array_equal(
            many[path][:N], run16.values[:, run16.parameters.index(path)]
        )
    empty = dj.draw_samples(dispersed, [], seed=3)
    assert all(v.shape == (0,) for v in empty.values())


def test_results_do_not_depend_on_chunking_or_sample_count(dispersed, run16):
    # One chunk of the default size (1024, padded): the program the uncertainty
    # notebook, the command line's default and the robust design's verification
    # use too, so that the suite compiles it once.
    whole = dj.monte_carlo(dispersed, N, seed=3)
    _assert_same(run16, whole)
    # The first 25 samples of a 25-sample run are the first 25 of the 40-sample run.
    fewer = dj.monte_carlo(dispersed, 25, seed=3, chunk_size=CHUNK)
    np.testing.assert_array_equal(fewer.values, run16.values[:25])
    other_seed = dj.monte_carlo(dispersed, N, seed=4, chunk_size=CHUNK)
    assert not np.array_equal(other_seed.values, run16.values)
    # A run smaller than a chunk pads it: the same program, the same first samples.
    before = dj.store_statistics()
    five = dj.monte_carlo(dispersed, 5, seed=3, chunk_size=CHUNK)
    assert dj.store_statistics() == before
    np.testing.assert_array_equal(five.values, run16.values[:5])
    np.testing.assert_array_equal(five.status, run16.status[:5])
    np.testing.assert_array_equal(five.min_tension, run16.min_tension[:5])


def test_running_minimum_equals_the_minimum_over_the_saved_steps(dispersed, run16):
    # The batch saves no step (the solver tracks the minimum of T_V itself,
    # deployjax/_engine/tracking.py). The saved series of the same samples, filled in by
    # NumPy's cubic Hermite interpolation (DeploymentResult.history), must give the
    # same minimum: up to the fill's resolution and the tracker's Newton polish.
    drawn = dj.draw_samples(dispersed, range(N), seed=3)
    for i in range(N):
        values = {p: float(v[i]) for p, v in drawn.items()}
        result = dj.simulate(dj.set_parameters(dispersed, values), save_series=True)
        dense = result.history(points_per_step=64)["tension"]
        assert run16.min_tension[i] <= dense.min() + 1e-9 * abs(dense.min())
        np.testing.assert_allclose(run16.min_tension[i], dense.min(), rtol=1e-6)


@pytest.mark.slow  # processes of their own: `pytest -m slow`, run by CI
def test_four_devices_give_the_same_results(run16, tmp_path):
    script = f"""
import json, jax, numpy as np, deployjax as dj
assert len(jax.local_devices()) == 4, jax.local_devices()
r = dj.monte_carlo(dj.load_case({str(DISPERSED)!r}), {N}, seed=3, chunk_size={CHUNK})
np.savez({str(tmp_path / "four.npz")!r}, values=r.values, status=r.status,
         deployment_time=r.deployment_time, min_tension=r.min_tension,
         rate_at_end=r.rate_at_end)
"""
    env = {"XLA_FLAGS": "--xla_force_host_platform_device_count=4"}
    done = run_python("-c", script, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    four = np.load(tmp_path / "four.npz")
    np.testing.assert_array_equal(four["status"], run16.status)
    np.testing.assert_array_equal(four["values"], run16.values)
    for name in ("deployment_time", "min_tension", "rate_at_end"):
        np.testing.assert_allclose(
            four[name], getattr(run16, name), rtol=1e-12, atol=1e-12
        )


def _case_with(default_dict, *dispersions):
    default_dict["dispersions"] = list(dispersions)
    return dj.case_from_dict(default_dict)


def test_truncated_normal_draws_stay_in_range_and_follow_scipy(default_dict):
    # vehicle.mass must be > 0: N(800, 600^2) is truncated there, never clipped.
    case = _case_with(
        default_dict,
        {"parameter": "vehicle.mass", "distribution": "normal", "std": 600.0},
        {
            "parameter": "bag.wake_factor",
            "distribution": "truncated_normal",
            "std": 0.2,
            "low": 0.2,
            "high": 0.35,
        },
        {
            "parameter": "parachute.sections[1].pressure_parameter",
            "distribution": "lognormal",
            "relative_std": 0.3,
        },
    )
    drawn = dj.draw_samples(case, np.arange(20000), seed=11)
    mass = drawn["vehicle.mass"]
    assert mass.min() > 0
    truncated = stats.truncnorm((0 - 800) / 600, np.inf, loc=800, scale=600)
    assert stats.kstest(mass, truncated.cdf).pvalue > 1e-3
    wake = drawn["bag.wake_factor"]
    assert wake.min() >= 0.2 and wake.max() <= 0.35
    expected = stats.truncnorm(
        (0.2 - 0.3) / 0.2, (0.35 - 0.3) / 0.2, loc=0.3, scale=0.2
    )
    assert stats.kstest(wake, expected.cdf).pvalue > 1e-3
    k = drawn["parachute.sections[1].pressure_parameter"]
    s = np.sqrt(np.log1p(0.3**2))
    assert stats.kstest(k, stats.lognorm(s, scale=0.10).cdf).pvalue > 1e-3
    assert np.std(k) / np.mean(k) == pytest.approx(0.3, rel=0.05)


@pytest.mark.parametrize(
    ("a", "b"),
    [
        (60.0, 160.0),  # the example: Phi is 1 on the whole interval
        (-160.0, -60.0),
        (30.0, 31.0),
        (5.0, 6.0),
        (-40.0, -39.0),
        (50.0, np.inf),
        (-np.inf, -50.0),
        (-1.0, 1.0),
        (-8.0, 2.0),
        (2.0, np.inf),
    ],
)
def test_truncated_normal_quantiles_far_in_the_tail(a, b):
    # Issue 13, class 8: nominal 0.004, std 1e-4, bounds [0.01, 0.02] put every draw
    # at the upper bound. The inverse CDF against scipy's truncnorm, in standardised
    # units (measured agreement 5e-12 at [30, 31], 1e-13 elsewhere; scipy itself
    # loses digits near u = 1 on wide intervals, so u stays within 1e-9 of 1).
    mean, std = 0.004, 1e-4
    low, high = mean + std * a, mean + std * b
    dispersion = dj.TruncatedNormalDispersion("atmosphere.density", std, low, high)
    u = np.array([1e-12, 1e-6, 0.01, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99, 1 - 1e-9])
    draw = jax.vmap(lambda x: dispersion.draw(x, mean, -np.inf, np.inf))
    z = (np.asarray(draw(u)) - mean) / std
    np.testing.assert_allclose(z, stats.truncnorm.ppf(u, a, b), rtol=0, atol=1e-10)
    assert np.all(np.diff(z) > 0)  # strictly increasing in u: no pile-up at a bound


def test_truncated_normal_far_tail_draws_follow_scipy(default_dict):
    case = _case_with(
        default_dict,
        {
            "parameter": "atmosphere.density",
            "distribution": "truncated_normal",
            "std": 1e-4,
            "low": 0.01,
            "high": 0.02,
        },
    )
    density = dj.draw_samples(case, np.arange(5000), seed=5)["atmosphere.density"]
    expected = stats.truncnorm(60.0, 160.0, loc=0.004, scale=1e-4)
    assert density.min() >= 0.01 and density.max() < 0.0101  # mean 0.0100017
    assert stats.kstest(density, expected.cdf).pvalue > 1e-3
    # The derivative of a draw with respect to the dispersion's settings is finite
    # there too (the far-tail branch is differentiable), checked by differences.
    dispersion = dj.TruncatedNormalDispersion("atmosphere.density", 1e-4, 0.01, 0.02)

    def drawn(std):
        return dj.TruncatedNormalDispersion("atmosphere.density", std, 0.01, 0.02).draw(
            0.3, 0.004, 0.0, np.inf
        )

    h = 1e-9
    fd = (drawn(1e-4 + h) - drawn(1e-4 - h)) / (2 * h)
    assert float(jax.grad(drawn)(1e-4)) == pytest.approx(float(fd), rel=1e-5)
    assert dispersion.draw(0.3, 0.004, 0.0, np.inf) == drawn(1e-4)


def test_known_failure_probability_is_inside_the_interval(default_dict):
    # Only the ejection velocity is dispersed, uniformly on [35, 45] m/s: the lines
    # go slack exactly when it is below the minimum velocity v*, so
    # P(slack) = (v* - 35) / 10, with v* from the independent scipy reference model.
    reference = json.loads(json.dumps(default_dict))

    def margin(v):
        reference["mortar"]["ejection_velocity"] = v
        return reference_simulate(reference)["min_tension"]

    v_star = brentq(margin, 35.0, 45.0, xtol=1e-10)
    p = (v_star - 35.0) / 10.0
    case = _case_with(
        default_dict,
        {
            "parameter": "mortar.ejection_velocity",
            "distribution": "uniform",
            "low": 35.0,
            "high": 45.0,
        },
    )
    result = dj.monte_carlo(case, 400, seed=1, chunk_size=200)
    estimate = result.failure_probability()["slack"]
    lo, hi = estimate["ci95"]
    assert lo < p < hi
    # Each sample's verdict agrees with the threshold.
    velocity = result.values[:, 0]
    far = np.abs(velocity - v_star) > 1e-6
    np.testing.assert_array_equal(
        result.failures()["slack"][far], velocity[far] < v_star
    )


def test_wilson_interval_coverage():
    rng = np.random.default_rng(0)
    for p, n in ((0.01, 200), (0.1, 100), (0.5, 50)):
        hits = 0
        trials = 2000
        for k in rng.binomial(n, p, size=trials):
            lo, hi = dj.wilson_interval(int(k), n)
            hits += lo <= p <= hi
        assert hits / trials > 0.92, (p, n, hits / trials)
    lo, hi = dj.wilson_interval(0, 1000)
    z = 1.959963984540054
    assert lo == 0.0 and hi == pytest.approx(z * z / (1000 + z * z))


def test_montecarlo_cli_json_csv_and_plot(capsys, tmp_path):
    csv_path, plot = tmp_path / "samples.csv", tmp_path / "mc.png"
    args = ["montecarlo", "-n", str(N), "--seed", "3", "--chunk-size", str(CHUNK)]
    assert main([*args, "--json", "--samples", str(csv_path), "--plot", str(plot)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {
        "samples",
        "seed",
        "outcomes",
        "failure_probability",
        "quantiles",
        "worst",
        "simulation_rate",
        "wall_time",
        "compile_time",
    }
    assert out["samples"] == N and out["seed"] == 3
    # The rate excludes the compilation, which the wall time includes.
    assert 0 <= out["compile_time"] < out["wall_time"]
    rate = out["simulation_rate"]
    assert rate * (out["wall_time"] - out["compile_time"]) == pytest.approx(N)
    assert sum(out["outcomes"].values()) == N
    assert set(out["failure_probability"]) == {"any", "slack", "stall", "late"}
    for value in out["failure_probability"].values():
        assert value["ci95"][0] <= value["estimate"] <= value["ci95"][1]
    assert set(out["quantiles"]) == {"min_tension", "deployment_time", "rate_at_end"}
    assert set(out["quantiles"]["min_tension"]) == {"p01", "p05", "p50", "p95", "p99"}
    # The values, against the independent scipy model run on the same draws, with
    # the failure rules written again in tests/reference.py.
    case_dict = tomllib.loads(DISPERSED.read_text())
    drawn = dj.draw_samples(dj.load_case(DISPERSED), np.arange(N), seed=3)
    ref = reference_monte_carlo(case_dict, drawn)
    for mode in ("any", "slack", "stall", "late"):
        assert out["failure_probability"][mode]["failures"] == int(ref[mode].sum())
    assert out["outcomes"]["full_stretch"] == int(
        np.sum(ref["status"] == "full_stretch")
    )
    for key, q in (("p05", 0.05), ("p50", 0.5), ("p95", 0.95)):
        # Measured over these 40 samples: each sample's minimum T_V within 4.2e-4 N
        # of the reference's (6e-6 relative; the engine's rtol is 1e-8, but the
        # tension is an acceleration, found by the tracking solver): a quantile
        # can be off by no more. Tolerance 1e-3 N, a factor of 2.4.
        assert out["quantiles"]["min_tension"][key] == pytest.approx(
            np.quantile(ref["min_tension"], q), abs=1e-3
        )
    header, *rows = csv_path.read_text().splitlines()
    parameters = [
        d["parameter"] for d in tomllib.loads(DISPERSED.read_text())["dispersions"]
    ]
    assert header.split(",") == [
        "index",
        *parameters,
        "status",
        "deployment_time",
        "min_tension",
        "rate_at_end",
    ]
    assert len(rows) == N
    assert plot.stat().st_size > 10_000


def test_montecarlo_cli_bad_input_exits_2(capsys):
    from conftest import DEFAULT_CASE

    assert main(["montecarlo", str(DEFAULT_CASE)]) == 2
    assert "no [[dispersions]]" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:  # argparse's own exit
        main(["montecarlo", "-n", "0"])
    assert exit_info.value.code == 2
    assert "argument -n: must be in [1, " in capsys.readouterr().err


@pytest.mark.slow  # processes of their own: `pytest -m slow`, run by CI
def test_two_processes_give_the_same_results(run16, tmp_path, capsys):
    # `--processes 2` runs a jax.distributed job of 2 processes on localhost (gloo
    # collectives on CPU), each pinned to its share of the CPUs (DEPLOYJAX_CPUS):
    # each runs its share of the chunks; process 0 writes the combined samples.
    # Each process keeps its chunk program in the suite's store (a later run of
    # the suite loads them).
    if len(os.sched_getaffinity(0)) < 2:
        pytest.fail("this test needs 2 CPUs (one per process)")
    for bad in ("0", str(len(os.sched_getaffinity(0)) + 1)):
        assert main(["montecarlo", "-n", "4", "--processes", bad]) == 2
        assert "--processes: must be between 1 and" in capsys.readouterr().err
    common = ["-n", str(N), "--seed", "3", "--chunk-size", str(CHUNK)]
    csv_path = tmp_path / "two.csv"
    # One JSON document: only process 0 reports.
    combined = deployjax_json(
        "montecarlo", *common, "--json", "--samples", csv_path, "--processes", "2"
    )
    assert combined["samples"] == N
    assert combined["outcomes"] == run16.outcomes()
    rows = [line.split(",") for line in csv_path.read_text().splitlines()[1:]]
    values = np.array(
        [[float(x) for x in row[1 : 1 + run16.values.shape[1]]] for row in rows]
    )
    np.testing.assert_array_equal(values, run16.values)
    # Every per-sample column, as one process computes it (the same compiled
    # program on the same draws: equal to rounding).
    assert [int(row[0]) for row in rows] == list(range(N))
    statuses = [run16.sample(i)["status"] for i in range(N)]
    assert [row[1 + run16.values.shape[1]] for row in rows] == statuses
    for column, name in (
        (-3, "deployment_time"),
        (-2, "min_tension"),
        (-1, "rate_at_end"),
    ):
        np.testing.assert_allclose(
            [float(row[column]) for row in rows],
            getattr(run16, name),
            rtol=1e-12,
            atol=1e-12,
            err_msg=name,
        )
    for mode, p in combined["failure_probability"].items():
        assert p == run16.failure_probability()[mode]


@pytest.mark.parametrize(
    ("environment", "message"),
    [
        ({"DEPLOYJAX_COORDINATOR": "127.0.0.1:1"}, "must be integers too"),
        (
            {"DEPLOYJAX_NUM_PROCESSES": "two", "DEPLOYJAX_PROCESS_ID": "0"},
            "must be integers too",
        ),
        (
            {"DEPLOYJAX_NUM_PROCESSES": "2", "DEPLOYJAX_PROCESS_ID": "2"},
            "DEPLOYJAX_PROCESS_ID must be in [0, 2), got 2",
        ),
        (
            {"DEPLOYJAX_NUM_PROCESSES": "0", "DEPLOYJAX_PROCESS_ID": "0"},
            "DEPLOYJAX_NUM_PROCESSES must be >= 1",
        ),
        (
            {"DEPLOYJAX_NUM_PROCESSES": "1", "DEPLOYJAX_PROCESS_ID": "0"}
            | {"DEPLOYJAX_CPUS": "9999"},
            "DEPLOYJAX_CPUS must be CPUs of this machine",
        ),
        (
            {"DEPLOYJAX_NUM_PROCESSES": "1", "DEPLOYJAX_PROCESS_ID": "0"}
            | {"DEPLOYJAX_COORDINATOR": "localhost"},
            "DEPLOYJAX_COORDINATOR must be host:port",
        ),
    ],
)
def test_bad_distributed_environment_exits_2(
    monkeypatch, run_cli, environment, message
):
    # The multi-process job's variables are checked like options: exit 2, one line
    # naming the variable, before any work.
    for name, value in {"DEPLOYJAX_COORDINATOR": "127.0.0.1:1", **environment}.items():
        monkeypatch.setenv(name, value)
    status, stdout, stderr = run_cli("montecarlo", "-n", "4")
    assert status == 2 and stdout == ""
    (line,) = stderr.strip().splitlines()
    assert line.startswith("deployjax montecarlo: error: environment: ")
    assert message in line


def test_import_never_reads_the_distributed_environment():
    # `import deployjax` (and optimize) in a fresh process whose job variables are
    # all wrong: nothing is read, nothing printed.
    env = {"DEPLOYJAX_COORDINATOR": "localhost"}
    env |= {"DEPLOYJAX_NUM_PROCESSES": "two", "DEPLOYJAX_PROCESS_ID": "2"}
    env |= {"DEPLOYJAX_CPUS": "9999"}
    imported = run_python("-c", "import deployjax, optimize", env=env, timeout=120)
    assert imported.returncode == 0 and imported.stderr == ""


def test_a_failing_process_of_a_local_job_is_reported(tmp_path, capfd):
    # One process of a --processes job fails: its status is the job's, and its
    # stderr is shown (process 0's goes straight through).
    from deployjax.internal import run_local_processes

    missing = str(tmp_path / "missing.toml")
    assert run_local_processes(["simulate", missing], 2) == 2
    err = capfd.readouterr().err
    assert "process 1 failed (exit status 2):" in err
    assert err.count("no such case file") == 2  # process 0's and process 1's


def test_failure_probability_sensitivity(default_dict):
    # Ejection velocity ~ N(40, 1.5^2): the lines go slack below v* = 38.904 m/s,
    # so P = Phi(z), z = (v* - v0) / sigma, with dP/dv0 = -phi(z) / sigma and
    # dP/dsigma = -phi(z) z / sigma. The smoothed estimate's exact derivative is
    # checked against central differences with the same draws, and against those.
    default_dict["mortar"]["ejection_velocity"] = 40.0
    default_dict["dispersions"] = [
        {"parameter": "mortar.ejection_velocity", "distribution": "normal", "std": 1.5}
    ]
    # The report's failure modes (the snatch mode is tested on its own below, the
    # opening mode in tests/test_inflation.py).
    del default_dict["snatch"], default_dict["constraints"]["max_snatch_load"]
    del default_dict["inflation"], default_dict["constraints"]["max_opening_load"]
    case = dj.case_from_dict(default_dict)
    paths = ["mortar.ejection_velocity", "dispersions[0].std"]
    n, seed = 160, 2
    result = dj.failure_sensitivity(case, paths, n, seed=seed)
    gradient = result["gradient"]["slack"]

    def smoothed(moved):
        return dj.failure_sensitivity(moved, paths, n, seed=seed)["smoothed"]["slack"]

    for path in paths:
        fd = parameter_difference(smoothed, case, path, rel_step=1e-5)
        assert gradient[path] == pytest.approx(fd, rel=1e-4), path
    # v* from the independent scipy model (brentq on its minimum tension), not a
    # constant copied from deployjax's output.
    reference_case = copy.deepcopy(default_dict)
    del reference_case["dispersions"]

    def reference_tension(velocity):
        reference_case["mortar"]["ejection_velocity"] = velocity
        return reference_simulate(reference_case, "mortar")["min_tension"]

    v_star = brentq(reference_tension, 30.0, 60.0, xtol=1e-12, rtol=1e-12)
    assert v_star == pytest.approx(38.9039, abs=1e-4)  # the figure in docs/design.md
    # What the estimator estimates, written independently: near v* the reference's
    # min T_V is linear in v (slope measured 118.8 and 119.3 N s/m either side), so
    # a draw v = v0 + sigma * eps has the smoothed indicator
    # logistic(slope * (v* - v) / width), and the expected estimate is that over
    # eps ~ N(0, 1) (scipy quad; derivatives under the integral). The smoothing
    # (20 N, i.e. 0.17 m/s of v) makes it differ from Phi(z) by 9 % in dP/dsigma.
    step = 1e-3
    slope = (reference_tension(v_star + step) - reference_tension(v_star - step)) / (
        2 * step
    )
    width = dj.SMOOTHING["slack"] / slope  # m/s

    def expected(integrand):
        return quad(
            lambda e: (
                stats.norm.pdf(e) * integrand(e, (v_star - 40.0 - 1.5 * e) / width)
            ),
            -12,
            12,
            points=[(v_star - 40.0) / 1.5],
            epsabs=1e-12,
        )[0]

    def kernel(u):  # d logistic(u) / du
        return special.expit(u) * special.expit(-u)

    truth = [
        expected(lambda e, u: special.expit(u)),
        expected(lambda e, u: -kernel(u) / width),  # d/dv0
        expected(lambda e, u: -kernel(u) * e / width),  # d/dsigma
    ]
    # (The smoothing widens the spread: P moves towards 1/2 by 0.0045.)
    assert 0 < truth[0] - stats.norm.cdf((v_star - 40.0) / 1.5) < 0.01
    # The estimate of 32 independent sets of n draws (seeds 100..131: the one
    # compiled chunk of n), against that within 4 standard errors of their mean
    # (measured with these seeds 0.1-1.9 standard errors, 0.1-0.8 over 256 seeds:
    # no bias to see; the standard errors are 2-3 % of the values). The test this replaces compared one set with Phi(z) at 25-50 %.
    estimates = np.array(
        [
            [
                r["smoothed"]["slack"],
                r["gradient"]["slack"][paths[0]],
                r["gradient"]["slack"][paths[1]],
            ]
            for r in (
                dj.failure_sensitivity(case, paths, n, seed=s) for s in range(100, 132)
            )
        ]
    )
    mean = estimates.mean(axis=0)
    error = estimates.std(axis=0, ddof=1) / np.sqrt(len(estimates))
    deviation = np.abs(mean - truth) / error
    assert (deviation < 4).all(), (mean, truth, error)
    assert (error < 0.05 * np.abs(mean)).all(), error
    # The smoothed probabilities are close to the counts of the same draws. The
    # counts: the limit of tiny widths, where each indicator is the rule itself
    # (that it equals monte_carlo's counts is checked on the snatch case below),
    # from the same compiled program (the widths are arrays, not its structure).
    tiny = {"slack": 1e-6, "stall": 1e-6, "late": 1e-9}
    counted = dj.failure_sensitivity(case, paths, n, seed=seed, smoothing=tiny)
    # No snatch mode without constraints.max_snatch_load, nor its width.
    assert tuple(result["smoothed"]) == tuple(counted["smoothed"]) == dj.FAILURE_MODES
    assert set(result["smoothing"]) == {"slack", "stall", "late"}
    for mode, smoothed in result["smoothed"].items():
        count = counted["smoothed"][mode] * n
        assert count == pytest.approx(round(count), abs=1e-9), mode  # a count
        assert smoothed == pytest.approx(counted["smoothed"][mode], abs=0.05), mode


def test_every_sample_failing_gives_valid_statistics(tmp_path):
    # Issue 13, class 8: a rocket too weak to move the pack (10 N) stalls every
    # sample at t = 0. No deployment time exists: the quantiles are null in JSON
    # and "-" in the text, not NaN nor the 0 s at which the runs stopped.
    text = DISPERSED.read_text().replace('system = "mortar"', 'system = "rocket"')
    text = re.sub(r"(\[rocket\][^\[]*?thrust = )[0-9.e+]+", r"\g<1>10.0", text)
    weak = tmp_path / "weak.toml"
    weak.write_text(text)
    with pytest.warns(dj.DispersionWarning, match="mortar.ejection_velocity"):
        result = dj.monte_carlo(dj.load_case(weak), 24, seed=2, chunk_size=8)
    assert result.outcomes()["stall"] == 24
    quantiles = result.quantiles()
    assert all(v is None for v in quantiles["deployment_time"].values())
    assert all(v is None for v in quantiles["rate_at_end"].values())
    # The lowest tension until the stall exists: quantiles over every sample.
    assert quantiles["min_tension"]["p50"] == pytest.approx(
        np.median(result.min_tension), rel=1e-12
    )
    run = run_deployjax(
        "montecarlo", weak, "-n", "24", "--chunk-size", "8", "--seed", "2", "--json"
    )
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)  # valid JSON: no NaN
    assert out["quantiles"]["deployment_time"]["p50"] is None
    assert out["quantile_samples"] == {
        "min_tension": 24,
        "deployment_time": 0,
        "rate_at_end": 0,
    }
    assert out["failure_probability"]["stall"]["failures"] == 24
    # The mortar's ejection velocity is dispersed but the rocket never reads it.
    assert "warning: dispersion of mortar.ejection_velocity changes no result" in (
        run.stderr
    )
    assert "Traceback" not in run.stderr and run.stderr.count("warning:") == 1


def test_dispersions_the_run_does_not_read_are_named(dispersed, default_dict):
    assert dj.unread_dispersions(dispersed) == ()
    for system, parameter, reason in (
        ("mortar", "rocket.thrust", "does not read [rocket]"),
        ("drogue", "mortar.ejection_velocity", "does not read [mortar]"),
        ("mortar", "mortar.stroke", "only the reaction load"),
        ("mortar", "flight.altitude", "the atmosphere is constant"),
    ):
        entry = {"parameter": parameter, "distribution": "normal", "relative_std": 0.1}
        case = _case_with(default_dict, entry).with_system(system)
        ((path, why),) = dj.unread_dispersions(case)
        assert path == parameter and reason in why
    # That monte_carlo warns about each is checked on the run of a weak rocket
    # above (test_every_sample_failing_gives_valid_statistics): a run here would
    # compile a program of its own for one warning.


# The snatch failure mode: the default case with a [snatch] table and a snatch-load
# limit, its ejection velocity and line friction dispersed. Its snatch loads run from
# 1.2 kN to 3.2 kN (p01, p99 of the 64 samples below): 2700 N fails about a third.
SNATCH_LIMIT = 2700.0
SNATCH_N, SNATCH_SEED = 64, 1


def _snatch_dict(base, limit=SNATCH_LIMIT):
    """``base`` (the default case's dict) with [snatch], the limit and dispersions."""
    case = copy.deepcopy(base)
    case["mortar"]["ejection_velocity"] = 42.0
    case["snatch"] = {"stiffness": 2.0e5, "elastic_length": 30.0}
    case["constraints"].pop("max_snatch_load", None)  # the default case's
    # The opening load's mode is tested in tests/test_inflation.py: here the
    # snatch mode alone, on the deployment's program without the inflation.
    case.pop("inflation", None)
    case["constraints"].pop("max_opening_load", None)
    if limit is not None:
        case["constraints"]["max_snatch_load"] = limit
    case["dispersions"] = [
        {"parameter": "mortar.ejection_velocity", "distribution": "normal", "std": 1.5},
        {
            "parameter": "parachute.sections[0].friction",
            "distribution": "uniform",
            "low": 20.0,
            "high": 40.0,
        },
    ]
    return case


@pytest.fixture(scope="module")
def snatch_case():
    # The default_dict fixture's content (module scope: one compiled run for all).
    from conftest import DEFAULT_CASE

    return dj.case_from_dict(_snatch_dict(tomllib.loads(DEFAULT_CASE.read_text())))


@pytest.fixture(scope="module")
def snatch_run(snatch_case):
    # The default chunk (1024, padded): the program of the command line's run and
    # of the robust verification below.
    return dj.monte_carlo(snatch_case, SNATCH_N, seed=SNATCH_SEED)


def test_snatch_failures_equal_a_count_from_single_simulations(
    snatch_case, snatch_run, tmp_path, capsys
):
    assert dj.failure_modes(snatch_case) == (*dj.FAILURE_MODES, "snatch")
    assert snatch_run.max_snatch_load == SNATCH_LIMIT
    # Every drawn sample through the plain jitted simulate: its snatch load, and
    # the failure rules written again here.
    drawn = dj.draw_samples(snatch_case, range(SNATCH_N), seed=SNATCH_SEED)
    loads, solver = [], []
    failed = {"slack": [], "stall": [], "late": [], "snatch": []}
    for i in range(SNATCH_N):
        values = {p: float(v[i]) for p, v in drawn.items()}
        result = dj.simulate(dj.set_parameters(snatch_case, values), save_series=False)
        status = dj.status_name(result.status)
        reached = status == "full_stretch"
        load = float(result.snatch_load)
        # A load from line stretch on: NaN only where the lines never came out.
        assert np.isnan(load) == np.isnan(float(result.line_stretch_time))
        loads.append(load)
        failed["slack"].append(float(result.min_tension) < 0.0)
        failed["stall"].append(not reached)  # short of full stretch
        failed["late"].append(
            status == "time_limit" or (reached and float(result.deployment_time) > 2.0)
        )
        failed["snatch"].append(np.isfinite(load) and load > SNATCH_LIMIT)
        solver.append(status == "solver_failure")
        assert int(dj.status_code(result.status)) == snatch_run.status[i]
    loads = np.array(loads)
    np.testing.assert_allclose(snatch_run.snatch_load, loads, rtol=1e-9)
    counted = {mode: np.array(f) for mode, f in failed.items()}
    counted["any"] = np.logical_or.reduce(list(counted.values()) + [solver])
    probability = snatch_run.failure_probability()
    assert list(probability) == ["any", "slack", "stall", "late", "snatch"]
    for mode, failures in counted.items():
        k = int(failures.sum())
        assert probability[mode]["failures"] == k, mode
        assert probability[mode]["estimate"] == k / SNATCH_N
        assert probability[mode]["ci95"] == list(dj.wilson_interval(k, SNATCH_N))
    # Measured: 24 of 64 fail by snatch, 0.375 [0.267, 0.497]; 26 in all.
    assert 10 < probability["snatch"]["failures"] < 40
    assert probability["any"]["failures"] > probability["snatch"]["failures"]
    # Quantiles of the snatch load over the samples that reached full stretch.
    full = snatch_run.status == int(dj.status_code(dj.Status.full_stretch))
    full &= ~np.isnan(loads)
    quantiles = snatch_run.quantiles()["snatch_load"]
    assert quantiles["p50"] == pytest.approx(np.quantile(loads[full], 0.5), rel=1e-9)
    assert quantiles["p01"] < SNATCH_LIMIT < quantiles["p99"]
    out = json.loads(json.dumps(snatch_run.to_json(), allow_nan=False))
    assert out["quantile_samples"]["snatch_load"] == int(full.sum())
    assert all("snatch_load" in sample for sample in out["worst"])
    path = tmp_path / "samples.csv"
    snatch_run.write_csv(path)
    header, *rows = path.read_text().splitlines()
    assert header.split(",")[-1] == "snatch_load" and len(rows) == SNATCH_N
    column = np.array([float(row.split(",")[-1]) for row in rows])
    np.testing.assert_array_equal(column, snatch_run.snatch_load)
    # The command line: the mode and its limit in the text, the quantiles' row.
    case_path = tmp_path / "snatch.toml"
    dj.save_case(snatch_case, case_path)
    args = ["montecarlo", str(case_path), "-n", str(SNATCH_N), "--seed", "1"]
    assert main(args) == 0
    text = capsys.readouterr().out
    k = probability["snatch"]["failures"]
    assert f"snatch load above {SNATCH_LIMIT:.6g} N" in text
    assert re.search(rf"\n  snatch +[0-9.]+ +\[.*\] +\({k} of {SNATCH_N}\)", text)
    assert re.search(r"\n  snatch_load +[0-9.]+", text)


def test_a_case_without_max_snatch_load_has_no_snatch_mode(
    dispersed, run16, snatch_run, default_dict
):
    # Without [snatch] (the dispersed case): the modes, quantiles and samples of
    # before, and no snatch width in the smoothing.
    assert dj.FAILURE_MODES == ("any", "slack", "stall", "late")
    assert dj.failure_modes(dispersed) == dj.FAILURE_MODES
    assert run16.snatch_load is None and run16.max_snatch_load is None
    assert tuple(run16.failure_probability()) == dj.FAILURE_MODES
    assert list(run16.quantiles()) == ["min_tension", "deployment_time", "rate_at_end"]
    assert list(run16.sample(0)) == [
        "index",
        "parameters",
        "status",
        "deployment_time",
        "min_tension",
        "rate_at_end",
    ]
    # With [snatch] but no limit: the snatch loads are kept, and the failures are
    # those of the other modes alone (any: one of them).
    unlimited_case = dj.case_from_dict(_snatch_dict(default_dict, limit=None))
    assert dj.failure_modes(unlimited_case) == dj.FAILURE_MODES
    unlimited = dataclasses.replace(snatch_run, max_snatch_load=None)
    limited, plain = snatch_run.failures(), unlimited.failures()
    assert tuple(plain) == dj.FAILURE_MODES
    for mode in ("slack", "stall", "late"):
        np.testing.assert_array_equal(plain[mode], limited[mode])
    np.testing.assert_array_equal(
        plain["any"], plain["slack"] | plain["stall"] | plain["late"]
    )
    np.testing.assert_array_equal(limited["any"], plain["any"] | limited["snatch"])
    assert "snatch_load" in unlimited.quantiles()
    # A sample short of full stretch snatches nothing (its load is NaN): it fails
    # by stall, not by snatch, and its load is in no quantile. (Every one of the
    # 64 samples reached full stretch: one is made a stall here.)
    status, loads = snatch_run.status.copy(), snatch_run.snatch_load.copy()
    first = int(np.flatnonzero(limited["snatch"])[0])
    status[first], loads[first] = int(dj.status_code(dj.Status.stall)), np.nan
    short = dataclasses.replace(snatch_run, status=status, snatch_load=loads)
    failures = short.failures()
    assert failures["stall"][first] and failures["any"][first]
    assert not failures["snatch"][first]
    assert failures["snatch"].sum() == limited["snatch"].sum() - 1
    assert short.quantile_samples()["snatch_load"].sum() == SNATCH_N - 1
    # The mode is refused where it does not exist.
    with pytest.raises(ValueError, match="modes: expected some of"):
        dj.failure_sensitivity(
            unlimited_case, ["mortar.ejection_velocity"], 4, modes=("snatch",)
        )


def test_smoothed_snatch_probability_tends_to_the_count(snatch_case, snatch_run):
    # failure_sensitivity over the same draws (samples 0..63 of seed 1) as the run.
    velocity = "mortar.ejection_velocity"
    args = (snatch_case, [velocity], SNATCH_N)
    smoothed = dj.failure_sensitivity(*args, seed=SNATCH_SEED)
    assert tuple(smoothed["smoothed"]) == dj.failure_modes(snatch_case)
    assert smoothed["smoothing"]["snatch"] == dj.SMOOTHING["snatch"] == 100.0
    counted = snatch_run.failure_probability()
    # Default widths: the logistic's bias is small beside the spread of the loads
    # (hundreds of N against 100 N). Measured 0.3745 against 0.375; tolerance 0.03,
    # about half a standard error of the 64-sample estimate.
    p = smoothed["smoothed"]
    assert p["snatch"] == pytest.approx(counted["snatch"]["estimate"], abs=0.03)
    assert p["any"] >= max(p["snatch"], p["slack"])
    # A faster mortar snatches harder: P(snatch) grows with the ejection velocity;
    # the derivative is that of the smoothed estimate (central differences, same
    # draws).
    gradient = smoothed["gradient"]["snatch"][velocity]
    assert gradient > 0
    fd = parameter_difference(
        lambda moved: dj.failure_sensitivity(
            moved, [velocity], SNATCH_N, seed=SNATCH_SEED
        )["smoothed"]["snatch"],
        snatch_case,
        velocity,
        1e-5 * 42.0,
    )
    assert gradient == pytest.approx(fd, rel=1e-4)
    # In the limit of tiny widths each smoothed indicator is the rule itself: the
    # smoothed probabilities equal the counts (no sample lies within 1e-6 of a
    # limit: the nearest snatch load is 9.6 N away).
    tiny = {"slack": 1e-6, "stall": 1e-6, "late": 1e-9, "snatch": 1e-6}
    sharp = dj.failure_sensitivity(*args, seed=SNATCH_SEED, smoothing=tiny)
    for mode in dj.failure_modes(snatch_case):
        assert sharp["smoothed"][mode] == pytest.approx(
            counted[mode]["estimate"], abs=1e-12
        ), mode


def test_robust_verification_counts_snatch_failures(snatch_case, snatch_run):
    # The verification Monte-Carlo of a robust design of this case (seed 1, 64
    # samples: the run above's draws) counts the snatch failures under `any`.
    from optimize import ChanceConstraint
    from optimize.internal import RobustProblem

    chance = ChanceConstraint(
        0.5, draws=SNATCH_N, verification_samples=SNATCH_N, verification_seed=1
    )
    variable = dj.DesignVariable("mortar.ejection_velocity", 35.0, 50.0)
    problem = RobustProblem(snatch_case, (variable,), chance)
    assert problem.modes == (*dj.FAILURE_MODES, "snatch")
    assert problem.smoothing["snatch"] == dj.SMOOTHING["snatch"]
    z = problem.coordinates([42.0])
    check = problem.verify_by_monte_carlo(z)
    expected = snatch_run.failure_probability()
    assert list(check["modes"]) == list(expected)
    assert check["modes"]["snatch"] == expected["snatch"]
    assert check["estimate"] == expected["any"]["estimate"]
    assert expected["any"]["failures"] > expected["slack"]["failures"]


def test_failure_modes_mean_the_same_for_counts_and_smoothed_estimates(snatch_case):
    # Every run stopped by a 0.3 s time limit, before full stretch and long before
    # the allowed 2 s: short of full stretch (stall) and not late, counted and
    # smoothed alike (the time limit is a leaf: the programs of the runs above).
    case = dj.set_parameter(snatch_case, "simulation.time_limit", 0.3)
    result = dj.monte_carlo(case, SNATCH_N, seed=SNATCH_SEED)
    assert result.outcomes()["time_limit"] == SNATCH_N
    counted = result.failure_probability()
    assert counted["stall"]["failures"] == SNATCH_N
    assert counted["late"]["failures"] == 0
    assert counted["any"]["failures"] == SNATCH_N
    velocity = "mortar.ejection_velocity"
    smoothed = dj.failure_sensitivity(case, [velocity], SNATCH_N, seed=SNATCH_SEED)
    assert smoothed["smoothed"]["stall"] > 0.99
    assert smoothed["smoothed"]["late"] < 1e-6
    assert smoothed["smoothed"]["any"] > 0.99


#: ``deployjax montecarlo -n 50000 --seed 0 --samples FILE`` on the built-in dispersed
#: case, its first 1024 rows, written by the engine as it was at c1e1308 (events
#: bisected to two ulp of time), before the Illinois event finder.
STORED_RESULTS = Path(__file__).parent / "data" / "montecarlo_dispersed_seed0_1024.csv"


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    import csv

    with path.open(newline="") as file:
        rows = list(csv.DictReader(file))
    return {
        key: np.array(
            [row[key] for row in rows], dtype=object if key == "status" else float
        )
        for key in rows[0]
    }


def test_results_equal_the_stored_ones_of_the_earlier_engine(dispersed, tmp_path):
    # The same samples as before a change of the engine's numerics: the draws
    # exactly, every status, and the results to 1e-9 (measured 2.5e-14 relative for
    # the time, 9.5e-12 N for the tension, 2.6e-12 m/s for the rate, on 50,000
    # samples); the failure counts, quantiles and worst samples follow from them.
    stored = _read_csv(STORED_RESULTS)
    result = dj.monte_carlo(dispersed, len(stored["index"]), seed=0)
    result.write_csv(tmp_path / "now.csv")
    now = _read_csv(tmp_path / "now.csv")
    assert now.keys() == stored.keys()
    np.testing.assert_array_equal(now["status"], stored["status"])
    assert (stored["status"] == "stall").sum() == 7  # the file holds both outcomes
    for key in now:
        if key == "status":
            continue
        if key in ("deployment_time", "min_tension", "rate_at_end"):
            scale = np.maximum(np.abs(stored[key]), 1.0)
            assert np.max(np.abs(now[key] - stored[key]) / scale) <= 1e-9, key
        else:  # the index and the drawn values
            np.testing.assert_array_equal(now[key], stored[key])
