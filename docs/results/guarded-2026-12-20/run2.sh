#!/usr/bin/env bash
# Issues 15 and 17 (2026-12-20, 2-core machine): with the force-limited arm
# (configs/experiments/guarded.toml), the heuristic adapted to it (it checks the open fingers'
# footprints against the heightmap) on the flat suite, and the push-and-grasp agent seed
# pair 1 (trained without the force limit) on the flat suite. The heuristic's results here were
# superseded by run4.sh's (the heuristic's final code), which `heuristic-adapted-flat` holds.
set -euo pipefail
out=docs/results/guarded-2026-12-20
q=${QPICK:-./target/release/qpick}
c=configs/experiments/guarded.toml
"$q" eval --config $c --model models/experiments/qpick-push-loss-s1.safetensors --suite scenes/flat --runs 2 --out $out/push-loss-s1-flat > /dev/null 2>&1 &
wait
