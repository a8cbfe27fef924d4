#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the recipe's three averaged models
# (models/experiments/qpick-mirror-sK-avg10, as in ../average-2026-12-21) and the adapted
# heuristic, evaluated with controller.plan_before_commit = true and
# controller.guard_watches_palm = true (configs/experiments/palm-guard-seedK.toml:
# plan-check-seedK.toml plus the second key; the heuristic with palm-guard-seed1.toml, which
# is guarded.toml, its baseline config, plus the two keys and learning.mirror_augmentation,
# which it does not read). 2 runs per scene, two at a time.
# Usage: run.sh SUITE [SUITE …]: a suite of scenes/, or unseen-flat (the fresh flat scenes of
# ../unseen-2026-12-21/scenes-flat, made by the command its run.sh names).
set -euo pipefail
out=docs/results/palm-guard-2026-12-21
q=${QPICK:-./target/release/qpick}
ev() {
  local scenes=scenes/$2
  [ "$2" = unseen-flat ] && scenes=docs/results/unseen-2026-12-21/scenes-flat
  case $1 in
    heuristic) "$q" eval --policy heuristic --config configs/experiments/palm-guard-seed1.toml \
      --suite $scenes --runs 2 --out $out/heuristic-$2 > /dev/null 2>&1 ;;
    s*) "$q" eval --config configs/experiments/palm-guard-seed${1#s}.toml \
      --model models/experiments/qpick-mirror-$1-avg10 \
      --suite $scenes --runs 2 --out $out/mirror-$1-avg10-$2 > /dev/null 2>&1 ;;
  esac
}
for suite in "$@"; do
  ev s1 "$suite" & p1=$!; ev s2 "$suite" & p2=$!; wait $p1 $p2
  ev s3 "$suite" & p1=$!; ev heuristic "$suite" & p2=$!; wait $p1 $p2
done
