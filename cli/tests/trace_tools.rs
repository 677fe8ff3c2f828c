//! The trace tools as a user pipes and filters them: standard input, `--follow` on a file another
//! process grows, `--ids`/`--from`/`--to`, `--time relative`, `--deg`, `demo --trace-stdout | trace
//! summary -`, and `trace export` to MCAP and ASC.

use std::io::{BufRead, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn smart5() -> Command {
    Command::new(env!("CARGO_BIN_EXE_smart5"))
}

fn run(args: &[&str], stdin: Option<&[u8]>) -> String {
    let mut c = smart5()
        .args(args)
        .stdin(if stdin.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run smart5");
    // fed from a thread: the child writes its output while it reads, and both pipes are bounded
    let feeder = stdin.map(|b| {
        let mut sin = c.stdin.take().expect("stdin");
        let b = b.to_vec();
        std::thread::spawn(move || sin.write_all(&b))
    });
    let o = c.wait_with_output().expect("wait");
    if let Some(f) = feeder {
        f.join().expect("feeder").expect("feed stdin");
    }
    assert!(
        o.status.success(),
        "smart5 {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A short in-process run's trace, made once per test.
fn demo_trace(dir: &Path) -> PathBuf {
    let out = dir.join("demo");
    run(
        &[
            "demo",
            "--settle",
            "0.2",
            "--out",
            &out.display().to_string(),
        ],
        None,
    );
    out.join("trace.log")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("smart5-tt-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("dir");
    d
}

#[test]
fn standard_input_reads_as_the_file_does() {
    let d = tmp("stdin");
    let t = demo_trace(&d);
    let ts = t.display().to_string();
    let bytes = std::fs::read(&t).expect("trace");
    assert_eq!(
        run(&["trace", "summary", "-"], Some(&bytes)),
        run(&["trace", "summary", &ts], None)
    );
    assert_eq!(
        run(&["trace", "decode", "-"], Some(&bytes)),
        run(&["trace", "decode", &ts], None)
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn summary_in_degrees_is_the_radians_table_converted() {
    let d = tmp("sumdeg");
    let t = demo_trace(&d).display().to_string();
    let rad = run(&["trace", "summary", &t], None);
    let deg = run(&["trace", "summary", &t, "--deg"], None);
    assert!(
        deg.contains("max |err| deg") && deg.contains("peak deg/s"),
        "{deg}"
    );
    let row = |text: &str| -> Vec<f64> {
        let l = text.lines().nth(3).expect("axis 3's row");
        l.split_whitespace()
            .map(|v| v.parse().expect("number"))
            .collect()
    };
    let (r, g) = (row(&rad), row(&deg));
    // peak speed and Table I's limit, converted; time at the limit and clamps unchanged
    for i in [2, 3, 4] {
        assert!(
            (g[i] - r[i].to_degrees()).abs() < 1e-3 * r[i].to_degrees().abs().max(1.0),
            "{rad}{deg}"
        );
    }
    assert_eq!((g[5], g[6]), (r[5], r[6]));
    // the rest of the summary is the same
    assert_eq!(
        rad.lines().skip(7).collect::<Vec<_>>(),
        deg.lines().skip(7).collect::<Vec<_>>()
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn demo_pipes_its_trace_into_summary() {
    let d = tmp("pipe");
    let model = demo_trace(&d).with_file_name("model.s5gm");
    let out = d.join("piped");
    // smart5 demo --trace-stdout | smart5 trace summary -
    let mut demo = smart5()
        .args([
            "demo",
            "--model",
            &model.display().to_string(),
            "--settle",
            "0.2",
        ])
        .args(["--out", &out.display().to_string(), "--trace-stdout"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("demo");
    let summary = smart5()
        .args(["trace", "summary", "-"])
        .stdin(demo.stdout.take().expect("demo's stdout"))
        .output()
        .expect("summary");
    let demo = demo.wait_with_output().expect("demo");
    assert!(
        demo.status.success(),
        "{}",
        String::from_utf8_lossy(&demo.stderr)
    );
    assert!(
        summary.status.success(),
        "{}",
        String::from_utf8_lossy(&summary.stderr)
    );
    // the demo's own words went to standard error; the summary is the file's
    assert!(String::from_utf8_lossy(&demo.stderr).contains("[4/5] run controller"));
    let file = run(
        &[
            "trace",
            "summary",
            &out.join("trace.log").display().to_string(),
        ],
        None,
    );
    assert_eq!(String::from_utf8_lossy(&summary.stdout), file);
    assert!(file.contains("cycles "));
    let _ = std::fs::remove_dir_all(&d);
}

/// Frames per identifier (3 or 8 hex digits as candump writes them) of a candump trace.
fn frames_per_id(text: &str) -> std::collections::BTreeMap<String, u64> {
    let mut m = std::collections::BTreeMap::new();
    for l in text.lines() {
        let id = l
            .split(' ')
            .nth(2)
            .and_then(|f| f.split('#').next())
            .expect("a frame");
        *m.entry(id.to_string()).or_insert(0) += 1;
    }
    m
}

#[test]
fn export_writes_every_frame_kept_as_mcap_channels_and_asc_lines() {
    let d = tmp("export");
    let t = demo_trace(&d);
    let text = std::fs::read_to_string(&t).expect("trace");
    let per_id = frames_per_id(&text);
    // MCAP from standard input, only setpoint A and feedback A: two channels, every frame of each
    let mcap = d.join("a.mcap");
    let said = run(
        &[
            "trace",
            "export",
            "-",
            "--out",
            &mcap.display().to_string(),
            "--ids",
            "182,302",
        ],
        Some(text.as_bytes()),
    );
    assert!(said.contains("messages on 2 channels"), "{said}");
    let bytes = std::fs::read(&mcap).expect("mcap");
    let mut topics = std::collections::BTreeMap::<String, u64>::new();
    let mut last = 0;
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a message");
        *topics.entry(m.channel.topic.clone()).or_insert(0) += 1;
        assert!(m.log_time >= last, "log times in the trace's order");
        last = m.log_time;
        let v: serde_json::Value = serde_json::from_slice(&m.data).expect("JSON");
        assert!(v.is_object());
    }
    assert_eq!(
        topics,
        [
            ("/smart5/FeedbackA".to_string(), per_id["302"]),
            ("/smart5/SetpointA".to_string(), per_id["182"])
        ]
        .into_iter()
        .collect()
    );
    // ASC of the whole trace: a line per frame, in order, after the header
    let asc = d.join("t.asc");
    run(
        &[
            "trace",
            "export",
            &t.display().to_string(),
            "--out",
            &asc.display().to_string(),
        ],
        None,
    );
    let asc = std::fs::read_to_string(&asc).expect("asc");
    let frames: Vec<&str> = asc.lines().filter(|l| l.contains(" Rx ")).collect();
    assert_eq!(frames.len() as u64, per_id.values().sum::<u64>());
    let first = text
        .lines()
        .next()
        .expect("a frame")
        .split(' ')
        .nth(2)
        .expect("frame");
    let (id, data) = first.split_once('#').expect("id#data");
    let f: Vec<&str> = frames[0].split_whitespace().collect();
    assert_eq!((f[0], f[2], f[4]), ("0.000000", id, "d"));
    assert_eq!(f[6..].concat(), data);
    assert!(asc.ends_with("End TriggerBlock\n"));
    let _ = std::fs::remove_dir_all(&d);
}

fn rows(csv: &str) -> Vec<Vec<f64>> {
    csv.lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|v| v.parse::<f64>().unwrap_or(f64::NAN))
                .collect()
        })
        .collect()
}

#[test]
fn filters_time_and_units_do_what_they_say() {
    let d = tmp("filters");
    let t = demo_trace(&d);
    let ts = t.display().to_string();
    let all = rows(&run(&["trace", "decode", &ts], None));
    // relative time: the first row at 0, the rest shifted by the first row's stamp
    let rel = rows(&run(&["trace", "decode", &ts, "--time", "relative"], None));
    assert_eq!(rel.len(), all.len());
    assert_eq!(rel[0][0], 0.0);
    let shift = all[0][0];
    for (a, r) in all.iter().zip(&rel).take(50) {
        assert!((a[0] - shift - r[0]).abs() < 2e-6, "{} {}", a[0], r[0]);
    }
    // degrees: every angle column is the radian one times 180/pi
    let deg = rows(&run(&["trace", "decode", &ts, "--deg"], None));
    let k = 180.0 / std::f64::consts::PI;
    for (a, g) in all.iter().zip(&deg).skip(100).take(50) {
        for c in 1..=24 {
            if a[c].is_finite() {
                assert!(
                    (a[c] * k - g[c]).abs() < 1e-5 * k.max(g[c].abs()),
                    "column {c}"
                );
            }
        }
        assert_eq!(a[25..31], g[25..31], "limit codes are not angles");
    }
    // a time window: rows only from 1 s to 1.5 s after the first frame, about 500 of them at 1 kHz
    let win = rows(&run(
        &[
            "trace", "decode", &ts, "--from", "1", "--to", "1.5", "--time", "relative",
        ],
        None,
    ));
    assert!((480..=520).contains(&win.len()), "{} rows", win.len());
    // by identifier: the setpoints of axes 1-2 (0x182) alone still make cycles; the drive's
    // feedback (0x302, 0x382, 0x402) left out, no actual position is known
    let sp_only = run(&["trace", "decode", &ts, "--ids", "182"], None);
    let sp = rows(&sp_only);
    assert_eq!(sp.len(), all.len());
    assert!(
        sp.iter().all(|r| r[7].is_nan()),
        "actual positions without feedback frames"
    );
    let summary = run(&["trace", "summary", &ts, "--ids", "182,202,282"], None);
    assert!(summary.contains("frames"), "{summary}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn follow_reads_a_trace_another_process_grows_until_ctrl_c() {
    let d = tmp("follow");
    let t = demo_trace(&d);
    let text = std::fs::read_to_string(&t).expect("trace");
    let lines: Vec<&str> = text.lines().collect();
    let half = lines.len() / 2;
    let grown = d.join("growing.log");
    let mut w = std::fs::File::create(&grown).expect("create");
    // the first half, then a line cut in the middle, as a writer between two writes leaves it
    for l in &lines[..half] {
        writeln!(w, "{l}").expect("write");
    }
    let (cut_a, cut_b) = lines[half].split_at(lines[half].len() / 2);
    write!(w, "{cut_a}").expect("write");
    w.flush().expect("flush");
    let mut c = smart5()
        .args(["trace", "decode", "--follow", &grown.display().to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("follow");
    let mut out = std::io::BufReader::new(c.stdout.take().expect("stdout"));
    // rows of the first half come while the file is still open for writing
    let mut got = Vec::new();
    let mut line = String::new();
    while got.len() < 10 {
        line.clear();
        assert!(
            out.read_line(&mut line).expect("read") > 0,
            "follower ended early"
        );
        got.push(line.clone());
    }
    // the rest, written by this process while the follower waits
    writeln!(w, "{cut_b}").expect("write");
    for l in &lines[half + 1..] {
        writeln!(w, "{l}").expect("write");
    }
    w.flush().expect("flush");
    drop(w);
    let whole = run(&["trace", "decode", &t.display().to_string()], None);
    let want = whole.lines().count();
    // every row but the last (held until the next cycle starts, or the end) comes while following
    while got.len() < want - 1 {
        line.clear();
        assert!(
            out.read_line(&mut line).expect("read") > 0,
            "follower ended early"
        );
        got.push(line.clone());
    }
    let st = Command::new("kill")
        .args(["-INT", &c.id().to_string()])
        .status()
        .expect("kill");
    assert!(st.success());
    let mut rest = String::new();
    out.read_to_string(&mut rest).expect("rest");
    let status = c.wait().expect("wait");
    assert!(status.success(), "follower after Ctrl-C: {status:?}");
    let followed: String = got.concat() + &rest;
    assert_eq!(
        followed, whole,
        "followed output is the whole file's decode"
    );
    let _ = std::fs::remove_dir_all(&d);
}
