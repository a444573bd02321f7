"""Progress bars: one convention (tqdm on stderr) for figures, bench, verify and whatever comes next."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any


class Silent:
    """The bar where none is shown (``--json``, or stderr not a terminal): the calls a tqdm bar takes, doing
    nothing, so that a run off a terminal does not import tqdm at all."""

    def __init__(self, total: int = 0) -> None:
        self.n, self.total = 0, total

    def __enter__(self) -> Silent:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def update(self, n: float = 1) -> None:
        self.n += int(n)

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        return None

    def reset(self, total: int | None = None) -> None:
        self.n, self.total = 0, self.total if total is None else total

    def refresh(self) -> None:
        return None

    def close(self) -> None:
        return None


def bar(total: int, desc: str, enabled: bool = True, unit: str = "run") -> Any:
    """A tqdm bar on stderr with runs done, rate and ETA.

    Silent when ``enabled`` is false (``--json``) and whenever stderr is not a terminal (pipes, CI logs,
    tests; what tqdm's ``disable=None`` does): there, stderr carries only the one-line errors, and the bar is
    a :class:`Silent` one (tqdm is not imported).
    """
    if not enabled or not sys.stderr.isatty():
        return Silent(total)
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        disable=None,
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
