"""``geoswarm design`` (docs/design.md): the error model against a hand computation, the search, the JSON
record, the refusals, and (slow) ``--check`` measuring within 1.5x of its own prediction."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import cli_json, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq
from scipy.stats import norm

from geoswarm.codegen.errors import InputError
from geoswarm.runtime.cli import main
from geoswarm.runtime.cli.parser import COMMAND_OPTIONS, make_parser
from geoswarm.runtime.design import (
    Candidate,
    DesignConfig,
    DesignResult,
    Layout,
    Measurement,
    Prediction,
    candidates,
    design,
    median_error,
    search,
)
from geoswarm.runtime.design.model import measured
from geoswarm.runtime.params import declared, flags
from geoswarm.runtime.swarm import SwarmConfig
from geoswarm.runtime.swarm.config import PAD
from geoswarm.runtime.swarm.estimators import position_noise

ROOT = Path(__file__).resolve().parents[1]
SINCOS = ROOT / "generated" / "sincos"
RATIO = 1.5


def test_with_no_bias_the_median_is_0_6745_sigma_over_K():
    s, K = np.full(200, 2e-3), np.full(200, 0.5)
    assert median_error(np.zeros(200), s, K) == pytest.approx(norm.ppf(0.75) * 2e-3 / 0.5, rel=1e-9)


def test_with_no_noise_the_median_is_the_median_bias():
    b, K = np.array([1e-3, 2e-3, 5e-3]), np.array([1.0, 1.0, 0.1])
    assert median_error(b, np.zeros(3), K) == pytest.approx(2e-3, rel=1e-9)


def test_the_pooled_median_matches_a_hand_computation():
    """Two points, e ~ N(b_i, s_i²): the m with the mean of P(|e_i| ≤ m|K_i|) = 1/2, solved here by brentq."""
    b, s, K = np.array([1e-3, 0.0]), np.array([1e-3, 4e-3]), np.array([0.5, 1.0])

    def within(m):
        return np.mean(norm.cdf((m * K - b) / s) - norm.cdf((-m * K - b) / s)) - 0.5

    assert median_error(b, s, K) == pytest.approx(brentq(within, 0, 1), rel=1e-9)


def test_points_without_an_estimate_count_as_misses():
    b, s, K = np.array([0.0, 0.0, 0.0, np.nan]), np.full(4, 1e-3), np.ones(4)
    assert median_error(b, s, K) > median_error(b[:3], s[:3], K[:3])  # the median moves up
    assert median_error(np.full(4, np.nan), s, K) == float("inf")


def _prediction(pct: float) -> Prediction:
    return Prediction(pct, 1.0, 4, 100)


def test_the_search_takes_the_fewest_communications_that_meet_the_target():
    errors = {Candidate(10, 0.1, 0.1): 2.0, Candidate(20, 0.1, 0.1): 0.4, Candidate(50, 0.1, 0.1): 0.1}
    items = [(c, c.followers * 100) for c in errors]
    best, weighed = search(items, lambda c: _prediction(errors[c]), 0.5)
    assert best.candidate == Candidate(20, 0.1, 0.1) and best.communications == 2000
    assert weighed == 2  # the walk stops at the first feasible group


def test_among_equal_communications_the_least_error_wins():
    a, b, c = Candidate(10, 0.1, 0.1), Candidate(10, 0.2, 0.1), Candidate(5, 0.1, 0.1)
    errors = {a: 0.3, b: 0.2, c: 0.45}
    items = [(a, 1000), (b, 1000), (c, 1000)]
    best, weighed = search(items, lambda x: _prediction(errors[x]), 0.5)
    assert best.candidate == b and weighed == 3


def test_no_feasible_candidate_is_refused_naming_the_best_achievable():
    errors = {Candidate(10, 0.1, 0.1): 2.0, Candidate(20, 0.05, 0.2): 0.9}
    items = [(c, c.followers) for c in errors]
    with pytest.raises(InputError) as exc:
        search(items, lambda c: _prediction(errors[c]), 0.5)
    text = str(exc.value)
    assert "\n" not in text and exc.value.param == "target_pct"
    assert text == (
        "no candidate reaches a median error of 0.5 %: the best achievable is 0.9 % (20 followers, d = 0.05, "
        "t_s = 0.2, 20 communications)"
    )


def test_the_candidates_cover_followers_spacing_period_and_passes_for_a_region():
    one, region = candidates(False), candidates(True)
    assert len(set(one)) == len(one) >= 27 and all(c.passes is None for c in one)
    assert {c.passes for c in region} == {1, 2, 3, 4}


def test_communications_are_agents_times_communication_times():
    run = SwarmConfig(head=(0, 0, 1, 0), followers=9, d=0.1, ts=0.5, T=10.0)
    assert Layout((run, run), 0.0, 0.0).communications == 2 * 10 * 21


def test_the_measured_noise_is_simulates():
    """Time j of a run reads padded time j + PAD's draws (seed, k), as simulate's blocks do."""
    run = SwarmConfig(head=(0, 0, 1, 0), followers=4, d=0.1, ts=0.1, T=0.3, noise_pos=1e-3, noise_seed=7)
    x = np.zeros((4 * 5, 2))
    pts = measured(lambda X: np.zeros(len(X)), x, run)
    n = position_noise((4 + 2 * PAD, 5), 0, 1e-3, 7)[PAD : PAD + 4].reshape(-1, 3)
    np.testing.assert_array_equal(pts, n)


def test_the_json_record():
    m = Measurement(0.3, 0.95, 1.2, 4, 900)
    r = DesignResult(Candidate(20, 0.1, 0.2), 10.0, 1, 0.25, 1071, 0.5, 1e-4, 1e-4, 1.2, 4, 0.0, 6, m)
    out = r.to_json()
    assert out["recommended"] == {"followers": 20, "d": 0.1, "ts": 0.2, "T": 10.0, "runs": 1}
    assert out["predicted_median_pct"] == 0.25 and out["measured_median_pct"] == 0.3
    assert out["communications"] == 1071 and out["ratio"] == pytest.approx(1.2)
    assert out["noise"] == {"pos": 1e-4, "height": 1e-4, "model": "surface"}
    plain = dataclasses.replace(r, recommended=Candidate(10, 0.1, 0.1, 2), measured=None).to_json()
    assert "measured_median_pct" not in plain and plain["recommended"]["passes"] == 2


def test_the_flags_are_the_declared_fields_and_the_options():
    parser = make_parser()
    action = next(a for a in parser._actions if a.choices and "design" in a.choices)  # no public walk
    p = action.choices["design"].complete()
    opts = {o for a in p._actions for o in a.option_strings}
    assert opts == set(flags(DesignConfig).values()) | set(COMMAND_OPTIONS["design"]) | {"-h", "--help", "--json"}
    for f, decl in declared(DesignConfig):
        assert decl.help, f.name
        if decl.kind == "float":
            assert re.search(r"units|percent", decl.help), f.name
    cli = (ROOT / "docs" / "cli.md").read_text()
    assert all(flag in cli for flag in opts - {"-h", "--help"})


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--noise-pos", "1e-4", "--target-pct", "0"], "--target-pct must be a positive finite number"),
        (["--noise-pos", "-1", "--target-pct", "1"], "--noise-pos must be a finite number >= 0"),
        (["--target-pct", "1", "--head=0,0,0,0"], "--head velocity is zero"),
        (["--target-pct", "1", "--region", "x=1:0,y=0:1"], "--region x: the low bound must be below the high one"),
    ],
)
def test_refusals_are_one_line(args, message, capsys):
    assert main(["design", str(SINCOS), *args]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith(f"geoswarm design: error: {message}") and err.count("\n") == 1


def test_a_folder_without_a_graph_potential_is_refused(capsys):
    assert main(["design", str(ROOT / "generated" / "wavy3"), "--target-pct", "1"]) == 2
    assert (
        capsys.readouterr().err == "geoswarm design: error: design needs a graph potential F(x, y); wavy3 is not one\n"
    )


def _within(r: dict) -> bool:
    return 1 / RATIO <= r["measured_median_pct"] / r["predicted_median_pct"] <= RATIO


@pytest.mark.slow
def test_check_measures_within_1_5x_of_its_prediction_on_sincos():
    r = cli_json("design", SINCOS, "--noise-pos", "1e-4", "--target-pct", "0.5", "--check", "--json")
    assert set(r) >= {"recommended", "predicted_median_pct", "measured_median_pct", "communications"}
    assert r["predicted_median_pct"] <= 0.5 and _within(r), r
    assert r["recommended"] == {"followers": 10, "d": 0.1, "ts": 0.1, "T": 10.0, "runs": 1}
    assert r["jet"]["share"] == 0.0  # one run: the lattice jet, every point its own window


@pytest.mark.slow
def test_check_on_a_region_and_on_the_tests_potential(tmp_path):
    folder = tmp_path / "xy"
    assert run_cli("generate", "x*y", "--coords", "x,y", "--name", "xy", "--out", folder).returncode == 0
    r = cli_json("design", folder, "--noise-pos", "1e-4", "--target-pct", "0.5", "--check", "--json")
    assert _within(r), r
    r = design(SINCOS, DesignConfig(target_pct=0.5, noise_pos=1e-4, params=[2.0], region="x=-2:2,y=-2:2"), True)
    assert "passes" in r.recommended.to_json() and r.runs >= 2
    assert _within(r.to_json()), r


@pytest.mark.slow
def test_an_unreachable_target_names_the_best_achievable():
    cfg = DesignConfig(target_pct=1e-6, noise_pos=1e-2, T=2.0, params=[2.0])
    with pytest.raises(InputError, match=r"^no candidate reaches a median error of 1e-06 %: the best achievable is "):
        design(SINCOS, cfg, progress=False)


@pytest.mark.slow
@settings(max_examples=2, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_check_holds_on_potentials_that_appear_nowhere_else(tmp_path_factory, seed):
    """F = fn(k·x + φ) + c·x·y + q·y² with terms drawn from the seed (so even hypothesis's first, simplest
    draw is no degenerate potential): --check within 1.5x of its prediction."""
    rng = np.random.default_rng(seed)
    fn = ("sin", "cos")[rng.integers(2)]
    k, phi, c, q = rng.uniform(0.3, 0.8), rng.uniform(-1, 1), rng.uniform(-0.3, 0.3), rng.uniform(0.05, 0.25)
    sigma = (1e-4, 1e-3)[rng.integers(2)]
    folder = tmp_path_factory.mktemp("drawn") / "f"
    expr = f"{fn}({k:.3f}*x + {phi:.3f}) + {c:.3f}*x*y + {q:.3f}*y**2"
    assert run_cli("generate", expr, "--coords", "x,y", "--name", "f", "--out", folder).returncode == 0
    target = 1.0 if sigma == 1e-4 else 3.0
    r = design(folder, DesignConfig(target_pct=target, noise_pos=sigma), check=True, progress=False).to_json()
    print(
        f"drawn {expr}, sigma {sigma:g}: predicted {r['predicted_median_pct']:.3g} %, measured "
        f"{r['measured_median_pct']:.3g} %"
    )
    assert _within(r), (expr, r)


def test_bench_sensing_is_a_section():
    from geoswarm.runtime.bench import SECTIONS

    parser = make_parser()
    action = next(a for a in parser._actions if a.choices and "bench" in a.choices)
    bench = action.choices["bench"]
    section = next(a for a in bench._actions if a.dest == "section")
    assert "sensing" in SECTIONS and "sensing" in section.choices
