#!/usr/bin/env bash
# Regenerates screenshots/*.png from the current build: each a scripted
# editor run to the end on a real CAD part (the bundled nut, or the filleted
# L-block of assets/), prepared first as `wnoffset offset` prepares it,
# captured from the real window under Xvfb.
# Usage: scripts/screenshots.sh   (a few minutes on 2 cores; needs xvfb-run)
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/wnoffset/target}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp/wnoffset-xdg}"
mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
cargo build --release --bin wnoffset-editor --bin wnoffset
editor="$CARGO_TARGET_DIR/release/wnoffset-editor"
work=${SCREENSHOT_WORK:-/tmp/wnoffset-screenshots}
mkdir -p "$work"
"$CARGO_TARGET_DIR/release/wnoffset" prepare assets/NH-Rep__00000006.obj -o "$work/nut.obj" > /dev/null
"$CARGO_TARGET_DIR/release/wnoffset" prepare assets/trimesh__groups.obj -o "$work/l-block.obj" > /dev/null
# More steps than any plan has: the run goes to its end (compensation included).
all=1000
shot() {
  local out=$1; shift
  echo "screenshots/$out"
  xvfb-run -a -s "-screen 0 1920x1200x24" "$editor" --size 1280x800 "$@" --screenshot "screenshots/$out"
}
# The first impression: `cargo run --release`, the bundled nut run to the end
# (Run prepares it, as `wnoffset offset` does), the Metrics tab.
shot overview.png --run-steps $all --tab metrics
shot slice.png --open "$work/l-block.obj" --run-steps $all --distance 3% --slice z=0.5
shot slice-cut.png --open "$work/l-block.obj" --run-steps $all --distance 3% --slice y=0.5 --cut
shot histogram.png --open "$work/nut.obj" --run-steps $all --distance 2% --tab metrics
shot patches.png --open "$work/nut.obj" --run-steps $all --distance 2% --tab patches
shot colour.png --open "$work/nut.obj" --run-steps $all --distance 2% --color-by distance --probe 0.5,0.45
shot help.png --open "$work/nut.obj" --show-help
# A cracked STL export: the window offers the weld (the scripted run then
# exits non-zero, as a file it could not open).
shot repair.png --open tests/data/trimesh__featuretype.STL || true
