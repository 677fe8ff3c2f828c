#!/usr/bin/env python3
"""Interoperability of smart5's traces and DBC with the tools people use on them.

    tests/interop/check.py SMART5_BINARY DBC WORKDIR

- can-utils' log2asc converts an in-process trace with every time right (the trace starts at the
  run's wall-clock time; log2asc takes a time of 0 for "not started");
- python-can reads every frame of the trace, standard ids as standard, with the same data;
- cantools loads the DBC strictly, with its value tables, and decodes every protocol frame;
- canmatrix exports the DBC to ARXML (AUTOSAR 3.2.3), and cantools loads that strictly too, every
  signal kept.

Exits non-zero, saying what failed, on the first failure.
"""
import subprocess
import sys
from pathlib import Path

import can
import cantools


def fail(msg):
    print(f"interop: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def candump_lines(path):
    """(time µs, id hex, data hex) of every line, parsed the simple way."""
    out = []
    for line in path.read_text().splitlines():
        ts, iface, frame = line.split()
        sec, usec = ts.strip("()").split(".")
        ident, data = frame.split("#", 1)
        out.append((int(sec) * 1_000_000 + int(usec), ident, data))
    return out


def main():
    smart5, dbc_path, work = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
    work.mkdir(parents=True, exist_ok=True)
    # an in-process trace of the built-in model (a trained one is not needed for this)
    model = work / "model.s5gm"
    out = work / "demo"
    subprocess.run([smart5, "synth", "--per-demonstrator", "2", "--out", str(work / "demos"), "--force"],
                   check=True, capture_output=True)
    subprocess.run([smart5, "retarget", str(work / "demos"), "--out", str(work / "joints"), "--force"],
                   check=True, capture_output=True)
    subprocess.run([smart5, "train", str(work / "joints"), "--points", "300", "--k-max", "4",
                    "--out", str(model), "--force"], check=True, capture_output=True)
    subprocess.run([smart5, "demo", "--model", str(model), "--settle", "0.2", "--out", str(out), "--force"],
                   check=True, capture_output=True)
    trace = out / "trace.log"
    lines = candump_lines(trace)
    if not lines:
        fail("empty trace")
    t0 = lines[0][0]
    if t0 < 1_000_000_000 * 1_000_000:
        fail(f"in-process trace starts at {t0} us, not at a wall-clock time")

    # log2asc: every time = the frame's time minus the first frame's
    asc = work / "trace.asc"
    subprocess.run(["log2asc", "-I", str(trace), "-O", str(asc), "inproc0"], check=True)
    times = []
    for row in asc.read_text().splitlines():
        parts = row.split()
        if len(parts) >= 4 and parts[1] == "1" and parts[3] in ("Rx", "Tx"):
            times.append(float(parts[0]))
    if len(times) != len(lines):
        fail(f"log2asc converted {len(times)} of {len(lines)} frames")
    wrong = sum(1 for (t, _, _), a in zip(lines, times) if abs((t - t0) * 1e-6 - a) > 1e-6)
    if wrong:
        fail(f"log2asc: {wrong} of {len(lines)} converted times are wrong")
    print(f"interop: log2asc converted {len(times)} frames, every time right")

    # python-can
    msgs = list(can.LogReader(str(trace)))
    if len(msgs) != len(lines):
        fail(f"python-can read {len(msgs)} of {len(lines)} frames")
    for m, (t, ident, data) in zip(msgs, lines):
        if m.is_extended_id != (len(ident) == 8) or m.arbitration_id != int(ident, 16) \
                or m.data.hex().upper() != data or abs(m.timestamp - t * 1e-6) > 1e-6:
            fail(f"python-can reads {m} for {ident}#{data} at {t}")
    print(f"interop: python-can read {len(msgs)} frames, identical")

    # cantools, strictly, with value tables; every protocol frame decodes
    db = cantools.database.load_file(str(dbc_path), strict=True)
    choices = sum(1 for m in db.messages for s in m.signals if s.choices)
    if choices < 20:
        fail(f"the DBC has {choices} signals with value tables")
    decoded = 0
    for m in msgs:
        try:
            frame = db.get_message_by_frame_id(m.arbitration_id)
        except KeyError:
            continue
        frame.decode(m.data, decode_choices=True)
        decoded += 1
    if decoded < len(msgs) * 0.99:
        fail(f"cantools decoded only {decoded} of {len(msgs)} frames")
    cycle = {m.name: m.cycle_time for m in db.messages}
    if cycle.get("SetpointA") != 1 or cycle.get("VelocityA") != 10 or cycle.get("Status") != 100:
        fail(f"cycle times: {cycle}")
    print(f"interop: cantools loads the DBC strictly ({len(db.messages)} messages, {choices} value "
          f"tables, cycle times), decodes {decoded} frames")

    # canmatrix -> ARXML -> cantools
    arxml = work / "smart5.arxml"
    # AUTOSAR 3.2.3: canmatrix's 4.1.0 writer leaves out BASE-TYPE-ENCODING, which cantools requires
    subprocess.run([sys.executable, "-m", "canmatrix.cli.convert", "--arxmlExportVersion", "3.2.3",
                    str(dbc_path), str(arxml)], check=True, capture_output=True)
    if not arxml.exists():
        fail("canmatrix wrote no ARXML (is canmatrix[arxml] installed?)")
    ax = cantools.database.load_file(str(arxml), strict=True)
    names = lambda d: sorted(s.name for m in d.messages for s in m.signals)
    if names(ax) != names(db):
        fail(f"ARXML signals differ: {set(names(db)) ^ set(names(ax))}")
    print(f"interop: canmatrix's ARXML export loads in cantools strictly, all "
          f"{len(names(ax))} signals")


if __name__ == "__main__":
    main()
