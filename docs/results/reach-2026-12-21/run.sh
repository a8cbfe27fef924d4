#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the recipe's three averaged models
# (models/experiments/qpick-mirror-sK-avg10) and the adapted heuristic evaluated with
# configs/experiments/reach-seedK.toml: palm-guard-seedK.toml (plan check, palm guard) plus
# controller.finger_clearance_m = 0.005 (the fingertips stop 5 mm over what the heightmap
# shows under the open fingers instead of pressing onto it until the guard stops them) and
# controller.reachable_grasps_only (the model's greedy choice passes over grasps whose
# fingers would then stop less than 1 cm below the target's surface; the heuristic already
# plans around its neighbours with the guarded arm). 2 runs per scene, one at a time
# (two trainings ran beside them).
# Usage: run.sh SUITE [SUITE …] (a suite of scenes/, or unseen-flat); POLICIES="s1 s2 s3 heuristic" by default.
set -euo pipefail
out=docs/results/reach-2026-12-21
q=${QPICK:-./target/release/qpick}
for suite in "$@"; do
  scenes=scenes/$suite
  [ "$suite" = unseen-flat ] && scenes=docs/results/unseen-2026-12-21/scenes-flat
  for p in ${POLICIES:-s1 s2 s3 heuristic}; do
    case $p in
      heuristic) "$q" eval --policy heuristic --config configs/experiments/reach-seed1.toml \
        --suite $scenes --runs 2 --out $out/heuristic-$suite > /dev/null 2>&1 ;;
      s*) "$q" eval --config configs/experiments/reach-seed${p#s}.toml \
        --model models/experiments/qpick-mirror-$p-avg10 \
        --suite $scenes --runs 2 --out $out/mirror-$p-avg10-$suite > /dev/null 2>&1 ;;
    esac
  done
done
# mirror-s2-avg10-tilted was run first (10:55 UTC) from a copy of reach-seed2.toml that differs only in its first comment line (its config.toml).
