# ruff: noqa: E501  (the peer programs are text; their long lines are C++ and Python inside strings)
"""Peer programs of ``geoswarm bench kernel``, run in their own process: SymForce and CasADi's C generator.

SymForce (the ``bench`` extra) derives the same graph closed forms with its
own symbolic engine, generates its fused C++ function and times it with
Eigen; CasADi's code generator emits C for the folder's saved
``kernel.casadi``. Each builds its timing program into the folder given as
its last argument and prints its code-generation seconds; the bench runs
the programs itself, alternately with geoswarm's, so that machine noise
hits all of them alike.
"""

from __future__ import annotations

# argv: expression (the benchmark's own fixed cases), coords, params, parts, output folder
SYMFORCE_KERNEL = r"""
import pathlib, subprocess, sys, tempfile, time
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
tmp = pathlib.Path(tempfile.mkdtemp())
cg.generate_function(output_dir=tmp, skip_directory_nesting=True)
gen_s = time.perf_counter() - t0
hdr = next(tmp.rglob("peer_kernel.h"))
decl = "".join(f"Eigen::Matrix<double,{m.shape[0]},1> o{k};" for k, m in enumerate(mats))
args = ", ".join(f"&o{k}" for k in range(len(mats)))
sink = " + ".join(f"o{k}(0)" for k in range(len(mats)))
timer = f'''
#include <chrono>
#include <cstdio>
#include "{hdr}"
int main() {{
  const int N = 1024; static double xs[N * {n}];
  for (int i = 0; i < N * {n}; ++i) xs[i] = -2.0 + 4.0 * ((i * 7919) % 1000) / 1000.0;
  Eigen::Matrix<double,{n},1> x; Eigen::Matrix<double,{len(ps)},1> p; p.setConstant(2.0);
  {decl}
  double best = 1e30, s = 0;
  for (int rep = 0; rep < 15; ++rep) {{
    auto t0 = std::chrono::steady_clock::now();
    for (int k = 0; k < 20; ++k) for (int i = 0; i < N; ++i) {{
      for (int j = 0; j < {n}; ++j) x(j) = xs[i * {n} + j];
      sym::PeerKernel<double>(x, p, {args}); s += {sink};
    }}
    double ns = std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count() / (20.0 * N);
    if (ns < best) best = ns;
  }}
  std::fprintf(stderr, "%g\\n", s); std::printf("%.3f\\n", best);
}}
'''
(tmp / "timer.cc").write_text(timer)
eigen = [d for d in ("/usr/include/eigen3", "/usr/local/include/eigen3") if pathlib.Path(d, "Eigen").is_dir()]
if not eigen:
    sys.exit("Eigen headers not found (apt-get install libeigen3-dev)")
subprocess.run(["c++", "-std=c++14", "-O2", f"-I{eigen[0]}", str(tmp / "timer.cc"), "-o", str(dest / "symforce_timer")], check=True)
print(gen_s)
"""

# argv: kernel.casadi path, dim, nparam, output folder
CASADI_C_KERNEL = r"""
import pathlib, subprocess, sys, tempfile, time
import casadi as ca
path, n, npar, dest = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), pathlib.Path(sys.argv[4])
f = ca.Function.load(path)
tmp = pathlib.Path(tempfile.mkdtemp())
t0 = time.perf_counter()
cg = ca.CodeGenerator("peer.c", {"with_header": True})
cg.add(f)
cg.generate(str(tmp) + "/")
gen_s = time.perf_counter() - t0
timer = f'''
#include <stdio.h>
#include <time.h>
#include "peer.h"
#define NPTS 1024
int main(void) {{
  static casadi_real xs[NPTS * {n}], out[{f.nnz_out(0)}], w[{max(f.sz_w(), 1)}];
  static casadi_int iw[{max(f.sz_iw(), 1)}];
  casadi_real p[{max(npar, 1)}] = {{2}}; const casadi_real *arg[{max(f.sz_arg(), 2)}]; casadi_real *res[{max(f.sz_res(), 1)}];
  struct timespec t0, t1; double best = 1e30, s = 0; int rep, k, i;
  for (i = 0; i < NPTS * {n}; ++i) xs[i] = -2.0 + 4.0 * ((i * 7919) % 1000) / 1000.0;
  arg[1] = p; res[0] = out;
  for (rep = 0; rep < 15; ++rep) {{
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < 20; ++k) for (i = 0; i < NPTS; ++i) {{ arg[0] = xs + i * {n}; kernel(arg, res, iw, w, 0); s += out[0]; }}
    clock_gettime(CLOCK_MONOTONIC, &t1);
    {{ double ns = ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / (20.0 * NPTS); if (ns < best) best = ns; }}
  }}
  fprintf(stderr, "%g\\n", s); printf("%.3f\\n", best); return 0;
}}
'''
(tmp / "timer.c").write_text(timer)
subprocess.run(["cc", "-std=gnu99", "-O2", f"-I{tmp}", "-include", str(tmp / "peer.c"), str(tmp / "timer.c"), "-lm", "-o", str(dest / "casadi_timer")], check=True)
print(gen_s)
"""
