//! Safety checks of the control path: finiteness of inputs and outputs, base attitude, the
//! clamping of joint targets to position and effort limits, and the robot side's command
//! watchdog. Pure functions, no allocation.

use crate::msg::{MotorMode, NUM_MOTORS, OperatorCommand, RobotCommand, RobotState};
use crate::robot::MotorLimit;

/// True when every number of the robot state the runtime reads is finite (the base estimate only
/// when it is flagged present) and the quaternion has a usable norm.
pub fn state_is_finite(s: &RobotState) -> bool {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let q_norm2: f64 = s.base_quat.iter().map(|x| x * x).sum();
    finite(&s.q)
        && finite(&s.qdot)
        && finite(&s.tau)
        && finite(&s.base_quat)
        && finite(&s.gyro)
        && finite(&s.accel)
        && (s.has_base_estimate == 0 || (finite(&s.base_pos) && finite(&s.base_lin_vel)))
        && q_norm2 > 0.25
        && q_norm2 < 4.0
}

/// True when the operator's velocity command is finite.
pub fn operator_is_finite(c: &OperatorCommand) -> bool {
    c.velocity.iter().all(|x| x.is_finite())
}

/// The base-frame functions of tgmp-core, which the training environment uses too.
pub use tgmp_core::obs::base::{projected_gravity, tilt};

/// The damping command: `tau = -kd qdot` on every motor (zero kp, zero targets but the measured
/// position `q`, which damping ignores). What the runtime sends when it stops and what a robot
/// driver applies when its [`CommandWatchdog`] expires.
pub fn damping_command(
    q: &[f64; NUM_MOTORS],
    kd: f64,
    time_ns: u64,
    sequence: u64,
) -> RobotCommand {
    RobotCommand {
        time_ns,
        sequence,
        q_target: *q,
        qdot_target: [0.0; NUM_MOTORS],
        kp: [0.0; NUM_MOTORS],
        kd: [kd; NUM_MOTORS],
        tau_ff: [0.0; NUM_MOTORS],
        mode: MotorMode::Damping as u32,
        reserved: 0,
    }
}

/// The robot side's command watchdog (docs/specification.md section 6), for a robot driver or
/// simulator bridge: it is fed every received command with the driver's receive time and says,
/// each control cycle, whether the latest command may still be applied.
///
/// Once a command has arrived, the watchdog expires when no fresh one (a `sequence` above the
/// last fresh one) arrived within `safety.robot-command-timeout-s`; the driver then damps
/// ([`damping_command`] with `gains.damping-kd`) until a fresh command arrives. Before the first
/// command the motors stay passive, as the runtime commands them then.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandWatchdog {
    timeout_s: f64,
    timeout_ns: u64,
    last: Option<(u64, u64)>,
}

impl CommandWatchdog {
    /// A watchdog with the given timeout, s (`safety.robot-command-timeout-s`).
    pub fn new(timeout_s: f64) -> Self {
        Self {
            timeout_s,
            timeout_ns: (timeout_s * 1e9) as u64,
            last: None,
        }
    }

    /// The timeout it was made with, s.
    pub fn timeout_s(&self) -> f64 {
        self.timeout_s
    }

    /// Takes a command received at `now_ns`; returns whether it is fresh (only fresh commands
    /// feed the watchdog and may be applied).
    pub fn on_command(&mut self, command: &RobotCommand, now_ns: u64) -> bool {
        let fresh = self
            .last
            .is_none_or(|(sequence, _)| command.sequence > sequence);
        if fresh {
            self.last = Some((command.sequence, now_ns));
        }
        fresh
    }

    /// True when a command has arrived but no fresh one within the timeout before `now_ns`.
    pub fn expired(&self, now_ns: u64) -> bool {
        self.last
            .is_some_and(|(_, t)| now_ns.saturating_sub(t) > self.timeout_ns)
    }
}

/// How many targets a clamp changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ClampCount {
    /// Targets moved inside the position limits.
    pub position: u32,
    /// Targets moved so that the PD torque stays within the effort limit.
    pub torque: u32,
}

/// Limits applied to joint targets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClampOptions {
    /// Margin kept inside the position limits, rad.
    pub margin: f64,
    /// Fraction of the effort limit the PD torque may reach.
    pub effort_fraction: f64,
}

/// Clamps PD targets in place so that the torque `kp (q* - q) - kd qdot` (the robot side's PD
/// law with zero velocity target) stays within the effort limits, then so that every target
/// lies within the position limits (which win where the two disagree).
pub fn clamp_targets(
    q_target: &mut [f64; NUM_MOTORS],
    state: &RobotState,
    kp: &[f64; NUM_MOTORS],
    kd: &[f64; NUM_MOTORS],
    limits: &[MotorLimit],
    options: ClampOptions,
) -> ClampCount {
    debug_assert_eq!(limits.len(), NUM_MOTORS);
    let mut count = ClampCount::default();
    for i in 0..NUM_MOTORS {
        let limit = &limits[i];
        let mut t = q_target[i];
        if kp[i] > 0.0 {
            let effort = limit.effort * options.effort_fraction;
            let bias = kd[i] * state.qdot[i];
            let lo = state.q[i] + (-effort + bias) / kp[i];
            let hi = state.q[i] + (effort + bias) / kp[i];
            if t < lo || t > hi {
                t = t.clamp(lo, hi);
                count.torque += 1;
            }
        }
        let lo = limit.lower + options.margin;
        let hi = limit.upper - options.margin;
        if lo <= hi && (t < lo || t > hi) {
            t = t.clamp(lo, hi);
            count.position += 1;
        }
        q_target[i] = t;
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Vec<MotorLimit> {
        (0..NUM_MOTORS)
            .map(|i| MotorLimit {
                name: format!("j{i}"),
                lower: -1.0,
                upper: 1.0,
                effort: 10.0,
            })
            .collect()
    }

    #[test]
    fn nonfinite_states_are_detected() {
        let ok = RobotState::default();
        assert!(state_is_finite(&ok));
        let mut s = ok;
        s.qdot[13] = f64::NAN;
        assert!(!state_is_finite(&s));
        let mut s = ok;
        s.gyro[2] = f64::INFINITY;
        assert!(!state_is_finite(&s));
        let mut s = ok;
        s.base_quat = [0.0; 4];
        assert!(!state_is_finite(&s));
        let mut s = ok;
        s.base_pos[0] = f64::NAN;
        assert!(state_is_finite(&s), "an absent estimate is not read");
        s.has_base_estimate = 1;
        assert!(!state_is_finite(&s));
        let mut c = OperatorCommand::default();
        assert!(operator_is_finite(&c));
        c.velocity[1] = f64::NEG_INFINITY;
        assert!(!operator_is_finite(&c));
    }

    #[test]
    fn the_command_watchdog_expires_without_fresh_commands() {
        let mut w = CommandWatchdog::new(0.1);
        assert!(
            !w.expired(10_000_000_000),
            "not armed before the first command"
        );
        let mut c = RobotCommand {
            sequence: 5,
            ..RobotCommand::default()
        };
        assert!(w.on_command(&c, 1_000_000_000));
        assert!(!w.expired(1_100_000_000));
        assert!(w.expired(1_100_000_001));
        assert!(
            !w.on_command(&c, 1_050_000_000),
            "a repeated command is not fresh"
        );
        assert!(w.expired(1_100_000_001));
        c.sequence = 6;
        assert!(w.on_command(&c, 1_200_000_000));
        assert!(!w.expired(1_250_000_000));
        let d = damping_command(&[0.5; NUM_MOTORS], 3.0, 7, 8);
        assert_eq!(d.mode, MotorMode::Damping as u32);
        assert_eq!((d.kp, d.kd), ([0.0; NUM_MOTORS], [3.0; NUM_MOTORS]));
    }

    #[test]
    fn targets_are_clamped_to_position_then_effort() {
        let limits = limits();
        let state = RobotState::default();
        let kp = [100.0; NUM_MOTORS];
        let kd = [0.0; NUM_MOTORS];
        let opts = ClampOptions {
            margin: 0.0,
            effort_fraction: 1.0,
        };
        let mut t = [0.0; NUM_MOTORS];
        t[0] = 0.05; // torque 5: fine
        t[1] = 0.5; // torque 50 > 10: clamped to 0.1
        t[2] = -3.0; // torque and position
        let c = clamp_targets(&mut t, &state, &kp, &kd, &limits, opts);
        assert_eq!(
            c,
            ClampCount {
                position: 0,
                torque: 2
            }
        );
        assert_eq!(t[0], 0.05);
        assert!((t[1] - 0.1).abs() < 1e-15);
        assert!((t[2] + 0.1).abs() < 1e-15);

        // At q = 0.95 the torque window [0.85, 1.05] crosses the upper limit: position wins.
        let state = RobotState {
            q: [0.95; NUM_MOTORS],
            ..RobotState::default()
        };
        let mut t = [2.0; NUM_MOTORS];
        let c = clamp_targets(&mut t, &state, &kp, &kd, &limits, opts);
        assert_eq!(c.position as usize, NUM_MOTORS);
        assert_eq!(c.torque as usize, NUM_MOTORS);
        assert!(t.iter().all(|&v| v == 1.0));
    }

    #[test]
    fn velocity_damping_shifts_the_torque_window() {
        let limits = limits();
        let state = RobotState {
            qdot: [1.0; NUM_MOTORS],
            ..RobotState::default()
        };
        let kp = [100.0; NUM_MOTORS];
        let kd = [5.0; NUM_MOTORS];
        let opts = ClampOptions {
            margin: 0.0,
            effort_fraction: 0.5,
        };
        // tau = 100 t - 5 must stay within +-5: t in [0, 0.1].
        let mut t = [0.2; NUM_MOTORS];
        clamp_targets(&mut t, &state, &kp, &kd, &limits, opts);
        for &v in &t {
            let tau = kp[0] * v - kd[0] * state.qdot[0];
            assert!(tau.abs() <= 5.0 + 1e-12, "{tau}");
        }
    }
}
