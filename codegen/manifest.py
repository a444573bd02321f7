"""The manifest of a generated folder (docs/generated_folder.md): one type that reads, validates and writes it.

A folder on disk is untrusted input, so :meth:`Manifest.read` checks every
field's type and the consistency between fields before anything uses them,
and the expression text goes back through the whitelist parser
(:meth:`Manifest.source`). Nothing else in geoswarm parses ``manifest.json``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeGuard

from .errors import InputError, ManifestError
from .names import POINT_QUANTITIES, check_name

if TYPE_CHECKING:  # SymPy loads only when a source is built or rebuilt, not to read a folder
    import sympy as sp

    from .potential import Metric, Potential

FILENAME = "manifest.json"
KINDS = ("graph", "metric")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")
Number = int | float


def _number(value: sp.Expr | None) -> Number | None:
    if value is None:
        return None
    return int(value) if value.is_Integer else float(value)


def _need(cond: bool, path: Path, what: str) -> None:
    if not cond:
        raise ManifestError(f"{path} is not a valid geoswarm manifest: {what}")


@dataclass(frozen=True)
class Manifest:
    """What a generated folder declares about itself: source, parameters, domain, output lengths, file hashes."""

    name: str
    kind: str
    expression: str | None
    metric: list[list[str]] | None
    coords: list[str]
    params: dict[str, Number | None]
    defaults: dict[str, Number]
    dim: int
    domain: dict[str, list[float]]
    functions: dict[str, int]
    command: str
    geoswarm_version: str
    sympy_version: str
    casadi_version: str
    files: dict[str, str]
    signature: list[int] = dataclasses.field(default_factory=list)  # (p, q); older folders: Riemannian
    kernel: list[str] = dataclasses.field(default_factory=list)  # the fused kernel's parts; older folders: none

    @classmethod
    def for_source(
        cls,
        source: Potential | Metric,
        functions: dict[str, int],
        files: dict[str, str],
        command: str,
        versions: dict[str, str],
        kernel: Sequence[str] = (),
    ) -> Manifest:
        """The manifest of a folder generated from ``source``; expressions are stored as parser-readable text."""
        from .potential import Potential

        n = source.dim
        return cls(
            name=source.name,
            kind=source.kind,
            expression=str(source.expr) if isinstance(source, Potential) else None,
            metric=None
            if isinstance(source, Potential)
            else [[str(source.expr_matrix[i, j]) for j in range(n)] for i in range(n)],
            coords=[c.name for c in source.coords],
            params={s.name: _number(v) for s, v in source.params.items()},
            defaults=dict(source.defaults),
            dim=n,
            domain={k: list(v) for k, v in source.domain.items()},
            signature=list(source.signature),
            functions=dict(functions),
            kernel=list(kernel),
            command=command,
            files=dict(files),
            **versions,
        )

    @classmethod
    def read(cls, folder: str | Path) -> Manifest:
        """Read and validate ``folder/manifest.json``; a one-line :class:`ManifestError` when it is not one."""
        folder = Path(folder)
        path = folder / FILENAME
        if not folder.is_dir():
            raise ManifestError(f"{folder} is not a folder")
        if not path.is_file():
            raise ManifestError(f"{folder} is not a geoswarm output (no {FILENAME})")
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise ManifestError(f"{path} is not valid JSON: {exc}") from None
        return cls.from_dict(data, path)

    @classmethod
    def from_dict(cls, data: Any, path: Path = Path(FILENAME)) -> Manifest:
        """Validate the decoded JSON field by field (types, names, consistency) and build the manifest."""
        _need(isinstance(data, dict), path, "not a JSON object")
        fields = [f.name for f in dataclasses.fields(cls)]
        if isinstance(data, dict) and "signature" not in data and isinstance(data.get("dim"), int):
            data = {**data, "signature": [data["dim"], 0]}  # written before signatures were recorded
        if isinstance(data, dict) and "kernel" not in data:
            data = {**data, "kernel": []}  # written before the fused kernel
        missing = [f for f in fields if f not in data]
        _need(not missing, path, f"missing {', '.join(missing)}")
        d = {f: data[f] for f in fields}
        _need(isinstance(d["name"], str), path, "name is not a string")
        try:
            check_name(d["name"])
        except InputError as exc:
            raise ManifestError(f"{path}: {exc}") from None
        for ok, what in _field_checks(d):
            _need(ok, path, what)
        return cls(**d)

    @property
    def digest(self) -> str:
        """sha256 of the canonical JSON of the manifest: names the folder's content (it lists every file's hash)."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def __hash__(self) -> int:
        return hash(self.digest)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of the manifest, keys in the documented order."""
        return dataclasses.asdict(self)

    def write(self, folder: str | Path) -> Path:
        """Write ``folder/manifest.json`` (indented, trailing newline: byte-deterministic)."""
        path = Path(folder) / FILENAME
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")
        return path

    def required_files(self) -> set[str]:
        """The files every later command reads: they must be listed (and so hashed) in ``files``."""
        c = {f"{self.name}{s}" for s in (".h", ".c", "_odmd.h", "_odmd.c", "_selftest.c")}
        return c | {f"casadi/{fn}.casadi" for fn in self.functions}

    def check_files(self, folder: str | Path, allow_modified: bool = False) -> None:
        """Refuse a folder whose files differ from the sha256 the manifest lists (a folder is untrusted input).

        A generated source edited afterwards (say, one that runs a command when
        it is compiled or loaded) is refused before anything compiles or loads
        it. ``allow_modified`` accepts such a folder on purpose.
        """
        folder = Path(folder)
        unlisted = sorted(self.required_files() - set(self.files))
        if unlisted:
            raise ManifestError(f"{folder}: the manifest does not list {', '.join(unlisted)}; regenerate the folder")
        if allow_modified:
            return
        bad = []
        root = folder.resolve()
        for rel, digest in sorted(self.files.items()):
            path = (folder / rel).resolve()
            if not path.is_relative_to(root) or not path.is_file():
                bad.append(f"{rel} (missing)")
            elif hashlib.sha256(path.read_bytes()).hexdigest() != digest:
                bad.append(rel)
        if bad:
            shown = ", ".join(bad[:4]) + (f" and {len(bad) - 4} more" if len(bad) > 4 else "")
            raise ManifestError(
                f"{folder} was modified after it was generated ({shown} differ from the manifest); "
                "regenerate it, or pass --allow-modified to use it as it is"
            )

    @property
    def runtime_params(self) -> list[str]:
        """Names of the parameters left as the ``p`` input of the generated functions, in order."""
        return [k for k, v in self.params.items() if v is None]

    def param_values(self, given: dict[str, float] | None = None) -> list[float]:
        """Values of the runtime parameters: ``given`` (``--param``) first, then the manifest's defaults."""
        given = given or {}
        runtime = self.runtime_params
        unknown = sorted(set(given) - set(runtime))
        if unknown:
            raise InputError(
                f"param {', '.join(unknown)}: not a runtime parameter of {self.name} "
                f"(runtime: {', '.join(runtime) or 'none'})",
                param="param",
            )
        out = []
        for k in runtime:
            if k in given:
                out.append(float(given[k]))
            elif k in self.defaults:
                out.append(float(self.defaults[k]))
            else:
                raise InputError(
                    f"param {k} has no value: pass --param {k}=VALUE (or generate with --default {k}=VALUE)",
                    param="param",
                )
        return out

    def source(self) -> Potential | Metric:
        """Rebuild the Potential or Metric with the whitelist parser (the expression text is untrusted)."""
        import sympy as sp

        from .potential import Metric, Potential

        params = {
            k: (None if v is None else sp.nsimplify(v, rational=True) if isinstance(v, float) else v)
            for k, v in self.params.items()
        }
        domain = {k: (float(v[0]), float(v[1])) for k, v in self.domain.items()}
        if self.kind == "graph":
            assert self.expression is not None  # checked in from_dict
            return Potential.parse(
                self.expression, self.coords, params, name=self.name, domain=domain, defaults=self.defaults
            )
        assert self.metric is not None
        return Metric.parse(
            self.metric,
            self.coords,
            params,
            name=self.name,
            domain=domain,
            defaults=self.defaults,
            signature=tuple(self.signature),
        )

    @property
    def riemannian(self) -> bool:
        """True when g is positive definite (the swarm and the graph closed forms need it)."""
        return self.signature == [self.dim, 0]


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _str_list(value: object, length: int | None = None) -> TypeGuard[list[str]]:
    return (
        isinstance(value, list) and (length is None or len(value) == length) and all(isinstance(t, str) for t in value)
    )


def _field_checks(d: dict[str, Any]) -> list[tuple[bool, str]]:
    """(holds, what it says) for every field; each guards its own types, so a wrong type gets its message."""
    coords_ok = _str_list(d["coords"])
    dim_ok = coords_ok and _is_int(d["dim"]) and d["dim"] == len(d["coords"])
    checks = [
        (d["kind"] in KINDS, f"kind must be one of {', '.join(KINDS)}"),
        (coords_ok, "coords is not a list of names"),
        (dim_ok, "dim does not match coords"),
        (d["kind"] != "graph" or isinstance(d["expression"], str), "a graph needs its expression text"),
        (
            d["kind"] != "metric"
            or (
                dim_ok
                and isinstance(d["metric"], list)
                and len(d["metric"]) == d["dim"]
                and all(_str_list(r, d["dim"]) for r in d["metric"])
            ),
            "a metric needs dim x dim component texts",
        ),
        (
            isinstance(d["params"], dict) and all(v is None or _is_number(v) for v in d["params"].values()),
            "params must map names to numbers or null",
        ),
        (
            isinstance(d["defaults"], dict) and all(_is_number(v) for v in d["defaults"].values()),
            "defaults must map names to numbers",
        ),
        (
            coords_ok
            and isinstance(d["domain"], dict)
            and sorted(d["domain"]) == sorted(d["coords"])
            and all(
                isinstance(b, list) and len(b) == 2 and all(_is_number(v) for v in b) for b in d["domain"].values()
            ),
            "domain must give [lo, hi] for every coordinate",
        ),
        (
            isinstance(d["functions"], dict) and all(_is_int(v) and v > 0 for v in d["functions"].values()),
            "functions must map names to positive output lengths",
        ),
        (
            isinstance(d["files"], dict) and all(isinstance(v, str) and _SHA256.match(v) for v in d["files"].values()),
            "files must map relative paths to sha256 digests",
        ),
    ]
    checks.append(
        (
            dim_ok
            and isinstance(d["signature"], list)
            and len(d["signature"]) == 2
            and all(_is_int(k) and k >= 0 for k in d["signature"])
            and sum(d["signature"]) == d["dim"],
            "signature must be [p, q] with p + q = dim",
        )
    )
    checks.append((_kernel_ok(d), "kernel must list the point quantities the kernel function concatenates"))
    checks += [
        (isinstance(d[k], str), f"{k} is not a string")
        for k in ("command", "geoswarm_version", "sympy_version", "casadi_version")
    ]
    return checks


def _kernel_ok(d: dict[str, Any]) -> bool:
    """The kernel's parts are distinct point quantities in API order whose lengths add up to the kernel's."""
    parts, funcs = d["kernel"], d["functions"]
    if not _str_list(parts) or not isinstance(funcs, dict):
        return False
    if "kernel" not in funcs:
        return parts == []
    order = [q for q in POINT_QUANTITIES if q in parts]
    return (
        bool(parts)
        and parts == order
        and all(q in funcs and _is_int(funcs[q]) for q in parts)
        and funcs["kernel"] == sum(funcs[q] for q in parts)
    )


def _is_number(value: object) -> bool:
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and value == value
        and abs(value) != float("inf")
    )
