//! The controller core driven directly, cycle by cycle, against a scripted bus and drive: CiA 402
//! bring-up, every stop reason, quick-stop repetition, the embedded-can contract, and a property test
//! with arbitrary frames and e-stop pin errors.

use can_protocol::e2e::AliveCounters;
use can_protocol::message::{AXES, Command, DriveState, NmtState, Position, Status, fault_code};
use can_protocol::{Function, Message, NodeIds, RawFrame};
use firmware_core::{Config, ConfigError, Controller, LoadError, Phase, StopReason, TABLE_I};
use proptest::prelude::*;
use std::collections::VecDeque;

/// A receive error of the scripted bus (an overrun).
#[derive(Debug, Clone, Copy)]
struct Overrun;
impl embedded_can::Error for Overrun {
    fn kind(&self) -> embedded_can::ErrorKind {
        embedded_can::ErrorKind::Overrun
    }
}

/// How the scripted bus answers `transmit`.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Tx {
    /// Take every frame.
    Accept,
    /// Transmit buffer full: `WouldBlock`.
    Full,
    /// Take the frame, handing back the lower-priority frame `pending` it displaced, once; then
    /// accept.
    DisplaceOnce,
    /// Take every frame, and hand `pending` back every time.
    DisplaceAlways,
}

struct Bus {
    rx: VecDeque<Result<RawFrame, Overrun>>,
    sent: Vec<RawFrame>,
    tx: Tx,
    /// A frame waiting in the transmit buffer (not yet on the bus).
    pending: Option<RawFrame>,
}

impl Bus {
    fn new() -> Self {
        Self {
            rx: VecDeque::new(),
            sent: Vec::new(),
            tx: Tx::Accept,
            pending: None,
        }
    }
    fn commands(&self) -> Vec<Command> {
        self.sent
            .iter()
            .filter_map(|f| match Message::decode(&NodeIds::default(), f) {
                Ok((Message::Command(c), _)) => Some(c),
                _ => None,
            })
            .collect()
    }
}

impl embedded_can::nb::Can for Bus {
    type Frame = RawFrame;
    type Error = Overrun;
    fn transmit(&mut self, f: &RawFrame) -> nb::Result<Option<RawFrame>, Overrun> {
        match self.tx {
            Tx::Accept => {
                self.sent.push(*f);
                Ok(None)
            }
            Tx::Full => Err(nb::Error::WouldBlock),
            Tx::DisplaceOnce => {
                self.tx = Tx::Accept;
                self.sent.push(*f);
                Ok(self.pending.take())
            }
            Tx::DisplaceAlways => {
                self.sent.push(*f);
                Ok(self.pending)
            }
        }
    }
    fn receive(&mut self) -> nb::Result<RawFrame, Overrun> {
        match self.rx.pop_front() {
            Some(Ok(f)) => Ok(f),
            Some(Err(e)) => Err(nb::Error::Other(e)),
            None => Err(nb::Error::WouldBlock),
        }
    }
}

/// The e-stop input: `Ok(true)` pressed (pulled low), `Ok(false)` released, `Err` unreadable.
struct Pin(Result<bool, ()>);
#[derive(Debug)]
struct PinError;
impl embedded_hal::digital::Error for PinError {
    fn kind(&self) -> embedded_hal::digital::ErrorKind {
        embedded_hal::digital::ErrorKind::Other
    }
}
impl embedded_hal::digital::ErrorType for Pin {
    type Error = PinError;
}
impl embedded_hal::digital::InputPin for Pin {
    fn is_high(&mut self) -> Result<bool, PinError> {
        self.0.map(|pressed| !pressed).map_err(|_| PinError)
    }
    fn is_low(&mut self) -> Result<bool, PinError> {
        self.0.map_err(|_| PinError)
    }
}
fn released() -> Pin {
    Pin(Ok(false))
}

/// A scripted CiA 402 drive: follows commands at once, echoes setpoints as positions, reports its
/// state in the feedback frames it queues for the next cycle.
struct Drive {
    ids: NodeIds,
    state: DriveState,
    q: [Position; AXES],
    counters: AliveCounters,
    /// Feedback frames per cycle (false: the drive is silent).
    talking: bool,
}

impl Drive {
    fn at(q: [f32; AXES]) -> Self {
        Self {
            ids: NodeIds::default(),
            state: DriveState::SwitchOnDisabled,
            q: q.map(|v| Position::from_rad(f64::from(v)).expect("in range")),
            counters: AliveCounters::new(),
            talking: true,
        }
    }

    fn push(&mut self, bus: &mut Bus, m: Message) {
        let c = self.counters.next(m.function());
        bus.rx.push_back(Ok(m.encode(&self.ids, c)));
    }

    /// React to what the controller sent, then queue this period's feedback.
    fn period(&mut self, bus: &mut Bus, from: usize) {
        for f in &bus.sent[from..] {
            match Message::decode(&self.ids, f) {
                Ok((Message::Command(c), _)) => {
                    use DriveState as S;
                    self.state = match (c, self.state) {
                        (Command::Shutdown, _) => S::ReadyToSwitchOn,
                        (Command::SwitchOn, S::ReadyToSwitchOn) => S::SwitchedOn,
                        (Command::EnableOperation, S::SwitchedOn) => S::OperationEnabled,
                        (Command::QuickStop, _) => S::QuickStopActive,
                        (Command::FaultReset, S::Fault) => S::SwitchOnDisabled,
                        (_, s) => s,
                    }
                }
                Ok((Message::Setpoint { group, q, .. }, _)) => group.put(q, &mut self.q),
                _ => {}
            }
        }
        if self.talking {
            for m in Message::feedback(&self.q, self.state) {
                self.push(bus, m);
            }
        }
    }
}

fn model() -> Vec<u8> {
    let mut buf = [0u8; firmware_core::selftest::MODEL_LEN];
    let n = firmware_core::selftest::fixed_model(&mut buf).expect("model");
    buf[..n].to_vec()
}

fn controller(duration: f32) -> Controller<3> {
    Controller::from_model(&model(), Config::<3>::new(duration)).expect("controller")
}

/// One cycle: the drive answers what the controller sent last cycle, then the controller steps.
fn cycle(ctl: &mut Controller<3>, bus: &mut Bus, drive: &mut Drive, pin: &mut Pin) -> usize {
    let from = bus.sent.len();
    ctl.step(bus, pin);
    drive.period(bus, from);
    from
}

fn hold() -> [f32; AXES] {
    Config::<3>::new(1.0).hold
}

/// Bring a controller and the scripted drive to Running.
fn running(duration: f32) -> (Controller<3>, Bus, Drive) {
    let (mut ctl, mut bus, mut drive) = (controller(duration), Bus::new(), Drive::at(hold()));
    for _ in 0..100 {
        cycle(&mut ctl, &mut bus, &mut drive, &mut released());
        if matches!(ctl.phase(), Phase::Approach | Phase::Running) {
            return (ctl, bus, drive);
        }
    }
    panic!("never reached Running: {:?}", ctl.phase());
}

#[test]
fn when_drive_follows_cia402_expect_shutdown_switch_on_enable_then_setpoints() {
    let (mut ctl, mut bus, mut drive) = (controller(1.0), Bus::new(), Drive::at(hold()));
    let mut first_setpoint = None;
    for n in 0..50 {
        let from = cycle(&mut ctl, &mut bus, &mut drive, &mut released());
        let sp = bus.sent[from..]
            .iter()
            .any(|f| f.id == NodeIds::default().id(Function::SetpointA, false));
        if sp && first_setpoint.is_none() {
            first_setpoint = Some(n);
        }
    }
    assert_eq!(
        bus.commands(),
        vec![
            Command::Shutdown,
            Command::SwitchOn,
            Command::EnableOperation
        ],
        "one command per state change, in CiA 402 order"
    );
    assert!(
        matches!(ctl.phase(), Phase::Approach | Phase::Running),
        "{:?}",
        ctl.phase()
    );
    assert_eq!(ctl.drive_state(), Some(DriveState::OperationEnabled));
    // each command as soon as the drive reports the state it answers; no setpoint before the
    // drive is enabled and its position known: cycles 0-2 send the three commands, cycle 3 sees
    // Operation enabled with a complete feedback set, cycle 4 sends the first setpoints
    assert_eq!(first_setpoint, Some(4));
    assert_eq!(ctl.stats().crc + ctl.stats().malformed, 0);
}

#[test]
fn when_drive_never_answers_expect_shutdown_repeated_every_10_cycles_and_no_setpoint() {
    let (mut ctl, mut bus) = (controller(1.0), Bus::new());
    for _ in 0..35 {
        ctl.step(&mut bus, &mut released());
    }
    assert_eq!(
        bus.commands(),
        vec![Command::Shutdown; 4],
        "cycles 0, 10, 20, 30"
    );
    assert_eq!(ctl.phase(), Phase::Startup);
    assert!(
        !bus.sent
            .iter()
            .any(|f| Function::from_code((f.id >> 7) as u8).is_some_and(Function::is_cyclic))
    );
}

#[test]
fn when_drive_reports_fault_while_running_expect_drive_fault_stop_with_its_code() {
    let (mut ctl, mut bus, mut drive) = running(2.0);
    drive.state = DriveState::Fault;
    drive.push(
        &mut bus,
        Message::Status(Status {
            state: DriveState::Fault,
            active_limits: 0,
            warnings: 0,
            fault_code: fault_code::FOLLOWING_ERROR,
            fault_axis: 2,
        }),
    );
    cycle(&mut ctl, &mut bus, &mut drive, &mut released());
    assert_eq!(
        ctl.phase(),
        Phase::Stopped(StopReason::DriveFault {
            code: fault_code::FOLLOWING_ERROR,
            axis: 2
        })
    );
}

#[test]
fn when_feedback_stops_expect_feedback_lost_after_the_timeout_and_not_before() {
    let (mut ctl, mut bus, mut drive) = running(2.0);
    drive.talking = false;
    let timeout = ctl.config().feedback_timeout_cycles;
    // the frames queued last period still arrive in the first silent cycle
    for n in 0..=timeout {
        cycle(&mut ctl, &mut bus, &mut drive, &mut released());
        assert!(
            matches!(ctl.phase(), Phase::Approach | Phase::Running),
            "cycle {n}"
        );
    }
    cycle(&mut ctl, &mut bus, &mut drive, &mut released());
    assert_eq!(ctl.phase(), Phase::Stopped(StopReason::FeedbackLost));
}

#[test]
fn when_drive_boots_again_or_leaves_operation_expect_drive_restarted() {
    let (mut ctl, mut bus, mut drive) = running(2.0);
    drive.push(
        &mut bus,
        Message::Heartbeat {
            controller: false,
            state: NmtState::BootUp,
        },
    );
    cycle(&mut ctl, &mut bus, &mut drive, &mut released());
    assert_eq!(ctl.phase(), Phase::Stopped(StopReason::DriveRestarted));

    let (mut ctl, mut bus, mut drive) = running(2.0);
    drive.state = DriveState::SwitchOnDisabled;
    cycle(&mut ctl, &mut bus, &mut drive, &mut released()); // the drive reports its new state
    cycle(&mut ctl, &mut bus, &mut drive, &mut released());
    assert_eq!(ctl.phase(), Phase::Stopped(StopReason::DriveRestarted));
}

#[test]
fn when_estop_pressed_or_unreadable_expect_estop_even_during_startup() {
    for mut pin in [Pin(Ok(true)), Pin(Err(()))] {
        let (mut ctl, mut bus, mut drive) = running(2.0);
        cycle(&mut ctl, &mut bus, &mut drive, &mut pin);
        assert_eq!(ctl.phase(), Phase::Stopped(StopReason::EStop));
    }
    let (mut ctl, mut bus) = (controller(1.0), Bus::new());
    ctl.step(&mut bus, &mut Pin(Ok(true)));
    assert_eq!(ctl.phase(), Phase::Stopped(StopReason::EStop));
    assert_eq!(bus.commands(), vec![Command::QuickStop]);
}

#[test]
fn when_drive_starts_outside_table_i_expect_bad_start_and_no_setpoint() {
    let mut q = hold();
    q[1] = TABLE_I[1].upper + 0.2;
    let (mut ctl, mut bus, mut drive) = (controller(1.0), Bus::new(), Drive::at(q));
    for _ in 0..20 {
        cycle(&mut ctl, &mut bus, &mut drive, &mut released());
    }
    assert_eq!(ctl.phase(), Phase::Stopped(StopReason::BadStart));
    assert!(
        !bus.sent
            .iter()
            .any(|f| f.id == NodeIds::default().id(Function::SetpointA, false))
    );
}

#[test]
fn when_stopped_expect_quick_stop_every_10_cycles_and_never_a_setpoint_again() {
    let (mut ctl, mut bus, mut drive) = running(2.0);
    let from = bus.sent.len();
    for _ in 0..25 {
        cycle(&mut ctl, &mut bus, &mut drive, &mut Pin(Ok(true)));
    }
    let after: Vec<RawFrame> = bus.sent[from..].to_vec();
    let quick_stops = after
        .iter()
        .filter(|f| {
            matches!(
                Message::decode(&NodeIds::default(), f),
                Ok((Message::Command(Command::QuickStop), _))
            )
        })
        .count();
    assert_eq!(quick_stops, 3, "cycles 0, 10, 20 after the stop");
    assert!(
        after
            .iter()
            .all(|f| { !Function::from_code((f.id >> 7) as u8).is_some_and(Function::is_cyclic) })
    );
    // releasing the e-stop does not restart the run
    for _ in 0..5 {
        cycle(&mut ctl, &mut bus, &mut drive, &mut released());
    }
    assert_eq!(ctl.phase(), Phase::Stopped(StopReason::EStop));
}

#[test]
fn when_transmit_full_or_frame_displaced_expect_counted_or_requeued_never_silently_lost() {
    let (mut ctl, mut bus, mut drive) = running(2.0);
    bus.tx = Tx::Full;
    let before = ctl.stats().tx_dropped;
    cycle(&mut ctl, &mut bus, &mut drive, &mut released());
    assert_eq!(ctl.stats().tx_dropped - before, 3, "three setpoint frames");

    let (mut ctl, mut bus, mut drive) = running(2.0);
    let from = bus.sent.len();
    let waiting = RawFrame::new(0x7FF, &[1, 2, 3]).expect("frame");
    bus.pending = Some(waiting);
    bus.tx = Tx::DisplaceOnce;
    cycle(&mut ctl, &mut bus, &mut drive, &mut released());
    let ids: Vec<u16> = bus.sent[from..].iter().map(|f| f.id).collect();
    let ids_of = |f| NodeIds::default().id(f, false);
    // the displaced frame was queued again right after the frame that displaced it
    assert_eq!(ids[..2], [ids_of(Function::SetpointA), 0x7FF], "{ids:03X?}");
    assert_eq!(ctl.stats().tx_dropped, 0);

    // displaced again on the retry (the buffer stays full of higher-priority frames): counted
    let (mut ctl, mut bus, _) = running(2.0);
    bus.pending = Some(waiting);
    bus.tx = Tx::DisplaceAlways;
    ctl.step(&mut bus, &mut released());
    assert_eq!(ctl.stats().tx_dropped, 3, "one per setpoint frame");
}

#[test]
fn when_receive_reports_an_error_expect_it_counted_and_the_frames_behind_it_read() {
    let (mut ctl, mut bus, mut drive) = running(2.0);
    bus.rx.push_front(Err(Overrun));
    let ok = ctl.stats().ok;
    cycle(&mut ctl, &mut bus, &mut drive, &mut released());
    assert_eq!(ctl.stats().rx_errors, 1);
    assert_eq!(
        ctl.stats().ok - ok,
        3,
        "the feedback behind the error was read"
    );
    assert!(matches!(ctl.phase(), Phase::Approach | Phase::Running));
}

#[test]
fn when_configuration_invalid_expect_typed_error_naming_the_field() {
    let bytes = model();
    let with = |f: &dyn Fn(&mut Config<3>)| {
        let mut c = Config::<3>::new(1.0);
        f(&mut c);
        Controller::from_model(&bytes, c).err()
    };
    let cfg = |e| Some(LoadError::Config(e));
    assert_eq!(with(&|c| c.duration = -1.0), cfg(ConfigError::Duration));
    assert_eq!(
        with(&|c| c.axes = [0, 0, 2]),
        cfg(ConfigError::Axis { output: 1 })
    );
    assert_eq!(
        with(&|c| c.axes = [0, 1, 6]),
        cfg(ConfigError::Axis { output: 2 })
    );
    assert_eq!(
        with(&|c| c.hold[4] = f32::NAN),
        cfg(ConfigError::Hold { axis: 4 })
    );
    assert_eq!(
        with(&|c| c.hold[2] = 1.0),
        cfg(ConfigError::Hold { axis: 2 })
    );
    assert_eq!(
        with(&|c| c.limits[0].v_max = 0.0),
        cfg(ConfigError::Limits { axis: 0 })
    );
    assert_eq!(
        with(&|c| c.limits[5].upper = 100.0),
        cfg(ConfigError::Limits { axis: 5 })
    );
    assert_eq!(
        with(&|c| c.ids.drive = c.ids.controller),
        cfg(ConfigError::NodeIds)
    );
    assert_eq!(
        with(&|c| c.feedback_timeout_cycles = 0),
        cfg(ConfigError::FeedbackTimeout)
    );
    assert_eq!(
        with(&|c| c.max_delta_counter = 15),
        cfg(ConfigError::MaxDeltaCounter)
    );
    assert!(matches!(
        Controller::<3>::from_model(&bytes[..10], Config::new(1.0)),
        Err(LoadError::Model(_))
    ));
}

/// Something arriving on the bus in a cycle.
#[derive(Clone, Debug)]
enum Noise {
    /// Any bytes under any standard identifier.
    Raw(u16, Vec<u8>),
    /// A well-formed protocol message with any alive counter.
    Valid(Message, u8),
    /// A receive error.
    Error,
}

fn message() -> impl Strategy<Value = Message> {
    let state = proptest::sample::select(DriveState::ALL);
    prop_oneof![
        (state.clone(), any::<u16>(), 0u8..=6).prop_map(|(state, fault_code, fault_axis)| {
            Message::Status(Status {
                state,
                active_limits: 0,
                warnings: 0,
                fault_code,
                fault_axis,
            })
        }),
        (
            proptest::sample::select(&can_protocol::Group::ALL[..]),
            -300_000i32..300_000,
            -300_000i32..300_000,
            state
        )
            .prop_map(|(group, a, b, state)| Message::Feedback {
                group,
                q: [a, b].map(|r| Position::from_raw(r).unwrap_or_default()),
                state,
            }),
        Just(Message::Heartbeat {
            controller: false,
            state: NmtState::BootUp
        }),
    ]
}

fn noise() -> impl Strategy<Value = Noise> {
    prop_oneof![
        3 => (0u16..0x800, proptest::collection::vec(any::<u8>(), 0..=8))
            .prop_map(|(id, d)| Noise::Raw(id, d)),
        3 => (message(), 0u8..15).prop_map(|(m, c)| Noise::Valid(m, c)),
        1 => Just(Noise::Error),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Whatever arrives and whatever the e-stop pin reads: no panic, no setpoint step above
    /// v_max dt on any axis, and once stopped the controller stays stopped and sends no setpoint.
    #[test]
    fn arbitrary_frames_and_pin_errors_never_step_beyond_v_max_dt_and_stop_is_final(
        cycles in proptest::collection::vec(
            (proptest::collection::vec(noise(), 0..6), prop_oneof![8 => Just(Ok(false)), 1 => Just(Ok(true)), 1 => Just(Err(()))]),
            1..300,
        ),
        real_drive in any::<bool>(),
    ) {
        let ids = NodeIds::default();
        let (mut ctl, mut bus, mut drive) = (controller(0.5), Bus::new(), Drive::at(hold()));
        let mut last: Option<[Position; AXES]> = None;
        let mut stopped = false;
        let dt = ctl.config().period.secs_f32();
        for (frames, pin) in cycles {
            for n in frames {
                bus.rx.push_back(match n {
                    Noise::Raw(id, d) => Ok(RawFrame::new(id, &d).expect("11-bit, <= 8 bytes")),
                    Noise::Valid(m, c) => Ok(m.encode(&ids, c)),
                    Noise::Error => Err(Overrun),
                });
            }
            let from = bus.sent.len();
            let r = ctl.step(&mut bus, &mut Pin(pin));
            if real_drive {
                drive.period(&mut bus, from);
            }
            if stopped {
                prop_assert!(matches!(r.phase, Phase::Stopped(_)), "left Stopped: {:?}", r.phase);
                prop_assert!(r.setpoint.is_none());
            }
            stopped |= matches!(r.phase, Phase::Stopped(_));
            if let (Some(p), Some(q)) = (last, r.setpoint) {
                for a in 0..AXES {
                    let step = (q[a].rad() - p[a].rad()).abs();
                    let bound = f64::from(TABLE_I[a].v_max * dt) + 2.0 * Position::RAD_PER_UNIT;
                    prop_assert!(step <= bound, "axis {a}: step {step} > {bound}");
                }
            }
            if r.setpoint.is_some() {
                last = r.setpoint;
            }
        }
    }
}
