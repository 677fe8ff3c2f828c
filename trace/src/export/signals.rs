//! The protocol's messages as named signals, the DBC's names and physical values: what an export
//! writes for each decoded frame. One table ([`Kind::fields`]) gives both the names (and so the
//! JSON schemas) and the order [`signals`] fills the values in.

use can_protocol::message::{Group, Status};
use can_protocol::{Function, Message};

/// The DBC's factor of the progress frame's time scale (1/65535 as the DBC writes it), so the
/// values are the ones a DBC decoder (cantools) computes.
const TIME_SCALE_FACTOR: f64 = 1.525_902_189_669_64e-5;

/// Every message of the protocol, by its DBC name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Kind {
    /// `Command`.
    Command,
    /// `Status`.
    Status,
    /// `SetpointA`..`SetpointC`.
    Setpoint(Group),
    /// `FeedbackA`..`FeedbackC`.
    Feedback(Group),
    /// `VelocityA` (0), `VelocityB` (1).
    Velocity(u8),
    /// `Progress`.
    Progress,
    /// `ControllerHeartbeat`.
    ControllerHeartbeat,
    /// `DriveHeartbeat`.
    DriveHeartbeat,
}

/// A signal's value kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Value {
    /// A whole number (counters, codes, states, flags).
    Integer,
    /// A physical value, with its unit ("" for none).
    Number(&'static str),
}

/// One signal: its DBC name and kind.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Field {
    /// The DBC's signal name.
    pub name: String,
    /// What it holds.
    pub value: Value,
}

fn group_letter(g: Group) -> char {
    (b'A' + g.index() as u8) as char
}

impl Kind {
    /// Every message, in identifier order.
    pub const ALL: [Kind; 13] = [
        Kind::Command,
        Kind::Status,
        Kind::Setpoint(Group::A),
        Kind::Setpoint(Group::B),
        Kind::Setpoint(Group::C),
        Kind::Feedback(Group::A),
        Kind::Feedback(Group::B),
        Kind::Feedback(Group::C),
        Kind::Velocity(0),
        Kind::Velocity(1),
        Kind::Progress,
        Kind::ControllerHeartbeat,
        Kind::DriveHeartbeat,
    ];

    /// The message's DBC name.
    pub fn name(self) -> String {
        match self {
            Kind::Command => "Command".into(),
            Kind::Status => "Status".into(),
            Kind::Setpoint(g) => format!("Setpoint{}", group_letter(g)),
            Kind::Feedback(g) => format!("Feedback{}", group_letter(g)),
            Kind::Velocity(g) => format!("Velocity{}", (b'A' + g) as char),
            Kind::Progress => "Progress".into(),
            Kind::ControllerHeartbeat => "ControllerHeartbeat".into(),
            Kind::DriveHeartbeat => "DriveHeartbeat".into(),
        }
    }

    /// Its place in [`Kind::ALL`].
    pub fn index(self) -> usize {
        Kind::ALL.iter().position(|k| *k == self).unwrap_or(0)
    }

    /// The message's signals in the order [`signals`] gives their values (the E2E CRC left out:
    /// a decoded frame has passed it).
    pub fn fields(self) -> Vec<Field> {
        let int = |n: String| Field {
            name: n,
            value: Value::Integer,
        };
        let num = |n: String, unit| Field {
            name: n,
            value: Value::Number(unit),
        };
        let mut v = vec![int(format!("{}Counter", self.name()))];
        match self {
            Kind::Command => v.push(int("CommandCode".into())),
            Kind::Status => {
                v.push(int("StatusState".into()));
                v.extend((1..=6).map(|a| int(format!("ActiveLimitAxis{a}"))));
                for w in [
                    "WarningE2E",
                    "WarningFollowingError",
                    "WarningLateSetpoints",
                    "WarningsReserved",
                    "FaultCode",
                    "FaultAxis",
                ] {
                    v.push(int(w.into()));
                }
            }
            Kind::Setpoint(g) => {
                let [a, b] = g.axes().map(|i| i + 1);
                v.push(int(format!("Axis{a}Limit")));
                v.push(int(format!("Axis{b}Limit")));
                v.push(num(format!("Axis{a}Target"), "rad"));
                v.push(num(format!("Axis{b}Target"), "rad"));
            }
            Kind::Feedback(g) => {
                let [a, b] = g.axes().map(|i| i + 1);
                v.push(int(format!("{}State", self.name())));
                v.push(num(format!("Axis{a}Actual"), "rad"));
                v.push(num(format!("Axis{b}Actual"), "rad"));
            }
            Kind::Velocity(g) => {
                for a in 1..=3 {
                    v.push(num(format!("Axis{}Velocity", 3 * g + a), "rad/s"));
                }
            }
            Kind::Progress => {
                v.push(int("Phase".into()));
                v.push(num("TimeScale".into(), ""));
                v.push(num("ModelTime".into(), "s"));
            }
            Kind::ControllerHeartbeat => v.push(int("ControllerNmtState".into())),
            Kind::DriveHeartbeat => v.push(int("DriveNmtState".into())),
        }
        v
    }
}

/// The most signals a message has (the status frame's).
pub const MAX_FIELDS: usize = 15;

/// A decoded message's signal values, in [`Kind::fields`] order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Signals {
    /// Which message.
    pub kind: Kind,
    values: [f64; MAX_FIELDS],
    len: usize,
}

impl Signals {
    /// The values, in [`Kind::fields`] order.
    pub fn values(&self) -> &[f64] {
        &self.values[..self.len]
    }
}

/// The signals of message `m` sent with alive counter `counter`.
pub fn signals(m: &Message, counter: u8) -> Signals {
    let mut values = [0.0; MAX_FIELDS];
    let mut len = 0;
    let mut put = |x: f64| {
        values[len] = x;
        len += 1;
    };
    put(f64::from(counter));
    let kind = match *m {
        Message::Command(c) => {
            put(f64::from(c as u8));
            Kind::Command
        }
        Message::Status(Status {
            state,
            active_limits,
            warnings,
            fault_code,
            fault_axis,
        }) => {
            put(f64::from(state as u8));
            for a in 0..6 {
                put(f64::from(active_limits >> a & 1));
            }
            for w in 0..3 {
                put(f64::from(warnings >> w & 1));
            }
            put(f64::from(warnings >> 3));
            put(f64::from(fault_code));
            put(f64::from(fault_axis));
            Kind::Status
        }
        Message::Setpoint { group, q, limited } => {
            put(f64::from(limited[0]));
            put(f64::from(limited[1]));
            put(q[0].rad());
            put(q[1].rad());
            Kind::Setpoint(group)
        }
        Message::Feedback { group, q, state } => {
            put(f64::from(state as u8));
            put(q[0].rad());
            put(q[1].rad());
            Kind::Feedback(group)
        }
        Message::Velocity { group, v } => {
            for x in v {
                put(x.rad_s());
            }
            Kind::Velocity(group)
        }
        Message::Progress {
            phase,
            scale,
            model_time_ms,
        } => {
            put(f64::from(phase as u8));
            put(f64::from(scale) * TIME_SCALE_FACTOR);
            put(f64::from(model_time_ms) * 1e-3);
            Kind::Progress
        }
        Message::Heartbeat { controller, state } => {
            put(f64::from(state as u8));
            if controller {
                Kind::ControllerHeartbeat
            } else {
                Kind::DriveHeartbeat
            }
        }
    };
    Signals { kind, values, len }
}

/// The message kind of a function (and, for heartbeats, whose).
pub fn kind_of(f: Function, controller: bool) -> Kind {
    match f {
        Function::Command => Kind::Command,
        Function::Status => Kind::Status,
        Function::Progress => Kind::Progress,
        Function::Heartbeat if controller => Kind::ControllerHeartbeat,
        Function::Heartbeat => Kind::DriveHeartbeat,
        Function::VelocityA => Kind::Velocity(0),
        Function::VelocityB => Kind::Velocity(1),
        f => match (Group::of_function(f), f.from_drive()) {
            (Some(g), true) => Kind::Feedback(g),
            (Some(g), false) => Kind::Setpoint(g),
            (None, _) => Kind::Command,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use can_protocol::NodeIds;
    use can_protocol::message::{Command, DriveState, NmtState, Position, RunPhase, Velocity};

    fn every_message() -> Vec<Message> {
        let q = [
            Position::from_rad(0.5).expect("in range"),
            Position::from_rad(-1.25).expect("in range"),
        ];
        let mut m = vec![
            Message::Command(Command::FaultReset),
            Message::Status(Status {
                state: DriveState::Fault,
                active_limits: 0b10_0101,
                warnings: 0b101,
                fault_code: 0x8611,
                fault_axis: 3,
            }),
            Message::Velocity {
                group: 0,
                v: [Velocity(-1500), Velocity(0), Velocity(32767)],
            },
            Message::Velocity {
                group: 1,
                v: [Velocity(1), Velocity(2), Velocity(3)],
            },
            Message::progress(RunPhase::Running, 0.5, 1.234),
            Message::Heartbeat {
                controller: true,
                state: NmtState::Operational,
            },
            Message::Heartbeat {
                controller: false,
                state: NmtState::PreOperational,
            },
        ];
        for g in Group::ALL {
            m.push(Message::Setpoint {
                group: g,
                q,
                limited: [2, 1],
            });
            m.push(Message::Feedback {
                group: g,
                q,
                state: DriveState::OperationEnabled,
            });
        }
        m
    }

    #[test]
    fn every_message_fills_exactly_its_fields_and_its_kind_is_the_frames() {
        let ids = NodeIds::default();
        let mut seen = std::collections::BTreeSet::new();
        for m in every_message() {
            let s = signals(&m, 7);
            assert_eq!(s.values().len(), s.kind.fields().len(), "{m:?}");
            assert_eq!(s.values()[0], 7.0, "the counter comes first");
            let f = m.encode(&ids, 7);
            let (func, controller) = ids.classify(f.id).expect("ours");
            assert_eq!(kind_of(func, controller), s.kind, "{m:?}");
            seen.insert(s.kind);
        }
        assert_eq!(seen.len(), Kind::ALL.len(), "every kind is made");
        assert!(Kind::ALL.iter().all(|k| k.fields().len() <= MAX_FIELDS));
    }

    #[test]
    fn values_are_physical_in_dbc_units_and_flags_split_out() {
        let st = signals(&every_message()[1], 0);
        let names: Vec<String> = st.kind.fields().into_iter().map(|f| f.name).collect();
        let get = |n: &str| st.values()[names.iter().position(|x| x == n).expect(n)];
        assert_eq!(get("StatusState"), 7.0);
        assert_eq!(get("FaultCode"), f64::from(0x8611_u16));
        assert_eq!(get("FaultAxis"), 3.0);
        let limits: Vec<f64> = (1..=6)
            .map(|a| get(&format!("ActiveLimitAxis{a}")))
            .collect();
        assert_eq!(limits, [1.0, 0.0, 1.0, 0.0, 0.0, 1.0]);
        assert_eq!(
            (get("WarningE2E"), get("WarningFollowingError")),
            (1.0, 0.0)
        );
        assert_eq!(get("WarningLateSetpoints"), 1.0);
        let sp = signals(
            &Message::Setpoint {
                group: Group::B,
                q: [
                    Position::from_raw(-125_000).expect("raw"),
                    Position::from_raw(1).expect("raw"),
                ],
                limited: [3, 0],
            },
            1,
        );
        let names: Vec<String> = sp.kind.fields().into_iter().map(|f| f.name).collect();
        assert_eq!(
            names,
            [
                "SetpointBCounter",
                "Axis3Limit",
                "Axis4Limit",
                "Axis3Target",
                "Axis4Target"
            ]
        );
        assert_eq!(sp.values(), [1.0, 3.0, 0.0, -1.25, 1e-5]);
    }
}
