#!/usr/bin/env bash
# Issue 15 (2026-12-21, 10:20–10:30 UTC, 2-core machine): two path changes tried without
# touching a limit, on the shipped model and scenes/flat, 1 run per scene, from
# configs/experiments/palm-guard-seed3.toml (baseline) with one key changed each
# (approach-blend-0.5.toml: controller.approach_blend_speed_m_s = 0.5; lift-blend-0.06.toml:
# controller.lift_blend_height_m = 0.06). The phases were read from the controller's debug log
# (RUST_LOG=info,qpick::phases=debug; logs/controller.log in each), before transitions kept them.
# Figures: `qpick cycle-time --transitions DIR/transitions.jsonl`.
set -euo pipefail
dir=docs/results/cycle-2026-12-21/tried
q=${QPICK:-./target/release/qpick}
ev() {
  RUST_LOG=info,qpick::phases=debug "$q" eval --config "$1" --model models/experiments/qpick-mirror-s3-avg10 \
    --suite scenes/flat --runs 1 --out "$2" > /dev/null 2>&1
}
ev configs/experiments/palm-guard-seed3.toml $dir/baseline
ev $dir/approach-blend-0.5.toml $dir/approach-blend-0.5
ev $dir/lift-blend-0.06.toml $dir/lift-blend-0.06
