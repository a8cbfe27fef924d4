#!/usr/bin/env bash
# Issue 17 (2026-12-21, 2-core machine): the agents of train.sh (shipped as the mean of their
# last 10 kept checkpoints: `qpick ship --session runs/push-clear-sK --name
# qpick-push-clear-sK-avg10 --out models/experiments --average-last 10`), evaluated with the
# config they were trained with, 2 runs per scene (the evaluation never resets, so the key
# changes nothing there).
# Usage: eval.sh K SUITE [SUITE …] (a suite of scenes/, or unseen-flat).
set -euo pipefail
k=$1; shift
exec bash docs/results/eval-seed.sh configs/experiments/push-clear-seed$k.toml \
  models/experiments/qpick-push-clear-s$k-avg10 \
  docs/results/push-clear-2026-12-21/push-clear-s$k-avg10 "$@"
