#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine; commit 06b013e, whose
# controller has controller.bin_release_clearance_m): the shipped recipe's three seed pairs
# (models/experiments/qpick-palm-guard-sK-avg10) on the sparse and medium scenes of the flat
# and tilted suites, 2 runs per scene, with the reach config (base-*) and with the held object
# lowered into the bin before the release (low-release-*: low-release-seedK.toml). Counted
# with ../bin-margin-2026-12-21/lost.py, timed with `qpick cycle-time --transitions`.
# Usage: run.sh K [K …]
set -euo pipefail
q=${QPICK:-./target/release/qpick}
here=docs/results/low-release-2026-12-21
suites=$(mktemp -d)
for s in flat tilted; do
  mkdir -p "$suites/$s-sm"
  cp scenes/$s/sparse-* scenes/$s/medium-* "$suites/$s-sm/"
done
for k in "$@"; do
  for s in flat tilted; do
    "$q" eval --config configs/experiments/reach-seed$k.toml \
      --model models/experiments/qpick-palm-guard-s$k-avg10 --suite "$suites/$s-sm" --runs 2 \
      --out $here/base-s$k-$s-sm > /dev/null 2>&1
    "$q" eval --config $here/low-release-seed$k.toml \
      --model models/experiments/qpick-palm-guard-s$k-avg10 --suite "$suites/$s-sm" --runs 2 \
      --out $here/low-release-s$k-$s-sm > /dev/null 2>&1
  done
done
