#!/usr/bin/env bash
# Issue 17: models trained WITHOUT the check (grasp-only seed pair 2, push-loss seed pair 2)
# on the packed suite with the fingers kept clear (controller.finger_clearance_m = 0.005):
# whether the check makes the packed rows adversarial to a grasp-only agent.
set -euo pipefail
out=docs/results/finger-clearance-2026-12-20
q=./target/release/qpick
c=configs/experiments/finger-clearance-seed2.toml
run() { "$q" eval "$@" --runs 2 > /dev/null 2>&1; }
run --config $c --model models/experiments/qpick-shipped-s2-1730.safetensors --suite scenes/packed --out $out/grasp-only-s2-packed-clear &
run --config $c --model models/experiments/qpick-push-loss-s2 --suite scenes/packed --out $out/push-loss-s2-packed-clear &
wait
# The heuristic baseline on the packed suite with the check (run after the two above, 17:50 UTC;
# without the check: docs/results/push-2026-12-19/heuristic-packed).
"$q" eval --policy heuristic --config $c --suite scenes/packed --runs 2 --out $out/heuristic-packed-clear > /dev/null 2>&1
