#!/usr/bin/env bash
# Issue 12 (2026-12-20, 2-core machine, alone): the grasp-only agent with the force-limited
# arm, seed pair 2, 3,000 iterations; shipped, then evaluated on the flat suite (2 runs per
# scene). Resumable: `qpick train --resume`.
set -euo pipefail
out=docs/results/guarded-2026-12-20
q=${QPICK:-./target/release/qpick}
c=configs/experiments/guarded-seed2.toml
"$q" train --config $c --session runs/guarded-grasp-s2 --iterations 3000 --quiet
"$q" ship --session runs/guarded-grasp-s2 --name qpick-guarded-grasp-s2 --out models/experiments
"$q" eval --config $c --model models/experiments/qpick-guarded-grasp-s2 --suite scenes/flat --runs 2 --out $out/guarded-grasp-s2-flat > /dev/null 2>&1
