#!/usr/bin/env bash
# Issue 17, second round: push-and-grasp trained from scratch with the 6 cm push edge margin
# and the push reward that sees losses (a push after which the heightmap's occupied area
# shrank by more than controller.push_loss_cells earns 0; outcome flag `area_lost`), two seed
# pairs, then every suite, 2 runs per scene, with the code of this commit. Run from the
# repository root after `cargo build --release --workspace`. The two trainings run side by
# side on the 2-core VM (lockstep: the learning does not depend on the wall clock).
# The tables: `qpick report --eval DIR …` per row; pushes and losses per primitive:
# python3 docs/results/push-2026-12-19/pushes.py DIR …
set -euo pipefail
out=docs/results/push-loss-2026-12-20
q=./target/release/qpick
"$q" train --push --session runs/push-loss-s1 --iterations 3000 --quiet &
"$q" train --push --config configs/experiments/shipped-seed2.toml --session runs/push-loss-s2 \
  --iterations 3000 --quiet &
wait
"$q" ship --session runs/push-loss-s1 --name qpick-push-loss-s1 --out models/experiments
"$q" ship --session runs/push-loss-s2 --name qpick-push-loss-s2 --out models/experiments
run() { "$q" eval "$@" --runs 2 > /dev/null 2>&1; }
for suite in flat tilted packed; do
  run --model models/experiments/qpick-push-loss-s1 --suite scenes/$suite --out $out/push-loss-s1-$suite &
  run --model models/experiments/qpick-push-loss-s2 --suite scenes/$suite --out $out/push-loss-s2-$suite &
  wait
done
# Grasp-only seed pair 2 on the packed suite (its flat and tilted rows are
# docs/results/eval-2026-12-18/shipped-s2-*), beside push-loss-s2.
run --model models/experiments/qpick-shipped-s2-1730.safetensors --suite scenes/packed --out $out/grasp-only-s2-packed
# A third seed pair, trained after the first two (beside their evaluations and CI).
"$q" train --push --config configs/experiments/shipped-seed3.toml --session runs/push-loss-s3 \
  --iterations 3000 --quiet
"$q" ship --session runs/push-loss-s3 --name qpick-push-loss-s3 --out models/experiments
for suite in flat tilted packed; do
  run --model models/experiments/qpick-push-loss-s3 --suite scenes/$suite --out $out/push-loss-s3-$suite &
done
# Grasp-only seed pair 3 on the packed suite (flat and tilted: docs/results/eval-2026-12-18/shipped-s3-*).
run --model models/experiments/qpick-shipped-s3-1730.safetensors --suite scenes/packed --out $out/grasp-only-s3-packed &
wait
