#!/usr/bin/env python3
"""Tables of the #14 before/after measurement from the JSON files beside this script.

bench: each row's median over the rounds, before and after, their ratio, and whether the after
median lies within the before rows' p90 (the median of the before rounds' p90s).
profile: per-stage p50 / p99 (median over the runs), before and after.
Usage: python3 compare.py [DIR]   (DIR defaults to this script's folder)
"""
import glob, json, os, statistics, sys

d = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.abspath(__file__))

def rounds(tag):
    out = []
    for f in sorted(glob.glob(os.path.join(d, f"{tag}-[0-9]*.json"))):
        rows = json.load(open(f))
        out.append({r["name"]: r for r in rows})
    return out

B, A = rounds("before"), rounds("after")
print(f"## bench: {len(B)} rounds before, {len(A)} after, alternating\n")
print("| row | unit | before median | before p90 | after median | after / before | after within before p90 |")
print("|---|---|---:|---:|---:|---:|---|")
outside = []
for name in A[0]:
    am = statistics.median(a[name]["median"] for a in A if name in a)
    unit = A[0][name]["unit"]
    if not any(name in b for b in B):
        print(f"| {name} | {unit} | (new) | | {am:.3f} | | |")
        continue
    bm = statistics.median(b[name]["median"] for b in B if name in b)
    bp = statistics.median(b[name]["p90"] for b in B if name in b)
    ok = am <= bp
    if not ok:
        outside.append(name)
    print(f"| {name} | {unit} | {bm:.3f} | {bp:.3f} | {am:.3f} | {am / bm:.3f} | {'yes' if ok else '**no**'} |")
print(f"\nrows outside the before p90: {len(outside)}" + (f" ({', '.join(outside)})" if outside else ""))

# The network rows again: the fcn-only rounds (`qpick bench --only fcn`, alternating), and
# those pooled with the full-suite rounds.
FB, FA = rounds("fcn-before"), rounds("fcn-after")
if FB and FA:
    for title, bb, aa in [("fcn-only rounds", FB, FA), ("pooled with the full-suite rounds", B + FB, A + FA)]:
        print(f"\n## network rows, {title}: {len(bb)} before, {len(aa)} after\n")
        print("| row | before median | before p90 | after median | after / before | within |")
        print("|---|---:|---:|---:|---:|---|")
        for name in FA[0]:
            bm = statistics.median(b[name]["median"] for b in bb if name in b)
            bp = statistics.median(b[name]["p90"] for b in bb if name in b)
            am = statistics.median(a[name]["median"] for a in aa if name in a)
            print(f"| {name} | {bm:.3f} | {bp:.3f} | {am:.3f} | {am / bm:.3f} | {'yes' if am <= bp else '**no**'} |")

def profiles(tag):
    out = []
    for f in sorted(glob.glob(os.path.join(d, f"profile-{tag}-*.json"))):
        r = json.load(open(f))
        out.append({s["stage"]: s for s in r["stages"] + r["servo"]})
    return out

PB, PA = profiles("before"), profiles("after")
if PB and PA:
    print(f"\n## qpick profile: {len(PB)} runs before, {len(PA)} after, 60 s of lockstep training each\n")
    print("| stage | before p50 ms | before p99 ms | after p50 ms | after p99 ms | after / before (p50) |")
    print("|---|---:|---:|---:|---:|---:|")
    for name in PA[0]:
        if name not in PB[0]:
            continue
        med = lambda R, k: statistics.median(r[name][k] for r in R if name in r)
        b50, b99, a50, a99 = med(PB, "p50_ms"), med(PB, "p99_ms"), med(PA, "p50_ms"), med(PA, "p99_ms")
        ratio = f"{a50 / b50:.3f}" if b50 > 0 else "-"
        print(f"| {name} | {b50:.3f} | {b99:.3f} | {a50:.3f} | {a99:.3f} | {ratio} |")
