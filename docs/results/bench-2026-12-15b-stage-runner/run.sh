#!/bin/bash
# The #14 before/after bench, second sitting (2026-12-15, later; BENCHMARKS.md "Stage runner and typed contract").
# BEFORE: a checkout of 12aae4c with its whole workspace built there (`cargo build --release --workspace`;
# a target/ copied from another tree must have its sources touched first, or cargo keeps the copied
# process binaries); AFTER: this checkout, built.
# Alternating rounds on a quiet machine: full-suite rounds (`full`), then network-only rounds (`fcn`,
# `qpick bench --only fcn`). The after rounds run the classic cycle (as before: the fast cycle
# came later) so that the training rows drive the same motions.
# Usage: BEFORE=/path/to/12aae4c-checkout AFTER=/path/to/this-checkout OUT=dir ./run.sh FULL_ROUNDS FCN_ROUNDS
# Tables: python3 docs/results/bench-2026-12-15-stage-runner/compare.py OUT
set -eu
: "${BEFORE:?}" "${AFTER:?}" "${OUT:?}"
full=${1:-2}; fcn=${2:-6}
mkdir -p "$OUT"
cp "$AFTER/configs/sim.toml" "$OUT/sim.toml.orig"
sed 's/^cycle = "fast"/cycle = "classic"/' "$OUT/sim.toml.orig" > "$OUT/sim-classic.toml"
restore() { cp "$OUT/sim.toml.orig" "$AFTER/configs/sim.toml"; }
trap restore EXIT
for r in $(seq 1 "$full"); do
  (cd "$BEFORE" && ./target/release/qpick bench --json > "$OUT/before-$r.json")
  cp "$OUT/sim-classic.toml" "$AFTER/configs/sim.toml"
  (cd "$AFTER" && ./target/release/qpick bench --json > "$OUT/after-$r.json")
  restore
done
for r in $(seq 1 "$fcn"); do
  (cd "$BEFORE" && ./target/release/qpick bench --json --only fcn > "$OUT/fcn-before-$r.json")
  (cd "$AFTER" && ./target/release/qpick bench --json --only fcn > "$OUT/fcn-after-$r.json")
done
