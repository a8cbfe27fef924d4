#!/bin/bash
# `qpick profile` over 60 s of a lockstep training run, before (12aae4c) and after (classic cycle), alternating.
# Usage: BEFORE=... AFTER=... OUT=dir ./profile.sh 1 2 3 4
set -u
: "${BEFORE:?}" "${AFTER:?}" "${OUT:?}"
prof() { # $1 tag, $2 checkout
  local s=/tmp/prof-$1
  rm -rf "$s"
  (cd "$2" && exec ./target/release/qpick train --quiet --iterations 100000 --session "$s" > /dev/null 2>&1) &
  local pid=$!
  for i in $(seq 1 120); do [ -s "$s/transitions.jsonl" ] && break; sleep 1; done
  local prefix
  prefix=$(grep -A2 '^\[deployment\]' "$s/.run-config.toml" | grep prefix | sed 's/.*= "\(.*\)"/\1/')
  (cd "$2" && ./target/release/qpick profile --prefix "$prefix" --duration 60s --json > "$OUT/profile-$1.json")
  kill -INT $pid; wait $pid
}
cp "$AFTER/configs/sim.toml" "$OUT/sim.toml.orig"
sed 's/^cycle = "fast"/cycle = "classic"/' "$OUT/sim.toml.orig" > "$OUT/sim-classic.toml"
for r in "$@"; do
  prof before-$r "$BEFORE"
  cp "$OUT/sim-classic.toml" "$AFTER/configs/sim.toml"
  prof after-$r "$AFTER"
  cp "$OUT/sim.toml.orig" "$AFTER/configs/sim.toml"
done
