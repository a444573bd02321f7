"""The wheel is complete: built, installed into a fresh venv outside the repo, and used from another directory.

The fresh venv gets geoswarm from the wheel alone (``--no-deps --no-index``);
its third-party dependencies are borrowed from the test's own environment by
a ``.pth`` line, which adds that site-packages directory to ``sys.path``
without running its ``.pth`` hooks, so the repo's editable install is not
visible there. Every file geoswarm itself needs must therefore be in the wheel.
Installing the wheel with its real dependencies and running every command from it is CI's wheel stage
(.ci/wheel, ``make wheel-smoke``).
"""

import os
import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest
from conftest import ROOT, need_tool, run_cli
from packaging.requirements import Requirement

pytestmark = pytest.mark.slow  # builds a wheel and a venv

ROOTS = ("codegen", "runtime", "templates", "generated")  # each is geoswarm/<root> in the wheel


def _not_in_a_checkout(folder: str, names: list[str]) -> set[str]:
    """What a fresh clone would not have (.gitignore): the venv, outputs, build products, caches."""
    top = {"out", "runs", "figures"} if Path(folder) == ROOT else set()
    return {n for n in names if n in top | {"build", "__pycache__"} or n.startswith(".") or n.endswith(".egg-info")}


def _tree(root: str) -> list[Path]:
    """The files of the checkout below ``root``, as git keeps them: no build products, caches or dot-files."""
    ignored = {"build", "__pycache__"}
    files = (p.relative_to(ROOT) for p in (ROOT / root).rglob("*") if p.is_file())
    return [p for p in files if not ignored & set(p.parts) and not any(q.startswith(".") for q in p.parts)]


@pytest.fixture(scope="module")
def wheel_env(tmp_path_factory):
    base = tmp_path_factory.mktemp("wheel")
    dist = base / "dist"
    # From a clean copy, as a fresh checkout builds: setuptools builds in place, and a stale build/lib/ of an
    # earlier wheel (a module since moved) would ship too.
    src = base / "src"
    shutil.copytree(ROOT, src, ignore=_not_in_a_checkout)
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(src)],
        check=True,
        capture_output=True,
        text=True,
    )
    (wheel,) = dist.glob("geoswarm-*.whl")
    env_dir = base / "env"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], check=True)
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    Path(site, "geoswarm_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    work = base / "elsewhere"
    work.mkdir()
    return {"wheel": wheel, "bin": env_dir / "bin", "work": work, "env_dir": env_dir}


def _run(env, *args):
    """The wheel's own ``geoswarm``, run from a folder outside the checkout and blind to its environment."""
    clean = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return run_cli(*args, cwd=env["work"], env=clean, timeout=600, exe=env["bin"] / "geoswarm")


def _metadata(wheel: Path) -> tuple[list[str], str]:
    """The wheel's METADATA header lines and its entry_points.txt."""
    zf = zipfile.ZipFile(wheel)
    info = next(n.split("/")[0] for n in zf.namelist() if n.endswith(".dist-info/METADATA"))
    header = zf.read(f"{info}/METADATA").decode().split("\n\n", 1)[0].splitlines()
    return header, zf.read(f"{info}/entry_points.txt").decode()


def test_wheel_declares_the_command_the_dependencies_and_the_extras_of_pyproject(wheel_env):
    """What pip reads from the wheel is what pyproject.toml declares: the ``geoswarm`` console script, every
    dependency, and every extra with its own, each as pyproject spells it; the version and the licence."""
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    header, entry_points = _metadata(wheel_env["wheel"])
    assert "geoswarm = geoswarm.runtime.cli:main" in entry_points.splitlines()
    requires = {line.removeprefix("Requires-Dist: ") for line in header if line.startswith("Requires-Dist: ")}
    extras = {line.removeprefix("Provides-Extra: ") for line in header if line.startswith("Provides-Extra: ")}
    assert extras == set(project["optional-dependencies"]) >= {"sweep", "maps"}

    def spelled(req: Requirement) -> tuple[str, str, tuple[str, ...], str]:
        return req.name, str(req.specifier), tuple(sorted(req.extras)), str(req.marker)

    declared = {spelled(Requirement(r)) for r in requires}
    wanted = {spelled(Requirement(d)) for d in project["dependencies"]}
    for extra, deps in project["optional-dependencies"].items():
        wanted |= {spelled(Requirement(f'{d}; extra == "{extra}"')) for d in deps}
    assert declared == wanted
    from geoswarm.codegen.version import __version__

    assert f"Version: {__version__}" in header and "Name: geoswarm" in header
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in zipfile.ZipFile(wheel_env["wheel"]).namelist())


def test_wheel_ships_every_package_and_data_file_of_the_tree(wheel_env):
    """By construction: every package (``__init__.py``), module, template and generated file in the tree is in
    the wheel, so a folder or file added to the tree cannot be left out of it."""
    names = set(zipfile.ZipFile(wheel_env["wheel"]).namelist())
    tree = {f"geoswarm/{p.as_posix()}" for root in ROOTS for p in _tree(root)}
    inits = {n for n in tree if n.endswith("/__init__.py")}
    assert {"geoswarm/runtime/maps/__init__.py", "geoswarm/templates/__init__.py"} <= inits
    assert len([n for n in tree if n.startswith("geoswarm/templates/c/")]) >= 9
    assert sorted(tree - names) == []
    shipped = {n for n in names if n.startswith(tuple(f"geoswarm/{root}/" for root in ROOTS))}
    assert sorted(shipped - tree) == []  # nor anything the tree does not hold (a stale build/ product)


def test_every_package_imports_and_map_and_figures_start_from_the_wheel(wheel_env):
    """The hand-kept package list once left out geoswarm.runtime.maps: `map` and `figures` failed from a wheel."""
    packages = sorted(
        ".".join(("geoswarm", *p.parent.parts))
        for root in ("codegen", "runtime")
        for p in _tree(root)
        if p.name == "__init__.py"
    )
    assert "geoswarm.runtime.maps" in packages
    code = f"import importlib\nfor name in {packages!r}:\n    importlib.import_module(name)\nprint('ok')"
    proc = subprocess.run(
        [str(wheel_env["bin"] / "python"), "-c", code], cwd=wheel_env["work"], capture_output=True, text=True
    )
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr
    for command in ("map", "figures"):
        proc = _run(wheel_env, command, "--help")
        assert proc.returncode == 0 and f"usage: geoswarm {command}" in proc.stdout, proc.stderr


def test_installed_geoswarm_is_the_wheel(wheel_env):
    proc = subprocess.run(
        [str(wheel_env["bin"] / "python"), "-c", "import geoswarm.codegen as c; print(c.__file__)"],
        cwd=wheel_env["work"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert Path(proc.stdout.strip()).is_relative_to(wheel_env["env_dir"])
    assert _run(wheel_env, "--version").stdout.strip() == "geoswarm 0.1.0"


def test_generate_and_build_from_the_wheel(wheel_env):
    proc = _run(
        wheel_env,
        "generate",
        "sin(x/a) + cos(y/a)",
        "--coords",
        "x,y",
        "--param",
        "a",
        "--default",
        "a=2",
        "--name",
        "sincos",
        "--out",
        "sincos",
    )
    assert proc.returncode == 0, proc.stderr
    proc = _run(wheel_env, "build", "sincos", "--json")
    assert proc.returncode == 0, proc.stderr
    assert '"failed": 0' in proc.stdout


def test_cortex_m4_build_and_run_from_the_wheel(wheel_env):
    need_tool("arm-none-eabi-gcc", "qemu-system-arm")
    if not (wheel_env["work"] / "sincos").is_dir():
        assert (
            _run(wheel_env, "generate", "x*y/4", "--coords", "x,y", "--name", "sincos", "--out", "sincos").returncode
            == 0
        )
    proc = _run(wheel_env, "build", "sincos", "--target", "cortex-m4", "--precision", "float", "--run", "--json")
    assert proc.returncode == 0, proc.stderr
    assert '"failed": 0' in proc.stdout and '"exit_code": 0' in proc.stdout
