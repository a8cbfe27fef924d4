#!/usr/bin/env bash
# The agents of train.sh, shipped as the mean of their last 10 kept checkpoints (`qpick ship
# --session runs/push-clear-sK --name qpick-push-clear-sK-avg10 --out models/experiments
# --average-last 10`), evaluated with today's code and the shipped config (configs/sim.toml),
# 2 runs per scene, as the shipped recipe's seed pairs 1–3 were (docs/results/empty-fix-2026-12-21).
# Usage: eval.sh K SUITE [SUITE …] (a suite of scenes/, or unseen-flat).
set -euo pipefail
k=$1; shift
exec bash docs/results/eval-seed.sh configs/sim.toml models/experiments/qpick-push-clear-s$k-avg10 \
  docs/results/shipped-code-2026-12-22/push-clear-s$k-avg10 "$@"
