#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the models trained with the plan check and the palm
# guard (train.sh; shipped as the mean of their last 10 kept checkpoints:
# `qpick ship --session runs/palm-guard-sK --name qpick-palm-guard-sK-avg10
# --out models/experiments --average-last 10`) evaluated as ../reach-2026-12-21 evaluates the
# earlier recipe's models: configs/experiments/reach-seedK.toml, 2 runs per scene, one at a
# time (a training ran beside them).
# Usage: eval.sh K SUITE [SUITE …] (a suite of scenes/, or unseen-flat).
set -euo pipefail
k=$1; shift
exec bash docs/results/eval-seed.sh configs/experiments/reach-seed$k.toml \
  models/experiments/qpick-palm-guard-s$k-avg10 \
  docs/results/trained-palm-guard-2026-12-21/palm-guard-s$k-avg10 "$@"
