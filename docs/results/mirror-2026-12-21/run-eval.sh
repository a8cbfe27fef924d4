#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the mirror-augmented grasp-only agents
# (models/experiments/qpick-mirror-sK, run-train.sh) on another suite, 2 runs per scene, each
# with its own seed config. Usage: run-eval.sh SUITE SEED [SEED …]; two evaluations at a time.
set -euo pipefail
out=docs/results/mirror-2026-12-21
q=${QPICK:-./target/release/qpick}
suite=$1; shift
ev() {
  "$q" eval --config configs/experiments/mirror-seed$1.toml --model models/experiments/qpick-mirror-s$1 \
    --suite scenes/$suite --runs 2 --out $out/mirror-s$1-$suite > /dev/null 2>&1
}
while [ $# -gt 0 ]; do
  ev "$1" & p1=$!; shift
  if [ $# -gt 0 ]; then ev "$1" & p2=$!; shift; wait $p2; fi
  wait $p1
done
