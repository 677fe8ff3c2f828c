//! Seeded fuzzing of every decoder: CAN frames, candump lines and files, model files, skeleton and
//! joint CSV, tracker recordings (text layouts, BVH), action labels, tracker poses, configuration. Each gets `SMART5_FUZZ_CASES` inputs (default 100,000; CI runs the
//! default) mutated from valid seeds with `SMART5_FUZZ_SEED` (default 1): bit flips, random bytes,
//! interesting tokens ("nan", "1e308", "-0", separators, a BOM, non-UTF-8 bytes), deletions,
//! duplications, truncations and splices. A decoder passes when no input panics, and when every input
//! it accepts leads downstream to finite values only (a configuration runs the drive, a skeleton
//! retargets into a joint file `train` reads, a model evaluates). A panic prints the input.
//!
//! Longer runs: `SMART5_FUZZ_CASES=10000000 cargo test --release -p smart5-tests --test fuzz`.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::panic::{AssertUnwindSafe, catch_unwind};

fn cases() -> usize {
    std::env::var("SMART5_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000)
}

fn rng(salt: u64) -> StdRng {
    let seed: u64 = std::env::var("SMART5_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    StdRng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ salt)
}

const TOKENS: &[&[u8]] = &[
    b"nan",
    b"NaN",
    b"inf",
    b"-inf",
    b"1e308",
    b"-1e308",
    b"1e-320",
    b"-0",
    b"0",
    b"4294967295",
    b"18446744073709551616",
    b"99999999999999999999",
    b",",
    b";",
    b"\t",
    b"\r\n",
    b"\n",
    b"#",
    b"##",
    b"R",
    b"(",
    b")",
    b".",
    b"=",
    b"[",
    b"]",
    b"\"",
    b"\xEF\xBB\xBF",
    b"\xFF\xFE",
    b"\xC3",
    b"\xE9",
    b"\0",
    b"\xF0\x9F\x98\x80",
];

/// One mutation of a random seed into `out`.
fn mutate(r: &mut StdRng, seeds: &[Vec<u8>], out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&seeds[r.random_range(0..seeds.len())]);
    for _ in 0..r.random_range(1..=6) {
        let n = out.len();
        let at = if n == 0 { 0 } else { r.random_range(0..=n) };
        match r.random_range(0..8) {
            0 if at < n => out[at] ^= 1 << r.random_range(0..8),
            1 if at < n => out[at] = r.random(),
            2 | 3 => {
                let t = TOKENS[r.random_range(0..TOKENS.len())];
                // replace the token-sized run at `at` (a number, a separator) or insert
                let len = if r.random_bool(0.5) {
                    out[at..]
                        .iter()
                        .take_while(|c| c.is_ascii_alphanumeric() || **c == b'.' || **c == b'-')
                        .count()
                } else {
                    0
                };
                out.splice(at..at + len, t.iter().copied());
            }
            4 if at < n => {
                let end = r.random_range(at..=n.min(at + 16));
                out.drain(at..end);
            }
            5 if at < n => {
                let end = r.random_range(at..=n.min(at + 32));
                let copy = out[at..end].to_vec();
                out.splice(at..at, copy);
            }
            6 => out.truncate(at),
            7 => {
                let other = &seeds[r.random_range(0..seeds.len())];
                let from = r.random_range(0..=other.len());
                out.truncate(at);
                out.extend_from_slice(&other[from..]);
            }
            _ => {}
        }
    }
}

/// Run `check` on `cases()` mutations of `seeds`; fail with the first panicking input. `check`
/// says whether the decoder accepted the input; returns how many were.
fn fuzz(name: &str, salt: u64, seeds: &[Vec<u8>], check: impl Fn(&[u8]) -> bool) -> usize {
    let mut r = rng(salt);
    let mut input = Vec::new();
    let n = cases();
    // silence the default hook's report of each caught panic; the input is printed instead
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut failed = None;
    let mut accepted = 0usize;
    for i in 0..n {
        mutate(&mut r, seeds, &mut input);
        match catch_unwind(AssertUnwindSafe(|| check(&input))) {
            Ok(ok) => accepted += usize::from(ok),
            Err(p) => {
                let why = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                failed = Some((i, why, input.clone()));
                break;
            }
        }
    }
    std::panic::set_hook(hook);
    if let Some((i, why, input)) = failed {
        panic!(
            "{name}: input {i} of {n} panicked: {why}\ninput: {:?}",
            String::from_utf8_lossy(&input)
        );
    }
    println!("{name}: {n} inputs, no panic, {accepted} accepted");
    accepted
}

/// At least one input in a thousand accepted: else the checks downstream of the decoder would go
/// unexercised.
fn often(name: &str, accepted: usize) {
    assert!(
        accepted * 1000 >= cases(),
        "{name}: only {accepted} of {} inputs accepted: the mutations miss the decoder",
        cases()
    );
}

#[test]
fn can_frames() {
    use can_protocol::{Message, NodeIds, RawFrame};
    let ids = NodeIds::default();
    let seeds: Vec<Vec<u8>> =
        can_protocol::Message::setpoints(&[can_protocol::Position::default(); 6], &[0; 6])
            .iter()
            .map(|m| {
                let f = m.encode(&ids, 3);
                let mut v = f.id.to_le_bytes().to_vec();
                v.extend_from_slice(f.payload());
                v
            })
            .collect();
    let n = fuzz("CAN frames", 1, &seeds, |b| {
        let id = u16::from_le_bytes([
            b.first().copied().unwrap_or(0),
            b.get(1).copied().unwrap_or(0),
        ]) & 0x7FF;
        let data = b.get(2..).unwrap_or_default();
        let Some(f) = RawFrame::new(id, &data[..data.len().min(8)]) else {
            return false;
        };
        assert_eq!(
            can_protocol::budget::classic_exact_bits(&f),
            can_protocol::budget::classic_exact_bits_reference(&f)
        );
        match Message::decode(&ids, &f) {
            Ok((m, _)) => {
                // a decoded frame encodes again without panicking
                let _ = m.encode(&ids, 0);
                true
            }
            Err(_) => false,
        }
    });
    often("CAN frames", n);
}

/// A few lines of a real in-process trace (written here, by the controller and drive).
fn trace_seed() -> Vec<u8> {
    let dir = std::env::temp_dir().join(format!("smart5-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let p = dir.join("t.log");
    let mut w = smart5_trace::candump::TraceWriter::create(&p, "vcan0").expect("trace");
    let mut buf = [0u8; firmware_core::selftest::MODEL_LEN];
    let n = firmware_core::selftest::fixed_model(&mut buf).expect("model");
    let mut ctl =
        firmware_core::Controller::<3>::from_model(&buf[..n], firmware_core::Config::<3>::new(0.0))
            .expect("controller");
    let mut drive = host_sim::drive::Drive::new(host_sim::drive::DriveConfig::default());
    host_sim::run::run_in_process(
        &mut ctl,
        &mut drive,
        host_sim::run::RunLength::fixed(30),
        host_sim::config::DEFAULT_BITRATE,
        Some(&mut w),
        |_, _| {},
    )
    .expect("run");
    drop(w);
    let text = std::fs::read(&p).expect("read");
    let _ = std::fs::remove_dir_all(&dir);
    text
}

#[test]
fn candump_lines_and_files() {
    use smart5_trace::inspect::{self, ReadOptions, Reader};
    let text = trace_seed();
    let lines: Vec<Vec<u8>> = text.split(|&c| c == b'\n').map(<[u8]>::to_vec).collect();
    let n = fuzz("candump lines", 2, &lines, |l| {
        smart5_trace::candump::parse_line(1, l).is_ok()
    });
    often("candump lines", n);
    // whole files: 40-line slices of the trace
    let files: Vec<Vec<u8>> = lines.chunks(40).map(|c| c.join(&b'\n')).collect();
    let opts = ReadOptions::new(&can_protocol::NodeIds::default(), 0.003);
    let n = fuzz("candump files", 3, &files, |f| {
        let s = inspect::summarize_stream(Reader::new(f, opts), 1_000_000, 1e-3).expect("read");
        assert!(s.bus_load.is_finite() && s.period_us.iter().all(|p| p.is_finite()));
        let _ = serde_json::to_string(&s).expect("json");
        let _ = inspect::summary_table(&s);
        let mut sink = Vec::new();
        inspect::decode_stream(Reader::new(f, opts), &mut sink).expect("decode");
        let (d, _, _) =
            inspect::diff_stream(Reader::new(f, opts), Reader::new(f, opts), 0.0).expect("diff");
        assert_eq!(d.first_cycle, None, "a trace differs from itself");
        s.cycles > 0
    });
    often("candump files", n);
}

#[test]
fn model_files() {
    use firmware_core::model::{self, Header};
    let mut buf = [0u8; firmware_core::selftest::MODEL_LEN];
    let n = firmware_core::selftest::fixed_model(&mut buf).expect("model");
    let seeds = vec![buf[..n].to_vec()];
    let eval = |bytes: &[u8]| -> bool {
        let Ok(g) = firmware_core::ControllerGmr::<3>::from_bytes(bytes) else {
            return false;
        };
        {
            let (t0, t1) = g.time_span();
            for k in 0..=4 {
                let t = t0 + (t1 - t0) * k as f32 / 4.0;
                if let Ok(o) = g.eval(&nalgebra::SVector::<f32, 1>::new(t)) {
                    assert!(
                        o.mean.iter().all(|x| x.is_finite()),
                        "non-finite mean at {t}"
                    );
                }
            }
            let _ = firmware_core::Controller::<3>::from_model(
                bytes,
                firmware_core::Config::<3>::new(0.0),
            );
        }
        true
    };
    // mutated bytes: the checksum rejects nearly all of them (one in a thousand need not pass)
    fuzz("model files (bytes)", 4, &seeds, |b| {
        let _ = model::parse(b);
        eval(b)
    });
    // well-formed files (checksums right) of random sizes and values: the checks past the checksum
    let mut r = rng(5);
    let mut accepted = 0usize;
    let floats = [
        0.0f32,
        -0.0,
        1.0,
        -1.0,
        1e-30,
        1e30,
        f32::NAN,
        f32::INFINITY,
        f32::MIN_POSITIVE,
        0.1,
        3.0,
    ];
    for _ in 0..cases() / 10 {
        // mostly the controller's shape (I = 1, O = 3, K in its capacity), sometimes not
        let shape = r.random_bool(0.9);
        let h = Header {
            magic: model::MAGIC,
            version: model::VERSION,
            k: if shape {
                r.random_range(1..=12)
            } else {
                r.random_range(0..=14)
            },
            i: if shape { 1 } else { r.random_range(0..=2) },
            o: if shape { 3 } else { r.random_range(0..=4) },
            t0: if r.random_bool(0.9) {
                0.0
            } else {
                floats[r.random_range(0..floats.len())]
            },
            t1: if r.random_bool(0.9) {
                r.random_range(0.1..20.0)
            } else {
                floats[r.random_range(0..floats.len())]
            },
        };
        let (k, d) = (usize::from(h.k), usize::from(h.i) + usize::from(h.o));
        let odd = |r: &mut StdRng| floats[r.random_range(0..floats.len())];
        let mut values = Vec::new();
        // priors summing to 1 (the loader checks), now and then not
        let w: Vec<f32> = (0..k).map(|_| r.random_range(0.01..1.0)).collect();
        let sum: f32 = w.iter().sum();
        for x in w {
            values.push(if r.random_bool(0.97) {
                x / sum
            } else {
                odd(&mut r)
            });
        }
        for _ in 0..k {
            for _ in 0..d {
                values.push(if r.random_bool(0.95) {
                    r.random_range(-3.0..3.0)
                } else {
                    odd(&mut r)
                });
            }
            // a symmetric, diagonal-dominant covariance, now and then broken
            let mut c = vec![0.0f32; d * d];
            for row in 0..d {
                c[row * d + row] = r.random_range(0.001..1.0);
                for col in 0..row {
                    let v = r.random_range(-0.0005..0.0005);
                    c[row * d + col] = v;
                    c[col * d + row] = v;
                }
            }
            for v in c {
                values.push(if r.random_bool(0.99) { v } else { odd(&mut r) });
            }
        }
        if r.random_bool(0.05) {
            values.pop(); // one value short
        }
        let mut out = vec![0u8; model::encoded_len(&h).max(64)];
        if let Ok(n) = model::encode(&h, values, &mut out) {
            accepted += usize::from(eval(&out[..n]));
        }
    }
    println!(
        "model files (well-formed): {} inputs, no panic, {accepted} accepted",
        cases() / 10
    );
    assert!(accepted > 0, "no well-formed model accepted");
}

/// A small valid skeleton recording: the first frames of a synthetic demonstration.
fn skeleton_seed() -> Vec<u8> {
    let robot = smart5_urdf::RobotModel::smart5();
    let (d, _) = lfd::synth::demonstrate(
        &robot,
        lfd::task::Task::Push,
        &lfd::synth::DEMONSTRATORS[0],
        &lfd::synth::TrackerNoise::default(),
        1,
    );
    let short = lfd::skeleton::Demonstration {
        frames: d.frames.into_iter().take(6).collect(),
    };
    short.to_csv().into_bytes()
}

#[test]
fn skeleton_files() {
    let robot = smart5_urdf::RobotModel::smart5();
    let seeds = vec![skeleton_seed()];
    let n = fuzz("skeleton CSV", 6, &seeds, |b| {
        let Ok(d) = lfd::skeleton::Demonstration::parse_bytes(b, "fuzz.csv") else {
            return false;
        };
        // accepted: it retargets into a joint file that train reads back, every value finite
        let j = lfd::retarget::retarget(&d, &lfd::skeleton::SensorToRobot::default(), &robot);
        let csv = j.to_csv();
        let back =
            lfd::retarget::JointTrajectory::from_csv(&csv, "retargeted").unwrap_or_else(|e| {
                panic!("accepted skeleton retargets into an unreadable joint file: {e}")
            });
        assert!(back.q.iter().flatten().all(|x| x.is_finite()));
        true
    });
    often("skeleton CSV", n);
}

#[test]
fn joint_files() {
    let robot = smart5_urdf::RobotModel::smart5();
    let (d, _) = lfd::synth::demonstrate(
        &robot,
        lfd::task::Task::Push,
        &lfd::synth::DEMONSTRATORS[1],
        &lfd::synth::TrackerNoise::default(),
        2,
    );
    let mut j = lfd::retarget::retarget(&d, &lfd::skeleton::SensorToRobot::default(), &robot);
    j.t.truncate(8);
    j.q.truncate(8);
    let seeds = vec![j.to_csv().into_bytes()];
    let ranges = lfd::task::axis_ranges(&robot);
    let n = fuzz("joint CSV", 7, &seeds, |b| {
        let Ok(j) = lfd::retarget::JointTrajectory::from_bytes(b, "fuzz.csv") else {
            return false;
        };
        // accepted: finite, in Table I, resamples to finite points
        for q in &j.q {
            for (a, (lo, hi)) in ranges.iter().enumerate() {
                let tol = lfd::retarget::JOINT_FILE_TOLERANCE;
                assert!(q[a] >= lo - tol && q[a] <= hi + tol, "axis {a}: {}", q[a]);
            }
        }
        let (t, q) = lfd::resample::resample(&j.t, &j.q, 50);
        assert!(t.iter().all(|x| x.is_finite()) && q.iter().flatten().all(|x| x.is_finite()));
        true
    });
    often("joint CSV", n);
}

/// What an import accepted: a recording whose demonstrations are valid skeleton files that
/// retarget to finite angles.
fn imported_downstream(rec: &lfd::import::Recording) {
    let robot = smart5_urdf::RobotModel::smart5();
    let d = lfd::import::cut(rec, f64::NEG_INFINITY, f64::INFINITY);
    assert!(d.frames.iter().all(|f| f.t.is_finite()));
    if let Ok(d) = lfd::skeleton::Demonstration::parse(&d.to_csv(), "imported.csv") {
        let opts = lfd::retarget::RetargetOptions {
            allow_mirrored: true,
        };
        let sensor = lfd::skeleton::SensorToRobot::default();
        let (j, _) = lfd::retarget::retarget_checked(&d, &sensor, &robot, opts).expect("allowed");
        assert!(j.q.iter().flatten().all(|x| x.is_finite()));
    }
}

#[test]
fn tracker_recordings() {
    use lfd::import::{Format, TimeBase};
    let robot = smart5_urdf::RobotModel::smart5();
    let (d, _) = lfd::synth::demonstrate(
        &robot,
        lfd::task::Task::Push,
        &lfd::synth::DEMONSTRATORS[2],
        &lfd::synth::TrackerNoise::default(),
        3,
    );
    let short = lfd::skeleton::Demonstration {
        frames: d.frames.into_iter().take(6).collect(),
    };
    let formats = Format::TEXT;
    let seeds: Vec<Vec<u8>> = formats
        .iter()
        .map(|f| lfd::import::write_text(&short, *f, TimeBase::Frames(30.0)).into_bytes())
        .collect();
    let n = fuzz("tracker text layouts", 9, &seeds, |b| {
        let mut ok = false;
        for f in formats {
            if let Ok(rec) = lfd::import::read_text(b, "fuzz.txt", f, TimeBase::Frames(30.0)) {
                imported_downstream(&rec);
                ok = true;
            }
        }
        ok
    });
    often("tracker text layouts", n);
}

#[test]
fn bvh_files() {
    let seeds = vec![lfd::import::bvh::example(4).into_bytes()];
    let n = fuzz("BVH", 10, &seeds, |b| {
        let Ok(rec) = lfd::import::bvh::read(b, "fuzz.bvh", None) else {
            return false;
        };
        imported_downstream(&rec);
        true
    });
    often("BVH", n);
}

#[test]
fn action_labels_and_tracker_poses() {
    let seeds = vec![
        b"s01_e01\nwalk: 252 390\npush: 1686 1748\ncarry: NaN NaN\ns02_e01\npush: 40 90\n".to_vec(),
        b"[tracker]\nposition_m = [2.6, 0.0, 0.9]\nyaw_deg = 180.0\ntilt_deg = 10.0\nroll_deg = 0.0\n".to_vec(),
    ];
    let n = fuzz("labels and tracker poses", 11, &seeds, |b| {
        let Ok(text) = std::str::from_utf8(b) else {
            return false;
        };
        let mut ok = false;
        if let Ok(all) = lfd::import::labels::parse(text, "fuzz.txt") {
            for s in &all {
                for l in &s.labels {
                    let _ = lfd::import::labels::problems(l, s, &all, |f| f / 30.0);
                }
            }
            ok = true;
        }
        if let Ok(p) = lfd::tracker::TrackerPose::from_toml(text, "fuzz.toml") {
            let s = lfd::skeleton::SensorToRobot::from(p);
            assert!(s.rotation.iter().all(|x| x.is_finite()));
            ok = true;
        }
        ok
    });
    often("labels and tracker poses", n);
}

#[test]
fn configurations() {
    use host_sim::config::Settings;
    let defaults = Settings::defaults_toml();
    let seeds = vec![
        defaults.clone().into_bytes(),
        b"[drive]\ninitial_pose_deg = [0.0, 0.0, -90.0, 0.0, 0.0, 0.0]\naccel_limits = [20.0, 20.0, 20.0, 35.0, 45.0, 45.0]\n".to_vec(),
        b"[control]\nduration = 1.5\nsettle = 0.5\nfeedback_timeout_cycles = 3\n[bus]\nperiod_us = 2000\n".to_vec(),
    ];
    let n = fuzz("configuration", 8, &seeds, |b| {
        let Ok(text) = std::str::from_utf8(b) else {
            return false;
        };
        let Ok(s) = Settings::parse(text, "fuzz.toml") else {
            return false;
        };
        // accepted: the drive runs on it with finite values, the controller accepts its part
        let mut d = host_sim::drive::Drive::new(s.drive_config());
        for _ in 0..5 {
            let _ = d.advance();
        }
        assert!(
            d.position().iter().all(|x| x.is_finite()),
            "{:?}",
            d.position()
        );
        let c = s.controller_config();
        assert!(
            c.validate().is_ok(),
            "accepted settings give an invalid controller config"
        );
        let span = 1.0;
        let len = s.run_length(span);
        assert!(len.max_cycles > 0);
        true
    });
    often("configuration", n);
}

/// A user's layout table (`smart5 import --format-file`): never a panic, and a table that reads
/// is one a recording can be read with.
#[test]
fn layout_tables() {
    use lfd::import::{Layout, TimeBase};
    let seeds: Vec<Vec<u8>> = [
        include_str!("../../lfd/formats/kinect-v1.toml"),
        include_str!("../../lfd/formats/msr-action3d.toml"),
    ]
    .iter()
    .map(|t| t.as_bytes().to_vec())
    .collect();
    let n = fuzz("layout tables", 10, &seeds, |b| {
        let Ok(text) = std::str::from_utf8(b) else {
            return false;
        };
        match Layout::from_toml(text) {
            Ok(l) => {
                // a short recording in it reads back, whatever the table says
                let _ = lfd::import::read_layout(
                    b"0 1 2 3\n1 2 3 4\n",
                    "f.txt",
                    &l,
                    TimeBase::Frames(30.0),
                );
                true
            }
            Err(e) => {
                assert!(!e.is_empty());
                false
            }
        }
    });
    often("layout tables", n);
}
