#!/bin/bash
# The #14 before/after bench, as run on 2026-12-15 (BENCHMARKS.md, "Stage runner and typed contract").
# BEFORE: a checkout of 12aae4c built with `cargo build --release --workspace`; AFTER: this checkout, built.
# Rounds alternate before/after on a quiet machine; the after rounds use the classic cycle
# (configs/experiments/classic-cycle.toml's cycle) so that the training rows compare like for like.
# Usage: BEFORE=/path/to/12aae4c-checkout AFTER=/path/to/this-checkout OUT=dir ./run.sh 1 2 3 4
set -eu
: "${BEFORE:?}" "${AFTER:?}" "${OUT:?}"
mkdir -p "$OUT"
cp "$AFTER/configs/sim.toml" "$OUT/sim.toml.orig"
sed 's/^cycle = "fast"/cycle = "classic"/' "$OUT/sim.toml.orig" > "$OUT/sim-classic.toml"
for r in "$@"; do
  (cd "$BEFORE" && ./target/release/qpick bench --json > "$OUT/before-$r.json")
  cp "$OUT/sim-classic.toml" "$AFTER/configs/sim.toml"
  (cd "$AFTER" && ./target/release/qpick bench --json > "$OUT/after-$r.json") || true
  cp "$OUT/sim.toml.orig" "$AFTER/configs/sim.toml"
done
