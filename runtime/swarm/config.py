"""The parameters of one swarm run (docs/swarm.md) and their validation, before anything is computed."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from geoswarm.codegen.errors import InputError, check_positive
from geoswarm.codegen.manifest import Manifest

PAD = 2  # extra communication times on each side: central (±1) and fourth-order (±2) differences
# Limits of one run, so that a mistyped flag is refused with an estimate instead of exhausting the machine.
BYTES_PER_AGENT_STEP = 400  # measured: states, Jacobi vectors and estimates kept per (time, agent)
MAX_BYTES = 16e9
MAX_RK4_STEPS = 2e10
MAX_SUBSTEPS = 10**6


@dataclass
class SwarmConfig:
    """One run: head ``(x0, y0, vx, vy)``, N followers at spacing d, period t_s, duration T, side, RK4 step;
    ``noise_pos``: the std of i.i.d. Gaussian noise on every measured position (chart units), seeded by
    ``noise_seed`` (the agents move exactly; only what the estimators see is noisy)."""

    head: tuple[float, ...]
    followers: int
    d: float
    ts: float
    T: float
    side: str = "left"
    step: float = 0.01
    reference: bool = False
    params: list[float] = field(default_factory=list)
    noise_pos: float = 0.0
    noise_seed: int = 0

    def validate(self) -> None:
        """Refuse values no run can use; each message names the parameter (the CLI names the flag)."""
        if not isinstance(self.followers, int) or self.followers < 3:
            raise InputError(f"followers must be at least 3 (got {self.followers})", param="followers")
        for name in ("d", "ts", "T", "step"):
            check_positive(name, getattr(self, name))
        if not (isinstance(self.noise_pos, (int, float)) and math.isfinite(self.noise_pos) and self.noise_pos >= 0):
            raise InputError(f"noise_pos must be a finite number >= 0 (got {self.noise_pos})", param="noise_pos")
        if isinstance(self.noise_seed, bool) or not isinstance(self.noise_seed, int) or self.noise_seed < 0:
            raise InputError(f"noise_seed must be an integer >= 0 (got {self.noise_seed})", param="noise_seed")
        if self.side not in ("left", "right"):
            raise InputError(f"side must be left or right (got {self.side!r})", param="side")
        if len(self.head) != 4 or not all(math.isfinite(v) for v in self.head):
            raise InputError("head must be four finite numbers x0,y0,vx,vy", param="head")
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
