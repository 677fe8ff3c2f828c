#!/usr/bin/env python3
"""`smart5 train` end to end on 45 synthetic reach demonstrations (3 demonstrators x 15, 1750
points, K = 1..12): the default (`--select bic`, the sweep on every 4th point), the sweep on every
point (`--sweep-stride 1`, the peer) and `--select cv` (5 folds). Prints a Markdown table.

    python3 bench/train_bench.py SMART5_RELEASE_BINARY WORKDIR
"""
import re
import subprocess
import sys
from pathlib import Path

smart5, work = sys.argv[1], Path(sys.argv[2])
work.mkdir(parents=True, exist_ok=True)


def quiet(cmd):
    subprocess.run(cmd, check=True, capture_output=True)


quiet([smart5, "synth", "--per-demonstrator", "15", "--out", str(work / "demos"), "--force"])
quiet([smart5, "retarget", str(work / "demos"), "--out", str(work / "joints"), "--force"])

runs = [("`train J` (default: BIC, sweep on every 4th point)", []),
        ("`train J --sweep-stride 1` (sweep on every point)", ["--sweep-stride", "1"]),
        ("`train J --select cv` (5 folds, every 4th point)", ["--select", "cv"])]
rows = []
for name, extra in runs:
    r = subprocess.run(["/usr/bin/time", "-f", "%e %U", smart5, "train", str(work / "joints"),
                        "--out", str(work / "model.s5gm"), "--force"] + extra,
                       capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"train_bench: {name} failed: {r.stderr[-2000:]}")
    wall, user = map(float, r.stderr.strip().splitlines()[-1].split())
    k = re.search(r"^K = (\d+)", r.stdout, re.M)
    chosen = re.search(r"^\s*(\d+)\s+(\S+).*<- chosen", r.stdout, re.M)
    rows.append((name, wall, user, k.group(1) if k else "?", chosen.group(2) if chosen else "?"))

base = rows[1][1]
print("| run | wall s | CPU s | wall / sweep on every point | chosen K | its mean loglik (every point) |")
print("|---|---|---|---|---|---|")
for name, wall, user, k, ll in rows:
    print(f"| {name} | {wall:.2f} | {user:.2f} | {wall / base:.2f} | {k} | {ll} |")
