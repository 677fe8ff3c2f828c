//! One axis of the simulated drive's servo and supervision, whatever protocol brings the setpoints:
//! smart5's own ([`crate::drive`]) and CiA 402 ([`crate::cia402`]) run the same arithmetic.

use can_protocol::message::{Command, DriveState, fault_code};
use firmware_core::limits::AxisLimits;

/// The velocity the servo asks for: a first-order loop of `bandwidth_hz` on the position error
/// (against what the encoder reads), with the setpoint's own speed fed forward; a load torque holds
/// it back by `load / stiffness` in steady state.
pub(crate) fn servo_velocity(
    target: f64,
    measured: f64,
    v_ff: f64,
    bandwidth_hz: f64,
    load: f64,
    stiffness: f64,
) -> f64 {
    let e = target - measured;
    let w = 2.0 * std::f64::consts::PI * bandwidth_hz;
    let sag = if load == 0.0 {
        0.0
    } else {
        load / stiffness.max(1e-9)
    };
    v_ff + w * (e - sag)
}

/// One period of one axis: `v_des` limited to `v_max`, to the acceleration limit (also when
/// braking), and — like a drive's software limit switches — to a speed from which it can still stop
/// inside the range; the position integrated. Returns whether the range's braking limit acted.
pub(crate) fn integrate(
    l: &AxisLimits,
    v_max: f64,
    q: &mut f64,
    v: &mut f64,
    v_des: f64,
    dt: f64,
) -> bool {
    let (lo, hi, amax) = (f64::from(l.lower), f64::from(l.upper), f64::from(l.a_max));
    let mut nv = v_des.clamp(-v_max, v_max);
    nv = nv.clamp(*v - amax * dt, *v + amax * dt);
    let brake = |room: f64| {
        if room <= 0.0 {
            0.0
        } else {
            amax * ((dt * dt + 2.0 * room / amax).sqrt() - dt)
        }
    };
    let (up, down) = (brake(hi - *q), brake(*q - lo));
    let limited = nv > up || nv < -down;
    nv = nv.clamp(-down, up);
    *q = (*q + nv * dt).clamp(lo, hi);
    *v = nv;
    limited
}

/// Supervision of one axis's new setpoint: outside the range (with `tol` of rounding), or a step
/// from the previous one faster than `v_max`. The fault code, if any.
pub(crate) fn check_setpoint(
    l: &AxisLimits,
    v_max: f64,
    sp: f64,
    prev: Option<f64>,
    dt: f64,
    tol: f64,
) -> Option<u16> {
    let (lo, hi) = (f64::from(l.lower), f64::from(l.upper));
    if sp < lo - tol || sp > hi + tol {
        return Some(fault_code::POSITION_LIMIT);
    }
    if let Some(prev) = prev
        && (sp - prev).abs() > v_max * dt * (1.0 + 1e-4) + 2.0 * tol
    {
        return Some(fault_code::SPEED_LIMIT);
    }
    None
}

/// The CiA 402 state machine: the state a command leads to from `s` (faults and the end of a stop
/// are the drive's own transitions, not commands). `None`: the command does nothing there.
pub(crate) fn next_state(c: Command, s: DriveState) -> Option<DriveState> {
    use DriveState as S;
    Some(match (c, s) {
        (Command::FaultReset, S::Fault) => S::SwitchOnDisabled,
        (_, S::Fault | S::FaultReactionActive) => return None,
        (
            Command::Shutdown,
            S::SwitchOnDisabled | S::SwitchedOn | S::OperationEnabled | S::ReadyToSwitchOn,
        ) => S::ReadyToSwitchOn,
        (Command::SwitchOn, S::ReadyToSwitchOn) => S::SwitchedOn,
        (Command::EnableOperation, S::SwitchedOn) => S::OperationEnabled,
        (Command::DisableOperation, S::OperationEnabled) => S::SwitchedOn,
        (Command::DisableVoltage, _) => S::SwitchOnDisabled,
        (Command::QuickStop, S::OperationEnabled) => S::QuickStopActive,
        (Command::QuickStop, S::ReadyToSwitchOn | S::SwitchedOn) => S::SwitchOnDisabled,
        _ => return None,
    })
}
