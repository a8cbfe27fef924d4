#!/usr/bin/env bash
# Issue 12 (2026-12-20, 2-core machine, beside the session's convolution work at nice 19): the grasp-only agent with the force-limited
# arm, seed pair 3, 3,000 iterations; shipped, then evaluated on the flat suite (2 runs per
# scene). Resumable: `qpick train --resume`.
set -euo pipefail
out=docs/results/guarded-2026-12-20
q=${QPICK:-./target/release/qpick}
c=configs/experiments/guarded-seed3.toml
"$q" train --config $c --session runs/guarded-grasp-s3 --iterations 3000 --quiet
"$q" ship --session runs/guarded-grasp-s3 --name qpick-guarded-grasp-s3 --out models/experiments
"$q" eval --config $c --model models/experiments/qpick-guarded-grasp-s3 --suite scenes/flat --runs 2 --out $out/guarded-grasp-s3-flat > /dev/null 2>&1
