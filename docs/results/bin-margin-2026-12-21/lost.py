#!/usr/bin/env python3
"""Objects lost (sim truth, scoring only) per class, from evaluation directories.

For each directory (results.jsonl + transitions.jsonl of one `qpick eval`): per class, the
objects that ended the runs elsewhere (neither in the bin nor in the workspace: what completion
misses), and the transitions during which objects left the workspace (`knocked_out_sim_truth`),
by what the action did: a grasp that placed its object, a grasp whose object slipped on the
way, a grasp that held nothing.

Usage: lost.py DIR [DIR ...]
"""
import json
import sys
from collections import defaultdict


def kind(flags):
    if "placed" in flags:
        return "placed"
    if "slipped" in flags:
        return "slipped"
    if "held" in flags:
        return "held, not placed"
    return "nothing held"


def main(dirs):
    ended = defaultdict(int)
    objects = defaultdict(int)
    during = defaultdict(lambda: defaultdict(int))
    for d in dirs:
        results = [json.loads(l) for l in open(f"{d}/results.jsonl")]
        transitions = [json.loads(l) for l in open(f"{d}/transitions.jsonl")]
        i = 0
        for r in results:
            n = r["transitions"]
            cls = r["scene_name"].split("-")[1]
            objects[cls] += r["objects_at_start_in_workspace"]
            ended[cls] += r["objects_elsewhere"]
            for t in transitions[i : i + n]:
                out = t.get("knocked_out_sim_truth") or 0
                if out:
                    during[cls][kind(t["flags"])] += out
            i += n
        if i != len(transitions):
            sys.exit(f"{d}: results count {i} transitions, the file has {len(transitions)}")
    kinds = ["placed", "slipped", "held, not placed", "nothing held"]
    print("| class | objects | ended elsewhere | left during: " + " | ".join(kinds) + " |")
    print("|---|---:|---:|" + "---:|" * len(kinds))
    for cls in ["sparse", "medium", "dense"]:
        if cls in objects:
            cells = " | ".join(str(during[cls][k]) for k in kinds)
            print(f"| {cls} | {objects[cls]} | {ended[cls]} | {cells} |")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
