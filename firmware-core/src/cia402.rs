//! The controller as a CANopen master for six CiA 402 axis nodes in cyclic synchronous position
//! mode: the [`Link`] for `smart5 control --profile cia402`.
//!
//! The nodes are `first`..`first + 5` (axis k on node `first + k - 1`), with the PDO mapping of
//! `can-protocol/smart5-cia402.eds` (RPDO1: controlword, target position; TPDO1: statusword,
//! position actual; both synchronous). Every cycle the master sends each node its RPDO1, then the
//! SYNC (so the targets take effect at this SYNC); each node answers with its TPDO1, read in the
//! next cycle as the own protocol's feedback is. NMT start (all nodes) goes out in the first cycle
//! and again every [`NMT_REPEAT_CYCLES`] while a node has not answered. The controller's command
//! becomes every node's controlword (fault reset as the rising edge of bit 7); the drive's state is
//! the least advanced node's, or Fault if any node faults; an EMCY names the fault, a boot-up a
//! restart.
//!
//! Positions: the nodes count µrad, the controller's wire positions 10 µrad; a feedback position is
//! rounded to the nearest 10 µrad.

use crate::link::Link;
use can_protocol::cia402::{self as co, Cob, NmtCommand, SYNC_ID};
use can_protocol::message::{AXES, Command, DriveState, NmtState, Position, RunPhase};
use can_protocol::{DecodeError, RawFrame, RxKind, RxStats};

/// NMT start is sent again this often (cycles) while a node has not answered.
pub const NMT_REPEAT_CYCLES: u32 = 100;

/// µrad per wire position unit (10 µrad).
const URAD_PER_UNIT: i32 = 10;

/// The master's side of six CiA 402 nodes.
#[derive(Clone, Debug)]
pub struct Cia402Link {
    first: u8,
    controller: u8,
    controlword: u16,
    /// Targets to send, µrad (`None`: hold where the axis reports).
    target: Option<[i32; AXES]>,
    fb_urad: [i32; AXES],
    fresh: [bool; AXES],
    statusword: [Option<u16>; AXES],
    fault: (u16, u8),
    cycle: u32,
}

impl Cia402Link {
    /// Nodes `first..=first + 5`; the master's own heartbeat on 0x700 + `controller`. `None` if
    /// the nodes do not fit 1..=127 or the controller's ID is one of them.
    pub fn new(first: u8, controller: u8) -> Option<Self> {
        let last = first.checked_add(AXES as u8)?.checked_sub(1)?;
        if first == 0 || last > 127 || controller == 0 || controller > 127 {
            return None;
        }
        if (first..=last).contains(&controller) {
            return None;
        }
        Some(Self {
            first,
            controller,
            controlword: 0,
            target: None,
            fb_urad: [0; AXES],
            fresh: [false; AXES],
            statusword: [None; AXES],
            fault: (0, 0),
            cycle: 0,
        })
    }

    /// Node ID of axis 1.
    pub fn first(&self) -> u8 {
        self.first
    }

    /// The axis (0-based) of `node`, if it is one of ours.
    fn axis_of(&self, node: u8) -> Option<usize> {
        let a = usize::from(node.checked_sub(self.first)?);
        (a < AXES).then_some(a)
    }

    /// Each node's CiA 402 state as its last statusword says.
    pub fn states(&self) -> [Option<DriveState>; AXES] {
        self.statusword
            .map(|sw| sw.and_then(co::state_of_statusword))
    }
}

/// How far along the bring-up a state is (faults and stops below everything).
const fn rank(s: DriveState) -> u8 {
    match s {
        DriveState::Fault | DriveState::FaultReactionActive => 0,
        DriveState::QuickStopActive => 1,
        DriveState::NotReadyToSwitchOn => 2,
        DriveState::SwitchOnDisabled => 3,
        DriveState::ReadyToSwitchOn => 4,
        DriveState::SwitchedOn => 5,
        DriveState::OperationEnabled => 6,
    }
}

impl Link for Cia402Link {
    fn receive(&mut self, raw: &RawFrame, stats: &mut RxStats) -> bool {
        let node = (raw.id & 0x7F) as u8;
        let Some(axis) = self.axis_of(node) else {
            // SYNC and NMT from another master, other nodes: not ours
            stats.count(RxKind::Foreign);
            return false;
        };
        let cob = Cob(node);
        let p = raw.payload();
        if raw.id == cob.tpdo(1) {
            let (Ok(sw), Ok(pos)) = (
                <[u8; 2]>::try_from(p.get(0..2).unwrap_or_default()),
                <[u8; 4]>::try_from(p.get(2..6).unwrap_or_default()),
            ) else {
                stats.count(RxKind::of_decode_error(&DecodeError::Length {
                    id: raw.id,
                    len: raw.len,
                    expected: 6,
                }));
                return false;
            };
            let (sw, pos) = (u16::from_le_bytes(sw), i32::from_le_bytes(pos));
            stats.count(RxKind::Ok);
            if let (Some(s), Some(q), Some(f)) = (
                self.statusword.get_mut(axis),
                self.fb_urad.get_mut(axis),
                self.fresh.get_mut(axis),
            ) {
                *s = Some(sw);
                *q = pos;
                *f = true;
            }
            return false;
        }
        if raw.id == cob.emcy() {
            stats.count(RxKind::Ok);
            let code = u16::from_le_bytes([
                p.first().copied().unwrap_or(0),
                p.get(1).copied().unwrap_or(0),
            ]);
            if code != 0 {
                let a = p.get(3).copied().unwrap_or(0);
                self.fault = (
                    code,
                    if a == 0 {
                        (axis as u8).saturating_add(1)
                    } else {
                        a
                    },
                );
            }
            return false;
        }
        if raw.id == cob.heartbeat() {
            stats.count(RxKind::Ok);
            if p == [NmtState::BootUp as u8] {
                if let Some(s) = self.statusword.get_mut(axis) {
                    *s = None;
                }
                return true;
            }
            return false;
        }
        // SDO replies, other PDOs: this master does not use them
        stats.count(RxKind::Foreign);
        false
    }

    fn take_complete(&mut self) -> bool {
        let complete = self.fresh.iter().all(|f| *f);
        if complete {
            self.fresh = [false; AXES];
        }
        complete
    }

    fn feedback(&self) -> [Position; AXES] {
        self.fb_urad.map(|u| {
            // nearest 10 µrad, halves away from zero
            let half = if u >= 0 { 5 } else { -5 };
            let units = (u.saturating_add(half) / URAD_PER_UNIT)
                .clamp(Position::MIN_RAW, Position::MAX_RAW);
            Position::from_raw(units).unwrap_or_default()
        })
    }

    fn drive_state(&self) -> Option<DriveState> {
        let mut worst: Option<DriveState> = None;
        for s in self.states() {
            let s = s?;
            if worst.is_none_or(|w| rank(s) < rank(w)) {
                worst = Some(s);
            }
        }
        // a fault reaction anywhere is that, before it ends in Fault
        if self
            .states()
            .contains(&Some(DriveState::FaultReactionActive))
        {
            return Some(DriveState::FaultReactionActive);
        }
        worst
    }

    fn fault(&self) -> (u16, u8) {
        self.fault
    }

    fn heartbeat<T: FnMut(&RawFrame)>(&mut self, stopped: bool, tx: &mut T) {
        let state = if stopped {
            NmtState::Stopped
        } else {
            NmtState::Operational
        };
        tx(&co::heartbeat(self.controller, state));
    }

    fn progress<T: FnMut(&RawFrame)>(&mut self, _: RunPhase, _: f32, _: f32, _: &mut T) {}

    fn command<T: FnMut(&RawFrame)>(&mut self, cmd: Command, _tx: &mut T) {
        self.controlword = match cmd {
            // a repeated fault reset needs a new rising edge: clear bit 7 for one command first
            Command::FaultReset if self.controlword & 0x80 != 0 => 0,
            c => co::controlword(c),
        };
    }

    fn setpoints<T: FnMut(&RawFrame)>(
        &mut self,
        pos: &[Position; AXES],
        _codes: &[u8; AXES],
        _tx: &mut T,
    ) {
        self.target = Some(pos.map(|p| p.raw().saturating_mul(URAD_PER_UNIT)));
    }

    fn finish<T: FnMut(&RawFrame)>(&mut self, tx: &mut T) {
        // Shutdown (to Ready to switch on: power stage off) takes effect at this last SYNC
        self.controlword = co::controlword(Command::Shutdown);
        self.end_cycle(tx);
        tx(&NmtCommand::EnterPreOperational.frame(0));
    }

    fn end_cycle<T: FnMut(&RawFrame)>(&mut self, tx: &mut T) {
        let answered = self.statusword.iter().all(Option::is_some);
        if self.cycle == 0 || (!answered && self.cycle.is_multiple_of(NMT_REPEAT_CYCLES)) {
            tx(&NmtCommand::Start.frame(0));
        }
        self.cycle = self.cycle.wrapping_add(1);
        let cw = self.controlword.to_le_bytes();
        for a in 0..AXES {
            // before the first setpoint, each axis is told to stay where it reports
            let t = match self.target {
                Some(t) => t.get(a).copied().unwrap_or(0),
                None => self.fb_urad.get(a).copied().unwrap_or(0),
            }
            .to_le_bytes();
            let node = self.first.wrapping_add(a as u8);
            if let Some(f) =
                RawFrame::new(Cob(node).rpdo(1), &[cw[0], cw[1], t[0], t[1], t[2], t[3]])
            {
                tx(&f);
            }
        }
        if let Some(f) = RawFrame::new(SYNC_ID, &[]) {
            tx(&f);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tpdo1(node: u8, sw: u16, urad: i32) -> RawFrame {
        let (s, p) = (sw.to_le_bytes(), urad.to_le_bytes());
        RawFrame::new(Cob(node).tpdo(1), &[s[0], s[1], p[0], p[1], p[2], p[3]]).unwrap()
    }

    #[test]
    fn when_nodes_report_expect_the_least_advanced_state_and_feedback_in_wire_units() {
        let mut l = Cia402Link::new(2, 1).unwrap();
        let mut st = RxStats::default();
        assert_eq!(l.drive_state(), None);
        for (k, node) in (2..8).enumerate() {
            let sw = if k == 3 { 0x0221 } else { 0x0637 };
            assert!(!l.receive(&tpdo1(node, sw, -15 + 10 * k as i32), &mut st));
        }
        assert_eq!(l.drive_state(), Some(DriveState::ReadyToSwitchOn));
        assert!(l.take_complete());
        assert!(!l.take_complete(), "the flags clear");
        assert_eq!(
            l.feedback()[0],
            Position::from_raw(-2).unwrap(),
            "-15 µrad rounds to -20"
        );
        assert_eq!(
            l.feedback()[1],
            Position::from_raw(-1).unwrap(),
            "-5 µrad: a half, away from zero"
        );
        // a fault anywhere is the drive's state, named by the EMCY
        l.receive(&co::emcy(5, 0x8611, 0x21, 4), &mut st);
        l.receive(&tpdo1(5, 0x0208, 0), &mut st);
        assert_eq!(l.drive_state(), Some(DriveState::Fault));
        assert_eq!(l.fault(), (0x8611, 4));
        // a boot-up is a restart
        assert!(l.receive(&co::heartbeat(6, NmtState::BootUp), &mut st));
        assert_eq!(l.drive_state(), None);
        assert!(
            Cia402Link::new(2, 4).is_none(),
            "the controller's ID among the nodes"
        );
        assert!(Cia402Link::new(123, 1).is_none());
    }

    #[test]
    fn when_a_cycle_ends_expect_six_rpdos_then_sync_and_fault_reset_edges() {
        let mut l = Cia402Link::new(2, 1).unwrap();
        let mut out = heapless::Vec::<RawFrame, 16>::new();
        let mut tx = |f: &RawFrame| {
            let _ = out.push(*f);
        };
        l.command(Command::Shutdown, &mut tx);
        l.end_cycle(&mut tx);
        let ids: heapless::Vec<u16, 16> = out.iter().map(|f| f.id).collect();
        assert_eq!(
            ids,
            [0x000, 0x202, 0x203, 0x204, 0x205, 0x206, 0x207, 0x080]
        );
        assert_eq!(out[1].payload(), [0x06, 0, 0, 0, 0, 0]);
        // setpoints in 10 µrad units become µrad
        out.clear();
        let mut tx = |f: &RawFrame| {
            let _ = out.push(*f);
        };
        l.setpoints(
            &[Position::from_raw(-3).unwrap(); AXES],
            &[0; AXES],
            &mut tx,
        );
        l.command(Command::FaultReset, &mut tx);
        l.end_cycle(&mut tx);
        l.command(Command::FaultReset, &mut tx);
        let after_second = l.controlword;
        l.command(Command::FaultReset, &mut tx);
        assert_eq!(
            out[0].payload(),
            [0x80, 0, 0xE2, 0xFF, 0xFF, 0xFF],
            "0x80, -30 µrad"
        );
        assert_eq!(after_second, 0, "bit 7 cleared before the next edge");
        assert_eq!(l.controlword, 0x80);
    }
}
