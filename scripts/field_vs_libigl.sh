#!/usr/bin/env bash
# Field throughput against libigl's (unsmoothed) fast winding number on the
# same queries, in one run: `wnoffset bench field MESH` (every face
# barycentre, median of 5, with its max error against the slow reference,
# and the rate of values with their gradients, the Jacobian's rows),
# then libigl's `fast_winding_number(V, F, Q)` on the barycentres of the
# same file, both on every core, and their ratio.
# Usage: scripts/field_vs_libigl.sh MESH [MESH ...]
# The virtual environment with libigl goes to $IGL_VENV (default
# ~/.cache/wnoffset/igl-venv) and is made on first use (needs PyPI).
# libigl's triangle-soup call builds its tree on every call, so its query
# time is (t(4 Q) - t(Q)) / 3; the rate with the build is printed too.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=${IGL_VENV:-$HOME/.cache/wnoffset/igl-venv}
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet libigl numpy
fi
source scripts/wnoffset_bin.sh
for mesh in "$@"; do
  ours=$("$bin" bench field "$mesh" --repeat 5 --check 200)
  rate=$(echo "$ours" | awk '/^throughput/ {print $2}')
  err=$(echo "$ours" | awk '/^max \|W - ref\|/ {print $5; exit}')
  with_gradients=$(echo "$ours" | awk '/^with gradients/ {print $(NF - 2)}')
  "$venv/bin/python" - "$mesh" "$rate" "$err" "$with_gradients" <<'PY'
import sys, time
import numpy as np, igl
mesh, ours, err, with_gradients = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4]
V, F = igl.read_triangle_mesh(mesh)[:2]
Q = np.ascontiguousarray(V[F].mean(axis=1))
Q4 = np.ascontiguousarray(np.vstack([Q] * 4))
once, four = [], []
for _ in range(5):
    t = time.perf_counter(); igl.fast_winding_number(V, F, Q); once.append(time.perf_counter() - t)
    t = time.perf_counter(); igl.fast_winding_number(V, F, Q4); four.append(time.perf_counter() - t)
t1, t4 = float(np.median(once)), float(np.median(four))
query = max((t4 - t1) / 3, 1e-9)
print(f"{mesh} ({len(F)} faces, {len(Q)} barycentres)")
print(f"  wnoffset bench field  {ours:12.0f} evaluations/s  (max |W - ref| {err})")
print(f"  libigl query only     {len(Q) / query:12.0f} evaluations/s   ratio {ours * query / len(Q):.2f}")
print(f"  libigl with its build {len(Q) / t1:12.0f} evaluations/s   ratio {ours * t1 / len(Q):.2f}")
print(f"  wnoffset with gradients {float(with_gradients):10.0f} value-and-gradient evaluations/s")
PY
done
