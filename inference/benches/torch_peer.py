"""The light network in qpick (candle + the project's convolution op) beside the same network in
PyTorch (`light_torch.py`, unchanged), interleaved round by round in one sitting.

    python3 inference/benches/torch_peer.py --install        # first time: PyTorch into its own venv
    python3 inference/benches/torch_peer.py [--rounds 5] [--out bench-peer.md]

PyTorch is never a dependency of the project: `--install` puts it into a virtual environment of
its own (default `target/torch-peer-venv`). Each round runs `qpick bench --quick --only fcn
--json` and then `light_torch.py`, so both see the same machine load; both warm up before they
time (qpick: one untimed call per row; light_torch.py: one untimed call, then 20 timed) and both
use every core (qpick's convolution op sizes its threads to the machine; light_torch.py sets
torch's threads to 2, the core count of the machine this project is measured on). The figures
are medians over rounds of each round's median (qpick) or mean (light_torch.py).
"""
import argparse
import datetime
import json
import os
import platform
import re
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))

# (what, qpick row, light_torch.py line): the same work on the same network.
PAIRS = [
    ("network forward, 16 views of 224 x 224", "fcn_light_network_forward_16_views", "infer_16_rotations_224"),
    ("forward incl. rotating 16 views and mapping back", "fcn_light_forward_16_rotations", "infer_16_rotations_224"),
    ("training step (forward, backward, SGD)", "fcn_light_training_step", "train_step_224"),
]


def fail(msg):
    print(f"torch_peer.py: {msg}", file=sys.stderr)
    sys.exit(1)


def venv_python(venv):
    return os.path.join(venv, "bin", "python")


def install(venv):
    if not os.path.exists(venv_python(venv)):
        subprocess.run([sys.executable, "-m", "venv", venv], check=True)
    subprocess.run([venv_python(venv), "-m", "pip", "install", "--quiet", "torch"], check=True)


def run_qpick(qpick):
    out = subprocess.run([qpick, "bench", "--quick", "--only", "fcn", "--json"], capture_output=True, text=True)
    if out.returncode != 0:
        fail(f"{qpick} bench failed ({out.returncode}): {out.stderr.strip()[-500:]}")
    try:
        rows = json.loads(out.stdout)
    except json.JSONDecodeError as e:
        fail(f"{qpick} bench --json printed no JSON ({e})")
    return {r["name"]: r["median"] for r in rows}


def run_torch(python):
    out = subprocess.run([python, os.path.join(HERE, "light_torch.py")], capture_output=True, text=True)
    if out.returncode != 0:
        fail(f"light_torch.py failed ({out.returncode}): {out.stderr.strip()[-500:]}")
    figures = {}
    for line in out.stdout.splitlines():
        m = re.match(r"(\w+): mean ([0-9.]+) ms, best ([0-9.]+) ms", line)
        if m:
            figures[m.group(1)] = float(m.group(2))
    for _, _, key in PAIRS:
        if key not in figures:
            fail(f"light_torch.py printed no `{key}` line; got:\n{out.stdout}")
    return figures


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--install", action="store_true", help="install PyTorch into the venv first")
    ap.add_argument("--venv", default=os.path.join(ROOT, "target", "torch-peer-venv"))
    ap.add_argument("--qpick", default=os.path.join(ROOT, "target", "release", "qpick"))
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--out", help="also write the table (markdown) to this file")
    args = ap.parse_args()
    if args.install:
        install(args.venv)
    python = venv_python(args.venv)
    if not os.path.exists(python):
        fail(f"no virtual environment at {args.venv}: run with --install once")
    if not os.path.exists(args.qpick):
        fail(f"no qpick binary at {args.qpick}: cargo build --release --workspace first")
    version = subprocess.run([python, "-c", "import torch; print(torch.__version__)"],
                             capture_output=True, text=True, check=True).stdout.strip()
    ours = {q: [] for _, q, _ in PAIRS}
    peer = {t: [] for _, _, t in PAIRS}
    for i in range(args.rounds):
        q = run_qpick(args.qpick)
        t = run_torch(python)
        for _, qk, tk in PAIRS:
            if qk not in q:
                fail(f"qpick bench has no row `{qk}`")
            ours[qk].append(q[qk])
            peer[tk].append(t[tk])
        print(f"round {i + 1}/{args.rounds}: " + ", ".join(f"{qk} {q[qk]:.1f} ms" for _, qk, _ in PAIRS), file=sys.stderr)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        f"Measured {stamp} on {platform.node()} ({os.cpu_count()} cores, {platform.machine()}), "
        f"PyTorch {version}, {args.rounds} interleaved rounds (`python3 inference/benches/torch_peer.py "
        f"--rounds {args.rounds}`).",
        "",
        "| work | qpick row | qpick (ms) | PyTorch (ms) | qpick / PyTorch |",
        "|---|---|---:|---:|---:|",
    ]
    for what, qk, tk in PAIRS:
        a, b = statistics.median(ours[qk]), statistics.median(peer[tk])
        lines.append(f"| {what} | `{qk}` | {a:.1f} | {b:.1f} | {a / b:.2f} |")
    table = "\n".join(lines) + "\n"
    print(table)
    if args.out:
        with open(args.out, "w") as f:
            f.write(table)


if __name__ == "__main__":
    main()
