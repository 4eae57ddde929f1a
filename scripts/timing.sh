#!/usr/bin/env bash
# Times two builds of `wnoffset offset` side by side on the same machine:
# fandisk +2% and joint +2% (../shared/data/gallery, default parameters),
# runs alternating A B A B so that load affects both alike; prints each
# run's wall time and the medians.
# Usage: scripts/timing.sh OLD_BIN [NEW_BIN] [ROUNDS]
#   OLD_BIN  a frozen binary of the build to compare against
#   NEW_BIN  default: this tree's release build
#   ROUNDS   runs of each binary per model (default 3)
set -euo pipefail
cd "$(dirname "$0")/.."
old=${1:?usage: scripts/timing.sh OLD_BIN [NEW_BIN] [ROUNDS]}
if [ -n "${2:-}" ]; then
  new=$2
else
  export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/wnoffset/target}"
  cargo build --release --bin wnoffset
  new="$CARGO_TARGET_DIR/release/wnoffset"
fi
rounds=${3:-3}
data=${WNOFFSET_SHARED_DATA:-../shared/data}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
models="$data/gallery/libigl-tutorial-data__fandisk.off $data/gallery/avaxman-DirectionalFields-school__joint.off"
run() { # bin model tag -> wall seconds
  local start end
  start=$(date +%s.%N)
  "$1" offset "$2" -o "$out/$3.obj" --distance=2% --quiet > /dev/null 2> "$out/$3.log"
  end=$(date +%s.%N)
  python3 -c "print(f'{$end - $start:.1f}')"
}
echo "A = $old"
echo "B = $new"
echo "threads: ${RAYON_NUM_THREADS:-all} of $(nproc)"
for m in $models; do
  name=$(basename "${m%.*}")
  a=(); b=()
  for r in $(seq "$rounds"); do
    a+=("$(run "$old" "$m" "$name-a$r")")
    b+=("$(run "$new" "$m" "$name-b$r")")
    echo "$name +2% round $r: A ${a[-1]} s, B ${b[-1]} s"
  done
  python3 - "$name" "${a[*]}" "${b[*]}" <<'PY'
import statistics, sys
name, a, b = sys.argv[1], [float(x) for x in sys.argv[2].split()], [float(x) for x in sys.argv[3].split()]
ma, mb = statistics.median(a), statistics.median(b)
print(f"{name} +2%: median A {ma:.1f} s, B {mb:.1f} s, B/A {mb / ma:.2f}")
PY
done
