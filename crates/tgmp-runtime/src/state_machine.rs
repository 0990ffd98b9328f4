//! The runtime's mode logic: wait for the robot, stand up to `q0`, walk with the policy, damp.
//!
//! Pure logic with no clock and no I/O: each tick the controller reports what it saw (robot
//! present, faults active, operator request, stand progress) and [`StateMachine::step`] answers
//! with at most one [`Transition`]. Priorities, highest first:
//!
//! 1. a damping fault (watchdog, non-finite state or action, attitude, policy error, missed
//!    deadlines) damps from any mode except `WaitForRobot` (which is already passive);
//! 2. an operator `Damp` request damps;
//! 3. while walking, a map fault (stale map or unknown cells under the scan) stands or damps as
//!    configured, and a non-finite operator command or a silent operator (operator timeout)
//!    stands;
//! 4. operator `Stop` (walking -> standing) and `Start` (standing, complete -> walking;
//!    damping or waiting with a healthy robot -> standing);
//! 5. automatic progress: stand at the first healthy state (`auto-stand`), walk once standing is
//!    complete (`auto-walk`).

use crate::config::StaleMapAction;
use crate::msg::OperatorRequest;

/// Fault bits, as published in `RuntimeStatus::active_faults` and `seen_faults`.
pub mod fault {
    /// No fresh robot state (advancing sequence and time) within `safety.state-timeout-s`.
    pub const STATE_TIMEOUT: u64 = 1 << 0;
    /// NaN or infinity in the robot state.
    pub const NONFINITE_STATE: u64 = 1 << 1;
    /// NaN or infinity in the operator command (the command is ignored).
    pub const NONFINITE_OPERATOR: u64 = 1 << 2;
    /// NaN or infinity in the policy output.
    pub const NONFINITE_ACTION: u64 = 1 << 3;
    /// Base tilt beyond `safety.max-tilt-rad`.
    pub const ATTITUDE: u64 = 1 << 4;
    /// No elevation map within `safety.map-timeout-s`, or an invalid one.
    pub const MAP_STALE: u64 = 1 << 5;
    /// Unknown (NaN) cells under the height scan, or no base position to place it.
    pub const MAP_UNKNOWN: u64 = 1 << 6;
    /// A joint target was clamped to the joint limits (counted; no mode change).
    pub const TARGET_CLAMPED: u64 = 1 << 7;
    /// A joint target was clamped to keep the PD torque within the effort limit (counted).
    pub const TORQUE_CLAMPED: u64 = 1 << 8;
    /// The policy failed to evaluate.
    pub const POLICY_ERROR: u64 = 1 << 9;
    /// An operator request with an unknown value (ignored).
    pub const BAD_REQUEST: u64 = 1 << 10;
    /// No operator command within `safety.operator-timeout-s` since the last one (the velocity
    /// command is zero while it lasts).
    pub const OPERATOR_TIMEOUT: u64 = 1 << 11;
    /// `safety.max-missed-deadlines` consecutive ticks sent their command late.
    pub const DEADLINE_MISSED: u64 = 1 << 12;

    /// Faults that send the robot to damping from any active mode.
    pub const DAMPING: u64 = STATE_TIMEOUT
        | NONFINITE_STATE
        | NONFINITE_ACTION
        | ATTITUDE
        | POLICY_ERROR
        | DEADLINE_MISSED;
    /// Operator faults: a walking robot stands, a standing one does not start walking.
    pub const OPERATOR: u64 = NONFINITE_OPERATOR | OPERATOR_TIMEOUT;
    /// Faults of the terrain input, handled by `safety.stale-map-action` while walking.
    pub const MAP: u64 = MAP_STALE | MAP_UNKNOWN;

    /// Names of the fault bits, in bit order.
    pub const NAMES: [(u64, &str); 13] = [
        (STATE_TIMEOUT, "state_timeout"),
        (NONFINITE_STATE, "nonfinite_state"),
        (NONFINITE_OPERATOR, "nonfinite_operator"),
        (NONFINITE_ACTION, "nonfinite_action"),
        (ATTITUDE, "attitude"),
        (MAP_STALE, "map_stale"),
        (MAP_UNKNOWN, "map_unknown"),
        (TARGET_CLAMPED, "target_clamped"),
        (TORQUE_CLAMPED, "torque_clamped"),
        (POLICY_ERROR, "policy_error"),
        (BAD_REQUEST, "bad_request"),
        (OPERATOR_TIMEOUT, "operator_timeout"),
        (DEADLINE_MISSED, "deadline_missed"),
    ];

    /// The names of the bits set in `bits`.
    pub fn names(bits: u64) -> impl Iterator<Item = &'static str> {
        NAMES
            .iter()
            .filter(move |(bit, _)| bits & bit != 0)
            .map(|(_, name)| *name)
    }
}

/// The runtime's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum Mode {
    /// No valid robot state yet: commands are passive.
    #[default]
    WaitForRobot = 0,
    /// Interpolating to, then holding, `q0` with the contract's gains.
    Standing = 1,
    /// The policy drives the joints.
    Walking = 2,
    /// Damping only (`tau = -kd qdot`); latched until an operator `Start`.
    Damping = 3,
}

impl Mode {
    /// The mode's name as logged.
    pub fn name(self) -> &'static str {
        match self {
            Self::WaitForRobot => "wait_for_robot",
            Self::Standing => "standing",
            Self::Walking => "walking",
            Self::Damping => "damping",
        }
    }

    /// The mode for a wire value.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            0 => Some(Self::WaitForRobot),
            1 => Some(Self::Standing),
            2 => Some(Self::Walking),
            3 => Some(Self::Damping),
            _ => None,
        }
    }
}

/// Why a transition happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum TransitionReason {
    /// No transition yet.
    #[default]
    None = 0,
    /// The first healthy robot state arrived (`auto-stand`).
    RobotReady = 1,
    /// Standing completed (`auto-walk`).
    StandComplete = 2,
    /// Operator `Start`.
    OperatorStart = 3,
    /// Operator `Stop`.
    OperatorStop = 4,
    /// Operator `Damp`.
    OperatorDamp = 5,
    /// A damping fault (see the transition's `faults`).
    Fault = 6,
    /// A map fault while walking.
    MapFault = 7,
    /// A non-finite operator command while walking.
    OperatorFault = 8,
    /// No operator command within `safety.operator-timeout-s` while walking.
    OperatorTimeout = 9,
}

impl TransitionReason {
    /// The reason's name as logged.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::RobotReady => "robot_ready",
            Self::StandComplete => "stand_complete",
            Self::OperatorStart => "operator_start",
            Self::OperatorStop => "operator_stop",
            Self::OperatorDamp => "operator_damp",
            Self::Fault => "fault",
            Self::MapFault => "map_fault",
            Self::OperatorFault => "operator_fault",
            Self::OperatorTimeout => "operator_timeout",
        }
    }
}

/// One change of mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Transition {
    /// Mode before.
    pub from: Mode,
    /// Mode after.
    pub to: Mode,
    /// Why.
    pub reason: TransitionReason,
    /// The faults active at the transition.
    pub faults: u64,
}

/// What the controller observed this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Events {
    /// A robot state has been received and is within the watchdog deadline.
    pub robot_present: bool,
    /// Faults active this tick ([`fault`] bits).
    pub faults: u64,
    /// The operator's request this tick.
    pub request: OperatorRequest,
    /// The stand interpolation has reached `q0`.
    pub stand_complete: bool,
}

/// Options of the state machine (from the config).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateMachineOptions {
    /// Stand at the first healthy state without waiting for `Start`.
    pub auto_stand: bool,
    /// Walk once standing is complete without waiting for `Start`.
    pub auto_walk: bool,
    /// What a map fault does while walking.
    pub stale_map_action: StaleMapAction,
}

/// The mode logic.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StateMachine {
    mode: Mode,
    options: StateMachineOptions,
}

impl StateMachine {
    /// A state machine in `WaitForRobot`.
    pub fn new(options: StateMachineOptions) -> Self {
        Self {
            mode: Mode::WaitForRobot,
            options,
        }
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Applies one tick's events; returns the transition taken, if any.
    pub fn step(&mut self, events: &Events) -> Option<Transition> {
        let next = self.decide(events)?;
        let transition = Transition {
            from: self.mode,
            to: next.0,
            reason: next.1,
            faults: events.faults,
        };
        self.mode = next.0;
        Some(transition)
    }

    fn decide(&self, e: &Events) -> Option<(Mode, TransitionReason)> {
        use Mode::{Damping, Standing, WaitForRobot, Walking};
        use TransitionReason as R;
        let damping_fault = e.faults & fault::DAMPING != 0;
        let map_fault = e.faults & fault::MAP != 0;
        let healthy = e.robot_present && !damping_fault;
        match self.mode {
            WaitForRobot => match e.request {
                OperatorRequest::Damp => Some((Damping, R::OperatorDamp)),
                OperatorRequest::Start if healthy => Some((Standing, R::OperatorStart)),
                _ if healthy && self.options.auto_stand => Some((Standing, R::RobotReady)),
                _ => None,
            },
            Standing | Walking if damping_fault => Some((Damping, R::Fault)),
            Standing | Walking if e.request == OperatorRequest::Damp => {
                Some((Damping, R::OperatorDamp))
            }
            Walking if map_fault => Some(match self.options.stale_map_action {
                StaleMapAction::Stand => (Standing, R::MapFault),
                StaleMapAction::Damp => (Damping, R::MapFault),
            }),
            Walking if e.faults & fault::NONFINITE_OPERATOR != 0 => {
                Some((Standing, R::OperatorFault))
            }
            Walking if e.faults & fault::OPERATOR_TIMEOUT != 0 => {
                Some((Standing, R::OperatorTimeout))
            }
            Walking if e.request == OperatorRequest::Stop => Some((Standing, R::OperatorStop)),
            Walking => None,
            Standing if !e.stand_complete || map_fault => None,
            Standing if e.request == OperatorRequest::Start => Some((Walking, R::OperatorStart)),
            Standing if self.options.auto_walk && e.faults & fault::OPERATOR == 0 => {
                Some((Walking, R::StandComplete))
            }
            Standing => None,
            Damping if healthy && e.request == OperatorRequest::Start => {
                Some((Standing, R::OperatorStart))
            }
            Damping => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(auto_stand: bool, auto_walk: bool, map: StaleMapAction) -> StateMachineOptions {
        StateMachineOptions {
            auto_stand,
            auto_walk,
            stale_map_action: map,
        }
    }

    fn machine_in(mode: Mode, opts: StateMachineOptions) -> StateMachine {
        StateMachine {
            mode,
            options: opts,
        }
    }

    fn healthy() -> Events {
        Events {
            robot_present: true,
            ..Events::default()
        }
    }

    const ALL_MODES: [Mode; 4] = [
        Mode::WaitForRobot,
        Mode::Standing,
        Mode::Walking,
        Mode::Damping,
    ];

    #[test]
    fn full_automatic_sequence() {
        let mut sm = StateMachine::new(options(true, true, StaleMapAction::Stand));
        assert_eq!(sm.step(&Events::default()), None, "no robot, stay waiting");
        let t = sm.step(&healthy()).unwrap();
        assert_eq!(
            (t.from, t.to, t.reason),
            (
                Mode::WaitForRobot,
                Mode::Standing,
                TransitionReason::RobotReady
            )
        );
        assert_eq!(sm.step(&healthy()), None, "stand not complete");
        let done = Events {
            stand_complete: true,
            ..healthy()
        };
        let t = sm.step(&done).unwrap();
        assert_eq!(
            (t.to, t.reason),
            (Mode::Walking, TransitionReason::StandComplete)
        );
        assert_eq!(sm.step(&done), None);
        let timeout = Events {
            robot_present: false,
            faults: fault::STATE_TIMEOUT,
            ..done
        };
        let t = sm.step(&timeout).unwrap();
        assert_eq!(
            (t.to, t.reason, t.faults),
            (Mode::Damping, TransitionReason::Fault, fault::STATE_TIMEOUT)
        );
        assert_eq!(sm.step(&done), None, "damping is latched without Start");
    }

    #[test]
    fn manual_mode_waits_for_the_operator() {
        let mut sm = StateMachine::new(options(false, false, StaleMapAction::Stand));
        assert_eq!(sm.step(&healthy()), None);
        let start = Events {
            request: OperatorRequest::Start,
            ..healthy()
        };
        assert_eq!(sm.step(&start).unwrap().to, Mode::Standing);
        assert_eq!(
            sm.step(&start),
            None,
            "Start before the stand completes is ignored"
        );
        let done = Events {
            stand_complete: true,
            ..healthy()
        };
        assert_eq!(sm.step(&done), None, "no auto-walk");
        let t = sm
            .step(&Events {
                request: OperatorRequest::Start,
                ..done
            })
            .unwrap();
        assert_eq!(
            (t.to, t.reason),
            (Mode::Walking, TransitionReason::OperatorStart)
        );
        let t = sm
            .step(&Events {
                request: OperatorRequest::Stop,
                ..done
            })
            .unwrap();
        assert_eq!(
            (t.to, t.reason),
            (Mode::Standing, TransitionReason::OperatorStop)
        );
    }

    #[test]
    fn start_without_a_robot_does_nothing() {
        let mut sm = StateMachine::new(options(false, false, StaleMapAction::Stand));
        let start = Events {
            request: OperatorRequest::Start,
            ..Events::default()
        };
        assert_eq!(sm.step(&start), None);
        let start_nan = Events {
            faults: fault::NONFINITE_STATE,
            ..start
        };
        assert_eq!(
            sm.step(&Events {
                robot_present: true,
                ..start_nan
            }),
            None
        );
    }

    #[test]
    fn every_damping_fault_damps_every_active_mode() {
        for bit in [
            fault::STATE_TIMEOUT,
            fault::NONFINITE_STATE,
            fault::NONFINITE_ACTION,
            fault::ATTITUDE,
            fault::POLICY_ERROR,
            fault::DEADLINE_MISSED,
        ] {
            for mode in [Mode::Standing, Mode::Walking] {
                let mut sm = machine_in(mode, options(true, true, StaleMapAction::Stand));
                let e = Events {
                    faults: bit,
                    stand_complete: true,
                    request: OperatorRequest::Start,
                    ..healthy()
                };
                let t = sm.step(&e).unwrap();
                assert_eq!(
                    (t.to, t.reason),
                    (Mode::Damping, TransitionReason::Fault),
                    "{bit} in {mode:?}"
                );
            }
        }
    }

    #[test]
    fn waiting_with_a_fault_stays_waiting() {
        let mut sm = StateMachine::new(options(true, true, StaleMapAction::Stand));
        for bit in [
            fault::STATE_TIMEOUT,
            fault::NONFINITE_STATE,
            fault::ATTITUDE,
        ] {
            assert_eq!(
                sm.step(&Events {
                    faults: bit,
                    ..healthy()
                }),
                None
            );
        }
        assert_eq!(sm.mode(), Mode::WaitForRobot);
    }

    #[test]
    fn operator_damp_works_from_every_mode() {
        for mode in ALL_MODES {
            let mut sm = machine_in(mode, options(true, true, StaleMapAction::Stand));
            let e = Events {
                request: OperatorRequest::Damp,
                stand_complete: true,
                ..healthy()
            };
            let t = sm.step(&e);
            if mode == Mode::Damping {
                assert_eq!(t, None);
            } else {
                assert_eq!(
                    t.map(|t| (t.to, t.reason)),
                    Some((Mode::Damping, TransitionReason::OperatorDamp))
                );
            }
        }
    }

    #[test]
    fn map_faults_follow_the_configured_action() {
        for (action, expected) in [
            (StaleMapAction::Stand, Mode::Standing),
            (StaleMapAction::Damp, Mode::Damping),
        ] {
            for bit in [fault::MAP_STALE, fault::MAP_UNKNOWN] {
                let mut sm = machine_in(Mode::Walking, options(true, true, action));
                let t = sm
                    .step(&Events {
                        faults: bit,
                        ..healthy()
                    })
                    .unwrap();
                assert_eq!((t.to, t.reason), (expected, TransitionReason::MapFault));
            }
        }
        let mut sm = machine_in(Mode::Standing, options(true, true, StaleMapAction::Stand));
        let e = Events {
            faults: fault::MAP_STALE,
            stand_complete: true,
            request: OperatorRequest::Start,
            ..healthy()
        };
        assert_eq!(sm.step(&e), None, "no walking onto a stale map");
    }

    #[test]
    fn nonfinite_operator_command_stops_walking() {
        let mut sm = machine_in(Mode::Walking, options(true, true, StaleMapAction::Damp));
        let t = sm
            .step(&Events {
                faults: fault::NONFINITE_OPERATOR,
                ..healthy()
            })
            .unwrap();
        assert_eq!(
            (t.to, t.reason),
            (Mode::Standing, TransitionReason::OperatorFault)
        );
        let e = Events {
            faults: fault::NONFINITE_OPERATOR,
            stand_complete: true,
            ..healthy()
        };
        assert_eq!(sm.step(&e), None, "and auto-walk waits for a clean command");
    }

    #[test]
    fn a_silent_operator_stops_walking_and_keeps_auto_walk_waiting() {
        let mut sm = machine_in(Mode::Walking, options(true, true, StaleMapAction::Damp));
        let silent = Events {
            faults: fault::OPERATOR_TIMEOUT,
            stand_complete: true,
            ..healthy()
        };
        let t = sm.step(&silent).unwrap();
        assert_eq!(
            (t.from, t.to, t.reason, t.faults),
            (
                Mode::Walking,
                Mode::Standing,
                TransitionReason::OperatorTimeout,
                fault::OPERATOR_TIMEOUT
            )
        );
        assert_eq!(
            sm.step(&silent),
            None,
            "no auto-walk while the operator is silent"
        );
        let t = sm
            .step(&Events {
                stand_complete: true,
                ..healthy()
            })
            .unwrap();
        assert_eq!(t.to, Mode::Walking, "walks again once the operator is back");
    }

    #[test]
    fn clamp_counters_never_change_the_mode() {
        for mode in ALL_MODES {
            let mut sm = machine_in(mode, options(false, false, StaleMapAction::Damp));
            let e = Events {
                faults: fault::TARGET_CLAMPED | fault::TORQUE_CLAMPED | fault::BAD_REQUEST,
                stand_complete: true,
                ..healthy()
            };
            assert_eq!(sm.step(&e), None, "{mode:?}");
        }
    }

    #[test]
    fn damping_recovers_only_on_start_with_a_healthy_robot() {
        let mut sm = machine_in(Mode::Damping, options(true, true, StaleMapAction::Stand));
        let start = Events {
            request: OperatorRequest::Start,
            ..healthy()
        };
        assert_eq!(
            sm.step(&Events {
                faults: fault::STATE_TIMEOUT,
                ..start
            }),
            None
        );
        assert_eq!(
            sm.step(&Events {
                robot_present: false,
                ..start
            }),
            None
        );
        let t = sm.step(&start).unwrap();
        assert_eq!(
            (t.from, t.to, t.reason),
            (
                Mode::Damping,
                Mode::Standing,
                TransitionReason::OperatorStart
            )
        );
    }

    #[test]
    fn fault_names_cover_every_bit() {
        let all = fault::NAMES.iter().fold(0, |acc, (bit, _)| acc | bit);
        assert_eq!(fault::names(all).count(), fault::NAMES.len());
        assert_eq!(
            fault::names(fault::ATTITUDE | fault::MAP_STALE).collect::<Vec<_>>(),
            ["attitude", "map_stale"]
        );
        for m in ALL_MODES {
            assert_eq!(Mode::from_u32(m as u32), Some(m));
        }
    }
}
