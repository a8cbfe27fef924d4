#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): a deeper bin (walls 12 cm instead of 8:
# workspace.bin_wall_height_m; the carry and release heights rise with them). The models
# trained with the plan check and the palm guard, with the reach config otherwise
# (configs/experiments/deep-bin-seedK.toml), and the heuristic with its stronger config
# (configs/experiments/deep-bin-heuristic.toml), 2 runs per scene, two evaluations at a time.
# Usage: eval.sh K SUITE [SUITE …] (K = 1, 2, 3 or heuristic; a suite of scenes/, or unseen-flat).
set -euo pipefail
k=$1; shift
out=docs/results/deep-bin-2026-12-21
if [ "$k" = heuristic ]; then
  exec bash docs/results/eval-seed.sh configs/experiments/deep-bin-heuristic.toml heuristic \
    $out/heuristic "$@"
fi
exec bash docs/results/eval-seed.sh configs/experiments/deep-bin-seed$k.toml \
  models/experiments/qpick-palm-guard-s$k-avg10 $out/deep-bin-s$k "$@"
