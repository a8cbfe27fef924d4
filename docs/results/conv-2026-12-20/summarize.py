"""Medians over rounds of the bench rows in this folder (run.sh), or in the folder given, before and after, and their ratio."""
import glob
import json
import os
import statistics
import sys

HERE = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.abspath(__file__))


def rows(pattern):
    runs = [{r["name"]: r["median"] for r in json.load(open(f))} for f in sorted(glob.glob(os.path.join(HERE, pattern)))]
    names = sorted({n for run in runs for n in run})
    return len(runs), {n: statistics.median([run[n] for run in runs if n in run]) for n in names}


for label, before_glob, after_glob in [
    ("fcn rows (--quick --full --only fcn)", "bench-before-*.json", "bench-after-*.json"),
    ("training rows (--quick --only training)", "bench-training-before*.json", "bench-training-after*.json"),
]:
    nb, before = rows(before_glob)
    na, after = rows(after_glob)
    print(f"\n{label}: median over {nb} round(s) before, {na} after\n")
    print("| row | before | after | after / before |")
    print("|---|---:|---:|---:|")
    for name, a in after.items():
        b = before.get(name)
        ratio = f"{a / b:.2f}" if b else "—"
        print(f"| `{name}` | {b:.3f} | {a:.3f} | {ratio} |" if b else f"| `{name}` | — | {a:.3f} | — |")
