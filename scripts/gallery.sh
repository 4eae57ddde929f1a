#!/usr/bin/env bash
# Regenerates docs/RESULTS.md: `wnoffset offset` (+2% and -2% of the major axis,
# default sigma and o_hat) then the metrics of `wnoffset check` on every model
# in ../shared/data/gallery and ../shared/data/open, on the raw CAD exports of
# ../shared/data/raw and dirty/trimesh__featuretype.STL (prepared first, as
# `wnoffset offset` prepares them), plus the assemblies at +1% (with
# --no-prepare, so their parts keep their ids).
# Usage: scripts/gallery.sh [model-filter-regex]   (takes a long time on 2 cores)
# GALLERY_TABLE_ONLY=1 only rewrites the table from the reports already there.
# GALLERY_RECHECK=1 (with it) first recomputes each gallery row's metrics from
# its output with the current `wnoffset check`, against the input prepared as
# `wnoffset offset` prepares it, for when the metrics changed but the engine did not.
set -euo pipefail
cd "$(dirname "$0")/.."
# WNOFFSET_BIN runs a given binary instead of building one.
source scripts/wnoffset_bin.sh
data=../shared/data
out=${GALLERY_OUT:-/tmp/wnoffset-gallery}
mkdir -p "$out"
filter=${1:-.}
gallery_models="$(ls $data/gallery/*.{obj,off,stl} $data/open/*.obj 2>/dev/null)"
export_models="$(ls $data/raw/*.obj) $data/dirty/trimesh__featuretype.STL"
if [ -z "${GALLERY_TABLE_ONLY:-}" ]; then
models=$(echo $gallery_models $export_models | tr ' ' '\n' | grep -E "$filter" || true)
for m in $models; do
  name=$(basename "${m%.*}")
  for d in 2% -2%; do
    tag="$name@$d"
    if [ ! -f "$out/$tag.json" ]; then
      start=$(date +%s.%N)
      if "$bin" offset "$m" -o "$out/$tag.obj" --distance="$d" --quiet --json "$out/$tag.json.tmp" 2> "$out/$tag.log"; then
        mv "$out/$tag.json.tmp" "$out/$tag.json"
      else
        echo "FAILED $tag (see $out/$tag.log)"; continue
      fi
      echo "$tag: $(python3 -c "print(round($(date +%s.%N)-$start,1))") s"
    fi
  done
done
for m in $(ls $data/assembly/*.obj | grep -E "$filter" || true); do
  name=$(basename "${m%.*}")
  tag="$name@1%"
  # --no-prepare: the parts (.partid) and the input's connectivity are kept, so
  # the part pairs below compare like with like.
  [ -f "$out/$tag.json" ] || { "$bin" offset "$m" -o "$out/$tag.obj" --distance=1% --no-prepare --quiet --json "$out/$tag.json.tmp" 2> "$out/$tag.log" && mv "$out/$tag.json.tmp" "$out/$tag.json" || echo "FAILED $tag"; }
done
fi
if [ -n "${GALLERY_RECHECK:-}" ]; then
for m in $(echo $gallery_models $export_models | tr ' ' '\n' | grep -E "$filter" || true); do
  name=$(basename "${m%.*}")
  for d in 2% -2%; do
    tag="$name@$d"
    [ -f "$out/$tag.json" ] || continue
    input="$m"
    if python3 -c "import json,sys; sys.exit(0 if json.load(open(sys.argv[1]))['prepared'] else 1)" "$out/$tag.json"; then
      input="$out/$name.prepared.obj"
      [ -f "$input" ] || "$bin" prepare "$m" -o "$input" > /dev/null
    fi
    "$bin" check "$input" "$out/$tag.obj" --target="$d" --json "$out/$tag.check.json" > /dev/null
    python3 - "$out/$tag.json" "$out/$tag.check.json" <<'PY'
import json, os, sys
report, check = sys.argv[1], sys.argv[2]
r = json.load(open(report)); r["metrics"] = json.load(open(check))
json.dump(r, open(report + ".tmp", "w"), indent=1); os.replace(report + ".tmp", report)
PY
    echo "rechecked $tag"
  done
done
fi
# The assemblies' own intersections (the input checked against itself), to tell
# new part-part intersections from those the input already had.
for m in $data/assembly/*.obj; do
  name=$(basename "${m%.*}")
  [ -f "$out/$name.input-check.json" ] || "$bin" check "$m" "$m" --json "$out/$name.input-check.json" > /dev/null
done
mkdir -p docs
python3 - "$out" $gallery_models -- $export_models > docs/RESULTS.md <<'PY'
import json, sys, glob, os
out = sys.argv[1]
split = sys.argv.index("--")
tags = lambda paths: [os.path.splitext(os.path.basename(m))[0] + d for m in paths for d in ("@2%", "@-2%")]
wanted, exports = tags(sys.argv[2:split]), tags(sys.argv[split + 1:])
def table_rows(wanted):
  rows = []
  for tag in wanted:
    f = os.path.join(out, tag + ".json")
    if not os.path.exists(f):
        continue
    r = json.load(open(f)); o, m = r["offset"], r["metrics"]
    si = m["self_intersections"]; dist = m["distance"]["smooth"]; dh = m["dihedral"]
    rel = dist.get("relative") or {}
    t = sum(s["seconds"]["total"] for s in o["steps"])
    kept = dh.get("kept")
    kept = f'{kept["mean_deg"]:.3f} ({kept["left_out"]})' if kept else "-"
    vso, vsk = dh.get("vs_offset"), dh.get("vs_offset_kept")
    vso = f'{vso["mean_deg"]:.3f} / {vsk["mean_deg"]:.3f}' if vso and vsk else "-"
    uq = m.get("unsqueezed_quality")
    uq = f'{uq["quality"]["min_angle_deg"]:.1f} ({uq["squeezed_faces"]})' if uq else "-"
    ks = m["distance"].get("smooth_kept") or {}
    krel = (ks.get("stats") or {}).get("relative")
    ks = f'{krel["p05"]:.3f}..{krel["p95"]:.3f} ({ks["left_out"]})' if krel else (f'none kept ({ks["left_out"]})' if ks else "-")
    zone = m["distance"].get("miter_zone") or {}
    zrel = zone.get("relative")
    zone = f'{zrel["p05"]:.3f}..{zrel["p95"]:.3f} ({zrel["count"]})' if zrel else "-"
    rows.append((tag, m["output"]["faces"], si["num_faces"], m["flipped_faces"]["count"], dh["mean_deg"], dh["p95_deg"],
                 rel.get("median"), rel.get("p05"), rel.get("p95"), m["output_quality"]["min_angle_deg"],
                 f'{len(o["steps"])}{" (stalled)" if o.get("stalled") else ""}', t, kept, zone, vso, uq, ks))
  return rows
fmt = lambda x, p=3: "-" if x is None else (f"{x:.{p}f}" if isinstance(x, float) else str(x))
def table(wanted):
  rows = table_rows(wanted)
  print("| model @ distance | faces | self-int. faces | flipped | dihedral mean (deg) | dihedral p95 | dihedral mean, kept creases (swallowed) | dihedral mean vs exact offset: all / kept | dist median | dist p05 | dist p95 | dist p05..p95 over the kept surface (smooth vertices left out) | miter zone p05..p95 (vertices) | min angle (deg) | min angle away from swallowed creases (squeezed faces) | steps | time (s) |")
  print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
  for r in rows:
    print("| " + " | ".join([r[0], str(r[1]), str(r[2]), str(r[3]), fmt(r[4]), fmt(r[5]), r[12], r[14], fmt(r[6]), fmt(r[7]), fmt(r[8]), r[16], r[13], fmt(r[9], 1), r[15], str(r[10]), fmt(r[11], 0)]) + " |")
  done = {r[0] for r in rows}
  missing = [t for t in wanted if t not in done]
  if missing:
    print("\nNot run yet (no report in the output folder): " + ", ".join(missing) + ".")
print("# Gallery results\n")
print("Generated by `scripts/gallery.sh` (offset with default sigma 0.005 and o_hat 0.2, then the metrics of `wnoffset check`).")
print("Distances are smooth-region vertex distances to the input divided by the target; the miter zone (smooth vertices whose closest input point is on a crease, where a sharp offset is meant to be farther than the target) is measured to the moved face planes instead (`metrics/distance.rs`).")
print("Faces are the offset mesh's: an input the field cannot resolve is prepared (remeshed to edges of 3 sigma) first, as `wnoffset offset` does.\n")
table(wanted)
print("\nFor negative targets the relative distances are distance / target, so p05 and p95 swap sides of 1.")
print("\"Kept creases\": the input's feature edges whose miter point (where the two moved face planes meet) is no closer than 0.98 of the target to the rest of the input and, where the offset moves into the crease's wedge, lies within reach of both faces (neither face's foot of it past a free border of an open surface), where the offset moves away from it, both faces' moved planes are there beside the miter point (halfway to their own offset of the crease), i.e. the creases the exact offset has at their place (`metrics/kept_creases.rs`); in brackets, the number of feature edges it swallows (a chamfer or slot narrower than the offset, the ends of edges by a corner of an inward offset, rims by a concave corner of an outward offset or by a wall bending tighter than it, the tips of nut-open's chamfer).")
print("\"Kept surface\": the smooth vertices whose offset point along their normal is no closer than 0.98 of the target to the rest of the input, i.e. where the exact offset has surface for them (`metrics/kept_surface.rs`); in brackets, the smooth vertices left out (a wall thinner than twice the offset, the band within the offset of a crease it moves past).")
print("\"Vs exact offset\": the deviation from the angle the exact offset has where the output puts each crease, instead of the input's angle (`metrics/offset_crease_angles.rs`): the two differ only beside curved faces, where an exact offset moves a crease to a point of another normal (sh2's ridges: 90 deg in the input, 66 deg in its exact +2% offset).")
print("\"Away from swallowed creases\": the smallest angle over the faces with no vertex on or next to a crease that the exact offset swallows (`metrics::faces_beside_swallowed`); keeping its connectivity, a mesh has to squeeze those faces to no width.")
print("\"(stalled)\": the run stopped early because its last 8 steps were all given back whole by the untangle guard (`MAX_STALLED_STEPS`).")
def worst_curves(wanted):
  """Rows whose dihedral mean misses the 1 degree target, with the feature
  curves that account for most of it (`metrics/crease_curves.rs`)."""
  rows = []
  for tag in wanted:
    f = os.path.join(out, tag + ".json")
    if not os.path.exists(f):
      continue
    dh = json.load(open(f))["metrics"]["dihedral"]
    curves = dh.get("curves")
    if dh["mean_deg"] < 1.0 or not curves:
      continue
    where = lambda c: ", ".join(f'{a:.2f}' if abs(b - a) < 5e-4 * (1 + abs(a)) else f'{a:.2f}..{b:.2f}' for a, b in zip(c["min"], c["max"]))
    kept = lambda c: "" if c.get("kept") is None else f', {c["kept"]} kept'
    worst = curves[0]
    rows.append(f'| {tag} | {dh["mean_deg"]:.3f} | {worst["share_deg"]:.3f}: {worst["edges"]} edges{kept(worst)}, mean {worst["mean_deg"]:.2f}, input angle {worst["angle_in_deg"]:.0f}, at ({where(worst)}) | {sum(c["share_deg"] for c in curves[:3]):.3f} | {sum(c["share_deg"] for c in curves):.3f} |')
  if rows:
    print("\nWhere the rows that miss the dihedral target lose it: the feature curves (chains of feature edges between corners) that account for most of the mean, each curve's share being its deviations' sum over all measured edges (`wnoffset check`'s \"worst curves\", `metrics/crease_curves.rs`).\n")
    print("| model @ distance | dihedral mean | worst curve: share of the mean (edges, kept creases, mean, input angle, bounding box x, y, z) | share of the worst 3 | of the worst 10 |")
    print("|---|---|---|---|---|")
    for r in rows:
      print(r)
worst_curves(wanted)
if table_rows(exports):
    print("\n## Prepared CAD exports\n")
    print("The raw OpenCascade tessellations of ../shared/data/raw and the cracked STL export dirty/trimesh__featuretype.STL, which `wnoffset offset` welds and remeshes (`wnoffset prepare`, edges of 3 sigma) before the offset; the metrics are against the prepared mesh. Same columns and defaults as above.\n")
    table(exports)
    worst_curves(exports)
asm = sorted(glob.glob(os.path.join(out, "*.input-check.json")))
if asm:
    print("\n## Assemblies\n")
    print("Part pairs whose faces touch or cross (exact predicates), in the input and after the offset; parts are the `.partid` groups, else the connected components.\n")
    print("| model @ distance | parts | touching/crossing part pairs in the input | in the output | new pairs | self-int. faces in / out | flipped | time (s) |")
    print("|---|---|---|---|---|---|---|---|")
    pairs = lambda si: {tuple(g["groups"]) for g in si["between_groups"]}
    for f in asm:
        name = os.path.basename(f)[: -len(".input-check.json")]
        inp = json.load(open(f))["self_intersections"]
        rep = os.path.join(out, name + "@1%.json")
        if not os.path.exists(rep):
            print(f"| {name}@1% | {inp['num_groups']} | {len(pairs(inp))} | not run | | {inp['num_faces']} / - | | |")
            continue
        r = json.load(open(rep)); m = r["metrics"]; si = m["self_intersections"]
        if si["grouping"] != inp["grouping"]:
            print(f"| {name}@1% | {si['num_groups']} | {len(pairs(inp))} ({inp['grouping']}) | {len(pairs(si))} ({si['grouping']}) | not comparable | {inp['num_faces']} / {si['num_faces']} | {m['flipped_faces']['count']} | |")
            continue
        new = sorted(pairs(si) - pairs(inp))
        t = sum(s["seconds"]["total"] for s in r["offset"]["steps"])
        print(f"| {name}@1% | {si['num_groups']} | {len(pairs(inp))} | {len(pairs(si))} | {len(new)}{' ' + str(new) if new else ''} | {inp['num_faces']} / {si['num_faces']} | {m['flipped_faces']['count']} | {t:.0f} |")
PY
# Where and how the reports were measured (machine, engine commit, load), if noted.
[ -f "$out/NOTE.md" ] && { echo; cat "$out/NOTE.md"; } >> docs/RESULTS.md
echo "wrote docs/RESULTS.md"
