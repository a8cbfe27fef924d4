#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the force-limited grasp-only recipe of 2026-12-20
# (configs/experiments/guarded*.toml) with mirror augmentation (learning.mirror_augmentation),
# seed pairs as given, one after another, 3,000 iterations each; each shipped to
# models/experiments/qpick-mirror-sK, its robot time summarised, then all evaluated on the flat
# suite (2 runs per scene, run-eval.sh), two at a time. Resumable:
# `qpick train --config configs/experiments/mirror-seedK.toml --session runs/mirror-sK --iterations 3000 --resume`.
# Usage: run-train.sh SEED [SEED …]
set -euo pipefail
out=docs/results/mirror-2026-12-21
q=${QPICK:-./target/release/qpick}
for s in "$@"; do
  "$q" train --config configs/experiments/mirror-seed$s.toml --session runs/mirror-s$s --iterations 3000 --quiet
  "$q" ship --session runs/mirror-s$s --name qpick-mirror-s$s --out models/experiments
  "$q" cycle-time --session runs/mirror-s$s > $out/cycle-time-training-mirror-s$s.txt
done
bash "$(dirname "$0")/run-eval.sh" flat "$@"
