#!/usr/bin/env python3
"""`smart5 experiment push` and `reach` (synthetic people, seed 1, the paper's protocol) on every
core and on one worker thread (`--threads 1`): wall time of each, and whether the two wrote the same
tables. Prints a Markdown table.

    python3 bench/experiments_bench.py SMART5_RELEASE_BINARY WORKDIR
"""
import os
import subprocess
import sys
import time
from pathlib import Path

smart5, work = sys.argv[1], Path(sys.argv[2])
work.mkdir(parents=True, exist_ok=True)


def tables(path):
    """The results' table rows (the run-time line left out)."""
    return [l for l in path.read_text().splitlines() if l.startswith("|")]


rows = []
for which in ("push", "reach"):
    got = {}
    for threads in (None, 1):
        out = work / f"{which}-{threads or 'all'}.md"
        cmd = [smart5, "experiment", which, "--out", str(out), "--force"]
        if threads:
            cmd += ["--threads", str(threads)]
        t0 = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if r.returncode != 0:
            sys.exit(f"experiments_bench: {' '.join(cmd)} failed: {r.stderr[-2000:]}")
        got[threads] = (wall, tables(out))
    (par, t_par), (ser, t_ser) = got[None], got[1]
    if not t_par:
        sys.exit(f"experiments_bench: {which} wrote no table")
    rows.append((which, par, ser, t_par == t_ser))

print(f"| experiment | {os.cpu_count()} worker threads | 1 worker thread | serial / parallel | same tables |")
print("|---|---|---|---|---|")
for which, par, ser, same in rows:
    print(f"| `smart5 experiment {which}` | {par:.0f} s | {ser:.0f} s | {ser / par:.2f} | {'yes' if same else 'NO'} |")
