#!/usr/bin/env python3
"""Interoperability of smart5's traces and DBC with the tools people use on them.

    tests/interop/check.py SMART5_BINARY DBC WORKDIR

- can-utils' log2asc converts an in-process trace with every time right (the trace starts at the
  run's wall-clock time; log2asc takes a time of 0 for "not started");
- python-can reads every frame of the trace, standard ids as standard, with the same data;
- cantools loads the DBC strictly, with its value tables, and decodes every protocol frame;
- canmatrix exports the DBC to ARXML (AUTOSAR 3.2.3), and cantools loads that strictly too, every
  signal kept;
- `smart5 trace export --format mcap` opens in the mcap package: a channel per message the trace
  holds, as many messages on it as the trace has frames of it, every JSON field equal to what
  cantools decodes from the same frame, log times the trace's; foreign frames on /can/undecoded;
- `smart5 trace export --format asc` reads in python-can's ASC reader with every frame equal
  (time since the first, identifier, 29-bit flag, data, error frames).

Exits non-zero, saying what failed, on the first failure.
"""
import subprocess
import sys
from pathlib import Path

import json

import can
import cantools
from mcap.reader import make_reader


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

    check_exports(smart5, db, trace, work)


def check_exports(smart5, db, trace, work):
    """MCAP and ASC exports of the trace with foreign frames mixed in, against cantools/python-can."""
    text = trace.read_text().splitlines()
    stamp = text[10].split()[0]
    foreign = [f"{stamp} inproc0 7F5#A5A5A5A5A5A5A5A5", f"{stamp} inproc0 12345678#DEAD",
               f"{stamp} inproc0 20000004#0004000000000000"]
    mixed = work / "mixed.log"
    mixed.write_text("\n".join(text[:11] + foreign + text[11:]) + "\n")
    lines = candump_lines(mixed)
    out = work / "export.mcap"
    subprocess.run([smart5, "trace", "export", str(mixed), "--out", str(out), "--force"],
                   check=True, capture_output=True)
    want = {}
    for _, ident, _ in lines:
        try:
            name = "/smart5/" + db.get_message_by_frame_id(int(ident, 16)).name if len(ident) == 3 else None
        except KeyError:
            name = None
        name = name or "/can/undecoded"
        want[name] = want.get(name, 0) + 1
    got = {}
    schemas = set()
    checked = 0
    with open(out, "rb") as f:
        reader = make_reader(f)
        counts = reader.get_summary().statistics.channel_message_counts
        channels = reader.get_summary().channels
        for schema, channel, message in reader.iter_messages():
            got[channel.topic] = got.get(channel.topic, 0) + 1
            if schema is None or schema.encoding != "jsonschema" or channel.message_encoding != "json":
                fail(f"MCAP channel {channel.topic}: schema {schema}, encoding {channel.message_encoding}")
            schemas.add(schema.name)
            t, ident, data = lines[checked]
            if message.log_time != t * 1000:
                fail(f"MCAP message {checked}: log time {message.log_time}, trace {t * 1000} ns")
            fields = json.loads(message.data)
            if channel.topic == "/can/undecoded":
                if fields["id"] != ident or fields["data"] != data.upper():
                    fail(f"MCAP undecoded {fields} for {ident}#{data}")
            else:
                ref = db.get_message_by_frame_id(int(ident, 16)).decode(bytes.fromhex(data),
                                                                        decode_choices=False)
                ref = {k: v for k, v in ref.items() if not k.endswith("CRC")}
                if set(ref) != set(fields) or any(abs(ref[k] - fields[k]) > 1e-9 * max(1, abs(ref[k]))
                                                  for k in ref):
                    fail(f"MCAP {channel.topic} at {t}: {fields}, cantools: {ref}")
            checked += 1
    if got != want:
        fail(f"MCAP messages per channel {got}, the trace's frames per message {want}")
    by_id = {channels[c].topic: n for c, n in counts.items()}
    if by_id != want:
        fail(f"MCAP statistics {by_id}, the trace's {want}")
    print(f"interop: mcap reads the MCAP export: {len(got)} channels, {checked} messages, as many "
          f"per channel as the trace has frames of each message, every field equal to cantools' "
          f"decoding, times the trace's; {want.get('/can/undecoded', 0)} foreign frames undecoded")

    asc = work / "export.asc"
    subprocess.run([smart5, "trace", "export", str(mixed), "--out", str(asc), "--force"],
                   check=True, capture_output=True)
    msgs = list(can.ASCReader(str(asc)))
    if len(msgs) != len(lines):
        fail(f"python-can's ASC reader read {len(msgs)} of {len(lines)} frames")
    t0 = lines[0][0]
    for m, (t, ident, data) in zip(msgs, lines):
        error = len(ident) == 8 and int(ident, 16) & 0x20000000
        same = abs(m.timestamp - (t - t0) * 1e-6) < 1e-7 and (
            m.is_error_frame if error else
            (m.arbitration_id == int(ident, 16) and m.is_extended_id == (len(ident) == 8)
             and m.data.hex().upper() == data.upper()))
        if not same:
            fail(f"ASC export: python-can reads {m} for {ident}#{data} at {(t - t0) * 1e-6:.6f} s")
    print(f"interop: python-can's ASC reader reads the ASC export: {len(msgs)} frames, every frame "
          f"equal (time since the first, identifier, data, error frame)")


if __name__ == "__main__":
    main()
