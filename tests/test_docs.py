"""Every fenced shell and Python block of README.md and docs/*.md runs as written (issue 20, "First contact").

How a file's blocks run (docs/development.md, "The docs test"):

- Each file is one test case, in a scratch folder of its own that holds what a user's checkout holds after
  ``make demo`` for the blocks to use: copies of ``examples/`` and ``generated/``. Nothing runs in the repo.
- Its blocks run in document order, as a user with ``.venv`` activated runs them: a shell block
  (``sh``, ``bash``, ``shell``; ``console`` runs its ``$ `` lines) with ``bash -euo pipefail``, the venv's
  ``bin`` first on PATH; a Python block (``python``, ``py``) as a script of its own under the venv's python.
  Blocks share nothing but the files on disk, so each Python block is self-contained (a reader can paste
  any one). The first failing block fails the file; errors name the doc's own file and line.
- Two marks in the info string keep a block from running, and each is checked so it cannot hide one that
  should: ``sh synopsis`` is a usage form and must hold a placeholder (an uppercase metavariable such as
  ``DIR``, or ``[...]``); ``sh setup`` is the set-up the scratch folder stands for and may hold only
  ``make demo``/``make test``/``make test-fast``/``make venv`` and the activation of ``.venv``.
- Every fence has an info string (``text``, ``toml``, ``json``, ``c`` ... for what is not run), so a
  command cannot sit unchecked in an unmarked block.

The files run concurrently on up to two threads (each case waits for its own file), so the slow case costs
about the longest file, not the sum.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SHELL = {"sh", "bash", "shell", "console"}
PYTHON = {"python", "py"}
MARKS = {"synopsis", "setup"}
PLACEHOLDER = re.compile(r"\b[A-Z][A-Z0-9_]+\b|\[[^\]\n]*\]|…|\.\.\.")
SETUP_LINE = re.compile(r"(make (demo|test|test-fast|venv)|(\.|source) \.venv/bin/activate)\s*(#.*)?")
FENCE = re.compile(r"^( *)(`{3,}|~{3,})(.*)$")
BLOCK_TIMEOUT = 900.0  # a safety net: the longest block takes about 30 s on an idle 2-core machine


@dataclass(frozen=True)
class Block:
    """One fenced block: its file, the line of its opening fence, its language, marks and text."""

    doc: Path
    line: int
    lang: str
    marks: frozenset[str]
    text: str

    @property
    def where(self) -> str:
        return f"{self.doc.relative_to(ROOT)}:{self.line}"


def blocks(doc: Path) -> list[Block]:
    """The fenced blocks of a Markdown file, in order (an indented fence's text dedented by its indent)."""
    out: list[Block] = []
    lines = doc.read_text().splitlines()
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence, info = len(m[1]), m[2], m[3].split()
        body: list[str] = []
        j = i + 1
        while j < len(lines) and not re.match(rf"^ *{re.escape(fence[0])}{{{len(fence)},}}\s*$", lines[j]):
            body.append(lines[j][indent:] if lines[j][:indent].strip() == "" else lines[j])
            j += 1
        lang = info[0].lower() if info else ""
        out.append(Block(doc, i + 1, lang, frozenset(info[1:]), "\n".join(body) + "\n"))
        i = j + 1
    return out


def all_blocks() -> list[Block]:
    return [b for doc in DOCS for b in blocks(doc)]


def runnable(b: Block) -> bool:
    return (b.lang in SHELL or b.lang in PYTHON) and not (b.marks & MARKS)


def test_every_fence_says_what_it_holds():
    """An unlabelled block would escape this test: every fence names its language, and marks are known ones."""
    bare = [b.where for b in all_blocks() if not b.lang]
    assert not bare, f"fences without an info string (use text, toml, json, sh synopsis ...): {bare}"
    unknown = [(b.where, sorted(b.marks - MARKS)) for b in all_blocks() if b.marks - MARKS]
    assert not unknown, f"unknown marks (known: {sorted(MARKS)}): {unknown}"


def test_a_synopsis_holds_a_placeholder():
    """``synopsis`` skips a block; only a usage form (a metavariable such as DIR, or [...]) may carry it."""
    for b in all_blocks():
        if "synopsis" in b.marks:
            logical = b.text.replace("\\\n", " ").splitlines()  # a continued line is one command
            commands = [ln for ln in logical if ln.strip() and not ln.lstrip().startswith("#")]
            bad = [ln for ln in commands if not PLACEHOLDER.search(ln.split(" #")[0])]
            assert not bad, f"{b.where}: a synopsis line without a placeholder would run as written: {bad}"


def test_a_setup_block_only_sets_up():
    """``setup`` skips a block; only the set-up that the scratch folder stands for may carry it."""
    for b in all_blocks():
        if "setup" in b.marks:
            bad = [ln for ln in b.text.splitlines() if ln.strip() and not SETUP_LINE.fullmatch(ln.strip())]
            assert not bad, f"{b.where}: not a set-up line: {bad}"


def test_toml_blocks_parse_and_match_the_file_they_name():
    """A spec shown in the docs parses; one headed ``# path`` (a file of the checkout) says what that file says."""
    for b in all_blocks():
        if b.lang == "toml":
            shown = tomllib.loads(b.text)
            first = b.text.splitlines()[0]
            named = ROOT / first[1:].strip() if first.startswith("# ") else None
            if named is not None and named.is_file():
                assert shown == tomllib.loads(named.read_text()), f"{b.where} differs from {named.relative_to(ROOT)}"


def test_the_readme_is_a_front_page():
    """Issue 20: the README is a front page of about 12 KB; the reference lives in docs/."""
    assert len((ROOT / "README.md").read_bytes()) <= 12_500


LINK = re.compile(r"\]\(([^)#\s]+)(#[^)\s]*)?\)")


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name if p.parent == ROOT else f"docs/{p.name}")
def test_relative_links_resolve(doc):
    """A moved section leaves no link into a file that is not there."""
    text = re.sub(r"```.*?```", "", doc.read_text(), flags=re.S)
    missing = [t for t, _ in LINK.findall(text) if "://" not in t and not (doc.parent / t).exists()]
    assert not missing, f"{doc.name}: links to missing files {missing}"


# --- running the blocks -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Failure:
    """The first block of a file that did not run, with what it printed."""

    block: Block
    returncode: int | None
    stdout: str
    stderr: str

    def __str__(self) -> str:
        code = "timed out" if self.returncode is None else f"exited {self.returncode}"
        return (
            f"{self.block.where} ({self.block.lang} block) {code}\n--- block\n{self.block.text}"
            f"--- stdout (tail)\n{_tail(self.stdout)}\n--- stderr (tail)\n{_tail(self.stderr)}"
        )


def _tail(text: str) -> str:
    return "\n".join(text.splitlines()[-40:])


def venv_bin() -> Path:
    """The ``bin`` of the environment running the tests: ``.venv/bin`` under ``make test``."""
    return Path(sys.executable).parent


def scratch_checkout(dest: Path) -> Path:
    """What a user's checkout holds for the blocks to read: ``examples/`` and ``generated/`` (no builds)."""
    for name in ("examples", "generated"):
        shutil.copytree(ROOT / name, dest / name, ignore=shutil.ignore_patterns("build", "__pycache__"))
    return dest


def script(b: Block) -> str:
    """The block as a file whose line numbers are the doc's (errors then point into the doc)."""
    text = b.text
    if b.lang == "console":
        text = "\n".join(ln[2:] if ln.startswith("$ ") else "" for ln in text.splitlines()) + "\n"
    return "\n" * b.line + text


@dataclass(frozen=True)
class DocRun:
    """What running a file's blocks gave: the first failure (None when every block ran) and each block's time."""

    failure: Failure | None
    seconds: tuple[tuple[str, float], ...]


def run_doc(doc: Path, work: Path) -> DocRun:
    """Run the runnable blocks of ``doc`` in order in ``work/checkout``, stopping at the first failure."""
    cwd = scratch_checkout(work / "checkout")
    scripts = work / "blocks"
    scripts.mkdir()
    env = {**os.environ, "PATH": f"{venv_bin()}{os.pathsep}{os.environ['PATH']}", "VIRTUAL_ENV": str(venv_bin().parent)}
    env.pop("PYTHONHOME", None)
    seconds: list[tuple[str, float]] = []
    for b in filter(runnable, blocks(doc)):
        is_py = b.lang in PYTHON
        path = scripts / f"{doc.name}-{b.line}.{'py' if is_py else 'sh'}"
        path.write_text(script(b))
        argv = [str(venv_bin() / "python"), str(path)] if is_py else ["bash", "-euo", "pipefail", str(path)]
        start = time.perf_counter()
        try:
            proc = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=BLOCK_TIMEOUT)
        except subprocess.TimeoutExpired as exc:
            out, err = (
                s.decode(errors="replace") if isinstance(s, bytes) else s or "" for s in (exc.stdout, exc.stderr)
            )
            return DocRun(Failure(b, None, out, err), tuple(seconds))
        seconds.append((b.where, time.perf_counter() - start))
        if proc.returncode != 0:
            return DocRun(Failure(b, proc.returncode, proc.stdout, proc.stderr), tuple(seconds))
    return DocRun(None, tuple(seconds))


@pytest.fixture(scope="session")
def doc_runs(request, tmp_path_factory):
    """Start every selected file's blocks at once on a small pool; each case then waits for its own file."""
    selected = [
        item.callspec.params["doc"]
        for item in request.session.items
        if getattr(item, "originalname", "") == "test_doc_blocks_run" and hasattr(item, "callspec")
    ]
    selected.sort(key=lambda doc: -sum(len(b.text.splitlines()) for b in blocks(doc) if runnable(b)))  # long first
    with ThreadPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as pool:
        runs: dict[Path, Future[DocRun]] = {
            doc: pool.submit(run_doc, doc, tmp_path_factory.mktemp(f"doc-{doc.stem}")) for doc in selected
        }
        yield runs
        for f in runs.values():
            f.cancel()


@pytest.mark.slow
@pytest.mark.parametrize(
    "doc",
    [d for d in DOCS if any(runnable(b) for b in blocks(d))],
    ids=lambda p: p.name if p.parent == ROOT else f"docs/{p.name}",
)
def test_doc_blocks_run(doc, doc_runs):
    """The file's shell and Python blocks run as written, in order, in a scratch checkout."""
    assert (venv_bin() / "geoswarm").exists(), f"no geoswarm in {venv_bin()}: run the tests from .venv (make test)"
    run = doc_runs[doc].result()
    for where, s in run.seconds:  # shown with -rP: what each block costs
        print(f"{where}: {s:.1f} s")
    if run.failure is not None:
        pytest.fail(str(run.failure), pytrace=False)
