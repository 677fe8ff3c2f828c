#!/usr/bin/env python3
"""Run every benchmark and write BENCHMARKS.md (called by scripts/bench)."""
import glob, json, os, platform, subprocess, sys, time

root = sys.argv[1] if len(sys.argv) > 1 else "."
os.chdir(root)
# `--m4-only`: rewrite only the emulated Cortex-M4's COST/MEM block in BENCHMARKS.md (its instruction
# counts are deterministic, so a change to the core regenerates them without the 25-minute run);
# `--world-only`: rewrite only the world-step section (a change to the engine's scene regenerates it in a minute);
# `--experiments-only`: rewrite only the experiments' section (both experiments on every core and on one: about
# half an hour); `--train-only`: rewrite only the `smart5 train` section (a minute)
m4_only = "--m4-only" in sys.argv
world_only = "--world-only" in sys.argv
experiments_only = "--experiments-only" in sys.argv
train_only = "--train-only" in sys.argv
env = dict(os.environ)

def run(cmd, **kw):
    print("+", " ".join(cmd), file=sys.stderr, flush=True)
    return subprocess.run(cmd, check=True, capture_output=True, text=True, **kw).stdout

def estimates(since):
    """criterion's mean estimates of the benchmarks it wrote at or after `since` (a time.time()): target/criterion
    also keeps every benchmark an earlier run measured, under names since renamed or in other benches."""
    res = {}
    for b in glob.glob("target/criterion/**/new/benchmark.json", recursive=True):
        if os.path.getmtime(b) < since:
            continue
        meta = json.load(open(b))
        est = json.load(open(os.path.join(os.path.dirname(b), "estimates.json")))
        res[meta["full_id"]] = est["mean"]["point_estimate"]
    return res

def criterion():
    since = time.time()
    run(["cargo", "bench", "-q", "-p", "smart5-bench", "--bench", "core", "--", "--warm-up-time", "1", "--measurement-time", "2"])
    return estimates(since)

WORLD = "## One step of the experiments' world (criterion)"
WORLD_STEPS = 2000  # bench/benches/world.rs's STEPS: each criterion iteration is one push of that many steps

def world_section():
    since = time.time()
    run(["cargo", "bench", "-q", "-p", "smart5-bench", "--bench", "world", "--", "--warm-up-time", "1", "--measurement-time", "5"])
    c = {k: v / WORLD_STEPS for k, v in estimates(since).items() if k.startswith("world step/")}
    if len(c) != 3:
        sys.exit(f"bench/run_all.py: the world bench gave {sorted(c)}, not its three rows")
    qs = next(v for k, v in c.items() if "quasi-static" in k)
    lines = [WORLD, "",
             "`cargo bench -p smart5-bench --bench world` — one 1 ms step of the reach experiment's world as",
             "`smart5_experiments::scene` builds and settles it with the arm at rest (the arm's links from the URDF, the tool, nine",
             "boxes in three stacks, asleep once settled), then the tool point pushing 20 cm into the centre stack's top box at 0.1 m/s (the bench",
             "checks once that it pushes the box 10 cm or more and no box sinks), the drive's load read when the",
             "arm touches a box; each criterion iteration is the whole push of 2,000 steps from a fresh world, divided here by",
             "2,000. The quasi-static pusher-slider (the experiments' world before the engine, now its oracle) steps the same push.",
             f"Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}" + (" alone (`python3 bench/run_all.py . --world-only`)." if world_only else " with the rest."), "",
             "| world | time per step | / quasi-static |", "|---|---|---|"]
    for k in sorted(c, key=c.get):
        lines.append(f"| {k.split('/', 1)[1]} | {ns(c[k])} | {c[k] / qs:.1f} |")
    return lines

EXPERIMENTS = "## The experiments on every core and on one"

def experiments_section():
    table = run([sys.executable, "bench/experiments_bench.py", "target/release/smart5", "target/experiments-bench"])
    return [EXPERIMENTS, "",
            "`python3 bench/experiments_bench.py target/release/smart5 target/experiments-bench` (natively; the default",
            "protocol, synthetic people, seed 1; `--threads 1` is the serial run of the same build). Generated",
            time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())
            + (" alone (`scripts/bench --experiments-only`)."
               if experiments_only else " with the rest."), ""] + table.strip().splitlines()

TRAIN = "## `smart5 train` end to end"

def train_section():
    table = run([sys.executable, "bench/train_bench.py", "target/release/smart5", "target/train-bench"])
    return [TRAIN, "",
            "`python3 bench/train_bench.py target/release/smart5 target/train-bench` (natively; 45 synthetic reach demonstrations,",
            "1750 points each, K = 1..12; the mean log-likelihood is the chosen K's row, scored on every point)."
            + (f" Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} alone (`scripts/bench --train-only`)."
               if train_only else ""), ""] + table.strip().splitlines()

def replace_section(title, new, before):
    """Put `new` (a section starting with its `## ` title) in BENCHMARKS.md in place of the section
    of that title, or before the section titled `before` when there is none."""
    lines = open("BENCHMARKS.md").read().rstrip("\n").split("\n")
    if title in lines:
        a = lines.index(title)
        b = next((i for i in range(a + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
        lines[a:b] = new + [""]
    else:
        a = lines.index(before)
        lines[a:a] = new + [""]
    open("BENCHMARKS.md", "w").write("\n".join(lines) + "\n")

def m4_run(image):
    return subprocess.run(["qemu-system-arm", "-cpu", "cortex-m4", "-machine", "mps2-an386", "-nographic", "-semihosting-config",
                           "enable=on,target=native", "-icount", "shift=0", "-kernel", f"target/thumbv7em-none-eabihf/m4/{image}"],
                          check=True, capture_output=True, text=True, timeout=600).stdout

def ns(v):
    return f"{v:.0f} ns" if v < 1e4 else (f"{v / 1e3:.1f} us" if v < 1e7 else f"{v / 1e6:.1f} ms")

if world_only:
    replace_section(WORLD, world_section(), EXPERIMENTS)
    sys.exit(0)

if train_only:
    replace_section(TRAIN, train_section(), WORLD)
    sys.exit(0)

if experiments_only:
    replace_section(EXPERIMENTS, experiments_section(), "## EM training against scikit-learn")
    sys.exit(0)

if m4_only:
    lines = open("BENCHMARKS.md").read().split("\n")
    m4 = m4_run("smart5-m4") + m4_run("smart5-m4-controller")
    new = [l for l in m4.splitlines() if l.startswith(("COST", "MEM"))]
    start = lines.index("## The controller core on an emulated Cortex-M4 (QEMU mps2-an386, -icount shift=0)")
    a = lines.index("```", start)
    b = lines.index("```", a + 1)
    lines[a + 1:b] = new
    open("BENCHMARKS.md", "w").write("\n".join(lines))
    sys.exit(0)

out = ["# Benchmarks", "",
       f"Machine: {platform.machine()}, {os.cpu_count()} cores, {platform.platform()}; generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.",
       "Every table below comes from one run of `scripts/bench`; comparisons are ratios measured in that same run.",
       "Speeds on this shared machine vary from run to run; the instruction counts on the emulated Cortex-M4 do not.", ""]

c = criterion()
out += ["## GMR evaluation on the host (criterion)", "",
        "`cargo bench -p smart5-bench --bench core -- gmr` — one evaluation with both covariances; f32 is firmware-core's",
        "fixed-size path, f64 is lfd's reference (dynamic matrices).", "",
        "| K | O=3 f32 | O=3 f64 | f64 / f32 | O=6 f32 | O=6 f64 | f64 / f32 |", "|---|---|---|---|---|---|---|"]
for k in (1, 2, 4, 8, 12):
    row = [str(k)]
    for o in (3, 6):
        a, b = c.get(f"gmr/f32/O{o}/{k}"), c.get(f"gmr/f64/O{o}/{k}")
        row += [ns(a), ns(b), f"{b / a:.1f}"] if a and b else ["?", "?", "?"]
    out.append("| " + " | ".join(row) + " |")
out += ["", "## GMR on EM-trained models (criterion)", "",
        "`cargo bench -p smart5-bench --bench core -- gmr_trained` — the controller's f32 GMR holding a model EM fitted with",
        "that K (6 synthetic reach demonstrations x 400 points), the time swept over its span. A trained model's components",
        "rarely overlap. The GMR holds its components field by field in lanes ordered by their time mean and evaluates them",
        "a block of four lanes at a time (SSE on the host) with a branch-free exp; a component whose weight is below e^-40 of",
        "the largest is dropped (`firmware_core::gmr::PRUNE_LOG_WEIGHT`), and a block of four such is skipped whole. The",
        "exact covariance's sums are gathered in the mean's own pass, centred on the heaviest component's conditional mean,",
        "in `wide`'s f32x4. At session 4's end (1844c1c, one component at a time, libm's expf) K = 10 took 195 ns mean only",
        "and 257 ns with covariances; at 86e59a0 (a second pass for the covariances, in plain arrays) 46 ns and 131 ns.", "",
        "| K | mean only | with covariances |", "|---|---|---|"]
for k in range(1, 13):
    a, b = c.get(f"gmr_trained/mean/{k}"), c.get(f"gmr_trained/covariance/{k}")
    out.append(f"| {k} | {ns(a) if a else '?'} | {ns(b) if b else '?'} |")
out += ["", "## Control-cycle pieces on the host (criterion)", "", "`cargo bench -p smart5-bench --bench core`", "", "| what | time |", "|---|---|"]
for key in sorted(k for k in c if not k.startswith("gmr/") and not k.startswith("gmr_trained/")):
    out.append(f"| {key} | {ns(c[key])} |")


m4 = m4_run("smart5-m4") + m4_run("smart5-m4-controller")
out += ["", "## The controller core on an emulated Cortex-M4 (QEMU mps2-an386, -icount shift=0)", "",
        "`cargo build -p smart5-m4 --profile m4 --target thumbv7em-none-eabihf`, then each image in QEMU: `smart5-m4` (the cost",
        "probes: SysTick counts instructions, one tick per 40) and `smart5-m4-controller` (the controller image alone: no probes,",
        "no float formatting). Both print the host build's setpoint stream bit for bit (`firmware-core/m4/tests`).", "", "```"]
out += [l for l in m4.splitlines() if l.startswith(("COST", "MEM"))] + ["```", "",
        "For comparison, measured the same way at earlier commits: 9334 instructions per step before the model's K was read at",
        "run time (0b054e4), 9487 with K at run time and before the approach and time scaling (3ded3a2), 10270 on the",
        "trajectory with the time scaling before the wire conversion moved to f32 and the square roots to the FPU's VSQRT",
        "(3ab0b48: 72,104 bytes of flash for the one image that held the probes too), 6945 on the trajectory (5808 without",
        "the loopback drive) at 1844c1c, before min/max were inline compares and the GMR ran in blocks of lanes; 4144",
        "without the loopback drive and 34,120 bytes of controller image at 5689d9a, before the image's lines were",
        "formatted without core::fmt and the CRC's slicing tables moved out of what the M4 links; 4069 without the",
        "loopback drive (5169 with it, its share 1099) and 31,584 bytes of controller image at dbe3626, before a full frame's",
        "CRC was an unrolled chain of lookups, the GMR's Jacobian was gathered in the mean's pass, the limiter left out the",
        "braking speeds of bounds far away and the wire conversion's range test also caught NaN.", "",
        "Where a cycle's instructions go, function by function (inlined ones too): `scripts/m4-profile` (QEMU's block log of",
        "the controller image, symbolised with llvm-symbolizer)."]

bus = run(["cargo", "bench", "-q", "-p", "smart5-tests", "--features", "vcan", "--bench", "bus"],
          env={**env, "CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER": os.path.abspath("tests/vm/can-run")})
native = os.path.exists("/sys/class/net/vcan0")
out += ["", "## Bus latency and throughput", "",
        "`CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER=tests/vm/can-run cargo bench -p smart5-tests --features vcan --bench bus`", "",
        "" if native else "This machine's kernel has no CAN: the vcan0 rows ran inside the QEMU VM under TCG emulation, so they are\n"
        "emulation figures (tens of times slower than a native kernel); the in-process rows ran in that same VM.", ""]
bus_rows = [l for l in bus.splitlines() if l.startswith("|")]
if not bus_rows:
    sys.exit("bench/run_all.py: the bus benchmark printed no table (its output: %r)" % bus[-2000:])
out += bus_rows

out += ["", "## In-process lockstep (natively)", "", "`cargo run --release -p smart5-bench --example lockstep` — the built-in model, every cycle on its trajectory", ""]
out += run(["cargo", "run", "-q", "--release", "-p", "smart5-bench", "--example", "lockstep"]).strip().splitlines()
out += ["", "At 1844c1c (session 4's end) the same example gave 0.68 M cycles/s with the trace written to a file and 0.93 M",
        "without it."]

run(["cargo", "build", "-q", "--release", "-p", "smart5", "--bin", "smart5"])
out += ["", "## The trace tools on an hour of trace", "",
        "`python3 bench/trace_bench.py target/release/smart5 can-protocol/smart5.dbc target/trace-bench` (natively)", ""]
out += run([sys.executable, "bench/trace_bench.py", "target/release/smart5", "can-protocol/smart5.dbc",
            "target/trace-bench"]).strip().splitlines()

out += [""] + train_section()

out += [""] + world_section()
out += [""] + experiments_section()

out += ["", "## EM training against scikit-learn", "", "`python3 bench/em_compare.py` (45 demonstrations x 1750 points x D = 4; K = 1..10; tol 1e-3, max_iter 100, n_init 1)", ""]
out += run([sys.executable, "bench/em_compare.py"]).strip().splitlines()
out += ["", "## GMR against the Python gmr package and NumPy", "", "`python3 bench/gmr_compare.py` (1000 queries, 20 repetitions)", ""]
out += run([sys.executable, "bench/gmr_compare.py"]).strip().splitlines()
open("BENCHMARKS.md", "w").write("\n".join(out) + "\n")
print("BENCHMARKS.md written", file=sys.stderr)
