"""``geoswarm design``: the fewest agent-communications whose predicted median error meets the target
(docs/design.md), and with ``check`` the recommendation measured through the engine."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from itertools import groupby
from pathlib import Path
from typing import Any

from geoswarm.codegen.errors import GeoswarmError, InputError
from geoswarm.runtime.backends import Backend, load
from geoswarm.runtime.engine import Run, execute
from geoswarm.runtime.folder import Folder, open_folder
from geoswarm.runtime.maps import MapConfig, Region
from geoswarm.runtime.maps.map import plan
from geoswarm.runtime.progress import bar
from geoswarm.runtime.swarm import SwarmConfig

from .config import PAPER_T, Candidate, DesignConfig, candidates
from .model import MODEL, Layout, Measurement, Prediction, measure, predict


@dataclass(frozen=True)
class Weighed:
    """A candidate with its layout's agent-communications and its prediction."""

    candidate: Candidate
    communications: int
    prediction: Prediction


@dataclass(frozen=True)
class DesignResult:
    """What ``design`` recommends: the candidate, the T and number of runs it implies, its predicted median
    error and communications, the noise and target it was designed for, the jet's radius, degree and centre
    sharing (part of the recommendation: ``--check`` runs that jet), how many candidates were weighed, and
    with ``check`` the measurement."""

    recommended: Candidate
    T: float
    runs: int
    predicted_median_pct: float
    communications: int
    target_pct: float
    noise_pos: float
    noise_height: float
    radius: float
    degree: int
    share: float
    weighed: int
    measured: Measurement | None = None

    def to_json(self) -> dict[str, Any]:
        """``{"recommended": {followers, d, ts[, passes], T, runs}, "predicted_median_pct", "communications",
        ...}`` and with ``--check`` ``"measured_median_pct"``, ``"calibration"`` and ``"ratio"``."""
        rec = {**self.recommended.to_json(), "T": self.T, "runs": self.runs}
        out: dict[str, Any] = {
            "recommended": rec,
            "predicted_median_pct": self.predicted_median_pct,
            "communications": self.communications,
            "target_pct": self.target_pct,
            "noise": {"pos": self.noise_pos, "height": self.noise_height, "model": MODEL},
            "jet": {"radius": self.radius, "degree": self.degree, "share": self.share},
            "candidates_weighed": self.weighed,
        }
        if self.measured is not None:
            m = self.measured
            out["measured_median_pct"] = m.median_pct
            out["calibration"] = m.calibration
            out["ratio"] = m.median_pct / self.predicted_median_pct if self.predicted_median_pct else None
        return out


def layout_of(lib: Backend, cfg: DesignConfig, region: Region | None, c: Candidate) -> Layout:
    """The runs a candidate makes: one run from ``cfg.head`` over T (10 by default), or the passes the map
    plans over ``region`` (T by default the time to cross it); each is checked as ``simulate`` would."""
    S, H = cfg.noise_pos, cfg.sigma_height
    if region is None:
        run = SwarmConfig(
            head=cfg.start,
            followers=c.followers,
            d=c.d,
            ts=c.ts,
            T=PAPER_T if cfg.T is None else cfg.T,
            params=list(cfg.params),
            noise_pos=S,
            noise_height=H,
            noise_seed=cfg.seed,
        )
        run.validate()
        return Layout((run,), S, H)
    mc = MapConfig(
        region=region,
        followers=c.followers,
        d=c.d,
        ts=c.ts,
        T=cfg.T,
        passes=c.passes,
        noise_pos=S,
        noise_height=H,
        seed=cfg.seed,
        params=list(cfg.params),
    )
    return Layout(tuple(plan(lib, mc)), S, H, region)


def search(
    items: Sequence[tuple[Candidate, int]],
    predictor: Callable[[Candidate], Prediction],
    target_pct: float,
    progress: bool = False,
) -> tuple[Weighed, int]:
    """The candidate with the fewest communications whose predicted median error is ≤ ``target_pct`` (among
    equal communications, the least error), and how many were weighed. Candidates are weighed from the
    fewest communications up, and the walk stops at the first group with a feasible one. None feasible:
    an InputError naming the best achievable."""
    ordered = sorted(items, key=lambda item: item[1])
    seen: list[Weighed] = []
    with bar(len(ordered), "design", progress, unit="candidate") as pb:
        for comms, group in groupby(ordered, key=lambda item: item[1]):
            weighed = [Weighed(c, comms, predictor(c)) for c, _ in group]
            pb.update(len(weighed))
            seen += weighed
            fit = [w for w in weighed if w.prediction.median_pct <= target_pct]
            if fit:
                return min(fit, key=lambda w: w.prediction.median_pct), len(seen)
    if not seen:
        raise InputError("design: no candidate to weigh")
    best = min(seen, key=lambda w: (w.prediction.median_pct, w.communications))
    c = best.candidate
    passes = "" if c.passes is None else f", {c.passes} passes"
    raise InputError(
        f"no candidate reaches a median error of {target_pct:g} %: the best achievable is "
        f"{best.prediction.median_pct:.3g} % ({c.followers} followers, d = {c.d:g}, t_s = {c.ts:g}{passes}, "
        f"{best.communications} communications)",
        param="target_pct",
    )


def _layouts(lib: Backend, cfg: DesignConfig, region: Region | None) -> dict[Candidate, Layout]:
    """Every candidate's layout; a candidate its runs refuse (too large, say) is left out, and the first such
    error is raised when every one is."""
    out, first = {}, None
    for c in candidates(region is not None):
        try:
            out[c] = layout_of(lib, cfg, region, c)
        except GeoswarmError as exc:
            first = first or exc
    if not out and first is not None:
        raise first
    return out


def design(
    folder: str | Path | Folder,
    cfg: DesignConfig,
    check: bool = False,
    workers: int | None = 0,
    scheduler: str | None = None,
    progress: bool = True,
) -> DesignResult:
    """Recommend followers, d, t_s (and passes, for ``cfg.region``) for the declared noise and target on the
    folder's graph potential; with ``check``, run the recommendation with the declared noise through the
    engine (serially, on ``workers`` or at ``scheduler``) and measure it."""
    handle = open_folder(folder)
    m = handle.manifest
    if m.dim != 2 or not m.riemannian or m.expression is None:
        raise InputError(f"design needs a graph potential F(x, y); {m.name} is not one")
    cfg.validate()
    region = None if cfg.region is None else Region.parse(cfg.region, handle.manifest.coords)
    lib = load(handle)
    layouts = _layouts(lib, cfg, region)
    items = [(c, lay.communications) for c, lay in layouts.items()]
    best, weighed = search(items, lambda c: predict(lib, layouts[c]), cfg.target_pct, progress)
    p = best.prediction
    chosen = replace(layouts[best.candidate], radius=p.radius, degree=p.degree, share=p.share)
    measured = None
    if check:
        with execute([Run(handle, chosen)], measure, workers, scheduler, libs=[lib]) as done:
            _, outcome = next(iter(done))
        if outcome.value is None:
            raise InputError(f"design --check: {outcome.error}")
        measured = outcome.value
    return DesignResult(
        recommended=best.candidate,
        T=chosen.runs[0].T,
        runs=len(chosen.runs),
        predicted_median_pct=p.median_pct,
        communications=best.communications,
        target_pct=cfg.target_pct,
        noise_pos=cfg.noise_pos,
        noise_height=cfg.sigma_height,
        radius=p.radius,
        degree=p.degree,
        share=p.share,
        weighed=weighed,
        measured=measured,
    )
