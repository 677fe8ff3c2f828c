//! `smart5 trace plot` and the trace figure `demo` writes: per axis the setpoint over the drive's
//! position and the speeds against Table I, the tracking error, the run's phases, faults and clamps.

use super::{PlotArgs, check_read, io_fail, open};
use crate::fail::{Fail, Result};
use crate::out::Outputs;
use crate::plot::{self, Panel};
use crate::term::say;
use smart5_trace::inspect::{CycleRow, Trace};
use std::path::Path;

/// At most about this many rows are kept for a figure (far more than its 1000 pixels' width).
pub const PLOT_ROWS: usize = 100_000;

/// The rows of a trace a figure keeps, chosen as they stream by: every row while there are at
/// most [`PLOT_ROWS`], then every k-th (k doubling whenever twice that many are kept) plus every
/// row where an axis's limit code changes, so the clamps' marks stay where they are. Memory stays
/// bounded whatever the trace's size.
#[derive(Default)]
pub struct PlotRows {
    stride: usize,
    i: usize,
    /// (row index, a limit code changed there, the row)
    rows: Vec<(usize, bool, CycleRow)>,
    on_stride: usize,
    prev_limited: Option<[u8; 6]>,
}

impl PlotRows {
    /// Keep `row` if the figure needs it.
    pub fn push(&mut self, row: &CycleRow) {
        self.stride = self.stride.max(1);
        let changed = self.prev_limited.is_some_and(|p| p != row.limited);
        self.prev_limited = Some(row.limited);
        let on = self.i.is_multiple_of(self.stride);
        if on || changed {
            self.rows.push((self.i, changed, row.clone()));
            self.on_stride += usize::from(on);
        }
        self.i += 1;
        if self.on_stride > PLOT_ROWS * 2 {
            self.stride *= 2;
            let s = self.stride;
            self.rows
                .retain(|(i, changed, _)| *changed || i.is_multiple_of(s));
            self.on_stride = self
                .rows
                .iter()
                .filter(|(i, _, _)| i.is_multiple_of(s))
                .count();
        }
    }

    /// The rows kept, in order.
    pub fn finish(self) -> Vec<CycleRow> {
        self.rows.into_iter().map(|(_, _, r)| r).collect()
    }
}

/// Read a trace file for a figure ([`PlotRows`]): one streaming pass.
pub fn load(p: &Path) -> Result<Trace> {
    let mut r = open(p, false)?;
    let mut rows = PlotRows::default();
    while let Some(row) = r.next_row().map_err(io_fail(p))? {
        rows.push(&row);
    }
    check_read(p, r.stats())?;
    Ok(Trace {
        rows: rows.finish(),
        stats: r.stats().clone(),
    })
}

/// A run phase's span colour ([`plot::SPAN_COLOURS`]) and its name in the figure.
fn phase_shade(phase: &str) -> Option<(usize, &'static str)> {
    Some(match phase {
        "Startup" => (4, "start-up"),
        "Approach" => (0, "approach"),
        "Running" => (1, "trajectory"),
        "Finished" => (2, "finished (settle)"),
        "Stopped" => (3, "stopped"),
        _ => return None,
    })
}

/// Seconds since `t0_us`, computed from whole µs: the same figure whatever the epoch time of the
/// run (an f64 difference of two epoch times in seconds would differ in its last bits).
fn since(t0_us: u64) -> impl Fn(u64) -> f64 + Copy {
    move |t_us| t_us.saturating_sub(t0_us) as f64 / 1e6
}

/// The run's phases as shaded spans: (from, to, name, colour), times by `rel`; the last phase
/// lasts to `end`.
fn phase_spans(tr: &Trace, rel: impl Fn(u64) -> f64, end: f64) -> Vec<(f64, f64, String, usize)> {
    let mut spans: Vec<(f64, f64, String, usize)> = Vec::new();
    let mut cur: Option<(&str, f64)> = None;
    for r in &tr.rows {
        if cur.is_none_or(|(p, _)| p != r.phase) {
            if let Some((p, from)) = cur
                && let Some((c, name)) = phase_shade(p)
            {
                spans.push((from, rel(r.t_us), name.to_string(), c));
            }
            cur = Some((r.phase, rel(r.t_us)));
        }
    }
    if let Some((p, from)) = cur
        && let Some((c, name)) = phase_shade(p)
    {
        spans.push((from, end, name.to_string(), c));
    }
    spans
}

/// The setpoint's speed at each row, by central differences over `2 w` cycles (the trace's times
/// carry the bus's jitter; one cycle's difference is mostly that).
fn setpoint_speed(tr: &Trace, ax: usize, rel: impl Fn(u64) -> f64, w: usize) -> Vec<(f64, f64)> {
    let n = tr.rows.len();
    (0..n)
        .filter_map(|i| {
            let (a, b) = (i.saturating_sub(w), (i + w).min(n - 1));
            let dt = rel(tr.rows[b].t_us) - rel(tr.rows[a].t_us);
            (dt > 0.0).then(|| {
                (
                    rel(tr.rows[i].t_us),
                    (tr.rows[b].setpoint[ax] - tr.rows[a].setpoint[ax]) / dt,
                )
            })
        })
        .collect()
}

/// The trace figure: per axis, the setpoint (dashed) over the drive's actual position and the
/// speeds against Table I; the tracking error of every axis in a panel of its own; the run's
/// phases shaded and named, faults and the limiter's clamps marked where they happened.
pub fn figure(tr: &Trace, axes: &[usize], stem: &Path, title: &str) -> Result {
    let mut panels = Vec::new();
    // the trace's whole span, frames before the first cycle and after the last included
    let (first_us, last_us) = tr.stats.span_us;
    let t0_us = tr.rows.first().map_or(first_us, |r| r.t_us).min(first_us);
    let rel = since(t0_us);
    let end = rel(last_us.max(tr.rows.last().map_or(0, |r| r.t_us)));
    // a fault is marked where it was first reported (the drive repeats it as its state moves on)
    let mut faults: Vec<(f64, String)> = Vec::new();
    let mut last_code = None;
    for f in &tr.stats.faults {
        if last_code != Some(f.code) {
            faults.push((
                // the fault's time back to its whole µs
                rel((f.t * 1e6).round() as u64),
                format!("fault {}", can_protocol::message::fault_code::Shown(f.code)),
            ));
        }
        last_code = Some(f.code);
    }
    let mut spans = phase_spans(tr, rel, end);
    // from the first fault on, the run is the fault's (the controller's progress frames, and so
    // the rows' phase, may stop with it)
    if let Some(&(tf, _)) = faults.first() {
        spans.retain(|s| s.0 < tf);
        for s in &mut spans {
            s.1 = s.1.min(tf);
        }
        spans.push((tf, end, "after the fault".into(), 3));
    }
    let panel = |title: String, unit: &str| {
        let mut p = Panel::new(title, unit);
        p.spans = spans.clone();
        p.events = faults.clone();
        p.min_x_span = 0.05;
        p.x_range = Some((0.0, end));
        p
    };
    let mut error = panel("tracking error (setpoint - actual)".into(), "mrad");
    for a in axes {
        let Some(ax) = a.checked_sub(1).filter(|a| *a < 6) else {
            return Err(Fail::usage(format!("--axes {a}: axes are 1..=6")));
        };
        let lim = firmware_core::TABLE_I[ax];
        let mut p = panel(format!("axis {a}: setpoint and actual position"), "rad");
        p.lines.push((
            1,
            "actual (drive)".into(),
            tr.rows
                .iter()
                .filter(|r| r.actual[ax].is_finite())
                .map(|r| (rel(r.t_us), r.actual[ax]))
                .collect(),
        ));
        p.dashed.push((
            0,
            "setpoint (controller)".into(),
            tr.rows
                .iter()
                .map(|r| (rel(r.t_us), r.setpoint[ax]))
                .collect(),
        ));
        p.limits = Some((f64::from(lim.lower), f64::from(lim.upper)));
        p.limits_label = "Table I range".into();
        // mark where the limiter started clamping
        let mut was = false;
        for r in &tr.rows {
            let on = r.limited[ax] != 0;
            if on && !was && p.events.len() < faults.len() + 12 {
                p.events.push((
                    rel(r.t_us),
                    ["", "range", "speed", "braking"][usize::from(r.limited[ax].min(3))]
                        .to_string(),
                ));
            }
            was = on;
        }
        panels.push(p);
        let mut v = panel(format!("axis {a}: speed"), "rad/s");
        v.lines.push((
            2,
            "velocity (drive)".into(),
            tr.rows
                .iter()
                .map(|r| (rel(r.t_us), r.velocity[ax]))
                .collect(),
        ));
        v.dashed
            .push((3, "setpoint speed".into(), setpoint_speed(tr, ax, rel, 5)));
        v.limits = Some((-f64::from(lim.v_max), f64::from(lim.v_max)));
        v.limits_label = "Table I speed".into();
        panels.push(v);
        error.lines.push((
            4 + ax,
            format!("axis {a}"),
            tr.rows
                .iter()
                .filter(|r| r.actual[ax].is_finite())
                .map(|r| (rel(r.t_us), (r.setpoint[ax] - r.actual[ax]) * 1e3))
                .collect(),
        ));
    }
    panels.push(error);
    plot::write(stem, title, &panels, "t (s)")?;
    Ok(())
}

/// `smart5 trace plot`: the trace figure.
pub fn plot(a: PlotArgs) -> Result {
    let stem = a.out.unwrap_or_else(|| a.file.with_extension(""));
    let mut outs = Outputs::new(std::slice::from_ref(&a.file), a.force.force);
    let tmp = outs.figure(&stem)?;
    let tr = load(&a.file)?;
    if tr.rows.is_empty() {
        return Err(Fail::input(format!(
            "{}: no setpoint cycles to plot",
            a.file.display()
        )));
    }
    figure(&tr, &a.axes, &tmp, &format!("trace {}", a.file.display()))?;
    outs.commit()?;
    say!("{}.png / .svg", stem.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(i: usize, limited: u8) -> CycleRow {
        CycleRow {
            t: i as f64 * 1e-3,
            t_us: i as u64 * 1000,
            setpoint: [0.0; 6],
            limited: [limited, 0, 0, 0, 0, 0],
            actual: [0.0; 6],
            velocity: [0.0; 6],
            state: "OperationEnabled",
            e2e: "ok",
            phase: "Running",
            s: 1.0,
            model_time: 0.0,
        }
    }

    #[test]
    fn a_short_trace_keeps_every_row_and_a_long_one_a_bounded_stride_and_every_clamp() {
        let mut short = PlotRows::default();
        for i in 0..1000 {
            short.push(&row(i, 0));
        }
        assert_eq!(short.finish().len(), 1000);
        // 1.1 M rows, the limit code switching on at 700,001 and off at 700,003
        let n = 1_100_000;
        let mut long = PlotRows::default();
        for i in 0..n {
            long.push(&row(i, u8::from((700_001..700_003).contains(&i))));
        }
        let kept = long.finish();
        assert!(kept.len() <= 2 * PLOT_ROWS + 2, "{} rows kept", kept.len());
        assert!(kept.len() >= PLOT_ROWS, "{} rows kept", kept.len());
        let at = |us: u64| kept.iter().any(|r| r.t_us == us);
        assert!(
            at(700_001_000) && at(700_003_000),
            "both changes of the limit code kept"
        );
        assert!(kept.windows(2).all(|w| w[0].t_us < w[1].t_us), "in order");
        assert_eq!(kept[0].t_us, 0);
    }
}
