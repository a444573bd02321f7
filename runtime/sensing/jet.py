"""``jet``: Gaussian curvature from measured samples by osculating jets (Cazals & Pouget; CGAL's
``Monge_via_jet_fitting``), with its own error bar (docs/sensing.md).

A pure function of the measured samples: nothing here knows the field, the swarm or the generated code.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from geoswarm.codegen.errors import InputError

from . import fit, select
from . import share as sharing
from .centres import evaluate
from .centres import fit_centres as centres_fit

if TYPE_CHECKING:  # the k-d tree's SciPy import stays off the lattice jet's path (a run's start-up)
    from .neighbours import Neighbours

MODELS = ("ambient", "surface")
DEGREES = (2, 3, 4)
# The bias of a degree-D jet from the jet of degree D + 2: on a ball symmetric about the point, the odd terms
# of degree D + 1 barely bias the even second derivatives, and a D + 1 jet would miss the even D + 2 terms.
BIAS_STEP = 2
ROUNDOFF = 16.0  # the round-off floor: ROUNDOFF·eps·(1 + max|x|) of noise on every coordinate (docs/sensing.md)
SHARE_CELLS = 2.0  # queries share centre jets only in cells at least two sample spacings wide (fewer centres
SHARE_DEGREE = 3  # than queries), and only a jet whose K varies over the ball (a quadric's K is one number),
SHARE_BIAS = 0.02  # in cells half as wide when the chosen (R, D)'s predicted bias² exceeds 2 % of its variance


@dataclass(frozen=True)
class JetEstimate:
    """K at each query point [Q] with its error bar E = √(bias² + std²) and its parts, the radius and degree of
    the jet and the samples in its ball; NaN (``n_samples`` still counted) where a ball holds too few samples
    for the jet and its bias jet."""

    K: np.ndarray
    E: np.ndarray
    bias: np.ndarray
    std: np.ndarray
    radius: np.ndarray
    degree: np.ndarray
    n_samples: np.ndarray


@dataclass(frozen=True)
class FixedFit:
    """One (R, D) on every query: K, the signed bias estimate K_D − K_{D+2}, the variance of K_D, the variance
    of that bias estimate (its noise), and the samples per ball."""

    K: np.ndarray
    bias: np.ndarray
    var: np.ndarray
    var_bias: np.ndarray
    n: np.ndarray


Progress = Callable[[int, int], None]  # progress(done, total) as a jet's fits advance

EVAL_BLOCK = 4096  # (query, centre) pairs evaluated per batch: the gathered [n, 28, 28] matrices stay ~25 MB


def fixed_fit(
    nb: Neighbours,
    at: np.ndarray,
    R: float,
    D: int,
    noise: tuple[float, float, str],
    floor: float,
    share: float = 0.0,
    progress: Progress | None = None,
) -> FixedFit:
    """K and its error parts at one radius and degree at every query ``at``: jets fitted on the balls of the
    centres of a grid of cells of side share·R and blended bilinearly at each query from its four centres
    (share.corners; 0: every query its own ball). ``floor`` is the round-off noise added in quadrature to the
    declared noise; ``progress(done, total)`` is told of the balls fitted, then the queries evaluated."""
    sigma_pos, sigma_height, model = noise
    noisy = (float(np.hypot(sigma_pos, floor)), float(np.hypot(sigma_height, floor)), model)
    centres, which, w = sharing.corners(at, share * R)
    tick = progress or (lambda done, total: None)
    if which.shape[1] == 1:
        return _own_balls(nb, at, R, D, noisy, tick)
    total = len(centres) + 2 * len(at)
    n_c = np.zeros(len(centres), dtype=int)
    fits, kept = [], []
    for rows, pts, valid, origin in nb.chunks(centres, R):
        cnt = valid.sum(axis=1)
        n_c[rows] = cnt
        ok = cnt >= fit.n_terms(D + BIAS_STEP)
        if ok.any():
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                (cf,) = centres_fit(pts[ok], valid[ok], origin[ok], R, (D,), noisy)
            fits.append(cf)
            kept.append(rows[ok])
        tick(int(rows[-1]) + 1, total)
    slot = np.full(len(centres), -1)
    parts = np.full((4, *which.shape), np.nan)
    if fits:
        cf = sharing.concat(fits)
        slot[np.concatenate(kept)] = np.arange(len(cf.coef))
        live = slot[which] >= 0
        # K and the bias estimate from every centre around a query, the variances (slowly varying, and the
        # costly part) from its nearest live centre alone
        near = np.argmax(np.where(live, w, -1.0), axis=1)
        for step, (variance, (q, m)) in enumerate(((False, np.nonzero(live)), (True, (np.arange(len(at)), near)))):
            q, m = q[live[q, m]], m[live[q, m]]
            for s in range(0, len(q), EVAL_BLOCK):
                qi, mi = q[s : s + EVAL_BLOCK], m[s : s + EVAL_BLOCK]
                with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                    res = evaluate(cf, slot[which[qi, mi]], at[qi], nb.chart, noisy, variance)
                got = slice(2, 4) if variance else slice(0, 2)
                parts[got, qi, mi] = np.stack(res[got])
                tick(len(centres) + int((step + (s + len(qi)) / len(q)) * len(at)), total)
    tick(total, total)
    K, bias, var, var_bias = sharing.blend(parts, w)
    return FixedFit(K, bias, var, var_bias, n_c[which[np.arange(len(at)), np.argmax(w, axis=1)]])


def _own_balls(
    nb: Neighbours, at: np.ndarray, R: float, D: int, noisy: tuple[float, float, str], tick: Progress
) -> FixedFit:
    """:func:`fixed_fit` with every query on its own ball, evaluated batch by batch (nothing to gather across
    batches)."""
    out = np.full((4, len(at)), np.nan)
    n = np.zeros(len(at), dtype=int)
    for rows, pts, valid, origin in nb.chunks(at, R):
        cnt = valid.sum(axis=1)
        n[rows] = cnt
        ok = cnt >= fit.n_terms(D + BIAS_STEP)
        if ok.any():
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                (cf,) = centres_fit(pts[ok], valid[ok], origin[ok], R, (D,), noisy)
                out[:, rows[ok]] = np.stack(evaluate(cf, np.arange(ok.sum()), at[rows[ok]], nb.chart, noisy))
        tick(int(rows[-1]) + 1, len(at))
    K, bias, var, var_bias = out
    return FixedFit(K, bias, var, var_bias, n)


def probe(
    nb: Neighbours, at: np.ndarray, R: float, degrees: tuple[int, ...], noise: tuple[float, float, str]
) -> list[FixedFit]:
    """Every degree's K and error parts at the probe points ``at``, each on its own ball of radius R."""
    out = np.full((len(degrees), 4, len(at)), np.nan)
    n = np.zeros(len(at), dtype=int)
    for rows, pts, valid, origin in nb.chunks(at, R):
        cnt = valid.sum(axis=1)
        n[rows] = cnt
        ok = cnt >= fit.n_terms(max(degrees) + BIAS_STEP)
        if ok.any():
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                fits = centres_fit(pts[ok], valid[ok], origin[ok], R, degrees, noise)
                for j, cf in enumerate(fits):
                    out[j][:, rows[ok]] = np.stack(evaluate(cf, np.arange(ok.sum()), at[rows[ok]], nb.chart, noise))
    return [FixedFit(out[j, 0], out[j, 1], out[j, 2], out[j, 3], n) for j in range(len(degrees))]


def choose(
    nb: Neighbours,
    at: np.ndarray,
    noise: tuple[float, float, str],
    floor: float,
    radius: float | None = None,
    degree: int | None = None,
    h: float | None = None,
) -> select.Choice:
    """The (R, D) of least predicted bias² + variance on the probe points (select.predicted_mse), over the
    ladder of radii (ascending, stopped two steps past the best) and DEGREES; a given ``radius`` or
    ``degree`` is kept and only the other one chosen; ``h``: the sample spacing when already known."""
    h = select.spacing(nb.samples, nb.chart) if h is None else h
    degrees = DEGREES if degree is None else (degree,)
    radii = np.array([radius]) if radius is not None else select.LADDER * h
    probes = at[select.probes(len(at))]
    noisy = (float(np.hypot(noise[0], floor)), float(np.hypot(noise[1], floor)), noise[2])
    mse = np.full((len(radii), len(degrees)), np.nan)
    parts = np.full((len(radii), len(degrees), 2), np.nan)
    for i, R in enumerate(radii):
        use = [j for j, D in enumerate(degrees) if radius is not None or select.usable(R, h, D, len(nb.samples))]
        if not use:
            continue
        fits = probe(nb, probes, R, tuple(degrees[j] for j in use), noisy)
        for j, f in zip(use, fits, strict=True):
            parts[i, j] = select.predicted_mse(f.K, f.bias, f.var, f.var_bias)
            mse[i, j] = parts[i, j].sum()
        seen = np.isfinite(mse[: i + 1]).any(axis=0)
        if seen.all() and i >= max(np.nanargmin(mse[: i + 1, j]) for j in range(len(degrees))) + 2:
            break
    best = (len(radii) - 1, 0) if not np.isfinite(mse).any() else np.unravel_index(np.nanargmin(mse), mse.shape)
    b2, var = parts[best[0], best[1]]
    return select.Choice(float(radii[best[0]]), int(degrees[best[1]]), radii, degrees, mse, float(b2), float(var))


def check_input(
    samples: np.ndarray,
    at: np.ndarray,
    sigmas: tuple[float, float],
    radius: float | None,
    degree: int | None,
    model: str,
) -> None:
    """Refuse inputs no jet can use, in one line each."""
    if samples.ndim != 2 or samples.shape[1] != 3:
        raise InputError(f"samples must be an (M, 3) array of measured points (got shape {samples.shape})")
    if at.ndim != 2 or at.shape[1] not in (2, 3):
        raise InputError(f"at must be a (Q, 3) or (Q, 2) array of query points (got shape {at.shape})")
    if not (np.all(np.isfinite(samples)) and np.all(np.isfinite(at))):
        raise InputError("samples and query points must be finite")
    for name, s in zip(("sigma_pos", "sigma_height"), sigmas, strict=True):
        if not (np.isfinite(s) and s >= 0):
            raise InputError(f"{name} must be a finite number >= 0 (got {s})", param=name)
    if radius is not None and not (np.isfinite(radius) and radius > 0):
        raise InputError(f"jet radius must be a finite number > 0 (got {radius})", param="jet_radius")
    if degree is not None and degree not in DEGREES:
        raise InputError(f"jet degree must be one of {', '.join(map(str, DEGREES))} (got {degree})", param="jet_degree")
    if model not in MODELS:
        raise InputError(f"noise model must be one of {', '.join(MODELS)} (got {model!r})", param="noise_model")


def jet_curvature(
    samples: np.ndarray,
    at: np.ndarray,
    sigma_pos: float,
    sigma_height: float | None = None,
    radius: float | None = None,
    degree: int | None = None,
    model: str = "ambient",
    share: float = 0.25,
    progress: Progress | None = None,
) -> JetEstimate:
    """K at every query point ``at`` ([Q, 3] measured points, or [Q, 2] chart points: K of the fitted surface
    above them) from the measured ``samples`` [M, 3] (x, y, height) within the jet's radius, with its error
    bar. The noise: std ``sigma_pos`` on x and y, ``sigma_height`` (default: sigma_pos) on the height;
    ``model="ambient"`` perturbs the three coordinates independently, ``"surface"`` reads the height at the
    perturbed chart point (a map's passes), so that chart noise slides a sample along the surface. R and D
    are chosen from the noise (:func:`choose`) unless given. For D ≥ 3, when a cell of side share·R (half
    that where the bias is a visible part of the predicted error) spans at least SHARE_CELLS sample spacings,
    the jets are fitted at the centres of a grid of such cells and each query blends its four centres'
    (0: every query fits its own ball). ``progress(done, total)``, when given, is called as the fits advance
    (units: balls fitted, then queries evaluated; ``done == total`` at the end). Raises InputError on
    unusable input."""
    samples, at = np.asarray(samples, dtype=float), np.asarray(at, dtype=float)
    H = sigma_pos if sigma_height is None else sigma_height
    check_input(samples, at, (sigma_pos, H), radius, degree, model)
    from .neighbours import Neighbours

    nb = Neighbours(samples, chart=at.shape[1] == 2)
    floor = ROUNDOFF * fit.EPS * (1.0 + float(np.max(np.abs(samples), initial=0.0)))
    noise = (float(sigma_pos), float(H), model)
    R, D = radius, degree
    h = select.spacing(samples, nb.chart)
    if R is None or D is None:
        c = choose(nb, at, noise, floor, radius, degree, h=h)
        R, D = c.radius, c.degree
        if not c.bias2 <= SHARE_BIAS * c.var:
            share = share / 2  # off-centre jets are more biased: finer cells
    if D < SHARE_DEGREE or share * R < SHARE_CELLS * h:
        share = 0.0  # a cell would hold a query or two, or a quadric's K is one number: every query its own ball
    return estimate(fixed_fit(nb, at, R, D, noise, floor, share, progress), float(R), int(D))


def estimate(f: FixedFit, radius: float, degree: int) -> JetEstimate:
    """The estimate of a fit, every jet's (this one's and the lattice jet's): E = √(bias² + std²) with bias²
    from :func:`bias_squared`, the radius and degree repeated per point."""
    bias2 = bias_squared(f.bias, f.var_bias)
    return JetEstimate(
        K=f.K,
        E=np.sqrt(bias2 + f.var),
        bias=np.sqrt(bias2),
        std=np.sqrt(f.var),
        radius=np.full(f.K.shape, radius),
        degree=np.full(f.K.shape, degree),
        n_samples=f.n,
    )


def bias_squared(bias: np.ndarray, var_bias: np.ndarray) -> np.ndarray:
    """The bias² that enters E: the squared bias estimate b̂² = (K_D − K_{D+2})², its own noise Var b̂ inside
    it. Among bars E² = f(b̂, Var b̂) + Var K_D of one point's own estimates this is on the frontier: with
    err = b + n and b̂ = b + m (n and m uncorrelated for nested least-squares fits) and Var b̂ ≈ 3–8 Var K_D
    (the D + 2 jet is the noisier), a smaller f (b̂² − Var b̂, Wiener's b̂⁴/(b̂² + Var b̂)) drops the coverage
    at 2E below 90 % where the bias is 2–5 noise units, a larger one lifts it above 99 % where the bias is
    0; pooling the bias over neighbouring points fails where it varies within the ball (docs/sensing.md,
    "Calibration")."""
    del var_bias  # kept in the signature: every jet passes its bias estimate's noise
    return np.asarray(np.where(np.isfinite(bias), np.asarray(bias, dtype=float) ** 2, np.nan))
