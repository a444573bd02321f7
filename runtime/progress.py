"""Progress bars: one convention (tqdm on stderr) for figures, bench, verify and whatever comes next."""

from __future__ import annotations

import sys
from typing import Any

from tqdm import tqdm


def bar(total: int, desc: str, enabled: bool = True, unit: str = "run") -> Any:
    """A tqdm bar on stderr with runs done, rate and ETA.

    Silent when ``enabled`` is false (``--json``) and whenever stderr is not a terminal (pipes, CI logs,
    tests; tqdm's ``disable=None``): there, stderr carries only the one-line errors.
    """
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        disable=None if enabled else True,
        file=sys.stderr,
        leave=True,
        dynamic_ncols=True,
        bar_format="{desc}: {n}/{total} |{bar}| {elapsed}<{remaining} {postfix}",
    )
