import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from geoswarm.codegen.golden import GOLDEN as GOLDEN_SOURCES

ROOT = Path(__file__).resolve().parent.parent
GENERATED = ROOT / "generated"
GOLDEN = list(GOLDEN_SOURCES)  # the golden set is defined once, in geoswarm.codegen.golden


def rel_err(a, b) -> float:
    """docs/conventions.md: max|a − b| / max|b| over the whole sample and all components."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def np_rk4(f, s, h):
    """One classical RK4 step in NumPy: the reference the generated steppers are held to."""
    k1 = f(s)
    k2 = f(s + h / 2 * k1)
    k3 = f(s + h / 2 * k2)
    k4 = f(s + h * k3)
    return s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def lattice(followers: str = "5", d: str = "0.1", ts: str = "0.1", T: str = "1") -> list[str]:
    """The lattice flags of ``simulate`` and ``control`` as a user types them (a small, fast run by default)."""
    return ["--followers", followers, "--d", d, "--ts", ts, "--T", T]


def need_tool(*tools: str) -> None:
    """Skip when a cross tool is missing, or fail when GEOSWARM_REQUIRE_CROSS=1 (as CI sets)."""
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        msg = (
            f"missing {', '.join(missing)} (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm)"
        )
        if os.environ.get("GEOSWARM_REQUIRE_CROSS") == "1":
            pytest.fail(msg)
        pytest.skip(msg)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def golden_copy(tmp_path):
    """A private copy of a generated/ folder (tests build into it without touching the tree)."""

    def make(name: str) -> Path:
        dest = tmp_path / name
        if dest.exists():
            return dest
        shutil.copytree(GENERATED / name, dest, ignore=shutil.ignore_patterns("build"))
        return dest

    return make


@pytest.fixture(autouse=True, scope="session")
def _private_sweep_cache(tmp_path_factory):
    """Sweep workers build into ``$GEOSWARM_CACHE``: the tests (and the processes they start) use their own,
    never the user's ``~/.cache/geoswarm``."""
    old = os.environ.get("GEOSWARM_CACHE")
    os.environ["GEOSWARM_CACHE"] = str(tmp_path_factory.mktemp("geoswarm-cache"))
    yield
    if old is None:
        del os.environ["GEOSWARM_CACHE"]
    else:
        os.environ["GEOSWARM_CACHE"] = old
