"""The checked-in ``generated/`` folders (docs/generated_folder.md): their one definition and the update switch.

``make generated`` runs ``python -m geoswarm.codegen.golden generated``; a
test regenerates every folder into a temporary directory and fails on any
byte of difference (SymForce-style golden files).
"""

from __future__ import annotations

import sys
from pathlib import Path

from .folder import write_generated
from .potential import Potential

# name -> (expression, coordinates, runtime parameters with their defaults)
GOLDEN: dict[str, tuple[str, tuple[str, ...], dict[str, int]]] = {
    "elliptic": ("(x**2+y**2)/a", ("x", "y"), {"a": 2}),
    "hyperbolic": ("(x**2-y**2)/a", ("x", "y"), {"a": 2}),
    "sincos": ("sin(x/a)+cos(y/a)", ("x", "y"), {"a": 2}),
    "wavy3": ("sin(x)*cos(y) + z**2/4 + x*y*z/5", ("x", "y", "z"), {}),
}
# Keys of manifest.json that record who wrote a folder rather than what it holds: a release alone
# changes them, and the golden test does not ask for a regeneration because of them.
PROVENANCE_KEYS = ("geoswarm_version",)


def golden_sources() -> list[Potential]:
    """The potentials of ``generated/``: the paper's three with runtime ``a`` (default 2), and wavy3 (n = 3)."""
    return [
        Potential.parse(text, list(coords), dict.fromkeys(defaults), name=name, defaults=defaults)
        for name, (text, coords, defaults) in GOLDEN.items()
    ]


def regenerate(root: str | Path) -> list[Path]:
    """Write every golden folder under ``root``, replacing earlier generated folders of the same name."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    written = []
    for source in golden_sources():
        write_generated(source, root / source.name, force=True)
        written.append(root / source.name)
    return written


if __name__ == "__main__":
    args = sys.argv[1:] or ["generated"]
    if len(args) != 1 or args[0].startswith("-"):  # `--help` is not a folder to write into
        sys.exit("usage: python -m geoswarm.codegen.golden [FOLDER]  (default: generated; what `make generated` runs)")
    for path in regenerate(args[0]):
        print(f"wrote {path}")
