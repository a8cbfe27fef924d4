#!/usr/bin/env bash
# Issue 17: grasp-only against push-and-grasp on every suite, 2 runs per scene, with the code
# of this commit. The push-and-grasp model is runs/push-s1 shipped as
# models/experiments/qpick-push-s1 (the shipped recipe and seeds, `qpick train --push`); the
# grasp-only model is the shipped one (models/qpick, the same recipe and seeds without the
# push head); the heuristic is the grasp-only baseline. Run from the repository root after
# `cargo build --release --workspace`; two at a time on the 2-core VM (lockstep: the rates do
# not depend on it). The tables: `qpick report --eval DIR …` per row.
set -euo pipefail
out=docs/results/push-2026-12-19
q=./target/release/qpick
run() { "$q" eval "$@" --runs 2 > /dev/null 2>&1; }
run --model models/qpick --suite scenes/packed --out $out/grasp-only-s1-packed &
run --policy heuristic --suite scenes/packed --out $out/heuristic-packed &
wait
for suite in flat tilted packed; do
  run --model models/experiments/qpick-push-s1 --suite scenes/$suite --out $out/push-s1-$suite &
  [ "$suite" = packed ] || run --model models/qpick --suite scenes/$suite --out $out/grasp-only-s1-$suite &
  wait
done
# With the 6 cm push edge margin (commit "a push stops controller.push_edge_margin_m …" and
# after): the same push model, and the model retrained with the margin (stopped at 2,122).
run --model models/experiments/qpick-push-s1 --suite scenes/packed --out $out/push-s1-margin-packed &
run --model models/experiments/qpick-push-margin-s1-2122 --suite scenes/packed --out $out/push-margin-s1-2122-packed &
wait
# The objects lost per primitive: python3 docs/results/push-2026-12-19/pushes.py $out/push-s1-*
