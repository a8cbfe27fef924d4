#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the paper's ablations of the push-clear recipe
# (../push-clear-2026-12-21: the push-and-grasp agent, the place that clears a training scene
# bootstrapping on the refilled one), seed pair 1 (configs/experiments/push-clear-seed1.toml):
# no depth (`--no-depth`) and no experience replay (`--no-replay`), 3,000 iterations each, both
# at once; each shipped as the mean of its last 10 kept checkpoints to
# models/experiments/qpick-push-clear-{nodepth,noreplay}-s1-avg10, then evaluated on the flat
# suite (2 runs per scene) with its session's own config.
# Resumable: `qpick train --push --session runs/push-clear-noABL-s1 --iterations 3000 --resume`.
set -euo pipefail
out=docs/results/push-clear-ablation-2026-12-21
q=${QPICK:-./target/release/qpick}
mkdir -p runs
one() {
  local abl=$1 s=runs/push-clear-no$1-s1
  "$q" train --push --config configs/experiments/push-clear-seed1.toml --no-$abl --session $s \
    --iterations 3000 --quiet > $s.log 2>&1
  "$q" ship --session $s --name qpick-push-clear-no$abl-s1-avg10 --out models/experiments \
    --average-last 10
  "$q" cycle-time --session $s > $out/cycle-time-training-push-clear-no$abl-s1.txt
  "$q" eval --config $s/config.toml --model models/experiments/qpick-push-clear-no$abl-s1-avg10 \
    --suite scenes/flat --runs 2 --out $out/push-clear-no$abl-s1-avg10-flat > /dev/null 2>&1
}
one depth &
one replay &
wait
