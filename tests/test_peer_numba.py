"""The Numba peer (``benchmarks/peer_numba.py``) against the scipy reference
(``tests/reference.py``, DOP853 at rtol 1e-11): the built-in default case with each
system, cases that end each way, 20 dispersed samples, and the quick run of its
benchmark beside ``deployjax montecarlo`` (``benchmarks/montecarlo_peer.py``).

The bounds are a few times the errors measured on this machine (written beside
each); the peer runs at rtol = atol = 1e-8, deployjax's defaults."""

import copy
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from helpers import PASSES_THEN_STALLS
from reference import reference_monte_carlo, reference_simulate

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("benchmarks")]
numba = pytest.importorskip("numba")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import peer_numba  # noqa: E402

CASES = ROOT / "deployjax" / "cases"
DEFAULT = tomllib.loads((CASES / "default.toml").read_text())
DISPERSED = tomllib.loads((CASES / "dispersed.toml").read_text())

#: Bounds (measured worst error in the comment): deployment time relative, the
#: minimum tension relative to max(|T_V|, 1 N), the rate at the end relative.
TIME_REL = 1e-7  # measured: 1.9e-8 (a dispersed sample), 1.1e-8 (default mortar)
TENSION_REL = 3e-6  # measured: 7.2e-7 (a dispersed sample), 4.1e-8 (default mortar)
RATE_REL = 5e-7  # measured: 1.1e-7 (default rocket)
#: The time of the default mortar's minimum tension (s): measured 1.9e-8.
TENSION_TIME = 1e-7


def _errors(ref: dict, peer: dict) -> dict:
    return {
        "time": abs(peer["deployment_time"] - ref["deployment_time"])
        / abs(ref["deployment_time"]),
        "tension": abs(peer["min_tension"] - ref["min_tension"])
        / max(abs(ref["min_tension"]), 1.0),
        "rate": abs(peer["rate_at_end"] - ref["rate_at_end"])
        / max(abs(ref["rate_at_end"]), 1.0),
    }


def _check(ref: dict, peer: dict, label: str) -> None:
    errors = _errors(ref, peer)
    print(f"{label}: {ref['status']}, errors {errors}")
    assert peer["status"] == ref["status"], label
    assert errors["time"] < TIME_REL, (label, errors)
    assert errors["tension"] < TENSION_REL, (label, errors)
    assert errors["rate"] < RATE_REL, (label, errors)


def _edited(case: dict, **paths) -> dict:
    out = copy.deepcopy(case)
    for path, value in paths.items():
        table, key = path.split("__")
        out[table][key] = value
    return out


#: Cases that end each way: (label, case, system).
CASES_BY_END = {
    "default mortar (slack lines)": (DEFAULT, "mortar"),
    "default drogue": (DEFAULT, "drogue"),
    "default rocket": (DEFAULT, "rocket"),
    "mortar at 5 m/s (stall)": (_edited(DEFAULT, mortar__ejection_velocity=5.0), None),
    "rocket, time limit 0.3 s (in the burn)": (
        _edited(DEFAULT, simulation__time_limit=0.3),
        "rocket",
    ),
    "drogue, time limit 1 s": (_edited(DEFAULT, simulation__time_limit=1.0), "drogue"),
    "rocket climbing at 30 deg": (
        _edited(DEFAULT, flight__flight_path_angle=30.0),
        "rocket",
    ),
}


@pytest.mark.parametrize("label", CASES_BY_END)
def test_against_reference(label):
    case, system = CASES_BY_END[label]
    _check(reference_simulate(case, system), peer_numba.simulate(case, system), label)


def test_default_mortar_leaves_the_lines_slack():
    # The report's example: the 38 m/s mortar's minimum tension is below zero
    # (in the reference), and the peer says so too.
    ref = reference_simulate(DEFAULT, "mortar")
    peer = peer_numba.simulate(DEFAULT, "mortar")
    assert ref["min_tension"] < 0.0
    assert peer["min_tension"] < 0.0
    assert abs(peer["min_tension_time"] - ref["min_tension_time"]) < TENSION_TIME


def test_full_stretch_just_before_a_stall():
    # The reference's sign test at step ends misses this crossing (it reports a
    # stall at x = 42.0001 m); its dense output says when x reached 42 m.
    from helpers import set_path
    from scipy.optimize import brentq

    case = copy.deepcopy(DISPERSED)
    for path, value in PASSES_THEN_STALLS.items():
        set_path(case, path, value)
    last = reference_simulate(case)["solutions"][-1]
    crossing = brentq(
        lambda t: last["sol"](t)[0] - 42.0, last["t_start"], last["t_end"], xtol=1e-14
    )
    peer = peer_numba.simulate(case)
    print("crossing", crossing, "peer", peer)
    assert peer["status"] == "full_stretch"
    # measured: 1.5e-6 s (x reaches 42 m at 0.08 m/s: a length error of 1e-7 m
    # is 1e-6 s), 3.7e-5 m/s
    assert abs(peer["deployment_time"] - crossing) < 1e-5
    assert abs(peer["rate_at_end"] - last["sol"](crossing)[1]) < 2e-4


@pytest.fixture(scope="module")
def dispersed():
    """20 samples of the dispersed case (numpy draws, seed 6: one sample stalls,
    one is late, one leaves the lines slack): the reference's
    Monte-Carlo results and the peer's."""
    samples = peer_numba.draw_samples(DISPERSED, 20, seed=6)
    ref = reference_monte_carlo(DISPERSED, samples)
    params = peer_numba.sample_parameters(DISPERSED, samples)
    return samples, ref, peer_numba.simulate_batch(params), params


def test_dispersed_samples(dispersed):
    _, ref, peer, _ = dispersed
    names = np.array(peer_numba.STATUS_NAMES)[peer["status"]]
    assert list(names) == list(ref["status"])
    time = np.abs(peer["deployment_time"] - ref["deployment_time"]) / np.abs(
        ref["deployment_time"]
    )
    tension = np.abs(peer["min_tension"] - ref["min_tension"]) / np.maximum(
        np.abs(ref["min_tension"]), 1.0
    )
    print(f"dispersed: max errors time {time.max():.3g}, tension {tension.max():.3g}")
    print("statuses", dict(zip(*np.unique(names, return_counts=True), strict=True)))
    assert time.max() < TIME_REL
    assert tension.max() < TENSION_REL
    # A stall short of full stretch, full stretch at the total length.
    length = peer["deployed_length"]
    assert np.all(np.where(peer["status"] == 0, length == 42.0, length < 42.0))


def test_dispersed_failures(dispersed):
    _, ref, peer, _ = dispersed
    found = peer_numba.failures(peer, DISPERSED)
    for mode in ("slack", "stall", "late", "any"):
        assert np.array_equal(found[mode], ref[mode]), mode
    # The samples are not all alike: some fail, some do not.
    assert 0 < ref["any"].sum() < len(ref["any"])


def test_threads_give_the_same_results(dispersed):
    _, _, serial, params = dispersed
    parallel = peer_numba.simulate_batch_parallel(params, threads=2)
    for key, value in serial.items():
        assert np.array_equal(parallel[key], value), key


def test_refusals():
    us = copy.deepcopy(DEFAULT)
    us["atmosphere"] = {"model": "us1976"}
    with pytest.raises(ValueError, match="constant atmosphere only"):
        peer_numba.case_parameters(us)
    with pytest.raises(ValueError, match="does not model parameter"):
        peer_numba.sample_parameters(DEFAULT, {"snatch.stiffness": [1.0]})
    no_drogue = copy.deepcopy(DEFAULT)
    del no_drogue["drogue"]
    with pytest.raises(ValueError, match=r"no \[drogue\] table"):
        peer_numba.case_parameters(no_drogue, "drogue")


def test_quick_benchmark():
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "montecarlo_peer.py"), "--quick"],
        cwd=ROOT,
        env=dict(os.environ),
        capture_output=True,
        text=True,
        timeout=900,
    )
    report = f"exit {done.returncode}\n{done.stdout[-4000:]}\n{done.stderr[-4000:]}"
    assert done.returncode == 0, report
    assert "ratio deployjax / peer, 1 process / thread" in done.stdout, report
    assert "ratio deployjax / peer, 2 processes / threads" in done.stdout, report
    assert "failure counts equal: True" in done.stdout, report
