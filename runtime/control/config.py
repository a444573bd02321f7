"""The DMD side of a ``geoswarm control`` run (docs/online_dmd.md), declared field by field
(geoswarm.runtime.params): the flags, the sweep keys and the checks derive from it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from geoswarm.codegen.errors import InputError
from geoswarm.runtime.params import param
from geoswarm.runtime.params import validate as validate_fields

if TYPE_CHECKING:
    from geoswarm.runtime.swarm import SwarmConfig


@dataclass
class ControlConfig:
    """The DMD side of a ``geoswarm control`` run (the lattice side is a SwarmConfig). ``threshold`` is the
    cond(P) above which the ``odmd`` predictor falls back to linear extrapolation: a constant of the method,
    recorded in the summary, not a flag or a sweep key."""

    k: int = param(
        3,
        kind="int",
        flag="--k",
        minimum=2,
        why=": online DMD of a 2-D velocity needs 2 informative snapshots",
        help="snapshots in the first window (at least 2)",
    )
    data: str = param(
        "original",
        kind="str",
        flag="--data",
        choices=("original", "approximate"),
        help="first window: original (each follower's true velocities) or approximate, the head's chart velocity",
    )
    rho: float = param(
        1.0,
        kind="float",
        flag="--rho",
        positive=True,
        maximum=1,
        help="forgetting factor of the odmd predictor (dimensionless; in (0, 1])",
    )
    noise: float = param(
        0.0,
        kind="float",
        flag="--noise",
        minimum=0,
        rule="a non-negative number",
        help="std of absolute i.i.d. Gaussian noise on measured velocities (chart units per time unit; >= 0)",
    )
    seed: int = param(0, kind="int", flag="--seed", minimum=0, help="seed of the velocity noise")
    switch: bool = param(
        True,
        kind="bool",
        flag="--no-switch",
        negate=True,
        help="odmd predictor: no fallback on ill-conditioned P",
    )
    threshold: float = param(1e6, kind="float", positive=True, spec=False, help="cond(P) of the odmd fallback")
    noise_window: str = param(
        "noisy",
        kind="str",
        flag="--noise-window",
        choices=("noisy", "clean"),
        help="noisy: noise on the first window too; clean: on the corrections only",
    )

    def validate(self, cfg: SwarmConfig) -> None:
        """Refuse values the loop cannot use, naming the parameter; ``cfg`` gives the number of steps."""
        validate_fields(self)
        if cfg.steps < self.k + 2:
            raise InputError(
                f"T / ts gives {cfg.steps + 1} communication times; k = {self.k} needs at least {self.k + 3}", param="T"
            )
