#!/usr/bin/env python3
"""python-canopen, a CANopen master smart5 did not write, drives `smart5 drive --profile cia402`.

Usage (where vcan0 exists: natively, or in the test VM through tests/vm/can-run):
    python3 tests/canopen/master.py SMART5_BINARY EDS_FILE [--seconds 10] [--iface vcan0]

What it does and checks, in order (any failure exits non-zero with what and where):
 1. the EDS loads with no warning or error from python-canopen's parser;
 2. the drive starts; an NMT reset of every node brings six boot-up messages (nodes 2-7);
 3. node 2's identity, device name (a segmented upload), a segmented download, and three wrong
    requests that must be refused with their CiA 301 abort codes;
 4. TPDO2 remapped in pre-operational (velocity actual, following error actual, every 10th SYNC)
    and read back over SDO; TPDO1 every 10th SYNC and RPDO1 event-driven (what Python keeps up with,
    and what BaseNode402 expects to send its controlword);
 5. SYNC every 1 ms (python-can's cyclic sender, the kernel's broadcast manager; the rate the
    drive took is measured from its trace and printed), NMT start, the CiA 402 state machine walked
    to Operation enabled by python-canopen's BaseNode402 through RPDO1's controlword;
 6. a CSP trajectory for --seconds: 0.1 rad out and back, the target updated as fast as Python
    runs while RPDO1 repeats every 1 ms; the positions in TPDO1 must stay on the commanded path
    (within 1 mrad, in order, whatever the lag), reach its far end, and end on it (within 2 µrad);
 7. a following error provoked (window 500 µrad, a 2 mrad step): EMCY 0x8611 and the Fault state;
    fault reset: the EMCY error reset, and Operation enabled again;
 8. NMT stop, the drive leaves on its own when the bus falls silent, with exit status 0; its
    trace shows TPDO1 at every 10th SYNC, and python-canopen received every one;
 9. smart5's trace tools read the drive's trace (`trace summary|decode --profile cia402`): the
    emergency, the aborts and the states are named, and TPDO2 decodes by its new mapping.
It prints the figures it measured (SYNC rate reached, tracking error, lag) for the record; none
of them is checked against a clock, so the script passes on an emulated machine beside a build.
"""
import argparse
import logging
import math
import os
import subprocess
import sys
import tempfile
import threading
import time

import canopen
from canopen.profiles.p402 import BaseNode402
from canopen.sdo.exceptions import SdoAbortedError

NODE = 2
NODES = range(2, 8)


class Failed(Exception):
    pass


def check(cond, what):
    if not cond:
        raise Failed(what)
    print(f"ok: {what}", flush=True)


class Warnings(logging.Handler):
    """Every warning or error python-canopen logs."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.records = []

    def emit(self, record):
        self.records.append(self.format(record))


def expect_abort(code, what, fn):
    try:
        fn()
    except SdoAbortedError as e:
        check(e.code == code, f"{what}: abort 0x{e.code:08X} (want 0x{code:08X})")
        return
    raise Failed(f"{what}: no abort (want 0x{code:08X})")


def on_path(samples, commanded, tol):
    """Match each (time, position) report, in order, to the commanded path (`commanded`: (time,
    target) updates, linear between them) where it went before the report and no earlier than the
    point the report before was matched to. A report is matched to the earliest such point within
    `tol` (greedy earliest is optimal for an in-order match). Returns the worst distance of a report
    from the path it could be matched to (its closest point), and each report's (time, lag behind
    the closest point)."""
    worst, lags, j = 0, [], 0
    for ts, pos in samples:
        closest, found = None, None     # (distance, index); the first index within tol
        i = j
        while i + 1 < len(commanded) and commanded[i][0] <= ts:
            (_, c1), (_, c2) = commanded[i], commanded[i + 1]
            d = max(min(c1, c2) - pos, pos - max(c1, c2), 0)
            if closest is None or d < closest[0]:
                closest = (d, i)
            if found is None and d <= tol:
                found = i
            i += 1
        if closest is None:
            continue            # a report from before the path's first segment
        worst = max(worst, closest[0])
        lags.append((ts, ts - commanded[closest[1]][0]))
        if found is not None:
            j = found
    return worst, lags


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("smart5")
    ap.add_argument("eds")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--iface", default="vcan0")
    ap.add_argument("--trace", help="where the drive writes its trace (default: a temporary folder)")
    a = ap.parse_args()

    warnings = Warnings()
    logging.getLogger("canopen").addHandler(warnings)
    od = canopen.import_od(a.eds, NODE)
    check(not warnings.records, f"the EDS loads with no warning ({len(list(od.keys()))} objects): {warnings.records}")
    check(od[0x1018][2].default == 0x53350402, "the EDS's product code")

    work = tempfile.mkdtemp(prefix="smart5-canopen-")
    trace = a.trace or os.path.join(work, "drive.log")
    # the drive refuses to replace a file; so does this script (it owns only what it writes)
    if os.path.exists(trace):
        raise Failed(f"--trace {trace} exists: remove it or give another path")
    drive = subprocess.Popen(
        # 2 ms: the nodes' default cycle (six axes' CSP traffic needs 1.57 ms at 1 Mbit/s); this
        # master sets node 2's to 1 ms over SDO, as a master configures the cycle it runs
        [a.smart5, "drive", "--profile", "cia402", "--period-us", "2000", "--iface", a.iface,
         "--idle-exit", "5", "--trace", trace],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    network = canopen.Network()
    # the kernel passes Python only node 2's frames and every heartbeat: not the 1 kHz SYNC the
    # broadcast manager sends (Python under emulation could not keep up with it)
    ids = [0x080 + NODE, 0x180 + NODE, 0x280 + NODE, 0x580 + NODE]
    filters = [{"can_id": i, "can_mask": 0x7FF} for i in ids] + [{"can_id": 0x700, "can_mask": 0x780}]
    network.connect(interface="socketcan", channel=a.iface, can_filters=filters)
    try:
        run(a, network, drive)
    except BaseException:
        # what the bus carried last, for the failure's reader
        time.sleep(0.5)
        # the drive writes its trace under a partial name (with its process id) until it ends
        folder = os.path.dirname(os.path.abspath(trace))
        mine = f"partial-{drive.pid}"
        files = [os.path.join(folder, f) for f in os.listdir(folder) if mine in f]
        if drive.poll() is not None:
            print(f"the drive exited with status {drive.returncode}:", drive.stdout.read(),
                  sep="\n", file=sys.stderr)
        lines = open(files[0]).read().splitlines() if files else []
        print("the drive's trace, last 40 of", len(lines), "frames:", *lines[-40:], sep="\n", file=sys.stderr)
        print("RPDO1 and SDO requests:", *[l for l in lines if " 202#" in l or " 602#" in l or " 582#" in l or " 000#" in l][-24:], sep="\n", file=sys.stderr)
        raise
    finally:
        if network.sync._task is not None:
            network.sync.stop()
        network.disconnect()
    out, _ = drive.communicate(timeout=60)
    print(out.strip())
    check(drive.returncode == 0, f"the drive exits with status 0 (got {drive.returncode})")
    check("Fault" not in out.split("final states")[-1].split(";")[0], "no axis ends in Fault")
    # the SYNCs the drive took: their rate over the trajectory, from its own trace
    lines = open(trace).read().splitlines()
    syncs = [float(l.split(")")[0][1:]) for l in lines if l.endswith(" 080#")]
    gaps = sorted(b - x for x, b in zip(syncs, syncs[1:]))
    span = syncs[-1] - syncs[0] if len(syncs) > 1 else 0.0
    rate = (len(syncs) - 1) / span if span > 0 else 0.0
    p99 = gaps[int(0.99 * (len(gaps) - 1))] * 1e3 if gaps else 0.0
    print(f"figure: the drive took {len(syncs)} SYNC in {span:.1f} s: {rate:.0f} per s, 99th percentile gap {p99:.2f} ms",
          flush=True)
    # 1 kHz asked; an emulated VM's timers reach ~800 Hz idle, ~300 beside a build: a figure, not a
    # check (the path checks above need the SYNCs the drive takes, at whatever rate they come)
    # TPDO1 every 10th SYNC: between the drive's first and last TPDO1, ten SYNCs per TPDO1 (one
    # either way at the ends, where a SYNC and the TPDO1 it triggers share a timestamp)
    tpdo1 = [float(l.split(")")[0][1:]) for l in lines if f" {0x180 + NODE:03X}#" in l]
    between = sum(1 for t in syncs if tpdo1[0] < t <= tpdo1[-1]) if tpdo1 else 0
    check(len(tpdo1) > 1 and abs(between - 10 * (len(tpdo1) - 1)) <= 1,
          f"TPDO1 at every 10th SYNC: {len(tpdo1)} TPDO1 over {between} SYNC")
    # and Python got every one the drive sent (the kernel queues them for it; TPDO1 runs only
    # while the node is operational, all of it inside Python's session)
    check(a.tpdo1_received == len(tpdo1),
          f"python-canopen received every TPDO1 the drive sent: {a.tpdo1_received} of {len(tpdo1)}")

    # 9. smart5's trace tools on the drive's trace
    summary = subprocess.run([a.smart5, "trace", "summary", "--profile", "cia402", trace],
                             capture_output=True, text=True)
    print(summary.stdout.strip())
    check(summary.returncode == 0, f"trace summary --profile cia402 exits 0 ({summary.stderr.strip()})")
    node2 = summary.stdout.split("node 2:")[1].split("node 3:")[0]
    check("FollowingError (0x8611)" in node2 and "error reset" in node2, "the summary names the EMCYs")
    check("0x06020000" in node2 and "0x06010002" in node2 and "0x06070012" in node2,
          "the summary names the three aborts")
    check("OperationEnabled at" in node2 and "Fault at" in node2, "the summary shows the CiA 402 states")
    decoded = subprocess.run([a.smart5, "trace", "decode", "--profile", "cia402", trace],
                             capture_output=True, text=True).stdout.splitlines()
    tpdo2 = [l for l in decoded if ",TPDO2,2," in l]
    check(tpdo2 and "velocity_actual_value=" in tpdo2[-1] and "following_error_actual_value=" in tpdo2[-1],
          f"trace decode reads TPDO2 by its new mapping: {tpdo2[-1] if tpdo2 else None}")


def run(a, network, drive):
    node = BaseNode402(NODE, a.eds)
    network.add_node(node)
    # the emulated machine is slow: python-canopen's own timeouts are for real hardware
    node.sdo.RESPONSE_TIMEOUT = 2.0
    for t in ("TIMEOUT_SWITCH_OP_MODE", "TIMEOUT_SWITCH_STATE_FINAL", "TIMEOUT_SWITCH_STATE_SINGLE",
              "TIMEOUT_CHECK_TPDO"):
        setattr(node, t, 5.0)

    # 2. boot: reset every node, collect the boot-ups
    booted = set()
    lock = threading.Condition()

    def on_heartbeat(can_id, data, timestamp):
        if data[:1] == b"\x00":
            with lock:
                booted.add(can_id - 0x700)
                lock.notify_all()
    for n in NODES:
        network.subscribe(0x700 + n, on_heartbeat)
    deadline = time.time() + 30
    while time.time() < deadline and drive.poll() is None:
        network.nmt.send_command(0x81)
        with lock:
            lock.wait_for(lambda: booted >= set(NODES), timeout=1.0)
            if booted >= set(NODES):
                break
    check(booted >= set(NODES), f"boot-up from nodes {sorted(booted)} after NMT reset node (all)")

    # 3. identity and SDO transfers
    ident = [node.sdo[0x1018][k].raw for k in (1, 2, 3, 4)]
    check(ident[1] == 0x53350402 and ident[3] == 1, f"identity over SDO: {[hex(v) for v in ident]}")
    name = node.sdo[0x1008].raw
    check(name == "smart5 simulated Comau Smart5 SiX axis", f"device name (segmented upload): {name!r}")
    check(node.sdo[0x1006].raw == 2000, "communication cycle period 2000 µs (the drive's default)")
    node.sdo[0x1006].raw = 1000
    check(node.sdo[0x1006].raw == 1000, "communication cycle period set to 1000 µs")
    node.sdo.download(0x2000, 0, (250).to_bytes(2, "little"), force_segment=True)
    check(node.sdo[0x2000].raw == 250, "a segmented download (SYNC loss timeout 250 ms) reads back")
    expect_abort(0x06020000, "read of 0x1234 (no such object)", lambda: node.sdo.upload(0x1234, 0))
    expect_abort(0x06010002, "write of the statusword (read only)",
                 lambda: node.sdo.download(0x6041, 0, b"\x00\x00"))
    expect_abort(0x06070012, "4 bytes into the 2-byte controlword",
                 lambda: node.sdo.download(0x6040, 0, b"\x00\x00\x00\x00"))

    # 4. remap TPDO2 in pre-operational
    node.tpdo.read()
    node.rpdo.read()
    tpdo2 = node.tpdo[2]
    tpdo2.clear()
    tpdo2.add_variable(0x606C)
    tpdo2.add_variable(0x60F4)
    tpdo2.trans_type = 10
    tpdo2.enabled = True
    tpdo2.save()
    mapped = [node.sdo[0x1A01][k].raw for k in range(0, 3)]
    check(mapped == [2, 0x606C0020, 0x60F40020] and node.sdo[0x1801][2].raw == 10,
          f"TPDO2 remapped: {[hex(v) for v in mapped]}")
    # TPDO1 (statusword, position actual) every 10th SYNC: 100 Hz of readings is what Python keeps
    # up with; the drive still runs every SYNC
    node.tpdo[1].trans_type = 10
    node.tpdo[1].save()
    check(node.sdo[0x1800][2].raw == 10, "TPDO1 every 10th SYNC")
    # RPDO1 (controlword, target position) event-driven: python-canopen's CiA 402 node sends it on
    # every controlword change; a target it carries still takes effect at the next SYNC (CSP)
    node.rpdo[1].trans_type = 255
    node.rpdo[1].save()
    check(node.sdo[0x1400][2].raw == 255, "RPDO1 event-driven")
    node.setup_402_state_machine(read_pdos=True)

    # 5. SYNC, start, the state machine
    following = []          # (timestamp, following error actual) from TPDO2
    tpdo2.add_callback(lambda m: following.append((m.timestamp, m["Following error actual value"].raw)))
    samples = []            # (timestamp, position actual) from TPDO1
    tpdo1 = node.tpdo[1]
    tpdo1.add_callback(lambda m: samples.append((m.timestamp, m["Position actual value"].raw)))
    a.tpdo1_received = 0

    def count(_):
        a.tpdo1_received += 1
    tpdo1.add_callback(count)
    network.sync.start(0.001)
    node.nmt.state = "OPERATIONAL"
    deadline = time.time() + 5
    while time.time() < deadline and node.nmt.wait_for_heartbeat(5) != "OPERATIONAL":
        pass
    check(node.nmt.state == "OPERATIONAL", "heartbeat says OPERATIONAL")
    node.op_mode = "CYCLIC SYNCHRONOUS POSITION"
    check(node.sdo[0x6061].raw == 8, "modes of operation display: CSP")
    rpdo1 = node.rpdo[1]
    q0 = node.sdo[0x6064].raw
    rpdo1["Target position"].raw = q0
    for state in ("READY TO SWITCH ON", "SWITCHED ON", "OPERATION ENABLED"):
        node.state = state
        check(node.state == state, f"state machine: {state} (statusword 0x{node.statusword:04X})")

    # 6. the CSP trajectory
    # µrad, s. The drive takes the target at each SYNC and faults on a step beyond v_max over the
    # 1 ms cycle (axis 1: 2.44 mrad). Python's updates and the kernel's SYNC come from two clocks of
    # an emulated machine: where one stalls, the step the drive sees is the path's motion over the
    # stall. At 0.3 rad a 26 ms stall at the peak speed (94 mrad/s) was that step, and it came (EMCY
    # 0x8400 mid-path in 2 of 3 runs on one idle day); at 0.1 rad (peak 31 mrad/s) it takes 78 ms.
    amp, T = 100_000, a.seconds
    rpdo1["Controlword"].raw = 0x0F
    rpdo1.start(0.001)
    commanded = []          # (time, target)
    samples.clear()
    following.clear()
    t0 = time.time()
    updates = 0
    while True:
        t = time.time() - t0
        if t > T:
            break
        target = q0 + round(amp * (1 - math.cos(2 * math.pi * t / T)) / 2)
        rpdo1["Target position"].raw = target
        rpdo1.update()
        commanded.append((time.time(), target))
        updates += 1
        time.sleep(0.001)
    rpdo1["Target position"].raw = q0
    rpdo1.update()
    commanded.append((time.time(), q0))
    time.sleep(1.0)
    # a fault on the way (a step the drive refused): say so now, not after matching a path the
    # drive stopped following (that match is slow when nothing fits)
    faults = [e for e in node.emcy.log if e.code != 0]
    check(not faults, f"no EMCY during the trajectory: {faults}")
    end = node.sdo[0x6064].raw
    n = len(samples)
    rate = n / (samples[-1][0] - samples[0][0]) if n > 1 else 0.0
    print(f"figure: {n} TPDO1 in the trajectory and hold, {rate:.0f} per s (one per 10 SYNC); "
          f"{updates} target updates from Python, {updates / T:.0f} per s", flush=True)
    # how many reach Python is the emulated machine's load (31-81 per s seen); that each is sent
    # at its SYNC and none is lost is checked from the drive's trace when it has ended
    check(n > 10, f"TPDO1 arrived ({n})")

    # each position on the path, in order: the positions TPDO1 reported must be where the commanded
    # path (continuous, between Python's updates) went, within 1 mrad (0.3 % of the 0.3 rad swing),
    # at a time before the report and no earlier than where the report before it was. That is what
    # following the path means, whatever the lag: an emulated machine under load delays SYNCs,
    # targets and readings by a varying amount (99th percentile 28-258 ms seen), so a fixed window of
    # lag is a timing assert and fails beside a build. Each report is matched to the earliest such
    # point of the path (greedy earliest is optimal for an in-order match); how long ago the path was
    # there is the lag, printed. The drive must also reach the swing's far end and come back (below),
    # so a drive that stands still cannot pass.
    worst, lags = on_path(samples, commanded, 1000)
    # the lag while the path moves (in the hold after it, the last update only grows older)
    lags = sorted(lag for ts, lag in lags if ts <= commanded[-1][0])
    lag50 = lags[len(lags) // 2] * 1e3 if lags else float("nan")
    lag99 = lags[int(0.99 * (len(lags) - 1))] * 1e3 if lags else float("nan")
    if os.environ.get("SMART5_CANOPEN_DUMP"):
        import json
        json.dump({"samples": samples, "commanded": commanded, "following": following},
                  open(os.environ["SMART5_CANOPEN_DUMP"], "w"))
    fe = max((abs(v) for _, v in following), default=None)
    print(f"figure: worst distance from the commanded path {worst} µrad; lag behind it median "
          f"{lag50:.1f} ms, 99th percentile {lag99:.1f} ms; worst following error the drive reported "
          f"{fe} µrad ({len(following)} TPDO2)", flush=True)
    check(worst <= 1000, f"positions on the commanded path, in order (worst {worst} µrad off)")
    far = max((pos for _, pos in samples), default=q0)
    check(far - q0 >= amp - 1000, f"the swing's far end reached: {far - q0} µrad of {amp}")
    check(len(following) > 10 * T * 0.5, f"TPDO2 (remapped) arrived {len(following)} times")
    check(abs(end - q0) <= 2, f"back at the start: {end} µrad vs {q0}")

    # 7. a following error, then fault reset
    node.sdo[0x6065].raw = 500
    node.emcy.reset()
    rpdo1["Target position"].raw = end + 2000
    rpdo1.update()
    emcy = node.emcy.wait(0x8611, timeout=5)
    check(emcy is not None, f"EMCY on a following error: {emcy}")
    rpdo1.stop()
    rpdo1.period = None     # python-canopen sends the controlword itself again
    deadline = time.time() + 5
    while node.state != "FAULT" and time.time() < deadline:
        node.check_statusword()
    check(node.state == "FAULT", f"Fault state (statusword 0x{node.statusword:04X})")
    check(node.sdo[0x603F].raw == 0x8611, "error code 0x603F = 0x8611")
    node.sdo[0x6065].raw = 100_000
    rpdo1["Target position"].raw = node.sdo[0x6064].raw
    node.reset_from_fault()
    check(node.state == "OPERATION ENABLED", "fault reset: Operation enabled again")
    check(any(e.code == 0 for e in node.emcy.log), "EMCY error reset (0x0000)")
    check(node.sdo[0x603F].raw == 0, "error code cleared")
    node.state = "SWITCH ON DISABLED"

    # 8. stop; the drive leaves when the bus is silent
    node.nmt.state = "STOPPED"
    # until python-canopen's listener has taken every TPDO1 the kernel queued (at most 5 s)
    deadline, seen = time.time() + 5, -1
    while seen != a.tpdo1_received and time.time() < deadline:
        seen = a.tpdo1_received
        time.sleep(0.5)


if __name__ == "__main__":
    try:
        main()
    except Failed as e:
        print(f"canopen master: FAILED: {e}", file=sys.stderr)
        sys.exit(1)
    print("canopen master: all checks passed")
