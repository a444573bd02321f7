"""The parameters of one swarm run (docs/swarm.md) and their validation, before anything is computed."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from geoswarm.codegen.errors import InputError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.params import param
from geoswarm.runtime.params import validate as validate_fields

PAD = 2  # extra communication times on each side: central (±1) and fourth-order (±2) differences
# Limits of one run, so that a mistyped flag is refused with an estimate instead of exhausting the machine.
BYTES_PER_AGENT_STEP = 400  # measured: states, Jacobi vectors and estimates kept per (time, agent)
MAX_BYTES = 16e9
MAX_RK4_STEPS = 2e10
MAX_SUBSTEPS = 10**6


@dataclass
class SwarmConfig:
    """One run: head ``(x0, y0, vx, vy)``, N followers at spacing d, period t_s, duration T, side, RK4 step;
    ``noise_pos``: the std of i.i.d. Gaussian noise on every measured position (chart x, y and the height;
    chart units), ``noise_height`` the height's alone (``None``: ``noise_pos``), seeded by ``noise_seed`` (the
    agents move exactly; only what the estimators see is noisy); ``jet_radius`` and ``jet_degree`` override the
    ``jet`` estimator's choice of R and D (docs/swarm.md). Each field declares its flag, help, kind and
    bounds (geoswarm.runtime.params)."""

    head: tuple[float, ...] = param(
        kind="vector",
        flag="--head",
        components=("x0", "y0", "vx", "vy"),
        help="start x0,y0 (chart units) and chart velocity vx,vy (chart units per time unit) of the head "
        "(write --head=-5,... for a negative first value)",
    )
    followers: int = param(kind="int", flag="--followers", minimum=3, help="number of followers N (at least 3)")
    d: float = param(
        kind="float", flag="--d", positive=True, help="inter-agent geodesic distance (arclength, chart units; > 0)"
    )
    ts: float = param(kind="float", flag="--ts", positive=True, help="communication period t_s (time units; > 0)")
    T: float = param(kind="float", flag="--T", positive=True, help="travel time of the head (time units; at least ts)")
    side: str = param(
        "left", kind="str", flag="--side", choices=("left", "right"), help="side of the head the followers keep"
    )
    step: float = param(0.01, kind="float", flag="--step", positive=True, help="RK4 step (arclength, chart units; > 0)")
    reference: bool = param(False, kind="bool", flag="--reference", help="integrate with SciPy DOP853 instead of RK4")
    params: list[float] = param(
        factory=list,
        kind="assign",
        flag="--param",
        spec=False,  # a sweep names the folder's runtime parameters themselves
        help="value of a runtime parameter of the folder (repeatable; default: the manifest's)",
    )
    noise_pos: float = param(
        0.0,
        kind="float",
        flag="--noise-pos",
        minimum=0,
        help="std of i.i.d. Gaussian noise on measured positions (chart units; >= 0)",
    )
    noise_height: float | None = param(
        None,
        kind="float",
        flag="--noise-height",
        minimum=0,
        optional=True,
        help="std of Gaussian noise on the measured height (or field value) alone (chart units; >= 0; "
        "default: --noise-pos)",
    )
    noise_seed: int = param(0, kind="int", flag="--seed", minimum=0, help="seed of the position noise")
    jet_radius: float | None = param(
        None,
        kind="float",
        flag="--jet-radius",
        positive=True,
        optional=True,
        help="radius R of the jet estimator's window (chart units; > 0; default: chosen from the declared noise)",
    )
    jet_degree: int | None = param(
        None,
        kind="int",
        flag="--jet-degree",
        minimum=2,
        maximum=4,
        optional=True,
        help="degree D of the jet estimator's polynomial (2 to 4; default: chosen from the declared noise)",
    )

    @property
    def sigma_height(self) -> float:
        """The std of the measured height's noise: ``noise_height``, else ``noise_pos`` (docs/swarm.md)."""
        return self.noise_pos if self.noise_height is None else self.noise_height

    @property
    def noisy(self) -> bool:
        """Whether the estimators see noisy positions or heights at all."""
        return bool(self.noise_pos or self.sigma_height)

    def validate(self) -> None:
        """Refuse values no run can use; each message names the parameter (the CLI names the flag)."""
        validate_fields(self)
        self.check_relations()

    def check_relations(self) -> None:
        """The checks :meth:`validate` makes beyond each field's own bounds (a sweep checks those once per
        value, then these per cell): the head's direction, T against ts, and the run's cost."""
        if self.head[2] == 0 and self.head[3] == 0:
            raise InputError("head velocity is zero: the head needs a direction", param="head")
        if self.ts > self.T:
            raise InputError(
                f"T must be at least ts (got T = {self.T:g}, ts = {self.ts:g}): a run needs one period", param="T"
            )
        self._check_cost()

    def _check_cost(self) -> None:
        """Refuse a run whose work or memory would be absurd, with the estimate, before anything runs."""
        sub = max(math.ceil(self.ts / self.step), math.ceil(self.d / self.step))
        if sub > MAX_SUBSTEPS:
            raise InputError(
                f"step {self.step:g} gives {sub:.3g} RK4 steps per interval of ts or d (at most "
                f"{MAX_SUBSTEPS:.0e}); use a larger --step",
                param="step",
            )
        agent_steps = (self.T / self.ts + 1 + 2 * PAD) * (self.followers + 1)
        memory, work = agent_steps * BYTES_PER_AGENT_STEP, agent_steps * math.ceil(self.d / self.step)
        if memory > MAX_BYTES or work > MAX_RK4_STEPS:
            raise InputError(
                f"T {self.T:g} with ts {self.ts:g} and {self.followers} followers is {agent_steps:.3g} "
                f"agent-steps: about {memory / 1e9:.3g} GB and {work:.3g} RK4 steps (limits "
                f"{MAX_BYTES / 1e9:.0f} GB, {MAX_RK4_STEPS:.0e}); lower T or followers, or raise ts, d "
                "or step",
                param="T",
            )

    @property
    def steps(self) -> int:
        """Index J of the last communication time t_J = J·t_s."""
        return round(self.T / self.ts)


def run_record(folder: str | Path, cfg: SwarmConfig, backend: str, manifest: Manifest) -> dict[str, Any]:
    """The ``config`` block of a run's summary: every parameter, the folder, its potential and the backend."""
    rec = asdict(cfg)
    rec.update(
        {
            "folder": Path(folder).name,
            "potential": manifest.expression or manifest.metric,
            "backend": backend,
            "param_names": manifest.runtime_params,
        }
    )
    return rec
