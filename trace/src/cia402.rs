//! Traces of a CANopen CiA 402 bus (`smart5 drive --profile cia402` and its master): every frame
//! named by its service, PDOs decoded by their mapping, and a summary of the run.
//!
//! The PDO mappings start as the EDS's defaults (`can-protocol/smart5-cia402.eds`) and follow the
//! master's SDO writes the trace shows (an expedited download the node confirmed), so a remapped
//! PDO decodes as remapped. Any node 1-127 is read; nothing here needs the run's settings.

use crate::candump::{LineFrame, parse_line};
use can_protocol::RawFrame;
use can_protocol::cia402::od::{self, Store};
use can_protocol::cia402::sdo::Abort;
use can_protocol::cia402::{NmtCommand, SYNC_ID, state_of_statusword};
use can_protocol::message::{DriveState, NmtState, fault_code};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{self, BufRead};

/// What one node's traffic showed.
#[derive(Clone, Debug)]
struct NodeView {
    store: Store,
    /// An expedited download awaiting the node's confirmation: (index, sub, raw value).
    pending: Option<(u16, u8, u32)>,
    nmt: Vec<(u64, NmtState)>,
    states: Vec<(u64, DriveState)>,
    emcy: Vec<(u64, u16, u8)>,
    aborts: Vec<(u64, u16, u8, u32)>,
    sdo_requests: u64,
    /// PDOs seen: TPDO1-4, RPDO1-4.
    pdos: [[u64; 4]; 2],
    position: Option<(i64, i64)>,
    /// (time, statusword, position actual µrad) of each TPDO carrying both, when kept.
    samples: Vec<(u64, u16, i64)>,
}

impl NodeView {
    fn new(node: u8) -> Self {
        Self {
            store: Store::new(node),
            pending: None,
            nmt: Vec::new(),
            states: Vec::new(),
            emcy: Vec::new(),
            aborts: Vec::new(),
            sdo_requests: 0,
            pdos: [[0; 4]; 2],
            position: None,
            samples: Vec::new(),
        }
    }
}

/// The services of CiA 301's predefined connection set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Service {
    Nmt,
    Sync,
    Emcy(u8),
    Tpdo(u8, u8),
    Rpdo(u8, u8),
    SdoResponse(u8),
    SdoRequest(u8),
    Heartbeat(u8),
    Other,
}

fn service(id: u16) -> Service {
    let node = (id & 0x7F) as u8;
    match (id >> 7, node) {
        (0, 0) => Service::Nmt,
        (1, 0) => Service::Sync,
        (1, n) => Service::Emcy(n),
        (3 | 5 | 7 | 9, n) if n > 0 => Service::Tpdo(((id >> 7) as u8 - 3) / 2, n),
        (4 | 6 | 8 | 10, n) if n > 0 => Service::Rpdo(((id >> 7) as u8 - 4) / 2, n),
        (11, n) if n > 0 => Service::SdoResponse(n),
        (12, n) if n > 0 => Service::SdoRequest(n),
        (14, n) if n > 0 => Service::Heartbeat(n),
        _ => Service::Other,
    }
}

fn snake(name: &str) -> String {
    name.to_ascii_lowercase().replace([' ', '-'], "_")
}

/// Reads a CiA 402 trace frame by frame.
#[derive(Debug, Default)]
pub struct Cia402Decoder {
    nodes: BTreeMap<u8, NodeView>,
    keep_samples: bool,
    syncs: Vec<u64>,
    frames: u64,
    others: u64,
    bad_lines: u64,
    first_us: Option<u64>,
    last_us: u64,
}

impl Cia402Decoder {
    /// Nothing seen yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// A decoder that also keeps every node's (time, statusword, position) samples
    /// ([`Cia402Decoder::samples`]): what a scenario's verdict reads; memory grows with the trace.
    pub fn keeping_samples() -> Self {
        Self {
            keep_samples: true,
            ..Self::default()
        }
    }

    /// A node's samples: (time µs, statusword, position actual µrad), from TPDOs carrying both.
    pub fn samples(&self, node: u8) -> &[(u64, u16, i64)] {
        self.nodes.get(&node).map_or(&[], |v| &v.samples)
    }

    /// When a node sent boot-up messages, µs.
    pub fn boot_ups(&self, node: u8) -> Vec<u64> {
        self.nodes.get(&node).map_or_else(Vec::new, |v| {
            v.nmt
                .iter()
                .filter(|(_, s)| *s == NmtState::BootUp)
                .map(|(t, _)| *t)
                .collect()
        })
    }

    /// A node's emergencies: (time µs, error code, error register).
    pub fn emergencies(&self, node: u8) -> &[(u64, u16, u8)] {
        self.nodes.get(&node).map_or(&[], |v| &v.emcy)
    }

    /// Frames read (classic 11-bit data frames).
    pub fn frames(&self) -> u64 {
        self.frames
    }

    fn node(&mut self, n: u8) -> &mut NodeView {
        self.nodes.entry(n).or_insert_with(|| NodeView::new(n))
    }

    /// Take one frame stamped `t_us`; what it says, as `service,node,detail` (the detail has no
    /// commas).
    pub fn frame(&mut self, t_us: u64, f: &RawFrame) -> String {
        self.frames += 1;
        self.first_us.get_or_insert(t_us);
        self.last_us = t_us;
        let p = f.payload();
        let mut d = String::new();
        let (name, node) = match service(f.id) {
            Service::Nmt => match NmtCommand::parse(f) {
                Some((c, n)) => {
                    let _ = write!(
                        d,
                        "{c:?} {}",
                        if n == 0 {
                            "all".into()
                        } else {
                            format!("node {n}")
                        }
                    );
                    ("NMT", n)
                }
                None => ("NMT", 0),
            },
            Service::Sync if p.len() <= 1 && f.id == SYNC_ID => {
                self.syncs.push(t_us);
                ("SYNC", 0)
            }
            Service::Sync => ("SYNC", 0),
            Service::Emcy(n) => {
                let code = u16::from_le_bytes([
                    p.first().copied().unwrap_or(0),
                    p.get(1).copied().unwrap_or(0),
                ]);
                let reg = p.get(2).copied().unwrap_or(0);
                let _ = write!(
                    d,
                    "{} register 0x{reg:02X} axis {}",
                    if code == 0 {
                        "error reset (0x0000)".to_string()
                    } else {
                        fault_code::Shown(code).to_string()
                    },
                    p.get(3).copied().unwrap_or(0)
                );
                self.node(n).emcy.push((t_us, code, reg));
                ("EMCY", n)
            }
            Service::Heartbeat(n) => {
                let st = p.first().and_then(|&b| NmtState::from_code(b));
                let _ = write!(d, "{}", st.map_or("?".to_string(), |s| s.to_string()));
                if let Some(s) = st {
                    let v = self.node(n);
                    if v.nmt.last().map(|x| x.1) != Some(s) {
                        v.nmt.push((t_us, s));
                    }
                }
                ("heartbeat", n)
            }
            Service::SdoRequest(n) => {
                self.sdo_request(n, p, &mut d);
                ("SDO request", n)
            }
            Service::SdoResponse(n) => {
                self.sdo_response(t_us, n, p, &mut d);
                ("SDO response", n)
            }
            Service::Tpdo(k, n) => {
                self.pdo(t_us, n, k, false, p, &mut d);
                (
                    ["TPDO1", "TPDO2", "TPDO3", "TPDO4"][usize::from(k.min(3))],
                    n,
                )
            }
            Service::Rpdo(k, n) => {
                self.pdo(t_us, n, k, true, p, &mut d);
                (
                    ["RPDO1", "RPDO2", "RPDO3", "RPDO4"][usize::from(k.min(3))],
                    n,
                )
            }
            Service::Other => {
                self.others += 1;
                ("other", 0)
            }
        };
        format!("{name},{node},{d}")
    }

    fn sdo_request(&mut self, n: u8, p: &[u8], d: &mut String) {
        let v = self.node(n);
        v.sdo_requests += 1;
        let Ok(r) = <[u8; 8]>::try_from(p) else {
            d.push_str("not 8 bytes");
            return;
        };
        let (index, sub) = (u16::from_le_bytes([r[1], r[2]]), r[3]);
        let name = od::locate(index, sub)
            .map(|(_, e)| e.name)
            .unwrap_or("unknown object");
        match r[0] >> 5 {
            2 => {
                let _ = write!(d, "read 0x{index:04X}:{sub} ({name})");
            }
            1 if r[0] & 0x02 != 0 => {
                let len = if r[0] & 0x01 != 0 {
                    4 - usize::from((r[0] >> 2) & 3)
                } else {
                    4
                };
                let mut b = [0u8; 4];
                b[..len].copy_from_slice(&r[4..4 + len]);
                let raw = u32::from_le_bytes(b);
                v.pending = Some((index, sub, raw));
                let _ = write!(d, "write 0x{index:04X}:{sub} ({name}) = 0x{raw:X}");
            }
            1 => {
                v.pending = None;
                let _ = write!(d, "write 0x{index:04X}:{sub} ({name}) segmented");
            }
            0 | 3 => d.push_str("segment"),
            4 => {
                let code = u32::from_le_bytes([r[4], r[5], r[6], r[7]]);
                let _ = write!(d, "client abort 0x{code:08X}");
            }
            _ => d.push_str("block transfer"),
        }
    }

    fn sdo_response(&mut self, t_us: u64, n: u8, p: &[u8], d: &mut String) {
        let v = self.node(n);
        let Ok(r) = <[u8; 8]>::try_from(p) else {
            d.push_str("not 8 bytes");
            return;
        };
        let (index, sub) = (u16::from_le_bytes([r[1], r[2]]), r[3]);
        match r[0] {
            0x80 => {
                let code = u32::from_le_bytes([r[4], r[5], r[6], r[7]]);
                let why = Abort(code).meaning().unwrap_or("unknown abort code");
                let _ = write!(d, "abort 0x{index:04X}:{sub} 0x{code:08X} ({why})");
                v.aborts.push((t_us, index, sub, code));
                v.pending = None;
            }
            0x60 => {
                let _ = write!(d, "written 0x{index:04X}:{sub}");
                if let Some((i, s, raw)) = v.pending.take()
                    && (i, s) == (index, sub)
                {
                    v.store.set(i, s, raw);
                }
            }
            b if b & 0xE3 == 0x43 => {
                let n = 4 - usize::from((b >> 2) & 3);
                let mut w = [0u8; 4];
                w[..n].copy_from_slice(&r[4..4 + n]);
                let raw = u32::from_le_bytes(w);
                let value = od::locate(index, sub).map_or(i64::from(raw), |(_, e)| e.ty.value(raw));
                let _ = write!(d, "0x{index:04X}:{sub} = {value}");
                // what a master read is the node's: the decoder's view follows it
                v.store.set(index, sub, raw);
            }
            0x41 => {
                let _ = write!(
                    d,
                    "0x{index:04X}:{sub} segmented, {} bytes",
                    u32::from_le_bytes([r[4], r[5], r[6], r[7]])
                );
            }
            _ => d.push_str("segment"),
        }
    }

    fn pdo(&mut self, t_us: u64, n: u8, k: u8, receive: bool, p: &[u8], d: &mut String) {
        let keep = self.keep_samples && !receive;
        let v = self.node(n);
        let (mut sw, mut pos) = (None, None);
        if let Some(c) = v.pdos[usize::from(receive)].get_mut(usize::from(k)) {
            *c += 1;
        }
        let map = if receive { 0x1600 } else { 0x1A00 } + u16::from(k);
        let count = v.store.value(map, 0).unwrap_or(0).clamp(0, 8) as u8;
        let mut at = 0usize;
        for s in 1..=count {
            let e = v.store.get(map, s).unwrap_or(0);
            let (index, sub, bits) = ((e >> 16) as u16, (e >> 8) as u8, e as u8);
            let bytes = usize::from(bits / 8);
            let Some(chunk) = p.get(at..at + bytes) else {
                let _ = write!(
                    d,
                    "{}short: {} of {} bytes",
                    if d.is_empty() { "" } else { " " },
                    p.len(),
                    at + bytes
                );
                return;
            };
            at += bytes;
            let mut b = [0u8; 4];
            b[..bytes.min(4)].copy_from_slice(&chunk[..bytes.min(4)]);
            let raw = u32::from_le_bytes(b);
            let Ok((_, en)) = od::locate(index, sub) else {
                continue;
            };
            let value = en.ty.value(raw);
            if !d.is_empty() {
                d.push(' ');
            }
            let _ = write!(d, "{}=", snake(en.name));
            match index {
                0x6041 => {
                    sw = Some(raw as u16);
                    let st = state_of_statusword(raw as u16);
                    let _ = write!(
                        d,
                        "0x{raw:04X}({})",
                        st.map_or("?".into(), |s| s.to_string())
                    );
                    if let Some(s) = st
                        && v.states.last().map(|x| x.1) != Some(s)
                    {
                        v.states.push((t_us, s));
                    }
                }
                0x6040 => {
                    let _ = write!(d, "0x{raw:04X}");
                }
                0x6062 | 0x6064 | 0x607A | 0x60F4 => {
                    let _ = write!(d, "{:.6}rad", value as f64 * 1e-6);
                    if index == 0x6064 {
                        pos = Some(value);
                        let (lo, hi) = v.position.unwrap_or((value, value));
                        v.position = Some((lo.min(value), hi.max(value)));
                    }
                }
                0x606C => {
                    let _ = write!(d, "{:.6}rad/s", value as f64 * 1e-6);
                }
                _ => {
                    let _ = write!(d, "{value}");
                }
            }
        }
        if let (true, Some(sw), Some(pos)) = (keep, sw, pos) {
            v.samples.push((t_us, sw, pos));
        }
    }

    /// The summary: frames by service, SYNC rate and gaps, per node its NMT and CiA 402 states,
    /// emergencies, SDO aborts, PDO counts and the range of its positions.
    pub fn summary(&self) -> String {
        let mut s = String::new();
        let span = self.last_us.saturating_sub(self.first_us.unwrap_or(0)) as f64 / 1e6;
        let _ = writeln!(
            s,
            "CiA 402 trace: {} frames over {span:.3} s ({} not of the predefined connection set), {} unreadable lines",
            self.frames, self.others, self.bad_lines
        );
        let mut gaps: Vec<u64> = self
            .syncs
            .windows(2)
            .map(|w| w[1].saturating_sub(w[0]))
            .collect();
        gaps.sort_unstable();
        if self.syncs.len() > 1 {
            let sync_span =
                self.syncs[self.syncs.len() - 1].saturating_sub(self.syncs[0]) as f64 / 1e6;
            let pct = |q: f64| gaps[((gaps.len() - 1) as f64 * q) as usize] as f64 / 1e3;
            let _ = writeln!(
                s,
                "SYNC: {} in {sync_span:.3} s, {:.1} per s; gap median {:.3} ms, 99th percentile {:.3} ms, max {:.3} ms",
                self.syncs.len(),
                (self.syncs.len() - 1) as f64 / sync_span.max(1e-9),
                pct(0.5),
                pct(0.99),
                pct(1.0)
            );
        } else {
            let _ = writeln!(s, "SYNC: {}", self.syncs.len());
        }
        let t = |us: u64| us.saturating_sub(self.first_us.unwrap_or(0)) as f64 / 1e6;
        for (n, v) in &self.nodes {
            let _ = writeln!(s, "node {n}:");
            let nmt: Vec<String> = v
                .nmt
                .iter()
                .map(|(u, st)| format!("{st} at {:.3} s", t(*u)))
                .collect();
            let _ = writeln!(
                s,
                "  NMT (heartbeats): {}",
                if nmt.is_empty() {
                    "none".into()
                } else {
                    nmt.join(", ")
                }
            );
            let states: Vec<String> = v
                .states
                .iter()
                .map(|(u, st)| format!("{st} at {:.3} s", t(*u)))
                .collect();
            let _ = writeln!(
                s,
                "  CiA 402 states (statusword): {}",
                if states.is_empty() {
                    "none seen".into()
                } else {
                    states.join(", ")
                }
            );
            let [tx, rx] = v.pdos;
            let _ = writeln!(
                s,
                "  PDOs: TPDO1-4 {} {} {} {} (from the node), RPDO1-4 {} {} {} {} (to it)",
                tx[0], tx[1], tx[2], tx[3], rx[0], rx[1], rx[2], rx[3]
            );
            for (u, code, reg) in &v.emcy {
                let what = if *code == 0 {
                    "error reset".to_string()
                } else {
                    fault_code::Shown(*code).to_string()
                };
                let _ = writeln!(s, "  EMCY at {:.3} s: {what}, register 0x{reg:02X}", t(*u));
            }
            let _ = writeln!(
                s,
                "  SDO: {} requests, {} aborted",
                v.sdo_requests,
                v.aborts.len()
            );
            for (u, i, sub, code) in &v.aborts {
                let why = Abort(*code).meaning().unwrap_or("unknown abort code");
                let _ = writeln!(
                    s,
                    "    abort at {:.3} s: 0x{i:04X}:{sub} 0x{code:08X} {why}",
                    t(*u)
                );
            }
            if let Some((lo, hi)) = v.position {
                let _ = writeln!(
                    s,
                    "  position actual: {:.6} .. {:.6} rad",
                    lo as f64 * 1e-6,
                    hi as f64 * 1e-6
                );
            }
        }
        s
    }
}

/// Read a candump-format trace of a CiA 402 bus: each frame as a CSV row
/// (`time_s,id,service,node,detail`) to `out` when given; the decoder, for its summary.
pub fn read(
    src: impl BufRead,
    out: Option<&mut dyn io::Write>,
    since_us: Option<u64>,
) -> io::Result<Cia402Decoder> {
    read_into(Cia402Decoder::new(), src, out, since_us)
}

/// [`read`] into a decoder made elsewhere ([`Cia402Decoder::keeping_samples`]).
pub fn read_into(
    mut dec: Cia402Decoder,
    src: impl BufRead,
    mut out: Option<&mut dyn io::Write>,
    since_us: Option<u64>,
) -> io::Result<Cia402Decoder> {
    if let Some(w) = out.as_deref_mut() {
        writeln!(w, "time_s,id,service,node,detail")?;
    }
    for (k, line) in src.split(b'\n').enumerate() {
        let line = line?;
        if line.trim_ascii().is_empty() {
            continue;
        }
        let Ok(l) = parse_line(k + 1, &line) else {
            dec.bad_lines += 1;
            continue;
        };
        let LineFrame::Classic(f) = l.frame else {
            dec.others += 1;
            continue;
        };
        let row = dec.frame(l.t_us, &f);
        if let Some(w) = out.as_deref_mut() {
            let t = match since_us {
                Some(_) => l.t_us.saturating_sub(dec.first_us.unwrap_or(0)),
                None => l.t_us,
            };
            writeln!(
                w,
                "{}.{:06},{:03X},{row}",
                t / 1_000_000,
                t % 1_000_000,
                f.id
            )?;
        }
    }
    Ok(dec)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TRACE: &str = "\
(1.000000) vcan0 702#00
(1.001000) vcan0 602#2F011A0000000000
(1.001100) vcan0 582#60011A0000000000
(1.002000) vcan0 602#23011A0120006C60
(1.002100) vcan0 582#60011A0100000000
(1.003000) vcan0 602#2F011A0001000000
(1.003100) vcan0 582#60011A0000000000
(1.004000) vcan0 602#2B41600000000000
(1.004100) vcan0 582#8041600002000106
(1.005000) vcan0 000#0102
(1.006000) vcan0 080#
(1.006100) vcan0 182#3716E8030000
(1.006200) vcan0 282#10270000
(1.007000) vcan0 080#
(1.007100) vcan0 082#1186210100000000
not a line
";

    #[test]
    fn when_a_cia402_trace_is_read_expect_services_named_and_a_remapped_pdo_decoded() {
        let mut out = Vec::new();
        let dec = read(TRACE.as_bytes(), Some(&mut out), None).expect("reads");
        let text = String::from_utf8(out).expect("utf-8");
        let rows: Vec<&str> = text.lines().collect();
        assert_eq!(rows[0], "time_s,id,service,node,detail");
        assert_eq!(rows.len(), 1 + 15, "{text}");
        assert!(rows[1].ends_with(",702,heartbeat,2,BootUp"), "{}", rows[1]);
        assert!(rows[9].contains("abort 0x6041:0 0x06010002"), "{}", rows[9]);
        assert!(rows[10].contains("NMT,2,Start node 2"), "{}", rows[10]);
        assert!(
            rows[12]
                .contains("statusword=0x1637(OperationEnabled) position_actual_value=0.001000rad"),
            "{}",
            rows[12]
        );
        // TPDO2 as remapped by the confirmed writes: velocity actual only
        assert!(
            rows[13].ends_with("TPDO2,2,velocity_actual_value=0.010000rad/s"),
            "{}",
            rows[13]
        );
        assert!(
            rows[15].contains("EMCY,2,FollowingError (0x8611) register 0x21 axis 1"),
            "{}",
            rows[15]
        );
        let s = dec.summary();
        assert!(s.contains("1 unreadable lines"), "{s}");
        assert!(s.contains("SYNC: 2 in 0.001 s"), "{s}");
        assert!(s.contains("OperationEnabled at 0.006 s"), "{s}");
        assert!(s.contains("attempt to write a read-only object"), "{s}");
    }

    #[test]
    fn when_any_bytes_are_read_expect_no_panic() {
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut text = String::new();
        for k in 0..20_000u64 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let ids = [
                0x000, 0x080, 0x082, 0x182, 0x282, 0x202, 0x582, 0x602, 0x702, 0x7FF,
            ];
            let id = ids[(x % 10) as usize];
            let n = ((x >> 8) % 9) as usize;
            let data: String = x.to_le_bytes()[..n]
                .iter()
                .map(|b| format!("{b:02X}"))
                .collect();
            text += &format!(
                "({}.{:06}) vcan0 {id:03X}#{data}\n",
                k / 1000,
                k % 1000 * 1000
            );
        }
        let mut out = Vec::new();
        let dec = read(text.as_bytes(), Some(&mut out), None).expect("reads");
        assert_eq!(dec.frames(), 20_000);
        let _ = dec.summary();
    }
}
