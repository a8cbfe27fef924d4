#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the force-limited grasp-only recipe trained with the
# greedy choice judged by its Q-map's mean over ±MM mm, seed pairs as given, one after another;
# each shipped to models/experiments/qpick-robust-qMM-sK and evaluated on the flat suite (2 runs
# per scene). Resumable: `qpick train --config … --session runs/robust-qMM-sK --iterations 3000 --resume`.
# Usage: run-train.sh MM SEED [SEED …]
set -euo pipefail
out=docs/results/robust-q-2026-12-21
q=${QPICK:-./target/release/qpick}
mm=$1; shift
for s in "$@"; do
  c=configs/experiments/robust-q$mm-seed$s.toml
  n=robust-q$mm-s$s
  "$q" train --config $c --session runs/$n --iterations 3000 --quiet
  "$q" ship --session runs/$n --name qpick-$n --out models/experiments
  "$q" cycle-time --session runs/$n > $out/cycle-time-training-$n.txt
done
for s in "$@"; do
  n=robust-q$mm-s$s
  "$q" eval --config configs/experiments/robust-q$mm-seed$s.toml --model models/experiments/qpick-$n \
    --suite scenes/flat --runs 2 --out $out/$n-flat > /dev/null 2>&1
done
