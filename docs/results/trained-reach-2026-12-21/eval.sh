#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the models trained with the reach keys (train.sh;
# shipped as the mean of their last 10 kept checkpoints: `qpick ship --session runs/reach-sK
# --name qpick-reach-sK-avg10 --out models/experiments --average-last 10`), evaluated with the
# config they were trained with (configs/experiments/reach-seedK.toml), 2 runs per scene.
# Usage: eval.sh K SUITE [SUITE …] (a suite of scenes/, or unseen-flat).
set -euo pipefail
k=$1; shift
exec bash docs/results/eval-seed.sh configs/experiments/reach-seed$k.toml \
  models/experiments/qpick-reach-s$k-avg10 \
  docs/results/trained-reach-2026-12-21/reach-s$k-avg10 "$@"
