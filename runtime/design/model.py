"""The error model of ``design`` (docs/design.md): a candidate's lattice, the jet's predicted error on its
noise-free samples, and what the jet measures on the same lattice with the declared noise added.

Both sides read the lattice ``run_swarm`` builds (cheap at these sizes) and the surface z = F(x, y) of the
generated ``potential``; noise: N(0, S²) on the chart x and y, the height read at the measured chart point,
plus N(0, H²) (the jet's ``surface`` model; H = 0 is on-surface noise, H > 0 off-surface). One run is the
run's own jet, the lattice jet (sensing/lattice_jet.py); a region's passes are pooled for the PCA jet at the
region's cells (jet_curvature), as ``map`` does.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.special import ndtr

from geoswarm.codegen.errors import InputError
from geoswarm.runtime.backends import Backend
from geoswarm.runtime.backends.source import RowFunction, potential_function
from geoswarm.runtime.maps import Region
from geoswarm.runtime.sensing import JetEstimate, jet_curvature, select
from geoswarm.runtime.sensing.jet import SHARE_BIAS
from geoswarm.runtime.sensing.lattice_jet import lattice_fit, lattice_jet
from geoswarm.runtime.swarm import SwarmConfig, run_swarm
from geoswarm.runtime.swarm.config import PAD
from geoswarm.runtime.swarm.estimators import position_noise

MODEL = "surface"  # simulate's noise: the height is read at the measured chart point (docs/swarm.md)
K_FRACTION = 0.01  # points with |K| below 1 % of max|K| carry no relative error (rule iii of docs/swarm.md)
MAX_QUERIES = 1000  # the prediction's queries, strided over the lattice: the median needs no more
GRID = 40  # a region's chart queries: the centres of GRID × GRID cells
BISECTIONS = 80
SHARE = 0.25  # the jet's cell side for shared centre jets, in radii (its default)


@dataclass(frozen=True)
class Layout:
    """What a candidate runs: its swarm runs (one, or a map's passes), the region whose cells are queried
    (None: the run's own measured points are), the declared noise (chart S, height H), and the jet's radius,
    degree and centre sharing (None: the jet chooses R and D itself)."""

    runs: tuple[SwarmConfig, ...]
    sigma_pos: float
    sigma_height: float
    region: Region | None = None
    radius: float | None = None
    degree: int | None = None
    share: float = SHARE

    @property
    def communications(self) -> int:
        """Agents × communication times, summed over the runs: (N + 1)·(J + 1) each."""
        return sum((r.followers + 1) * (r.steps + 1) for r in self.runs)


@dataclass(frozen=True)
class Prediction:
    """The predicted median relative error (%) of a candidate, the jet's radius, degree and centre sharing
    it is predicted for (what ``--check`` runs), and the points it is taken over."""

    median_pct: float
    radius: float
    degree: int
    points: int
    share: float = SHARE


@dataclass(frozen=True)
class Measurement:
    """The measured median relative error (%) with the declared noise, the calibration (share of kept points
    within 2E), the jet's radius and degree, the points kept, and the median error bar 100·E/|K| (%)."""

    median_pct: float
    calibration: float
    radius: float
    degree: int
    points: int
    error_bar_pct: float = float("nan")


def surface(lib: Backend, params: list[float]) -> RowFunction:
    """F of the folder's graph potential as a row evaluator; refused for a general metric."""
    F = potential_function(lib.manifest, params, lib)
    if F is None:
        raise InputError(f"design needs a graph potential F(x, y); {lib.manifest.name} is a general metric")
    return F


def lattice(lib: Backend, run: SwarmConfig) -> tuple[np.ndarray, np.ndarray]:
    """The true chart positions [M, 2] of a run's lattice (times × agents, flattened) and K there."""
    result = run_swarm(lib, replace(run, noise_pos=0.0, noise_height=0.0), mask=False)
    return result.arrays["x"].reshape(-1, 2), result.arrays["K"].ravel()


def measured(F: RowFunction, x: np.ndarray, run: SwarmConfig) -> np.ndarray:
    """The measured points [M, 3] of a run's true positions x: the run's own noise (``position_noise`` with
    its seed, padded time k drawing from (seed, k) as in ``simulate``), the height read at the measured chart
    point plus the height's noise."""
    times, agents = run.steps + 1, run.followers + 1
    noise = position_noise((times + 2 * PAD, agents), 0, run.noise_pos, run.noise_seed, run.sigma_height)
    n = noise[PAD : PAD + times].reshape(-1, 3)
    xs = x + n[:, :2]
    return np.column_stack([xs, F(xs) + n[:, 2]])


def _points(lib: Backend, layout: Layout, noisy: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pooled samples [M, 3], the queries ([Q, 3] the samples themselves, [Q, 2] a region's cells) and
    the exact K at the queries (at the true point of a measured query)."""
    F = surface(lib, layout.runs[0].params)
    parts, Ks = [], []
    for run in layout.runs:
        x, K = lattice(lib, run)
        parts.append(measured(F, x, run) if noisy else np.column_stack([x, F(x)]))
        Ks.append(K)
    samples = np.concatenate(parts)
    if layout.region is None:
        return samples, samples, np.concatenate(Ks)
    xs, ys = layout.region.grid(GRID)
    cells = np.column_stack([a.ravel() for a in np.meshgrid(xs, ys)])
    return samples, cells, lib.call("gaussian_curvature", cells, layout.runs[0].params)[:, 0]


def kept(K: np.ndarray) -> np.ndarray:
    """The points that carry a relative error: finite K with |K| ≥ 1 % of max|K|."""
    ok = np.isfinite(K)
    return np.asarray(ok & (np.abs(K) >= K_FRACTION * np.max(np.abs(K[ok]), initial=0.0)))


def median_error(bias: np.ndarray, std: np.ndarray, K: np.ndarray) -> float:
    """The median of |e_i| / |K_i| pooled over the points when e_i ~ N(b_i, s_i²): the m with
    mean_i P(|e_i| ≤ m |K_i|) = 1/2, by bisection. A point without an estimate (NaN) never counts as within;
    inf when half the points have none. With s = 0 it is the median of |b_i| / |K_i|; with b = 0, the
    median over points of 0.6745·s_i / |K_i| when all are alike."""
    b, s, k = np.abs(bias), np.asarray(std, dtype=float), np.abs(K)
    ok = np.isfinite(b) & np.isfinite(s)
    if 2 * ok.sum() < len(k) or not len(k):
        return float("inf")
    b, s, k, share = b[ok], s[ok], k[ok], ok.mean()

    def within(m: float) -> float:
        lo, hi = (-m * k - b), (m * k - b)
        with np.errstate(divide="ignore", invalid="ignore"):
            p = np.where(s > 0, ndtr(hi / s) - ndtr(lo / s), (b <= m * k).astype(float))
        return float(share * np.mean(p))

    lo, hi = 0.0, float(np.max((b + 8 * s) / k))
    if within(hi) < 0.5:
        return float("inf")
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if within(mid) < 0.5 else (lo, mid)
    return hi


def _stride(n: int) -> slice:
    return slice(None, None, max(1, -(-n // MAX_QUERIES)))


def predict(lib: Backend, layout: Layout) -> Prediction:
    """The jet's error model on the layout's noise-free samples: bias b̂ = K_D − K_{D+2} from the next-order
    fit, std from the least-squares covariance with the declared σ and the sampling, and the predicted median
    relative error :func:`median_error` over the kept queries. One run: the lattice jet's
    (:func:`_predict_run`); a region's passes: the pooled PCA jet's (:func:`predict_pooled`)."""
    if layout.region is None and len(layout.runs) == 1:
        return _predict_run(lib, layout)
    return predict_pooled(lib, layout)


def predict_pooled(lib: Backend, layout: Layout) -> Prediction:
    """:func:`predict` for the PCA jet (jet_curvature) on the layout's pooled samples, at the region's cells
    (or at most MAX_QUERIES of the runs' points, evenly strided).

    R and D are chosen as the jet would choose them on every kept query (on the same probe rows,
    ``select.probes`` of all of them) but from the noise-free samples, where the bias estimate carries no
    noise; neighbouring queries share centre jets as the jet shares them (in cells half as wide where the
    bias is a visible part of the predicted error).
    The prediction is for that jet: ``--check`` runs it with the same R, D and sharing."""
    samples, at, K = _points(lib, layout, noisy=False)
    ok = kept(K)
    at, K = at[ok], K[ok]
    if not len(at):
        raise InputError("no point of the run has |K| >= 1 % of max|K|: nothing to design for")
    S, H = layout.sigma_pos, layout.sigma_height
    probe = jet_curvature(samples, at[select.probes(len(at))], S, H, model=MODEL)
    R, D = float(probe.radius[0]), int(probe.degree[0])
    b2, var = probe.bias**2, probe.std**2
    fine = np.isfinite(b2) & np.isfinite(var)
    trim = var[fine] <= np.quantile(var[fine], select.TRIM) if fine.any() else fine[fine]
    noise_led = bool(fine.any()) and np.mean(b2[fine][trim]) <= SHARE_BIAS * np.mean(var[fine][trim])
    pick = _stride(len(at)) if layout.region is None else slice(None)
    share = SHARE if noise_led else SHARE / 2  # as the jet shares: finer cells where the bias shows
    est = jet_curvature(samples, at[pick], S, H, radius=R, degree=D, model=MODEL, share=share)
    return Prediction(100 * median_error(est.bias, est.std, K[pick]), R, D, len(K[pick]), share)


def measure(lib: Backend, layout: Layout) -> Measurement:
    """The jet (the layout's R, D and sharing, or its own choice) on the layout's measured samples (the
    declared noise, the runs' seeds) at every kept query: the median relative error (a query without an
    estimate counts as an infinite error) and the calibration. One run: the lattice jet on its lattice."""
    if layout.region is None and len(layout.runs) == 1:
        pts, K = _run_lattice(lib, layout.runs[0], noisy=True)
        S, H = layout.sigma_pos, layout.sigma_height
        est = lattice_jet(pts, S, H, layout.radius, layout.degree, MODEL)
        ok = kept(K.ravel())
        est = JetEstimate(*(np.ravel(getattr(est, f))[ok] for f in JetEstimate.__dataclass_fields__))
        K = K.ravel()[ok]
    else:
        samples, at, K = _points(lib, layout, noisy=True)
        ok = kept(K)
        est = _jet(samples, at[ok], layout)
        K = K[ok]
    err = np.where(np.isfinite(est.K), np.abs(est.K - K) / np.abs(K), np.inf)
    fine = np.isfinite(est.K) & np.isfinite(est.E)
    cal = float(np.mean(np.abs(est.K[fine] - K[fine]) <= 2 * est.E[fine])) if fine.any() else float("nan")
    bar = 100 * float(np.median(est.E[fine] / np.abs(K[fine]))) if fine.any() else float("nan")
    return Measurement(100 * float(np.median(err)), cal, float(est.radius[0]), int(est.degree[0]), int(ok.sum()), bar)


def _run_lattice(lib: Backend, run: SwarmConfig, noisy: bool) -> tuple[np.ndarray, np.ndarray]:
    """A run's samples as its lattice [times, agents, 3] (measured with the run's noise, or exact) and K."""
    F = surface(lib, run.params)
    x, K = lattice(lib, run)
    pts = measured(F, x, run) if noisy else np.column_stack([x, F(x)])
    shape = (run.steps + 1, run.followers + 1)
    return pts.reshape(*shape, 3), K.reshape(shape)


def _predict_run(lib: Backend, layout: Layout) -> Prediction:
    """:func:`predict` for one run: the lattice jet on the noise-free lattice with the declared noise chooses R
    and D (its bias estimates carry no noise there: ``exact``) and gives each point's signed bias b̂ = K_D − K_{D+2}
    and std; the median over the kept points as :func:`median_error`. Every point has its own window
    (``share`` 0)."""
    pts, K = _run_lattice(lib, layout.runs[0], noisy=False)
    lf = lattice_fit(pts, layout.sigma_pos, layout.sigma_height, model=MODEL, exact=True)
    ok = kept(K.ravel())
    if not ok.any():
        raise InputError("no point of the run has |K| >= 1 % of max|K|: nothing to design for")
    f = lf.fit
    bias, std, Ks = f.bias.ravel()[ok], np.sqrt(f.var).ravel()[ok], K.ravel()[ok]
    return Prediction(100 * median_error(bias, std, Ks), lf.radius, lf.degree, int(ok.sum()), 0.0)


def _jet(samples: np.ndarray, at: np.ndarray, layout: Layout) -> JetEstimate:
    if not len(at):
        raise InputError("no point of the run has |K| >= 1 % of max|K|: nothing to design for")
    S, H = layout.sigma_pos, layout.sigma_height
    return jet_curvature(samples, at, S, H, layout.radius, layout.degree, MODEL, layout.share)
