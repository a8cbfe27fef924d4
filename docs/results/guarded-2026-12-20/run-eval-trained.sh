#!/usr/bin/env bash
# Issues 15 and 17 (2026-12-20, 2-core machine): the agents trained with the force-limited arm
# (run-train.sh), each shipped and evaluated on the flat and packed suites (2 runs per scene)
# as soon as its own training ends.
set -euo pipefail
out=docs/results/guarded-2026-12-20
q=${QPICK:-./target/release/qpick}
c=configs/experiments/guarded.toml
one() {
  local kind=$1
  while pgrep -f "train.*--session runs/guarded-$kind-s1 " > /dev/null; do sleep 20; done
  "$q" ship --session runs/guarded-$kind-s1 --name qpick-guarded-$kind-s1 --out models/experiments
  for suite in flat packed; do
    "$q" eval --config $c --model models/experiments/qpick-guarded-$kind-s1 --suite scenes/$suite --runs 2 --out $out/guarded-$kind-s1-$suite > /dev/null 2>&1
  done
}
one grasp &
one push &
wait
