"""The package list and package data, derived from the tree (pyproject.toml holds all the metadata).

The four top-level folders are the ``geoswarm`` namespace: codegen/ is ``geoswarm.codegen``, runtime/ is
``geoswarm.runtime``, and so on. setuptools' own discovery (``find_namespace``) cannot add that prefix to a
folder's name, so a hand-kept list did it, and fell behind the tree (it left out ``geoswarm.runtime.maps``).
Here the list is walked: in the code roots every folder with an ``__init__.py`` is a package, in the data roots
every folder is one, and each package ships all its files (the ``.py`` ones as modules, the rest as data). So
a module, template or generated file added anywhere below a root is in the wheel, and no data folder is left
undeclared (setuptools' "Package would be ignored" warning).
"""

import os
from pathlib import Path

from setuptools import setup

HERE = Path(__file__).resolve().parent
CODE_ROOTS = ("codegen", "runtime")
DATA_ROOTS = ("templates", "generated")
# What .gitignore keeps out of the tree: a generated folder's build/ products, caches, dot-files.
SKIPPED = {"build", "__pycache__"}


def _folders(root: str) -> list[tuple[Path, list[str]]]:
    """Every folder below ``root`` (itself included) with its file names, build products and caches left out."""
    found = []
    for path, dirs, files in os.walk(HERE / root):
        dirs[:] = sorted(d for d in dirs if d not in SKIPPED and not d.startswith("."))
        found.append((Path(path), sorted(f for f in files if not f.startswith(".") and not f.endswith(".pyc"))))
    return found


def _package(root: str, path: Path) -> tuple[str, str]:
    """The package a data folder's files belong to, and the folder relative to that package's own folder.

    A folder is its own package when each name on its path is an identifier; one that is not (``c-bench``)
    cannot be imported, so its files ship as data of the nearest ancestor that can.
    """
    parts = path.relative_to(HERE / root).parts
    n = next((i for i, part in enumerate(parts) if not part.isidentifier()), len(parts))
    return ".".join(("geoswarm", root, *parts[:n])), "/".join(parts[n:])


def layout() -> tuple[list[str], dict[str, str], dict[str, list[str]]]:
    """The ``packages``, ``package_dir`` and ``package_data`` of the wheel, read off the tree."""
    packages: list[str] = []
    package_data: dict[str, list[str]] = {}
    for root in CODE_ROOTS + DATA_ROOTS:
        for path, files in _folders(root):
            if root in CODE_ROOTS and "__init__.py" not in files:
                continue  # no package: tests/test_packaging.py names any file of the tree the wheel lacks
            package, below = _package(root, path)
            if not below:
                packages.append(package)
            data = package_data.setdefault(package, [])
            data += [f"{below}/{f}" if below else f for f in files if below or not f.endswith(".py")]
    package_dir = {f"geoswarm.{root}": root for root in CODE_ROOTS + DATA_ROOTS}
    return packages, package_dir, {package: data for package, data in package_data.items() if data}


PACKAGES, PACKAGE_DIR, PACKAGE_DATA = layout()
setup(packages=PACKAGES, package_dir=PACKAGE_DIR, package_data=PACKAGE_DATA)
