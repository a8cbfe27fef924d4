#!/usr/bin/env python3
"""Failed grasps per evaluation directory, and how many of them never felt an object.

python3 docs/results/packed-mix-2026-12-22/misses.py DIR [DIR …]
For each directory's transitions.jsonl: grasp attempts, the failed ones (reward < 1), those
of them without the `contact` flag (the gripper reported no object at any moment of the close
or lift: a close on nothing), the unexecutable ones, and the pushes.
"""
import json
import sys

for d in sys.argv[1:]:
    recs = [json.loads(l) for l in open(f"{d}/transitions.jsonl") if l.strip()]
    grasps = [r for r in recs if r.get("primitive", 0) == 0]
    failed = [r for r in grasps if r["reward"] < 1.0]
    no_contact = sum("contact" not in r["flags"] for r in failed)
    invalid = sum("invalid" in r["flags"] for r in failed)
    pushes = len(recs) - len(grasps)
    print(f"{d}: {len(grasps)} grasps, {len(failed)} failed, {no_contact} of them without "
          f"contact, {invalid} unexecutable; {pushes} pushes")
