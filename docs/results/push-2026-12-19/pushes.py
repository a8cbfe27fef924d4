#!/usr/bin/env python3
"""Pushes and the objects lost in them, per evaluation directory (sim truth, scoring only).

python3 docs/results/push-2026-12-19/pushes.py docs/results/push-2026-12-19/push-s1-packed ...
For each directory: actions per primitive (grasp, push, push_back), how many were refused
(invalid), and the objects that left the workspace and the bin during them
(`knocked_out_sim_truth` of each transition); the push directions' range (rad); for pushes,
how many the heightmap flagged `area_lost` (the reward's loss test) and how many of those
really lost objects.
"""
import json
import sys

NAMES = {0: "grasp", 1: "push", 2: "push_back"}

for d in sys.argv[1:]:
    recs = [json.loads(l) for l in open(f"{d}/transitions.jsonl") if l.strip()]
    print(d)
    for p in sorted({r.get("primitive", 0) for r in recs}):
        rs = [r for r in recs if r.get("primitive", 0) == p]
        inv = sum("invalid" in r["flags"] for r in rs)
        lost = sum(r.get("knocked_out_sim_truth") or 0 for r in rs)
        losing = sum((r.get("knocked_out_sim_truth") or 0) > 0 for r in rs)
        dirs = [r["target"][3] % 6.283185307179586 for r in rs if r.get("target") and p]
        span = f", directions {min(dirs):.2f}–{max(dirs):.2f} rad" if dirs else ""
        # `area_lost`: the robot's own heightmap test (what the push reward sees), beside the
        # sim truth; the two agree when the flag is set exactly on the losing pushes.
        flagged = [r for r in rs if "area_lost" in r["flags"]]
        seen = sum((r.get("knocked_out_sim_truth") or 0) > 0 for r in flagged)
        area = f"; {len(flagged)} flagged area_lost, {seen} of them lost objects" if p else ""
        print(f"  {NAMES.get(p, p)}: {len(rs)} actions, {inv} refused, {losing} of them lost objects, {lost} objects lost in all{span}{area}")
