#!/usr/bin/env bash
# Issues 12, 15 and 17 (2026-12-20, 2-core machine, at eee16c8): with the force-limited arm, the
# agents trained with it and the adapted heuristic on the random-orientation suite
# (scenes/tilted, 2 runs per scene).
set -euo pipefail
out=docs/results/guarded-2026-12-20
q=${QPICK:-./target/release/qpick}
c=configs/experiments/guarded.toml
run() { "$q" eval "$@" --config $c --suite scenes/tilted --runs 2 > /dev/null 2>&1; }
run --model models/experiments/qpick-guarded-grasp-s1 --out $out/guarded-grasp-s1-tilted &
run --model models/experiments/qpick-guarded-push-s1 --out $out/guarded-push-s1-tilted &
run --policy heuristic --out $out/heuristic-adapted-tilted &
wait
