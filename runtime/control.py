"""Online-DMD formation control (paper section IV, DESIGN §5) against the exact lattice of the swarm runtime.

Each follower i keeps a model of its own chart velocity. At step t it
predicts ŷ_{t+1}, moves on it, then receives the measured lattice velocity
from its right-hand neighbour (the one closer to the head), *replaces* its
prediction with that measurement (the correction law), and updates its model
with the pair (y_t, measured y_{t+1}).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .odmd import OnlineDMD
from .swarm import PAD, SwarmConfig, build_lattice, geodesic_distances

PREDICTORS = ("odmd", "odmd_paper", "odmd_rho0.9", "odmd_rho0.5", "constant_velocity", "linear_extrapolation",
              "batch_dmd")
HORIZON = 10


@dataclass
class ControlConfig:
    """The DMD side of a ``geoswarm control`` run (the lattice side is a SwarmConfig)."""

    k: int = 3
    data: str = "original"
    rho: float = 1.0
    noise: float = 0.0
    seed: int = 0
    switch: bool = True
    threshold: float = 1e6


class Predictor:
    """Linear extrapolation and constant velocity; DMD predictors override ``fit``/``model``."""

    def __init__(self, kind: str):
        self.kind = kind
        self.fallback = False

    def start(self, window: np.ndarray) -> None:
        self.ys = list(window)

    def _extrapolate(self, h: int) -> np.ndarray:
        y, prev = self.ys[-1], self.ys[-2]
        return y if self.kind == "constant_velocity" else y + h * (y - prev)

    def predict(self, h: int = 1) -> np.ndarray:
        return self._extrapolate(h)

    def update(self, y_next: np.ndarray) -> None:
        self.ys.append(y_next)


class DMDPredictor(Predictor):
    """Online DMD with optional fallback to linear extrapolation while cond(P) exceeds the threshold."""

    def __init__(self, kind: str, rho: float, switch: bool, threshold: float):
        super().__init__("linear_extrapolation")
        self.name, self.rho, self.switch, self.threshold = kind, rho, switch, threshold
        self.model: OnlineDMD | None = None
        self.note = ""

    def start(self, window: np.ndarray) -> None:
        super().start(window)
        X, Y = window[:-1].T, window[1:].T
        self.model = OnlineDMD(2, self.rho)
        try:
            self.model.initialize(X, Y)
        except ValueError as exc:
            if not self.switch:  # the paper's algorithm cannot start: its step 2 needs (X Xᵀ)⁻¹
                self.model, self.note = None, str(exc)
                return
            self.model.initialize(X, Y, ridge=1e-9 * max(1.0, float(np.trace(X @ X.T))))
            self.note = "singular first window: regularised start, fallback until the data are informative"
        self._refresh()

    def _refresh(self) -> None:
        self.fallback = self.switch and not self.model.cond() <= self.threshold

    def predict(self, h: int = 1) -> np.ndarray:
        if self.model is None:
            return np.full(2, np.nan)
        if self.fallback:
            return self._extrapolate(h)
        return np.linalg.matrix_power(self.model.A, h) @ self.ys[-1]

    def update(self, y_next: np.ndarray) -> None:
        if self.model is not None:
            self.model.update(self.ys[-1], y_next)
            self._refresh()
        super().update(y_next)


class BatchDMD(Predictor):
    """DMD refitted every step over a sliding window of the last k snapshot pairs: A = Y X⁺."""

    def __init__(self, k: int):
        super().__init__("batch_dmd")
        self.k = k

    def predict(self, h: int = 1) -> np.ndarray:
        W = np.array(self.ys[-(self.k + 1):])
        A = W[1:].T @ np.linalg.pinv(W[:-1].T)
        return np.linalg.matrix_power(A, h) @ self.ys[-1]


def make_predictor(name: str, cc: ControlConfig) -> Predictor:
    if name == "odmd":
        return DMDPredictor(name, cc.rho, cc.switch, cc.threshold)
    if name.startswith("odmd"):
        return DMDPredictor(name, 1.0 if name == "odmd_paper" else float(name[len("odmd_rho"):]), False, np.inf)
    if name == "batch_dmd":
        return BatchDMD(cc.k)
    return Predictor(name)


def measurements(V: np.ndarray, cc: ControlConfig) -> np.ndarray:
    """Measured velocities: the ideal lattice velocity plus i.i.d. Gaussian noise (absolute, chart units)."""
    rng = np.random.default_rng(cc.seed)
    return V + (cc.noise * rng.standard_normal(V.shape) if cc.noise > 0 else 0.0)


def run_follower(name: str, i: int, V: np.ndarray, M: np.ndarray, cc: ControlConfig) -> dict:
    """One predictor on follower i: one-step and 10-step predictions and the fallback record, per step."""
    J = V.shape[0] - 1
    window = M[:cc.k + 1, 0] if cc.data == "approximate" else M[:cc.k + 1, i]
    pred = make_predictor(name, cc)
    pred.start(np.array(window, float))
    one, ten, fb = np.full((J + 1, 2), np.nan), np.full((J + 1, 2), np.nan), np.zeros(J + 1, bool)
    for t in range(cc.k, J):
        fb[t + 1] = pred.fallback
        one[t + 1] = pred.predict(1)
        if t + HORIZON <= J:
            ten[t + HORIZON] = pred.predict(HORIZON)
        pred.update(M[t + 1, i])
    return {"one": one, "ten": ten, "fallback": fb, "note": getattr(pred, "note", "")}


def _pct(pred: np.ndarray, ideal: np.ndarray) -> np.ndarray:
    return 100 * np.linalg.norm(pred - ideal, axis=-1) / np.linalg.norm(ideal, axis=-1)


def run_control(lib, cfg: SwarmConfig, cc: ControlConfig) -> dict:
    """Run every predictor on every follower; returns per-follower metrics and the first follower's series."""
    if cc.k < 2:
        raise ValueError("--k must be at least 2 (online DMD of a 2-D velocity needs 2 informative snapshots)")
    if cc.data not in ("original", "approximate"):
        raise ValueError(f"--data must be original or approximate, got {cc.data!r}")
    if not 0 < cc.rho <= 1 or cc.noise < 0:
        raise ValueError("--rho must be in (0, 1] and --noise non-negative")
    lat = build_lattice(lib, cfg)
    J, N = cfg.steps, cfg.followers
    if J < cc.k + 2:
        raise ValueError(f"--T / --ts gives {J + 1} communication times; k = {cc.k} needs at least {cc.k + 3}")
    sl = slice(PAD, PAD + J + 1)
    V, X = lat.jac[sl], lat.x[sl]  # ideal chart velocity of every agent is its Jacobi vector S = dx/dt
    M = measurements(V, cc)
    rows, series, notes = [], {}, {}
    for name in PREDICTORS:
        results = [run_follower(name, i, V, M, cc) for i in range(1, N + 1)]
        one = np.stack([r["one"] for r in results], axis=1)   # [t, follower-1, 2]
        ten = np.stack([r["ten"] for r in results], axis=1)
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
        e10 = _pct(ten[cc.k + HORIZON:], V[cc.k + HORIZON:, 1:])
        for f in range(N):
            fb = results[f]["fallback"][steps]
            rows.append({"follower": f + 1, "predictor": name, "one_step_mean_pct": _nanstat(np.mean, e1[:, f]),
                         "one_step_max_pct": _nanstat(np.max, e1[:, f]),
                         "open_loop10_max_pct": _nanstat(np.max, e10[:, f]),
                         "fallback_fraction": float(fb.mean()),
                         "nan_count": int((~np.isfinite(one[steps, f]).all(axis=1)).sum()),
                         "formation_max": _nanstat(np.max, form[:, f]),
                         "formation_rms": _nanstat(lambda v: np.sqrt(np.mean(v**2)), form[:, f])})
        series[name] = one[:, 0]
        if results[0]["note"]:
            notes[name] = results[0]["note"]
    return {"rows": rows, "ideal": V[:, 1], "t": lat.t[sl], "series": series, "notes": notes}


def _nanstat(f, v: np.ndarray):
    v = v[np.isfinite(v)]
    return float(f(v)) if v.size else None


FOLLOWER_FIELDS = ["follower", "predictor", "one_step_mean_pct", "one_step_max_pct", "open_loop10_max_pct",
                   "fallback_fraction", "nan_count", "formation_max", "formation_rms"]


def control(folder, cfg: SwarmConfig, cc: ControlConfig, out, backend: str = "c") -> dict:
    """``geoswarm control``: write summary.json (first follower), followers.csv (all) and velocity.png."""
    import csv
    from dataclasses import asdict
    from pathlib import Path

    from geoswarm.codegen.folder import read_manifest

    from .backend import load
    from .run import atomic_run, config_record

    manifest = read_manifest(folder)
    summary = {"status": "failed", "config": {**config_record(folder, cfg, backend, manifest), **asdict(cc)},
               "predictors": {}, "formation": {}}

    def body(tmp: Path) -> None:
        cfg.validate()
        result = run_control(load(folder, backend), cfg, cc)
        first = [r for r in result["rows"] if r["follower"] == 1]
        for r in first:
            summary["predictors"][r["predictor"]] = {k: r[k] for k in FOLLOWER_FIELDS[2:7]}
            summary["formation"][r["predictor"]] = {"max": r["formation_max"], "rms": r["formation_rms"]}
        if result["notes"]:
            summary["notes"] = result["notes"]
        with (tmp / "followers.csv").open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=FOLLOWER_FIELDS)
            w.writeheader()
            w.writerows(result["rows"])
        from .plots import velocity_figure
        velocity_figure(result["t"], result["ideal"], {k: result["series"][k] for k in
                                                       ("odmd", "odmd_paper", "constant_velocity")},
                        tmp / "velocity.png", f"first follower, {manifest['name']}, data = {cc.data}, noise = {cc.noise:g}")
    return atomic_run(out, summary, body)


def format_control(summary: dict) -> str:
    """The first follower's numbers per predictor, as a table."""
    fmt = lambda v: f"{v:10.3g}" if v is not None else f"{'-':>10}"  # noqa: E731
    lines = [f"{'predictor':22} {'1-step mean%':>12} {'1-step max%':>11} {'10-step max%':>12} {'fallback':>8} "
             f"{'NaN':>4} {'form. max':>10} {'form. rms':>10}"]
    for name, p in summary["predictors"].items():
        f = summary["formation"][name]
        lines.append(f"{name:22} {fmt(p['one_step_mean_pct']):>12} {fmt(p['one_step_max_pct']):>11} "
                     f"{fmt(p['open_loop10_max_pct']):>12} {p['fallback_fraction']:8.2f} {p['nan_count']:4d} "
                     f"{fmt(f['max'])} {fmt(f['rms'])}")
    for name, note in summary.get("notes", {}).items():
        lines.append(f"note: {name}: {note}")
    return "\n".join(lines)
