"""``make generated``: rebuild the checked-in folders of DESIGN §6.4 (the one update switch)."""

from __future__ import annotations

import sys
from pathlib import Path

from geoswarm.codegen.folder import write_generated
from geoswarm.codegen.potential import Potential

PAPER = {
    "elliptic": "(x**2+y**2)/a",
    "hyperbolic": "(x**2-y**2)/a",
    "sincos": "sin(x/a)+cos(y/a)",
}
WAVY3 = "sin(x)*cos(y) + z**2/4 + x*y*z/5"


def golden_sources() -> list[Potential]:
    """The potentials of ``generated/``: the paper's three with runtime ``a`` (default 2), and wavy3 (n = 3)."""
    out = [Potential.parse(text, ["x", "y"], {"a": None}, name=name, defaults={"a": 2}) for name, text in PAPER.items()]
    out.append(Potential.parse(WAVY3, ["x", "y", "z"], name="wavy3"))
    return out


def regenerate(root: str | Path) -> list[Path]:
    """Write every golden folder under ``root`` (replacing existing geoswarm outputs)."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    written = []
    for source in golden_sources():
        write_generated(source, root / source.name, force=True)
        written.append(root / source.name)
    return written


if __name__ == "__main__":
    for path in regenerate(sys.argv[1] if len(sys.argv) > 1 else "generated"):
        print(f"wrote {path}")
