# Sourced by the scripts that run the CLI: builds outside the clone, and
# sets $bin to the `wnoffset` to run. WNOFFSET_BIN names a given binary
# instead (a frozen copy, so the tree can be rebuilt while the runs go on).
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/wnoffset/target}"
if [ -n "${WNOFFSET_BIN:-}" ]; then
  bin=$WNOFFSET_BIN
else
  cargo build --release --bin wnoffset
  bin="$CARGO_TARGET_DIR/release/wnoffset"
fi
