#!/usr/bin/env bash
# Issue 17: push-loss-s1 (trained without the check) on the five flat dense scenes of
# scenes/flat, as trained (no check: its rows are docs/results/push-loss-2026-12-20/push-loss-s1-flat),
# with the fingers kept clear, and with the reachable-grasp choice too. Run on 2026-12-20 16:20-17:07
# UTC (the first from a scratch copy of the five scenes, as here).
set -euo pipefail
out=docs/results/finger-clearance-2026-12-20
q=./target/release/qpick
reach=configs/experiments/finger-clearance-reachable.toml
run() { "$q" eval "$@" --runs 2 > /dev/null 2>&1; }
# push-loss-s1 on the five flat dense scenes: as trained (no check; its rows in
# docs/results/push-loss-2026-12-20/push-loss-s1-flat), with the fingers kept clear, and with
# the reachable-grasp choice too. The first again here for the simulator's log of how blocks
# left (it is identical in every figure to its rows in push-loss-s1-flat: lockstep is deterministic).
dense=$(mktemp -d)
cp scenes/flat/dense-*.toml "$dense"/
run --model models/experiments/qpick-push-loss-s1 --suite "$dense" --out $out/push-loss-s1-flat-dense
run --config configs/experiments/finger-clearance-seed1.toml --model models/experiments/qpick-push-loss-s1 --suite "$dense" --out $out/push-loss-s1-flat-dense-clear
run --config $reach --model models/experiments/qpick-push-loss-s1 --suite "$dense" --out $out/push-loss-s1-flat-dense-reachable
