"""Online-DMD formation control on the paper's settings (elliptic paraboloid a = 20, k = 3, t_s = d = 0.1)."""

import csv
import json
import math

import numpy as np
import pytest
from conftest import cli_json, lattice, run_cli

from geoswarm.runtime import load
from geoswarm.runtime.control import PREDICTORS, ControlConfig, run_control
from geoswarm.runtime.control.loop import FOLLOWER_FIELDS
from geoswarm.runtime.swarm import SwarmConfig

STRAIGHT = (0.0, 0.0, 1.0, 0.0)
PRINTED = (-5.0, 0.0, math.cos(6 / math.pi), math.sin(6 / math.pi))


def first(result):
    return {r.predictor: r.to_json() for r in result.first()}


def control(folder, head, followers=3, **kw):
    cfg = SwarmConfig(head=head, followers=followers, d=0.1, ts=0.1, T=10.0, params=[20.0])
    return run_control(load(folder), cfg, ControlConfig(**kw))


@pytest.mark.slow
@pytest.mark.parametrize("head", [STRAIGHT, PRINTED])
def test_formation_bounded_and_odmd_beats_constant_velocity(head, golden_copy):
    res = control(golden_copy("elliptic"), head, followers=5)
    for r in (r for r in res.rows if r.predictor == "odmd"):
        assert r.nan_count == 0 and r.formation_max < 1e-3  # 1 % of d over T = 10
    f = first(res)
    assert f["odmd"]["one_step_mean_pct"] < f["constant_velocity"]["one_step_mean_pct"] / 5
    assert len(res.rows) == 5 * len(PREDICTORS)


@pytest.mark.slow
def test_near_linear_noise_fallback_against_the_paper(golden_copy):
    d = golden_copy("elliptic")
    ours, paper = [], []
    for seed in range(10):
        f = first(control(d, STRAIGHT, noise=1e-4, seed=seed))
        assert f["odmd"]["nan_count"] == 0 and f["odmd"]["one_step_max_pct"] < 1.0
        assert f["odmd"]["fallback_fraction"] > 0.9  # cond(P) stays above 1e6: linear extrapolation
        assert f["odmd"]["open_loop10_max_pct"] <= f["odmd_paper"]["open_loop10_max_pct"]
        ours.append(f["odmd"]["open_loop10_max_pct"])
        paper.append(f["odmd_paper"]["open_loop10_max_pct"])
    # Worst case over the seeds: the paper's predictor can blow up through its ill-conditioned P, ours cannot.
    assert max(paper) >= 10 * max(ours)


@pytest.mark.slow
def test_approximate_data_singular_window_is_handled(golden_copy):
    res = control(golden_copy("elliptic"), STRAIGHT, data="approximate", noise=0.0)
    f = first(res)
    assert f["odmd"]["nan_count"] == 0 and f["odmd"]["one_step_max_pct"] is not None
    assert "regularised start" in res.notes["odmd"]
    assert f["odmd_paper"]["nan_count"] > 0 and "linearly independent snapshots" in res.notes["odmd_paper"]


def test_no_switch_gives_the_papers_behaviour(golden_copy):
    d = golden_copy("elliptic")
    a = first(control(d, PRINTED, switch=False, noise=1e-4))
    assert a["odmd"]["fallback_fraction"] == 0.0
    assert a["odmd"]["one_step_mean_pct"] == pytest.approx(a["odmd_paper"]["one_step_mean_pct"], rel=1e-12)


@pytest.mark.slow
def test_control_cli_outputs(golden_copy, tmp_path):
    out = tmp_path / "ctl"
    s = cli_json(
        "control",
        str(golden_copy("elliptic")),
        "--head=-5,0,cos(6/pi),sin(6/pi)",
        *lattice("4", "0.1", "0.1", "5"),
        "--param",
        "a=20",
        "--noise",
        "1e-4",
        "--seed",
        "3",
        "--out",
        str(out),
        "--json",
    )
    assert s == json.loads((out / "summary.json").read_text()) and s["status"] == "ok"
    assert set(s["predictors"]) == set(PREDICTORS) == set(s["formation"])
    for p in s["predictors"].values():
        assert set(p) == {
            "one_step_mean_pct",
            "one_step_max_pct",
            "open_loop10_max_pct",
            "fallback_fraction",
            "nan_count",
        }
    assert s["config"]["noise"] == 1e-4 and s["config"]["k"] == 3
    with open(out / "followers.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == FOLLOWER_FIELDS and len(rows) == 4 * len(PREDICTORS)
    assert (out / "velocity.png").stat().st_size > 10_000


def test_control_bad_input(golden_copy, tmp_path):
    proc = run_cli(
        "control",
        str(golden_copy("elliptic")),
        "--head=0,0,1,0",
        *lattice("4", "0.1", "0.1", "0.3"),
        "--param",
        "a=20",
        "--out",
        str(tmp_path / "c"),
    )
    assert proc.returncode == 2 and "k = 3 needs at least" in proc.stderr and "Traceback" not in proc.stderr
    assert "--T / ts gives 4 communication times" in proc.stderr, proc.stderr
    assert not (tmp_path / "c").exists(), "flags are validated before anything is written"


def test_a_clean_first_window_breaks_the_papers_predictor_and_not_geoswarms(golden_copy):
    """--noise-window clean: the first k + 1 velocities are exact and the corrections carry the same noise
    as before. On the near-linear case cond(X Xᵀ) ≈ 1e17, so the paper's predictor, started on exact data,
    amplifies the first noisy correction without bound; geoswarm's falls back and stays at about 1 %."""
    from geoswarm.runtime.control.loop import measurements

    lib = load(golden_copy("elliptic"))
    cfg = SwarmConfig(head=(0.0, 0.0, 1.0, 0.0), followers=3, d=0.1, ts=0.1, T=10.0, params=[20.0])
    V = np.random.default_rng(0).standard_normal((20, 4, 2))
    noisy = measurements(V, ControlConfig(noise=1e-4, seed=2))
    clean = measurements(V, ControlConfig(noise=1e-4, seed=2, noise_window="clean"))
    assert np.array_equal(clean[:4], V[:4]) and np.array_equal(clean[4:], noisy[4:])
    rows = run_control(lib, cfg, ControlConfig(noise=1e-4, seed=0, noise_window="clean")).rows
    ten = {r.predictor: r.open_loop10_max_pct for r in rows if r.follower == 1}
    assert ten["odmd_paper"] > 1e6 and ten["odmd"] < 2
