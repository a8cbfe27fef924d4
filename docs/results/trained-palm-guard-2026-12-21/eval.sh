#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the models trained with the plan check and the palm
# guard (train.sh; shipped as the mean of their last 10 kept checkpoints:
# `qpick ship --session runs/palm-guard-sK --name qpick-palm-guard-sK-avg10
# --out models/experiments --average-last 10`) evaluated as ../reach-2026-12-21 evaluates the
# earlier recipe's models: configs/experiments/reach-seedK.toml, 2 runs per scene, one at a
# time (a training ran beside them).
# Usage: eval.sh K SUITE [SUITE …] (a suite of scenes/, or unseen-flat).
set -euo pipefail
out=docs/results/trained-palm-guard-2026-12-21
q=${QPICK:-./target/release/qpick}
k=$1; shift
for suite in "$@"; do
  scenes=scenes/$suite
  [ "$suite" = unseen-flat ] && scenes=docs/results/unseen-2026-12-21/scenes-flat
  "$q" eval --config configs/experiments/reach-seed$k.toml \
    --model models/experiments/qpick-palm-guard-s$k-avg10 \
    --suite $scenes --runs 2 --out $out/palm-guard-s$k-avg10-$suite > /dev/null 2>&1
done
