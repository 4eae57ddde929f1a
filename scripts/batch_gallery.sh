#!/usr/bin/env bash
# Offsets every model of ../shared/data/gallery by +2% as one batch, first
# with --jobs 2 (two files at once, each on its share of the cores), then
# with --jobs 1 (one file after another, each on every core), and writes
# both summaries and the two wall times to docs/batch-gallery.md (with the
# --jobs 2 summary as docs/batch-gallery.csv and .json).
# Usage: scripts/batch_gallery.sh   (takes a long time on 2 cores)
# BATCH_OUT=DIR keeps the runs there (default /tmp/wnoffset-batch-gallery); a
# run whose WALL file is there already is not repeated, so the page can be
# rewritten from finished runs. WNOFFSET_BIN runs a given binary.
# BATCH_EXCLUDE=REGEX leaves out the gallery files whose name matches (the
# page says which, and BATCH_EXCLUDE_WHY why).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/wnoffset_bin.sh
out=${BATCH_OUT:-/tmp/wnoffset-batch-gallery}
inputs=$(ls ../shared/data/gallery/*.{obj,off,stl,ply} 2>/dev/null | grep -Ev "${BATCH_EXCLUDE:-^$}" || true)
excluded=$(ls ../shared/data/gallery/*.{obj,off,stl,ply} 2>/dev/null | grep -E "${BATCH_EXCLUDE:-^$}" | xargs -r -n1 basename | tr '\n' ' ' || true)
for jobs in 2 1; do
  dir="$out/jobs-$jobs"
  [ -f "$dir/WALL" ] && continue
  rm -rf "$dir" && mkdir -p "$dir"
  start=$(date +%s)
  status=0
  # shellcheck disable=SC2086
  "$bin" offset $inputs --distance=2% --jobs "$jobs" --out-dir "$dir" \
      --require targets --quiet || status=$?
  echo "exit $status wall $(( $(date +%s) - start )) s" > "$dir/WALL"
done
cp "$out/jobs-2/summary.csv" docs/batch-gallery.csv
cp "$out/jobs-2/summary.json" docs/batch-gallery.json
python3 - "$out" "$excluded" "${BATCH_EXCLUDE_WHY:-}" > docs/batch-gallery.md <<'PY'
import csv, sys, os
out, excluded, why = sys.argv[1], sys.argv[2].split(), sys.argv[3]
def wall(j):
    w = open(f"{out}/jobs-{j}/WALL").read().split()
    return int(w[1]), int(w[3])
def rows(j):
    return list(csv.DictReader(open(f"{out}/jobs-{j}/summary.csv")))
(s2, t2), (s1, t1) = wall(2), wall(1)
print("# The gallery as one batch\n")
print("Written by `scripts/batch_gallery.sh`: `wnoffset offset` on the files of ../shared/data/gallery "
      "with `--distance=2% --require targets --out-dir DIR`, with `--jobs 2` and with `--jobs 1`, "
      f"on this machine's {os.cpu_count()} cores.\n")
if excluded:
    print(f"Left out (BATCH_EXCLUDE): {', '.join(excluded)}" + (f": {why}" if why else "") + ".\n")
print("| run | wall time (s) | exit status | sum of the files' own times (s) |")
print("|---|---|---|---|")
for j, t, s in ((2, t2, s2), (1, t1, s1)):
    print(f"| `--jobs {j}` | {t} | {s} | {sum(float(r['seconds']) for r in rows(j)):.0f} |")
print(f"\n`--jobs 2` took {t2 / t1:.2f} of the time of one file after another.\n")
print("Its summary (docs/batch-gallery.csv, .json): distances over the target, "
      "angles in degrees; `missed` names the targets of docs/RESULTS.md a file missed.\n")
cols = ["input", "outcome", "exit_code", "steps", "seconds", "faces", "self_intersections",
        "flipped", "dihedral_mean", "p05", "p95", "min_angle", "missed_or_error"]
print("| " + " | ".join(cols) + " |")
print("|" + "---|" * len(cols))
def cell(r, c):
    v = r[c]
    if c == "input":
        return os.path.basename(v)
    try:
        f = float(v)
        if c in ("exit_code", "steps", "faces", "self_intersections", "flipped"):
            return f"{f:.0f}"
        return f"{f:.1f}" if c == "seconds" else f"{f:.3f}"
    except ValueError:
        return v
for r in rows(2):
    print("| " + " | ".join(cell(r, c) for c in cols) + " |")
PY
echo "wrote docs/batch-gallery.md"
