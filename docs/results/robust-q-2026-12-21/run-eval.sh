#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the force-limited grasp-only agents of 2026-12-20
# (models/experiments/qpick-guarded-grasp-sK, trained with each pixel's own Q) evaluated with
# the greedy choice judged by the Q-map's mean over ±MM mm (configs/experiments/robust-qMM-seedK.toml),
# and again with their own configs (MM = 0) for a baseline from the same build and sitting.
# Usage: run-eval.sh SUITE MM SEED [SEED …]; two evaluations at a time.
set -euo pipefail
out=docs/results/robust-q-2026-12-21
q=${QPICK:-./target/release/qpick}
suite=$1 mm=$2; shift 2
run() {
  local s=$1 cfg
  if [ "$mm" = 0 ]; then
    cfg=configs/experiments/guarded-seed$s.toml; [ "$s" = 1 ] && cfg=configs/experiments/guarded.toml
  else
    cfg=configs/experiments/robust-q$mm-seed$s.toml
  fi
  "$q" eval --config "$cfg" --model models/experiments/qpick-guarded-grasp-s$s \
    --suite scenes/$suite --runs 2 --out $out/guarded-grasp-s$s-q$mm-$suite > /dev/null 2>&1
}
set -- "$@"
while [ $# -gt 0 ]; do
  run "$1" & p1=$!; shift
  if [ $# -gt 0 ]; then run "$1" & p2=$!; shift; wait $p2; fi
  wait $p1
done
