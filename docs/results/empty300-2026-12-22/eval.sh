#!/usr/bin/env bash
# The agents of train.sh, shipped as the mean of their last 10 kept checkpoints (`qpick ship
# --session runs/empty300-sK --name qpick-empty300-sK-avg10 --out models/experiments
# --average-last 10`), evaluated with the shipped config (configs/sim.toml: the 100-cell end
# test), 2 runs per scene, beside docs/results/sim-recipe-2026-12-21 (same suites, same config).
# Usage: eval.sh K SUITE [SUITE …] (a suite of scenes/, or unseen-flat).
set -euo pipefail
k=$1; shift
exec bash docs/results/eval-seed.sh configs/sim.toml models/experiments/qpick-empty300-s$k-avg10 \
  docs/results/empty300-2026-12-22/empty300-s$k-avg10 "$@"
