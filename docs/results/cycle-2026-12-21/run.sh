#!/usr/bin/env bash
# Issue 15 (2026-12-21, 2-core machine): where a grasp-and-place spends its robot time with the
# force-limited arm, per phase (`phases_s` in each transition, whose medians
# `qpick cycle-time --transitions` prints): the shipped model (mirror seed pair 3, averaged) on
# scenes/flat with configs/experiments/reach-seed3.toml, 2 runs per scene. The same runs as
# ../reach-2026-12-21/mirror-s3-avg10-flat (lockstep: the same attempts), with phases logged.
set -euo pipefail
out=docs/results/cycle-2026-12-21
q=${QPICK:-./target/release/qpick}
"$q" eval --config configs/experiments/reach-seed3.toml --model models/experiments/qpick-mirror-s3-avg10 \
  --suite scenes/flat --runs 2 --out $out/mirror-s3-avg10-flat > /dev/null 2>&1
"$q" cycle-time --transitions $out/mirror-s3-avg10-flat/transitions.jsonl > $out/cycle-time.txt
