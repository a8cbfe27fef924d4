#!/usr/bin/env bash
# The agents of train.sh, shipped as the mean of their last 10 kept checkpoints (`qpick ship
# --session runs/packed-mix-sK --name qpick-packed-mix-sK-avg10 --out models/experiments
# --average-last 10`), evaluated with the shipped config (configs/sim.toml), 2 runs per scene.
# Usage: eval.sh K SUITE [SUITE …] (a suite of scenes/, or unseen-flat).
set -euo pipefail
k=$1; shift
exec bash docs/results/eval-seed.sh configs/sim.toml models/experiments/qpick-packed-mix-s$k-avg10 \
  docs/results/packed-mix-2026-12-22/packed-mix-s$k-avg10 "$@"
