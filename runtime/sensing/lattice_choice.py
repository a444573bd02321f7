"""The lattice jet's run-wide choices: the window's radius R and the degree D from the declared noise, and the
plan a run is filtered with (docs/sensing.md, "The jet on a run's lattice"; the filters are lattice_jet's).

The filters' module imports this one at its top (its entry points plan before they filter), so the filter's
names this one uses are imported where they are used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geoswarm.codegen.errors import InputError

from . import select
from .fit import EPS
from .jet import DEGREES, MODELS, ROUNDOFF


def spacings(points: np.ndarray) -> tuple[float, float]:
    """The median 3-D distance between neighbours along the agents (axis 1) and along the times (axis 0)."""
    from .lattice_jet import WINDOW_VALUES

    nj, ni = points.shape[:2]
    per = max(1, WINDOW_VALUES // (3 * ni))  # the differences by blocks of rows: a run's lattice is 10⁷ points
    h = []
    for ax in (1, 0):
        dist = np.empty((nj, ni - 1) if ax == 1 else (nj - 1, ni))
        for r0 in range(0, len(dist), per):
            r1 = min(len(dist), r0 + per)
            dist[r0:r1] = np.linalg.norm(np.diff(points[r0 : r1 + (ax == 0)], axis=ax), axis=-1)
        h.append(float(np.nanmedian(dist)))
    return h[0], h[1]


def halves_of(R: float, h: tuple[float, float], shape: tuple[int, ...]) -> tuple[int, int] | None:
    """The window half-widths (agents, times) of a radius R in chart units on lattice spacings h: R / h per
    axis, at least MIN_HALF, at most what the lattice holds; None when the lattice is narrower than that."""
    from .lattice_jet import MIN_HALF

    out = []
    for hk, n in zip(h, (shape[1], shape[0]), strict=True):
        top = (n - 1) // 2
        if top < MIN_HALF:
            return None
        out.append(int(np.clip(round(R / hk) if hk > 0 else MIN_HALF, MIN_HALF, top)))
    return out[0], out[1]


def probes(shape: tuple[int, ...], halves: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The (j, i) of select.probes of the lattice points whose window is centred on them: the shifted windows
    of the edge bands carry more bias and would decide for the interior, where most points are."""
    a, b = halves
    inner = (shape[0] - 2 * b, shape[1] - 2 * a)
    jj, ii = np.divmod(select.probes(inner[0] * inner[1]), inner[1])
    return jj + b, ii + a


def _relative(K: np.ndarray) -> np.ndarray:
    """1 / |K̂| per probe, |K̂| floored at the probes' median: the choice weighs relative errors, as the
    median relative error it is judged by (an absolute MSE is decided by the points of largest |K|, and a
    relative one by those nearest K = 0)."""
    mag = np.abs(K)
    floor = float(np.nanmedian(mag)) if np.isfinite(mag).any() else 1.0
    return np.asarray(1.0 / np.maximum(mag, floor if floor > 0 else 1.0))


def choose(
    points: np.ndarray,
    noise: tuple[float, float, str],
    radius: float | None = None,
    degree: int | None = None,
    exact: bool = False,
) -> select.Choice | None:
    """The window (its radius) and degree of least predicted bias² + variance on the :func:`probes` of each
    window (select.predicted_mse), over the radii select.LADDER × the mean lattice spacing (ascending, each
    degree of DEGREES walked two steps past its best), each probe's error relative to its |K̂| (:func:`_relative`),
    a bias its noise hides bounded by a larger radius's (:func:`_hidden_bias`); a given ``radius`` or ``degree``
    is kept. ``exact``: the points carry no noise (``design``'s model), so
    the bias estimates carry none either and their declared variance is not subtracted. None when the
    lattice is too small for any window."""
    from .lattice_jet import fixed

    h = spacings(points)
    degrees = DEGREES if degree is None else (degree,)
    radii = np.array([radius]) if radius is not None else select.LADDER * float(np.sqrt(h[0] * h[1]))
    mse = np.full((len(radii), len(degrees)), np.nan)
    parts = np.full((len(radii), len(degrees), 2), np.nan)
    seen_bias = np.full((len(radii), len(degrees), 2), np.nan)  # mean b̂² − Var b̂ and mean Var b̂ (:func:`_seen`)
    seen: set[tuple[int, int]] = set()
    for k, R in enumerate(radii):
        halves = halves_of(R, h, points.shape)
        if halves is None:
            return None
        if halves in seen:
            continue  # the window did not grow (capped by the lattice)
        # a degree is walked two radii past its best, then left
        alive = [
            m for m in range(len(degrees)) if not (np.isfinite(mse[:k, m]).any() and k >= np.nanargmin(mse[:k, m]) + 3)
        ]
        if not alive:
            break
        seen.add(halves)
        jj, ii = probes(points.shape, halves)
        for m, f in zip(alive, fixed(points, jj, ii, halves, tuple(degrees[m] for m in alive), noise), strict=True):
            scale = _relative(f.K)
            var_bias = 0.0 * f.var_bias if exact else f.var_bias * scale**2
            parts[k, m] = select.predicted_mse(f.K * scale, f.bias * scale, f.var * scale**2, var_bias)
            seen_bias[k, m] = _seen(f.K * scale, f.bias * scale, f.var * scale**2, f.var_bias * scale**2)
            mse[k, m] = parts[k, m].sum()
    if not exact:  # exact bias estimates hide nothing
        _hidden_bias(parts, seen_bias, radii, degrees)
        mse = parts.sum(axis=2)
    finite = np.isfinite(mse).any()
    best = np.unravel_index(np.nanargmin(mse), mse.shape) if finite else (0, len(degrees) - 1)
    b2, var = parts[best[0], best[1]]
    return select.Choice(float(radii[best[0]]), int(degrees[best[1]]), radii, degrees, mse, float(b2), float(var))


def _seen(K: np.ndarray, bias: np.ndarray, var: np.ndarray, var_bias: np.ndarray) -> tuple[float, float]:
    """The probes' mean b̂² − Var b̂ and mean Var b̂, unfloored, over select.predicted_mse's probes (NaN where
    it has too few): a bias is resolved where the first exceeds the second (b̂ at least twice its noise)."""
    ok = np.isfinite(K) & np.isfinite(var) & np.isfinite(bias)
    if ok.sum() < max(4, 0.5 * len(K)):
        return float("nan"), float("nan")
    keep = var[ok] <= np.quantile(var[ok], select.TRIM)
    return float(np.mean((bias[ok] ** 2 - var_bias[ok])[keep])), float(np.mean(var_bias[ok][keep]))


def _hidden_bias(parts: np.ndarray, seen: np.ndarray, radii: np.ndarray, degrees: tuple[int, ...]) -> None:
    """Raise, in place, the predicted bias² ``parts[k, m, 0]`` of each candidate whose bias its noise hides
    (:func:`_seen`) to the nearest larger radius's resolved bias² scaled down by the fit's order: K_D's bias
    grows as R^(2·⌊D/2⌋) (a centred window's odd terms add nothing at its centre). Without it, where every
    probe shares one wide window, their mean b̂² − Var b̂ is one draw of the bias estimate's noise, and the
    least predicted MSE picks the window whose bias read low, where E under-covers (docs/sensing.md,
    "Calibration on hypothesis-drawn potentials")."""
    for m, D in enumerate(degrees):
        resolved = [j for j in range(len(radii)) if np.isfinite(seen[j, m, 0]) and seen[j, m, 0] > seen[j, m, 1]]
        for k in range(len(radii)):
            if not np.isfinite(seen[k, m, 0]) or seen[k, m, 0] > seen[k, m, 1]:
                continue  # not weighed, or its own bias is resolved
            larger = [j for j in resolved if j > k]
            if larger:
                j = larger[0]
                floor = seen[j, m, 0] * (radii[k] / radii[j]) ** (4 * (D // 2))
                parts[k, m, 0] = max(parts[k, m, 0], floor)


def _check(
    points: np.ndarray, sigmas: tuple[float, float], radius: float | None, degree: int | None, model: str
) -> None:
    """Refuse inputs no lattice jet can use, in one line each."""
    if points.ndim != 3 or points.shape[2] != 3:
        raise InputError(f"points must be a (times, agents, 3) lattice of measured points (got shape {points.shape})")
    for name, s in zip(("sigma_pos", "sigma_height"), sigmas, strict=True):
        if not (np.isfinite(s) and s >= 0):
            raise InputError(f"{name} must be a finite number >= 0 (got {s})", param=name)
    if radius is not None and not (np.isfinite(radius) and radius > 0):
        raise InputError(f"jet radius must be a finite number > 0 (got {radius})", param="jet_radius")
    if degree is not None and degree not in DEGREES:
        raise InputError(f"jet degree must be one of {', '.join(map(str, DEGREES))} (got {degree})", param="jet_degree")
    if model not in MODELS:
        raise InputError(f"noise model must be one of {', '.join(MODELS)} (got {model!r})", param="noise_model")


@dataclass(frozen=True)
class Plan:
    """The run-wide choices of a lattice jet: the window's half-widths (None: the lattice is too small),
    the radius R and degree D, and the noise (S, H, model) with the round-off floor."""

    halves: tuple[int, int] | None
    radius: float | None
    degree: int | None
    noise: tuple[float, float, str]


def plan(
    points: np.ndarray,
    sigma_pos: float,
    sigma_height: float | None = None,
    radius: float | None = None,
    degree: int | None = None,
    model: str = "ambient",
    exact: bool = False,
) -> Plan:
    """The window and degree of :func:`lattice_fit` on ``points`` (its arguments), chosen once for the whole
    lattice (:func:`choose` unless both are given); raises InputError on unusable input."""
    H = sigma_pos if sigma_height is None else sigma_height
    _check(points, (sigma_pos, H), radius, degree, model)
    floor = ROUNDOFF * EPS * (1.0 + float(np.nanmax(np.abs(points), initial=0.0)))
    noise = (float(np.hypot(sigma_pos, floor)), float(np.hypot(H, floor)), model)
    R, D = radius, degree
    if R is None or D is None:
        c = choose(points, noise, radius, degree, exact)
        R, D = (c.radius, c.degree) if c is not None else (radius, degree)
    halves = None if R is None or D is None else halves_of(R, spacings(points), points.shape)
    return Plan(halves, R, D, noise)
