"""The jet's plan: the (R, D) and centre sharing chosen once for every query of a call (docs/sensing.md,
"Refining R across radii"), the coarse choice refined by the bias measured across radii. After the plan each
query's K and E depend on the samples and on that query alone."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from . import fit, jet, select

if TYPE_CHECKING:  # SciPy's k-d tree loads only when a plan is made (a run's lattice jet never needs it)
    from .neighbours import Neighbours

# A refined (R, D) halves its cells only where its bias² exceeds its variance: at the least bias² + variance
# the bias² is ~3/4 of the variance by construction, and cells a quarter of R wide were measured as accurate
# there (docs/sensing.md)
SHARE_BIAS_FINE = 1.0
COVER_STRIDE = 1000  # strided queries (besides the outermost) a refined radius must keep covered


@dataclass(frozen=True)
class JetPlan:
    """The (R, D) and centre sharing a jet uses on every query (:func:`plan`), the predicted mean bias² and
    variance at that R over the probes, and the coarse choice it refined (``coarse``: jet.choose's)."""

    radius: float
    degree: int
    share: float
    bias2: float
    var: float
    coarse: select.Choice | None = None


def refine(
    nb: Neighbours,
    at: np.ndarray,
    coarse: select.Choice,
    noise: tuple[float, float, str],
    floor: float,
    h: float,
    degrees: tuple[int, ...] = jet.DEGREES,
) -> tuple[float, int, float, float]:
    """(R, D) on the fine ladder around the coarse choice (select.FINE × its radius, every degree of
    ``degrees``, each probe of select.FINE_PROBES on a ball of its own) of least predicted β_D²R^(2p) +
    mean Var K, β_D² from the differences across radii (select.cross_radius_bias); returns (R, D, bias²,
    var) there. The coarse choice stands where no degree has a usable pair of radii."""
    radii = coarse.radius * select.FINE
    radii = radii[[select.usable(R, h, min(degrees), len(nb.samples)) for R in radii]]
    probes = at[np.unique(np.linspace(0, len(at) - 1, min(select.FINE_PROBES, len(at))).astype(int))]
    noisy = (float(np.hypot(noise[0], floor)), float(np.hypot(noise[1], floor)), noise[2])
    K = np.full((len(degrees), len(radii), len(probes)), np.nan)
    var = np.full_like(K, np.nan)
    for k, R in enumerate(radii):
        use = [j for j, D in enumerate(degrees) if select.usable(R, h, D, len(nb.samples))]
        if use:
            for j, f in zip(use, jet.probe(nb, probes, float(R), tuple(degrees[j] for j in use), noisy), strict=True):
                K[j, k], var[j, k] = f.K, f.var
    best = (coarse.radius, coarse.degree, coarse.bias2, coarse.var)
    mse = np.inf
    for j, D in enumerate(degrees):
        rows = np.nonzero(np.isfinite(K[j]).any(axis=1))[0]
        fine = np.all(np.isfinite(K[j, rows]) & np.isfinite(var[j, rows]), axis=0)
        if len(rows) <= select.FINE_GAP or fine.sum() < 8:
            continue
        # the TRIM share of probes with the smallest variance: edge points, with half a ball, would decide
        keep = fine & (var[j, rows[0]] <= np.quantile(var[j, rows[0]][fine], select.TRIM))
        beta2 = select.cross_radius_bias(radii[rows], K[j][rows][:, keep], var[j][rows][:, keep], select.bias_power(D))
        if not np.isfinite(beta2):
            continue
        b2 = beta2 * radii[rows] ** (2 * select.bias_power(D))
        v = np.mean(var[j][rows][:, keep], axis=1)
        m = int(np.argmin(np.where(_covers(nb, at, radii[rows], coarse.radius, D), b2 + v, np.inf)))
        if b2[m] + v[m] < mse:
            mse, best = b2[m] + v[m], (float(radii[rows[m]]), D, float(b2[m]), float(v[m]))
    return best


def _covers(nb: Neighbours, at: np.ndarray, radii: np.ndarray, R0: float, D: int) -> np.ndarray:
    """Whether each radius leaves no more queries without enough samples for the jet and its bias jet than
    R0 does, counted on the outermost queries (a smaller ball drops a map's corner cells first, where no
    probe sits) and COVER_STRIDE more, evenly strided."""
    xy = at[:, :2]
    rim = np.any((xy == xy.min(axis=0)) | (xy == xy.max(axis=0)), axis=1)  # the outermost queries, and a stride
    check = at[rim | (np.arange(len(at)) % max(1, len(at) // COVER_STRIDE) == 0)]
    need = fit.n_terms(D + jet.BIAS_STEP)
    lost0 = int(np.sum(nb.counts(check, R0) < need)) if np.any(radii < R0) else 0
    return np.array([R >= R0 or int(np.sum(nb.counts(check, float(R)) < need)) <= lost0 for R in radii])


def plan(
    samples: np.ndarray,
    at: np.ndarray,
    sigma_pos: float,
    sigma_height: float | None = None,
    radius: float | None = None,
    degree: int | None = None,
    model: str = "ambient",
    share: float = 0.25,
) -> JetPlan:
    """The (R, D) and sharing for jet.jet_curvature on these samples and queries, chosen once for every
    query: jet.choose's coarse (R, D), then (R, D) refined on a finer ladder of radii around it by the
    bias measured across radii (:func:`refine`) unless the radius is given; a given ``radius`` or ``degree``
    is kept. The sharing is ``share``, halved where the predicted bias² exceeds SHARE_BIAS of the variance
    (SHARE_BIAS_FINE for a refined choice). Given to jet.jet_curvature (radius, degree, share), every
    query's K and E depend on the samples and on that query alone: a map may split its queries into chunks
    after planning on all of them. Raises InputError on unusable input."""
    samples, at = np.asarray(samples, dtype=float), np.asarray(at, dtype=float)
    H = sigma_pos if sigma_height is None else sigma_height
    jet.check_input(samples, at, (sigma_pos, H), radius, degree, model)
    from .neighbours import Neighbours

    nb = Neighbours(samples, chart=at.shape[1] == 2)
    floor = jet.ROUNDOFF * fit.EPS * (1.0 + float(np.max(np.abs(samples), initial=0.0)))
    noise = (float(sigma_pos), float(H), model)
    if radius is not None and degree is not None:
        return JetPlan(float(radius), int(degree), share, float("nan"), float("nan"))
    h = select.spacing(samples, nb.chart)
    c = jet.choose(nb, at, noise, floor, radius, degree, h=h)
    R, D, b2, var = c.radius, c.degree, c.bias2, c.var
    limit = jet.SHARE_BIAS
    if radius is None:
        R, D, b2, var = refine(nb, at, c, noise, floor, h, jet.DEGREES if degree is None else (degree,))
        limit = SHARE_BIAS_FINE
    if not b2 <= limit * var:
        share = share / 2  # off-centre jets are more biased: finer cells
    return JetPlan(float(R), int(D), share, float(b2), float(var), c)
