#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): each force-limited training run of 2026-12-20
# (runs/guarded-grasp-sK) and 2026-12-21 (runs/mirror-sK) shipped as the uniform mean of its
# last 10 kept checkpoints (iterations 2,100–3,000; `qpick ship --average-last 10`), then
# evaluated with the run's own config on the SUITES (2 runs per scene, two evaluations at a
# time). K = 10 was fixed before any evaluation and is not tuned on the suites.
# Usage: run.sh SUITE [SUITE …]  (ships first when a model is missing)
set -euo pipefail
out=docs/results/average-2026-12-21
q=${QPICK:-./target/release/qpick}
cfg() {
  case $1 in
    guarded-grasp-s1) echo configs/experiments/guarded.toml ;;
    guarded-grasp-s*) echo configs/experiments/guarded-seed${1#guarded-grasp-s}.toml ;;
    mirror-s*) echo configs/experiments/mirror-seed${1#mirror-s}.toml ;;
  esac
}
runs="guarded-grasp-s1 guarded-grasp-s2 guarded-grasp-s3 mirror-s1 mirror-s2 mirror-s3"
for r in $runs; do
  [ -f models/experiments/qpick-$r-avg10.safetensors ] ||
    "$q" ship --session runs/$r --name qpick-$r-avg10 --out models/experiments --average-last 10
done
ev() {
  "$q" eval --config "$(cfg $1)" --model models/experiments/qpick-$1-avg10 \
    --suite scenes/$2 --runs 2 --out $out/$1-avg10-$2 > /dev/null 2>&1
}
for suite in "$@"; do
  set -- $runs
  while [ $# -gt 0 ]; do
    ev "$1" "$suite" & p1=$!; shift
    if [ $# -gt 0 ]; then ev "$1" "$suite" & p2=$!; shift; wait $p2; fi
    wait $p1
  done
done
