"""The optional dependencies: a missing extra is one line naming what to install; code generation needs none."""

import os
import subprocess
import sysconfig
import venv
from pathlib import Path

import pytest
from conftest import run_cli
from test_packaging import wheel_env  # noqa: F401  (the built wheel, as the packaging tests build it)

from geoswarm.codegen.errors import InputError
from geoswarm.runtime import extras

EXTRA_MODULES = ("dask", "distributed", "pyarrow", "trimesh")


def test_require_and_load_name_the_extra(monkeypatch):
    extras.require("sweep")
    extras.require("maps")
    assert extras.load("pyarrow.parquet").__name__ == "pyarrow.parquet"
    monkeypatch.setattr(extras.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(
        InputError, match=r"^the sweep engine needs the 'sweep' extra: pip install 'geoswarm\[sweep\]'$"
    ):
        extras.require("sweep")
    with pytest.raises(InputError, match=r"^the curvature map needs the 'maps' extra: pip install 'geoswarm\[maps\]'$"):
        extras.require("maps")

    def no_module(name):
        raise ModuleNotFoundError(name)

    monkeypatch.setattr(extras.importlib, "import_module", no_module)
    with pytest.raises(InputError, match="'geoswarm\\[maps\\]'"):
        extras.load("trimesh")


def test_every_import_of_an_extra_goes_through_the_helper():
    root = Path(__file__).resolve().parents[1] / "runtime"
    for path in root.rglob("*.py"):
        for line in path.read_text().splitlines():
            words = line.split()
            if words[:1] in (["import"], ["from"]) and len(words) > 1:
                assert words[1].split(".")[0] not in EXTRA_MODULES, (path, line)


@pytest.fixture(scope="module")
def bare_env(wheel_env, tmp_path_factory):  # noqa: F811
    """A fresh venv with the wheel (``--no-deps``) and the test environment's packages but the extras'."""
    base = tmp_path_factory.mktemp("bare")
    env_dir = base / "env"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    subprocess.run(
        [str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel_env["wheel"])], check=True
    )
    # the core dependencies, borrowed as test_packaging does, from a copy of site-packages without the extras
    core = base / "core"
    core.mkdir()
    hidden = ("dask", "distributed", "pyarrow", "trimesh", "__editable__", "geoswarm", "_geoswarm")
    for entry in Path(sysconfig.get_paths()["purelib"]).iterdir():
        if not entry.name.lower().startswith(hidden) and entry.suffix != ".pth":
            (core / entry.name).symlink_to(entry)
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    Path(site, "geoswarm_core_deps.pth").write_text(f"{core}\n")
    work = base / "elsewhere"
    work.mkdir()
    return {"bin": env_dir / "bin", "work": work}


def _run(env, *args):
    clean = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return run_cli(*args, cwd=env["work"], env=clean, timeout=600, exe=env["bin"] / "geoswarm")


@pytest.mark.slow
def test_without_the_extras_generate_works_and_sweep_and_map_say_what_to_install(bare_env):
    py = bare_env["bin"] / "python"
    for module in EXTRA_MODULES:
        probe = subprocess.run([str(py), "-c", f"import {module}"], capture_output=True, text=True)
        assert probe.returncode != 0, f"{module} is importable in the bare venv"
    proc = _run(bare_env, "generate", "sin(x) + cos(y)", "--coords", "x,y", "--name", "sc", "--out", "sc")
    assert proc.returncode == 0, proc.stderr
    assert (bare_env["work"] / "sc" / "manifest.json").is_file()
    spec = bare_env["work"] / "spec.toml"
    spec.write_text('command = "simulate"\nfolder = "sc"\n')
    for argv, line in [
        (["sweep", "spec.toml", "--out", "sw"], "geoswarm sweep: error: the sweep engine needs the 'sweep' extra"),
        (
            ["map", "sc", "--region", "x=-1:1,y=-1:1", "--followers", "5", "--d", "0.1", "--ts", "0.1", "--out", "m"],
            "geoswarm map: error: the curvature map needs the 'maps' extra",
        ),
        (["figures", "--out", "f"], "geoswarm figures: error: the curvature map needs the 'maps' extra"),
    ]:
        proc = _run(bare_env, *argv)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.strip().splitlines() == [line + f": pip install 'geoswarm[{line.split(chr(39))[1]}]'"]
