#!/usr/bin/env bash
# The agents of train.sh, shipped as the mean of their last 10 kept checkpoints (`qpick ship
# --session runs/sim-sK --name qpick-sim-sK-avg10 --out models/experiments --average-last 10`),
# evaluated with the shipped config (configs/sim.toml), 2 runs per scene.
# Usage: eval.sh K SUITE [SUITE …] (a suite of scenes/, or unseen-flat).
set -euo pipefail
k=$1; shift
exec bash docs/results/eval-seed.sh configs/sim.toml models/experiments/qpick-sim-s$k-avg10 \
  docs/results/sim-recipe-2026-12-21/sim-s$k-avg10 "$@"
