#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the recipe chosen on the suites (mirror augmentation,
# mean of the last 10 checkpoints; models/experiments/qpick-mirror-sK-avg10) and the adapted
# heuristic on flat scenes no run had seen before this one: `qpick sim generate-suite --kind
# flat --out docs/results/unseen-2026-12-21/scenes-flat --seed-base 9500000 --per-class 5`
# (seed base 9400000 was tried first: the generator rejected its own dense-05, an object
# settled 3.7 mm into the table). 2 runs per scene, two evaluations at a time.
set -euo pipefail
out=docs/results/unseen-2026-12-21
q=${QPICK:-./target/release/qpick}
suite=$out/scenes-flat
ev() {
  case $1 in
    heuristic) "$q" eval --policy heuristic --config configs/experiments/guarded.toml \
      --suite $suite --runs 2 --out $out/heuristic-adapted-flat > /dev/null 2>&1 ;;
    *) "$q" eval --config configs/experiments/mirror-seed$1.toml --model models/experiments/qpick-mirror-s$1-avg10 \
      --suite $suite --runs 2 --out $out/mirror-s$1-avg10-flat > /dev/null 2>&1 ;;
  esac
}
ev 1 & ev heuristic & wait
ev 2 & ev 3 & wait
