#!/usr/bin/env bash
# Issue 12 (2026-12-21, night, 2-core machine): the empty-workspace test with
# controller.empty_workspace_cells = 100 instead of VPG's 300 (a lone half-disc lying arc up
# shows ≈ 290 cells above 2 cm, and tilted-medium-03's runs ended with it left). The push-clear
# agents (models/experiments/qpick-push-clear-sK-avg10) evaluated with configs/sim.toml (the
# push-clear recipe with the new threshold; evaluation is greedy, so the config's seeds do not
# enter) and the heuristic with its stronger config plus the new threshold
# (configs/experiments/palm-guard-seed1-empty100.toml); 2 runs per scene, one at a time (two
# trainings ran beside them).
# Usage: run.sh SUITE [SUITE …] (a suite of scenes/); POLICIES="s1 s2 s3 heuristic" by default.
set -euo pipefail
out=docs/results/empty-fix-2026-12-21
for suite in "$@"; do
  for p in ${POLICIES:-s1 s2 s3 heuristic}; do
    case $p in
      heuristic) bash docs/results/eval-seed.sh configs/experiments/palm-guard-seed1-empty100.toml \
        heuristic $out/heuristic "$suite" ;;
      s*) bash docs/results/eval-seed.sh configs/sim.toml \
        models/experiments/qpick-push-clear-$p-avg10 $out/push-clear-$p-avg10 "$suite" ;;
    esac
  done
done
