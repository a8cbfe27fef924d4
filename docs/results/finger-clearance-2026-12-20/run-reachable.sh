#!/usr/bin/env bash
# Issue 17, after run.sh: the same two models (trained with the fingers kept clear) evaluated
# with the greedy choice passing over unreachable grasps (controller.reachable_grasps_only).
set -euo pipefail
out=docs/results/finger-clearance-2026-12-20
q=./target/release/qpick
reach=configs/experiments/finger-clearance-reachable.toml
run() { "$q" eval "$@" --runs 2 > /dev/null 2>&1; }
for suite in flat packed; do
  run --config $reach --model models/experiments/qpick-clear-s1 --suite scenes/$suite --out $out/clear-s1-$suite-reachable &
  run --config $reach --model models/experiments/qpick-clear-s2 --suite scenes/$suite --out $out/clear-s2-$suite-reachable &
  wait
done
