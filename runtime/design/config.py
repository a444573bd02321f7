"""The parameters of ``geoswarm design`` (docs/design.md), declared field by field (geoswarm.runtime.params),
and the grid of candidate formations the search walks."""

from __future__ import annotations

import math
from dataclasses import dataclass

from geoswarm.codegen.errors import InputError
from geoswarm.runtime.params import param, same
from geoswarm.runtime.params import validate as validate_fields
from geoswarm.runtime.swarm import SwarmConfig

# The paper's run (section III): head at the origin heading at 10 degrees, T = 10.
PAPER_HEAD = (0.0, 0.0, math.cos(math.pi / 18), math.sin(math.pi / 18))
PAPER_T = 10.0
# The candidates: every combination, walked from the fewest agent-communications up.
FOLLOWERS = (10, 20, 50, 100, 200)
SPACINGS = (0.05, 0.1, 0.2)
PERIODS = (0.05, 0.1, 0.2)
REGION_FOLLOWERS = (10, 20, 40)
REGION_SPACINGS = (0.1, 0.2)
REGION_PERIODS = (0.1, 0.2)
PASSES = (1, 2, 3, 4)


@dataclass
class DesignConfig:
    """What ``design`` is asked: the declared sensor noise, the target median relative error, and the run
    (head and T for one run, or a region crossed by passes); the seed and parameters as for ``simulate``."""

    target_pct: float = param(
        kind="float",
        flag="--target-pct",
        positive=True,
        help="the median relative error of K to reach, |K_est - K| / |K| over the kept points (percent; > 0)",
    )
    noise_pos: float = same(SwarmConfig, "noise_pos")
    noise_height: float | None = same(SwarmConfig, "noise_height")
    region: str | None = param(
        None,
        kind="text",
        flag="--region",
        optional=True,
        help="design a map of this chart rectangle instead of one run, e.g. x=-4:4,y=-4:4 "
        "(chart units; default: one run)",
    )
    head: tuple[float, ...] | None = same(
        SwarmConfig,
        "head",
        default=None,
        optional=True,
        help="start x0,y0 and chart velocity vx,vy of the head of the one run (chart units; default the "
        "paper's 0,0,cos(pi/18),sin(pi/18))",
    )
    T: float | None = same(
        SwarmConfig,
        "T",
        default=None,
        optional=True,
        help="travel time of the head (time units; default 10 for one run, the time to cross for a region)",
    )
    seed: int = same(SwarmConfig, "noise_seed", help="seed of the position noise of --check")
    params: list[float] = same(SwarmConfig, "params")

    @property
    def sigma_height(self) -> float:
        """The std of the height's noise: ``noise_height``, else ``noise_pos``."""
        return self.noise_pos if self.noise_height is None else self.noise_height

    @property
    def start(self) -> tuple[float, ...]:
        """The head of the one run: ``head``, else the paper's."""
        return PAPER_HEAD if self.head is None else tuple(self.head)

    def validate(self) -> None:
        """Refuse values no design can use, naming the parameter (the CLI names the flag)."""
        validate_fields(self)
        if self.head is not None and self.head[2] == 0 and self.head[3] == 0:
            raise InputError("head velocity is zero: the head needs a direction", param="head")


@dataclass(frozen=True)
class Candidate:
    """One formation the search weighs: followers N, spacing d (chart units), period t_s (time units) and,
    for a region, the heads per edge (None for one run)."""

    followers: int
    d: float
    ts: float
    passes: int | None = None

    def to_json(self) -> dict[str, float | int | None]:
        """``{"followers", "d", "ts"}`` and ``"passes"`` for a region."""
        out: dict[str, float | int | None] = {"followers": self.followers, "d": self.d, "ts": self.ts}
        if self.passes is not None:
            out["passes"] = self.passes
        return out


def candidates(region: bool) -> list[Candidate]:
    """The grid of candidates, for one run or (``region``) for a map with its passes."""
    if not region:
        return [Candidate(n, d, ts) for n in FOLLOWERS for d in SPACINGS for ts in PERIODS]
    return [
        Candidate(n, d, ts, p)
        for n in REGION_FOLLOWERS
        for d in REGION_SPACINGS
        for ts in REGION_PERIODS
        for p in PASSES
    ]
