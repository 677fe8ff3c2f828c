//! Trace inspection on a hand-edited candump file: the opening of a real demo trace, with a foreign
//! frame, an error frame, an extended and an FD frame, a line that is not candump, and a truncated
//! last line written in by hand.

use smart5_trace::inspect::{read, rows_csv, summarize, summary_table};

const FIXTURE: &str = include_str!("data/handwritten.log");

#[test]
fn when_hand_edited_trace_expect_rows_unknowns_error_frames_and_skipped_lines_reported() {
    let tr = read(FIXTURE, &can_protocol::NodeIds::default(), 0.003);
    assert!(tr.rows.len() >= 20, "{} cycles", tr.rows.len());
    assert_eq!(
        tr.stats.unknown.get("123"),
        Some(&1),
        "{:?}",
        tr.stats.unknown
    );
    assert_eq!(
        tr.stats.unknown.get("1ABCDE00"),
        Some(&1),
        "{:?}",
        tr.stats.unknown
    );
    assert_eq!(
        tr.stats.unknown.get("301"),
        Some(&1),
        "{:?}",
        tr.stats.unknown
    );
    assert_eq!(tr.stats.error_frames, 1);
    let bad_line = FIXTURE
        .lines()
        .position(|l| l == "this is not a candump line")
        .expect("fixture")
        + 1;
    assert_eq!(
        tr.stats.bad_lines.iter().map(|b| b.0).collect::<Vec<_>>(),
        vec![bad_line]
    );
    assert!(tr.stats.truncated_last_line);
    // the real part decodes: setpoints and actual positions near the calibration pose on axis 3
    let r = &tr.rows[5];
    assert!(
        (r.setpoint[2] + std::f64::consts::FRAC_PI_2).abs() < 0.05 && r.actual[2].is_finite(),
        "{r:?}"
    );
    let csv = rows_csv(&tr);
    assert_eq!(csv.lines().count(), tr.rows.len() + 1);
    let table = summary_table(&summarize(&tr, 1_000_000, 1e-3));
    assert!(
        table.contains("error frames: 1") && table.contains("unknown frames: 123 (1)"),
        "{table}"
    );
    assert!(table.contains("a truncated last line"), "{table}");
}
