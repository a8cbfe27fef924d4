#!/usr/bin/env python3
"""The README's realtime table from the `qpick bench-realtime --json` files beside this script
(or in the folder given as the first argument)."""
import glob, json, os, sys
d = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.abspath(__file__))
print("| run (file) | rate | min | iterations | robot tick jitter p50 / p99 / max µs | state → command p50 / p99 / max µs | missed ticks | late set-points | state publish jitter p50 / p99 / max µs |")
print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
for f in sorted(glob.glob(os.path.join(d, "*.json"))):
    r = json.load(open(f))
    print(f"| `{os.path.basename(f)}` | {r['servo_rate_hz']:.0f} Hz | {r['duration_s'] / 60:.0f} | {r['iterations']} "
          f"| {r['tick_jitter_p50_us']:.0f} / {r['tick_jitter_p99_us']:.0f} / {r['tick_jitter_max_us']:.0f} "
          f"| {r['state_to_command_p50_us']:.0f} / {r['state_to_command_p99_us']:.0f} / {r['state_to_command_max_us']:.0f} "
          f"| {r['missed_ticks']} | {r['late_commands']} of {r['commands']} ({100 * r['late_fraction']:.4f} %) "
          + (f"| {r['state_publish_jitter_p50_us']:.0f} / {r['state_publish_jitter_p99_us']:.0f} / {r['state_publish_jitter_max_us']:.0f} |"
             if "state_publish_jitter_p99_us" in r else "| (the robot tick jitter column: measured at publication) |"))
