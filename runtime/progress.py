"""Progress bars: one convention (tqdm on stderr) for figures, bench, verify and whatever comes next."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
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


@contextmanager
def stages(names: Sequence[str], desc: str, enabled: bool = True) -> Iterator[Callable[[str], None]]:
    """A :func:`bar` over named stages, for a callback-style ``progress(stage)`` that is called as each stage
    starts (``codegen.folder.write_generated``, which may not import runtime): the stages before it count as
    done, the current one shows as the postfix, and all are done when the block exits cleanly."""
    with bar(len(names), desc, enabled, unit="stage") as b:

        def enter(name: str) -> None:
            done = list(names).index(name) if name in names else b.n
            b.update(max(done - b.n, 0))
            b.set_postfix_str(name)

        yield enter
        b.update(len(names) - b.n)
