#!/usr/bin/env bash
# Issue 17 (2026-12-21, 2-core machine): the push-and-grasp agents of train.sh (shipped as
# the mean of their last 10 kept checkpoints: `qpick ship --session runs/push-reach-sK
# --name qpick-push-reach-sK-avg10 --out models/experiments --average-last 10`), evaluated
# with the config they were trained with, 2 runs per scene, as the grasp-only agents of
# ../trained-palm-guard-2026-12-21 are (their eval.sh: the same config, the same suites).
# Usage: eval.sh K SUITE [SUITE …] (a suite of scenes/, or unseen-flat).
set -euo pipefail
k=$1; shift
exec bash docs/results/eval-seed.sh configs/experiments/reach-seed$k.toml \
  models/experiments/qpick-push-reach-s$k-avg10 \
  docs/results/push-reach-2026-12-21/push-reach-s$k-avg10 "$@"
