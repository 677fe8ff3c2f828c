#!/usr/bin/env python3
"""The trace tools on an hour-long trace: frames per second and peak memory, against python-can +
cantools decoding a slice of the same trace (per frame). Prints a Markdown table.

    python3 bench/trace_bench.py SMART5_RELEASE_BINARY DBC WORKDIR

The trace is an hour of in-process run at 1 kHz (`smart5 demo --duration 3600`), about 1 GB.
"""
import os
import subprocess
import sys
import time
from pathlib import Path

smart5, dbc, work = sys.argv[1], sys.argv[2], Path(sys.argv[3])
work.mkdir(parents=True, exist_ok=True)


def timed(cmd, stdout=subprocess.DEVNULL):
    """(wall s, peak RSS MiB) of a command, by GNU time."""
    r = subprocess.run(["/usr/bin/time", "-f", "%e %M"] + cmd, stdout=stdout,
                       stderr=subprocess.PIPE, text=True)
    if r.returncode not in (0, 4):  # diff of a trace with itself exits 0; a faulted run 4
        sys.exit(f"trace_bench: {cmd} failed: {r.stderr[-2000:]}")
    wall, rss = r.stderr.strip().splitlines()[-1].split()
    return float(wall), int(rss) / 1024


def quiet(cmd):
    subprocess.run(cmd, check=True, capture_output=True)


model = work / "model.s5gm"
quiet([smart5, "synth", "--per-demonstrator", "2", "--out", str(work / "demos"), "--force"])
quiet([smart5, "retarget", str(work / "demos"), "--out", str(work / "joints"), "--force"])
quiet([smart5, "train", str(work / "joints"), "--points", "300", "--k-max", "4", "--out", str(model), "--force"])
out = work / "hour"
wall, rss = timed([smart5, "demo", "--model", str(model), "--duration", "3600", "--settle", "0",
                   "--out", str(out), "--force"])
trace = out / "trace.log"
size = trace.stat().st_size
with open(trace, "rb") as f:
    frames = sum(buf.count(b"\n") for buf in iter(lambda: f.read(1 << 24), b""))
cycles = 3_600_000

rows = []
rows.append(("`smart5 demo --duration 3600` (run, trace written, summary, plots)", wall, rss, None))
for name, cmd in [
    ("`smart5 trace summary`", [smart5, "trace", "summary", str(trace)]),
    ("`smart5 trace decode` (CSV to /dev/null)", [smart5, "trace", "decode", str(trace)]),
    ("`smart5 trace diff` (the trace against itself)", [smart5, "trace", "diff", str(trace), str(trace)]),
]:
    w, m = timed(cmd)
    per = 2 if "diff" in name else 1
    rows.append((name, w, m, per * frames / w))

# the whole demo as a user first meets it: synthesize, retarget, train, then the hour's run, its
# summary (made as the trace is written) and plots
e2e = work / "hour-e2e"
w, m = timed([smart5, "demo", "--duration", "3600", "--out", str(e2e), "--force"])
rows.append(("`smart5 demo --duration 3600` end to end (synthesize, train, run, summary, plots)", w, m, None))
import shutil  # noqa: E402

shutil.rmtree(e2e)

# the peer: python-can reads, cantools decodes (choices too), on a slice
import can  # noqa: E402
import cantools  # noqa: E402

db = cantools.database.load_file(dbc, strict=True)
by_id = {m.frame_id: m for m in db.messages}
slice_lines = 300_000
part = work / "slice.log"
with open(trace, "rb") as src, open(part, "wb") as dst:
    for i, line in enumerate(src):
        if i >= slice_lines:
            break
        dst.write(line)
t0 = time.perf_counter()
n = 0
for msg in can.LogReader(str(part)):
    m = by_id.get(msg.arbitration_id)
    if m is not None:
        m.decode(msg.data, decode_choices=True)
    n += 1
py_s = time.perf_counter() - t0
py_rate = n / py_s
decode_rate = rows[2][3]

print(f"An hour of in-process run at 1 kHz: {cycles:,} cycles, {frames:,} frames, {size / 1e9:.2f} GB "
      f"(`smart5 demo --duration 3600`). Release build; peak memory is the process's maximum resident set "
      f"(GNU time).")
print()
print("| what | wall time | frames/s | peak memory |")
print("|---|---|---|---|")
for name, w, m, rate in rows:
    r = f"{rate / 1e6:.2f} M" if rate else f"{cycles / w / 1e6:.2f} M cycles/s"
    print(f"| {name} | {w:.1f} s | {r} | {m:.0f} MiB |")
print(f"| python-can LogReader + cantools decode, first {n:,} frames | {py_s:.1f} s | "
      f"{py_rate / 1e6:.3f} M | - |")
print()
print(f"Per frame, python-can + cantools take {decode_rate / py_rate:.0f}x as long as `smart5 trace decode` "
      f"(which also builds the per-cycle rows and writes the CSV).")
for p in (trace, part, out / "trace.png", out / "trace.svg"):
    try:
        os.remove(p)
    except OSError:
        pass
