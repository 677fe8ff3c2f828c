//! Where two traces first part, cycle by cycle.
use super::*;
use can_protocol::message::AXES;
use serde::Serialize;
use std::io::{self, BufRead};

/// Where two traces diverge.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Divergence {
    /// First cycle whose setpoints or actual positions differ by more than the tolerance.
    pub first_cycle: Option<usize>,
    /// Its time in A, s.
    pub first_time: Option<f64>,
    /// Largest |difference| per axis of setpoints, rad.
    pub max_setpoint_diff: [f64; AXES],
    /// Largest |difference| per axis of actual positions, rad.
    pub max_actual_diff: [f64; AXES],
    /// Cycles in A and B.
    pub cycles: (usize, usize),
}

/// Compare two traces cycle by cycle (by index: the cycles' times may differ).
pub fn diff(a: &Trace, b: &Trace, tol: f64) -> Divergence {
    let mut d = Differ::new(tol);
    for (ra, rb) in a.rows.iter().zip(&b.rows) {
        d.push(ra, rb);
    }
    let next = a.rows.get(d.cycles).or(b.rows.get(d.cycles)).map(|r| r.t);
    d.finish(a.rows.len(), b.rows.len(), next)
}

/// Compare two traces as they stream by (bounded memory).
pub fn diff_stream<A: BufRead, B: BufRead>(
    mut a: Reader<A>,
    mut b: Reader<B>,
    tol: f64,
) -> io::Result<(Divergence, TraceStats, TraceStats)> {
    let mut d = Differ::new(tol);
    let (mut na, mut nb) = (0, 0);
    let mut next = None;
    loop {
        let (ra, rb) = (a.next_row()?, b.next_row()?);
        na += usize::from(ra.is_some());
        nb += usize::from(rb.is_some());
        match (ra, rb) {
            (Some(ra), Some(rb)) => d.push(&ra, &rb),
            (Some(r), None) | (None, Some(r)) => {
                next.get_or_insert(r.t);
            }
            (None, None) => break,
        }
    }
    let div = d.finish(na, nb, next);
    Ok((div, a.stats().clone(), b.stats().clone()))
}

/// A comparison built one pair of rows at a time.
struct Differ {
    tol: f64,
    d: Divergence,
    cycles: usize,
}

impl Differ {
    fn new(tol: f64) -> Self {
        Self {
            tol,
            d: Divergence {
                first_cycle: None,
                first_time: None,
                max_setpoint_diff: [0.0; AXES],
                max_actual_diff: [0.0; AXES],
                cycles: (0, 0),
            },
            cycles: 0,
        }
    }

    fn push(&mut self, ra: &CycleRow, rb: &CycleRow) {
        let d = &mut self.d;
        let mut differs = false;
        for k in 0..AXES {
            let ds = (ra.setpoint[k] - rb.setpoint[k]).abs();
            let da = (ra.actual[k] - rb.actual[k]).abs();
            let nan_mismatch = ra.actual[k].is_nan() != rb.actual[k].is_nan();
            if ds.is_finite() {
                d.max_setpoint_diff[k] = d.max_setpoint_diff[k].max(ds);
            }
            if da.is_finite() {
                d.max_actual_diff[k] = d.max_actual_diff[k].max(da);
            }
            differs |= ds > self.tol || da > self.tol || nan_mismatch;
        }
        if differs && d.first_cycle.is_none() {
            d.first_cycle = Some(self.cycles);
            d.first_time = Some(ra.t);
        }
        self.cycles += 1;
    }

    /// With the row counts of A and B and the time of the first row only one of them has.
    fn finish(mut self, na: usize, nb: usize, next: Option<f64>) -> Divergence {
        self.d.cycles = (na, nb);
        if self.d.first_cycle.is_none() && na != nb {
            self.d.first_cycle = Some(na.min(nb));
            self.d.first_time = next;
        }
        self.d
    }
}
