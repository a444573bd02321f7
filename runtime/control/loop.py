"""Online-DMD formation control (paper section IV, docs/online_dmd.md) against the exact lattice of the swarm.

Each follower i keeps a model of its own chart velocity. At step t it
predicts ŷ_{t+1}, moves on it, then receives the measured lattice velocity
from its right-hand neighbour (the one closer to the head), *replaces* its
prediction with that measurement (the correction law), and updates its model
with the pair (y_t, measured y_{t+1}).
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from geoswarm.runtime.backends import Backend, load
from geoswarm.runtime.folder import Folder, open_folder
from geoswarm.runtime.progress import bar
from geoswarm.runtime.rundir import check_run_target, write_run
from geoswarm.runtime.swarm import PAD, SwarmConfig, build_lattice, geodesic_distances, run_record
from geoswarm.runtime.swarm.guards import check_head_start

from .predictors import PREDICTORS, ControlConfig, make_predictor
from .results import FOLLOWER_FIELDS, ControlResult, ControlSummary, FollowerRow, PredictorRun

HORIZON = 10


def measurements(V: np.ndarray, cc: ControlConfig) -> np.ndarray:
    """Measured velocities: the ideal lattice velocity plus i.i.d. Gaussian noise (absolute, chart units).

    With ``noise_window="clean"`` the first window (k + 1 times) is the ideal velocity and only the later
    corrections are noisy; the noise drawn is the same either way, so the two runs differ only there.
    """
    rng = np.random.default_rng(cc.seed)
    M = V + (cc.noise * rng.standard_normal(V.shape) if cc.noise > 0 else 0.0)
    if cc.noise_window == "clean":
        M[: cc.k + 1] = V[: cc.k + 1]
    return M


def run_predictor(name: str, V: np.ndarray, M: np.ndarray, cc: ControlConfig) -> PredictorRun:
    """One predictor on every follower at once (a batched model per follower): one-step and 10-step
    predictions, shape (J + 1, N, 2), and the fallback record (J + 1, N)."""
    J, N = V.shape[0] - 1, V.shape[1] - 1
    first = M[: cc.k + 1, :1] if cc.data == "approximate" else M[: cc.k + 1, 1:]
    pred = make_predictor(name, cc, N)
    pred.start(np.broadcast_to(np.asarray(first, float), (cc.k + 1, N, 2)).copy())
    one, ten = np.full((J + 1, N, 2), np.nan), np.full((J + 1, N, 2), np.nan)
    fb = np.zeros((J + 1, N), bool)
    for t in range(cc.k, J):
        fb[t + 1] = pred.fallback
        one[t + 1] = pred.predict(1)
        if t + HORIZON <= J:
            ten[t + HORIZON] = pred.predict(HORIZON)
        pred.update(M[t + 1, 1:])
    return PredictorRun(one=one, ten=ten, fallback=fb, note=pred.note)


def _pct(pred: np.ndarray, ideal: np.ndarray) -> np.ndarray:
    return np.asarray(100 * np.linalg.norm(pred - ideal, axis=-1) / np.linalg.norm(ideal, axis=-1))


def run_control(lib: Backend, cfg: SwarmConfig, cc: ControlConfig) -> ControlResult:
    """Run every predictor on every follower; returns per-follower metrics and the first follower's series."""
    cfg.validate()
    cc.validate(cfg)
    return _run(lib, cfg, cc)


def _run(lib: Backend, cfg: SwarmConfig, cc: ControlConfig, tick: Callable[[str], None] | None = None) -> ControlResult:
    """:func:`run_control` on configs that were validated already; ``tick`` is called after each predictor."""
    lat = build_lattice(lib, cfg)
    J = cfg.steps
    sl = slice(PAD, PAD + J + 1)
    V, X = lat.jac[sl], lat.x[sl]  # ideal chart velocity of every agent is its Jacobi vector S = dx/dt
    M = measurements(V, cc)
    rows: list[FollowerRow] = []
    series: dict[str, np.ndarray] = {}
    notes: dict[str, str] = {}
    for name in PREDICTORS:
        result = run_predictor(name, V, M, cc)
        rows += _follower_rows(lib, cfg, cc, name, result, V, X)
        series[name] = result.one[:, 0]
        if result.note:
            notes[name] = result.note
        if tick is not None:
            tick(name)
    return ControlResult(rows=tuple(rows), ideal=V[:, 1], t=lat.t[sl], series=series, notes=notes)


def _follower_rows(
    lib: Backend, cfg: SwarmConfig, cc: ControlConfig, name: str, result: PredictorRun, V: np.ndarray, X: np.ndarray
) -> list[FollowerRow]:
    """Each follower's prediction errors and formation error under one predictor."""
    J, N = cfg.steps, cfg.followers
    one, ten = result.one, result.ten  # [t, follower-1, 2]
    # Moving on the prediction over [t, t+1] displaces the agent by t_s·(ŷ − v) from its lattice site.
    moved = X[:, 1:] + cfg.ts * (one - V[:, 1:])
    steps = np.arange(cc.k + 1, J + 1)
    prev = np.concatenate([X[:, :1], moved[:, :-1]], axis=1)  # the head (agent 0) moves exactly
    a, b = prev[steps].reshape(-1, 2), moved[steps].reshape(-1, 2)
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    dist = np.full(a.shape[0], np.nan)
    if ok.any():
        dist[ok] = geodesic_distances(lib, a[ok], b[ok], cfg.params)
    form = np.abs(dist - cfg.d).reshape(len(steps), N)
    e1 = _pct(one[steps], V[steps][:, 1:])
    e10 = _pct(ten[cc.k + HORIZON :], V[cc.k + HORIZON :, 1:])
    return [
        FollowerRow(
            follower=f + 1,
            predictor=name,
            one_step_mean_pct=_nanstat(np.mean, e1[:, f]),
            one_step_max_pct=_nanstat(np.max, e1[:, f]),
            open_loop10_max_pct=_nanstat(np.max, e10[:, f]),
            fallback_fraction=float(result.fallback[steps, f].mean()),
            nan_count=int((~np.isfinite(one[steps, f]).all(axis=1)).sum()),
            formation_max=_nanstat(np.max, form[:, f]),
            formation_rms=_nanstat(lambda v: np.sqrt(np.mean(v**2)), form[:, f]),
        )
        for f in range(N)
    ]


def _nanstat(f: Callable[[np.ndarray], Any], v: np.ndarray) -> float | None:
    v = v[np.isfinite(v)]
    return float(f(v)) if v.size else None


def control(
    folder: str | Path | Folder,
    cfg: SwarmConfig,
    cc: ControlConfig,
    out: str | Path,
    backend: str = "c",
    force: bool = False,
    progress: bool = False,
) -> ControlSummary:
    """``geoswarm control``: write summary.json (first follower), followers.csv (all) and velocity.png.

    ``progress``: a bar on stderr over the predictors (runtime.progress: silent when stderr is no terminal).

    ``folder`` is a handle of :func:`~geoswarm.runtime.folder.open_folder` (a path is opened here, refused
    when modified). An existing ``out`` is replaced only with ``force``, and only if it is a run folder.
    """
    handle = open_folder(folder)
    cfg.validate()
    cc.validate(cfg)
    check_run_target(out, force)
    lib = load(handle, backend)
    check_head_start(lib, cfg.head, cfg.params)  # a head that starts where no run can: before anything is written
    config = {**run_record(handle.path, cfg, backend, handle.manifest), **asdict(cc)}
    record = ControlSummary(config).to_json()
    done: list[ControlResult] = []

    def body(tmp: Path) -> None:
        with bar(len(PREDICTORS), "control", progress, unit="predictor") as b:

            def tick(name: str) -> None:
                b.set_postfix_str(name)
                b.update(1)

            result = _run(lib, cfg, cc, tick)
        done.append(result)
        record.update(ControlSummary(config, result.first(), result.notes).to_json())
        with (tmp / "followers.csv").open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=FOLLOWER_FIELDS)
            w.writeheader()
            w.writerows(r.to_json() for r in result.rows)
        from geoswarm.runtime.plots import run_title, velocity_figure

        velocity_figure(
            result.t,
            result.ideal,
            {k: result.series[k] for k in ("odmd", "odmd_paper", "constant_velocity")},
            tmp / "velocity.png",
            run_title(
                config, f"first follower; data = {cc.data}, k = {cc.k}, ρ = {cc.rho:g}, velocity noise {cc.noise:g}"
            ),
        )

    write_run(out, record, body, force)
    r = done[0] if done else None
    return ControlSummary(
        config,
        first=r.first() if r else (),
        notes=r.notes if r else {},
        status=record["status"],
        error=record.get("error"),
    )
