# ruff: noqa: E501  (the peer programs are text; their long lines are Python inside strings)
"""Peer generators of ``geoswarm bench kernel`` and ``bench generate``, run in their own process: SymForce and
CasADi's C code generator.

Each script only generates its peer's code into the folder given as its last
argument and prints, on its last line, its code-generation seconds and the
output sizes its timing program needs. The timing programs
(``templates/c/bench/symforce_timer.cc.j2``, ``casadi_timer.c.j2``) are
rendered and compiled by :mod:`.kernel` with the same flags as geoswarm's own,
so every program keeps all its outputs alive, reads p at run time and prints
a checksum of all its outputs.
"""

from __future__ import annotations

# argv: expression (the benchmark's own fixed cases), coords, params, parts, output folder.
# Prints: generation seconds, then the length of each output vector (in the order of parts).
SYMFORCE_KERNEL = r"""
import pathlib, sys, time
import symforce
symforce.set_epsilon_to_symbol()
import symforce.symbolic as sf
from symforce import codegen
from symforce.values import Values
expr, coords, params, parts = sys.argv[1], sys.argv[2].split(","), [p for p in sys.argv[3].split(",") if p], sys.argv[4].split(",")
dest = pathlib.Path(sys.argv[5])
t0 = time.perf_counter()
n = len(coords)
xs = [sf.Symbol(c) for c in coords]
ps = [sf.Symbol(p) for p in params] or [sf.Symbol("unused")]
F = sf.sympy.sympify(expr)  # SymForce's engine parses the text itself (no eval)
d1 = [F.diff(x) for x in xs]
d2 = [[d1[i].diff(xs[j]) for j in range(n)] for i in range(n)]
iW2 = 1 / (1 + sum(f * f for f in d1))
gi = [[(1 if i == j else 0) - d1[i] * d1[j] * iW2 for j in range(n)] for i in range(n)]
Rl = lambda a, b, c, d: (d2[a][c] * d2[b][d] - d2[a][d] * d2[b][c]) * iW2
R4 = [(a, b, c, d) for a in range(n) for b in range(n) for c in range(n) for d in range(n)]
outs = {
    "christoffel": lambda: [d1[a] * d2[b][c] * iW2 for a in range(n) for b in range(n) for c in range(n)],
    "riemann": lambda: [sum(gi[e][a] * Rl(a, b, c, d) for a in range(n)) for e, b, c, d in R4],
    "scalar_curvature": lambda: [sum(gi[a][c] * gi[b][d] * Rl(a, b, c, d) for a, b, c, d in R4)],
    "gaussian_curvature": lambda: [(d2[0][0] * d2[1][1] - d2[0][1] ** 2) * iW2 ** 2],
}
mats = [sf.Matrix(outs[q]()) for q in parts]
cg = codegen.Codegen(
    inputs=Values(x=sf.Matrix(xs), p=sf.Matrix(ps)),
    outputs=Values(**{f"o{k}": m for k, m in enumerate(mats)}),
    config=codegen.CppConfig(),
    name="peer_kernel",
)
cg.generate_function(output_dir=dest / "symforce", skip_directory_nesting=True)
print(time.perf_counter() - t0, *(m.shape[0] for m in mats))
"""

# argv: kernel.casadi path, output folder.
# Prints: generation seconds, nnz of the output, sz_w, sz_iw, sz_arg, sz_res, nnz of the parameter input.
CASADI_C_KERNEL = r"""
import pathlib, sys, time
import casadi as ca
f, dest = ca.Function.load(sys.argv[1]), pathlib.Path(sys.argv[2])
t0 = time.perf_counter()
(dest / "casadi").mkdir(parents=True, exist_ok=True)
cg = ca.CodeGenerator("peer.c", {"with_header": True})
cg.add(f)
cg.generate(str(dest / "casadi") + "/")
print(time.perf_counter() - t0, f.nnz_out(0), f.sz_w(), f.sz_iw(), f.sz_arg(), f.sz_res(), f.nnz_in(1))
"""
