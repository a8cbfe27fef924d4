#!/usr/bin/env bash
# The shipped model (models/qpick = qpick-palm-guard-s2-avg10) with the shipped config
# (configs/sim.toml: the plan check and the palm guard, no finger clearance), 2 runs per scene:
# what `qpick eval` gives a new user. Usage: shipped-default.sh SUITE [SUITE …]
set -euo pipefail
out=docs/results/trained-palm-guard-2026-12-21
q=${QPICK:-./target/release/qpick}
for suite in "$@"; do
  "$q" eval --model models/qpick --suite scenes/$suite --runs 2 --out $out/shipped-default-$suite > /dev/null 2>&1
done
