"""``geoswarm bench sensing``: the ``jet`` estimator on the paper's run under noise, its cost against the
simulation's, and ``design --check``'s measured error against its prediction (docs/design.md,
docs/sensing.md).

The pure path: ``run_swarm`` for the lattice, the declared noise added with the run's seed, and the lattice
jet (sensing/lattice_jet.py) on the measured lattice.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from .core import Row, golden_copy, row

SIGMAS = {0.0: 0.01, 1e-4: 0.5, 1e-3: 3.0}  # σ: the target median relative error (%) of the paper case
CALIBRATION = (0.90, 0.98)  # the target share of kept points within 2E
RATIO = 1.5  # design --check: measured within 1.5x of its own prediction
# design --check cases: folder, runtime parameters, noise S = H and target (%)
DESIGNS = (("sincos", [2.0], 1e-4, 0.5), ("elliptic", [2.0], 1e-3, 2.0), ("hyperbolic", [2.0], 1e-3, 2.0))
TEST_POTENTIAL = ("x*y", 1e-4, 0.5)  # as in tests/test_cli.py
COST_SIGMAS = (0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2)
COST_GOAL = 2.0  # issue 19: a run's jet costs no more than 2x its simulation
COST_REPEATS = 5


def _verdict(ok: bool) -> str:
    return "met" if ok else "missed"


def bench_jet_paper() -> list[Row]:
    """sincos a = 2, 100 followers, d = t_s = 0.1, T = 10, the paper's head: the jet's median relative error
    at σ = 0, 1e-4, 1e-3 (off-surface noise: S = H = σ) and its calibration, each against its target."""
    from geoswarm.runtime.backends import load
    from geoswarm.runtime.design import Candidate, DesignConfig, layout_of, measure

    rows = []
    with golden_copy("sincos") as folder:
        lib = load(folder)
        for sigma, target in SIGMAS.items():
            cfg = DesignConfig(target_pct=target, noise_pos=sigma, params=[2.0])
            m = measure(lib, layout_of(lib, cfg, None, Candidate(100, 0.1, 0.1)))
            case = f"paper case jet, sigma = {sigma:g} (S = H)"
            note = (
                f"target <= {target:g} %: {_verdict(m.median_pct <= target)}; median error bar E/|K| "
                f"{m.error_bar_pct:.3g} %; R = {m.radius:.3g}, D = {m.degree}"
            )
            rows.append(row("sensing", f"{case} median rel. error", m.median_pct, "%", note=note))
            lo, hi = CALIBRATION
            cal = f"target {100 * lo:.0f}-{100 * hi:.0f} %: {_verdict(lo <= m.calibration <= hi)}"
            rows.append(row("sensing", f"{case} calibration (within 2E)", 100 * m.calibration, "%", note=cal))
    return rows


def bench_jet_cost() -> list[Row]:
    """The paper case's jet CPU time over its simulation's (``run_swarm`` with every other estimator and its
    error bars), medians of COST_REPEATS side by side at each σ of COST_SIGMAS (off-surface noise, as
    ``simulate`` reads it), against the ≤ 2x goal."""
    import numpy as np

    from geoswarm.runtime.backends import load
    from geoswarm.runtime.backends.source import potential_function
    from geoswarm.runtime.sensing.lattice_jet import lattice_jet
    from geoswarm.runtime.swarm import SwarmConfig, run_swarm
    from geoswarm.runtime.swarm.config import PAD
    from geoswarm.runtime.swarm.estimators import position_noise
    from geoswarm.runtime.swarm.sensed import measured_points

    rows = []
    a = np.pi / 18
    with golden_copy("sincos") as folder:
        lib = load(folder)
        F = potential_function(lib.manifest, [2.0], lib)
        assert F is not None
        for sigma in COST_SIGMAS:
            cfg = SwarmConfig(
                head=(0, 0, np.cos(a), np.sin(a)), followers=100, d=0.1, ts=0.1, T=10, params=[2.0], noise_pos=sigma
            )
            sims, jets = [], []
            for _ in range(COST_REPEATS):
                t0 = time.process_time()
                x = run_swarm(lib, cfg, mask=False).arrays["x"]
                sims.append(time.process_time() - t0)
                shape = (x.shape[0] + 2 * PAD, x.shape[1])
                noise = position_noise(shape, 0, sigma, cfg.noise_seed, sigma)[PAD:-PAD] if sigma else None
                pts = measured_points(x, F, noise)
                t0 = time.process_time()
                lattice_jet(pts, sigma, sigma)
                jets.append(time.process_time() - t0)
            sim, jet = float(np.median(sims)), float(np.median(jets))
            note = (
                f"goal <= {COST_GOAL:g}x: {_verdict(jet <= COST_GOAL * sim)}; jet {jet:.3g} s, simulation {sim:.3g} s"
            )
            rows.append(
                row("sensing", f"paper case jet / simulation CPU time, sigma = {sigma:g}", jet / sim, "x", note=note)
            )
    return rows


def _design_row(folder: Path, params: list[float], sigma: float, target: float, name: str) -> Row:
    from geoswarm.codegen.errors import InputError
    from geoswarm.runtime.design import DesignConfig, design

    cfg = DesignConfig(target_pct=target, noise_pos=sigma, params=params)
    try:
        r = design(folder, cfg, check=True, progress=False).to_json()
    except InputError as exc:  # no candidate is predicted to meet the target: nothing to check
        note = f"target within {RATIO:g}x: missed; sigma {sigma:g}, target {target:g} %: {exc}"
        return row("sensing", f"design --check {name}: measured / predicted", None, "x", note=note)
    ratio, rec = r["ratio"], r["recommended"]
    ok = ratio is not None and 1 / RATIO <= ratio <= RATIO
    note = (
        f"target within {RATIO:g}x: {_verdict(ok)}; sigma {sigma:g}, target {target:g} %: {rec['followers']} "
        f"followers, d = {rec['d']:g}, t_s = {rec['ts']:g}; predicted {r['predicted_median_pct']:.3g} %, "
        f"measured {r['measured_median_pct']:.3g} %"
    )
    return row("sensing", f"design --check {name}: measured / predicted", ratio, "x", note=note)


def bench_design_check() -> list[Row]:
    """``design --check`` on three golden potentials and on the tests' x*y: measured / predicted median error
    of the recommendation (the target: within 1.5x either way)."""
    from geoswarm.codegen.folder import write_generated
    from geoswarm.codegen.potential import Potential

    rows = []
    for name, params, sigma, target in DESIGNS:
        with golden_copy(name) as folder:
            rows.append(_design_row(folder, params, sigma, target, name))
    expr, sigma, target = TEST_POTENTIAL
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "xy"
        write_generated(Potential.parse(expr, ["x", "y"], {}, name="xy"), folder)
        rows.append(_design_row(folder, [], sigma, target, expr))
    return rows


def bench_sensing() -> list[Row]:
    """The jet on the paper's run at three noise levels, its cost at six, then design --check on four
    potentials."""
    return bench_jet_paper() + bench_jet_cost() + bench_design_check()
