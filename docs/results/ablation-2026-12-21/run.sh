#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the paper's ablations of the final recipe (the
# force-limited arm, mirror augmentation, the last 10 kept checkpoints averaged), seed pair 1
# (configs/experiments/mirror-seed1.toml): no depth (`--no-depth`) and no experience replay
# (`--no-replay`), 3,000 iterations each, both at once; each shipped as the mean of its last 10
# kept checkpoints to models/experiments/qpick-mirror-{nodepth,noreplay}-s1-avg10, then
# evaluated on the flat suite (2 runs per scene) with its session's own config.
# Resumable: `qpick train --session runs/mirror-ABL-s1 --iterations 3000 --resume`.
set -euo pipefail
out=docs/results/ablation-2026-12-21
q=${QPICK:-./target/release/qpick}
one() {
  local abl=$1
  "$q" train --config configs/experiments/mirror-seed1.toml --no-$abl --session runs/mirror-no$abl-s1 \
    --iterations 3000 --quiet
  "$q" ship --session runs/mirror-no$abl-s1 --name qpick-mirror-no$abl-s1-avg10 --out models/experiments \
    --average-last 10
  "$q" cycle-time --session runs/mirror-no$abl-s1 > $out/cycle-time-training-mirror-no$abl-s1.txt
  "$q" eval --config runs/mirror-no$abl-s1/config.toml --model models/experiments/qpick-mirror-no$abl-s1-avg10 \
    --suite scenes/flat --runs 2 --out $out/mirror-no$abl-s1-avg10-flat > /dev/null 2>&1
}
one depth &
one replay &
wait
