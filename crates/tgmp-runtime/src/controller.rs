//! One control tick, as pure code: the latest inputs in, a checked motor command out.
//!
//! The loop (and the replay tool) feed each received message to [`Controller::on_state`],
//! [`Controller::on_map`] or [`Controller::on_operator`] with its receive time, then call
//! [`Controller::tick`] at the policy rate. The controller owns every buffer it needs from
//! construction on; a tick allocates nothing (with the native executor; tract allocates inside
//! its own inference).
//! Given the same calls with the same arguments it produces the same commands bit for bit.

use std::time::Instant;

use tgmp_core::obs::{
    COMMAND_DIM, FrameInputs, NUM_ACTIONS, NUM_MOTORS, ObsError, ObservationBuilder, PROPRIO_DIM,
    SCAN_LEN,
};
use tgmp_core::scan::ScanError;

use crate::config::RuntimeConfig;
use crate::contract::PolicyContract;
use crate::msg::{
    ElevationMap, MotorMode, OperatorCommand, OperatorRequest, RobotCommand, RobotState,
    RuntimeStatus,
};
use crate::nonfinite::Float;
use crate::policy::{Policy, PolicyRunError};
use crate::robot::RobotLimits;
use crate::safety::{self, ClampOptions};
use crate::state_machine::{Events, Mode, StateMachine, StateMachineOptions, Transition, fault};
use crate::terrain_input::{TerrainInput, yaw_of};

/// Nanoseconds per second.
const NS_PER_S: f64 = 1e9;

/// Errors building a controller from a contract.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    /// The contract's observation scales are invalid for `tgmp_core::obs::ObservationBuilder`.
    #[error("invalid observation settings: {0}")]
    Observation(#[from] ObsError),
    /// The contract's height-scan pattern is invalid for `tgmp_core::scan::HeightScanner`.
    #[error("invalid height-scan pattern: {0}")]
    Scan(#[from] ScanError),
}

/// Something that maps policy inputs to an action: the [`Policy`], or a stand-in in tests.
pub trait ActionSource {
    /// Evaluates one observation into `action`.
    ///
    /// # Errors
    /// [`PolicyRunError`] when evaluation fails.
    fn act(
        &mut self,
        proprio: &[f32; PROPRIO_DIM],
        height_scan: &[f32; SCAN_LEN],
        action: &mut [f32; NUM_ACTIONS],
    ) -> Result<(), PolicyRunError>;
}

impl ActionSource for Policy {
    fn act(
        &mut self,
        proprio: &[f32; PROPRIO_DIM],
        height_scan: &[f32; SCAN_LEN],
        action: &mut [f32; NUM_ACTIONS],
    ) -> Result<(), PolicyRunError> {
        self.run(proprio, height_scan, action)
    }
}

/// The policy's inputs and output of one tick (logged in the tick record, `crate::log::json`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "ipc", derive(schemars::JsonSchema))]
pub struct PolicyIo {
    /// `proprio` (425).
    #[serde(with = "Float::<[f32; PROPRIO_DIM]>")]
    pub proprio: [f32; PROPRIO_DIM],
    /// `height_scan` (63).
    #[serde(with = "Float::<[f32; SCAN_LEN]>")]
    pub height_scan: [f32; SCAN_LEN],
    /// The raw `action` (26) as the network returned it.
    #[serde(with = "Float::<[f32; NUM_ACTIONS]>")]
    pub action: [f32; NUM_ACTIONS],
}

impl Default for PolicyIo {
    fn default() -> Self {
        Self {
            proprio: [0.0; PROPRIO_DIM],
            height_scan: [0.0; SCAN_LEN],
            action: [0.0; NUM_ACTIONS],
        }
    }
}

/// Time spent in the stages of one tick, ns (zero for a stage that did not run).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StageTimes {
    /// Sampling the 9 x 7 height scan from the elevation map.
    pub patch_ns: u64,
    /// Building the observation (history, scales, clips) and converting it for the network.
    pub observation_ns: u64,
    /// The policy network.
    pub inference_ns: u64,
    /// Everything else: fault checks, state machine, command and its clamps.
    pub safety_ns: u64,
}

/// What one tick produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutput<'a> {
    /// The command to send.
    pub command: &'a RobotCommand,
    /// The status after the tick.
    pub status: &'a RuntimeStatus,
    /// The transition taken this tick (at most two happen, e.g. walking then a policy fault:
    /// the last one is reported here, every one in `status`).
    pub transitions: [Option<Transition>; 2],
    /// The policy's inputs and output when it ran this tick.
    pub policy_io: Option<&'a PolicyIo>,
    /// Where the tick's time went.
    pub stages: StageTimes,
}

/// Settings the controller takes from the config and the contract.
#[derive(Debug, Clone, PartialEq)]
struct Settings {
    q0: [f64; NUM_ACTIONS],
    head_target: [f64; NUM_MOTORS - NUM_ACTIONS],
    kp: [f64; NUM_MOTORS],
    kd: [f64; NUM_MOTORS],
    action_scale: f64,
    action_clip: f32,
    damping_kd: f64,
    stand_duration_s: f64,
    state_timeout_ns: u64,
    map_timeout_ns: u64,
    operator_timeout_ns: u64,
    max_missed_deadlines: u32,
    max_tilt: f64,
    max_velocity: [f64; COMMAND_DIM],
    clamp: ClampOptions,
}

/// The control pipeline: observation, height scan, policy, state machine and safety.
#[derive(Debug)]
pub struct Controller<P> {
    settings: Settings,
    limits: RobotLimits,
    policy: P,
    machine: StateMachine,
    obs: ObservationBuilder,
    reset_history: bool,
    proprio64: [f64; PROPRIO_DIM],
    raw_scan: [f64; SCAN_LEN],
    scan64: [f64; SCAN_LEN],
    last_action64: [f64; NUM_ACTIONS],
    terrain: TerrainInput,
    state: RobotState,
    state_received_ns: Option<u64>,
    state_fault: bool,
    velocity: [f64; COMMAND_DIM],
    operator_received_ns: Option<u64>,
    operator_fault: bool,
    missed_deadlines: u32,
    pending_request: OperatorRequest,
    bad_request: bool,
    stand_from: [f64; NUM_ACTIONS],
    stand_elapsed_s: f64,
    last_action: [f32; NUM_ACTIONS],
    io: PolicyIo,
    stages: StageTimes,
    command: RobotCommand,
    status: RuntimeStatus,
}

impl<P: ActionSource> Controller<P> {
    /// A controller in `WaitForRobot` for a contract already checked against `limits` and
    /// `config` (see [`PolicyContract::check`]).
    ///
    /// # Errors
    /// [`ControllerError`] when the contract's observation or scan settings are rejected by the
    /// shared builders (never for a contract that passed [`PolicyContract::validate`]). The head
    /// is held at [`PolicyContract::head_target`], which the check keeps inside the head limits.
    pub fn new(
        config: &RuntimeConfig,
        contract: &PolicyContract,
        limits: RobotLimits,
        policy: P,
    ) -> Result<Self, ControllerError> {
        let mut q0 = [0.0; NUM_ACTIONS];
        q0.copy_from_slice(&contract.q0[..NUM_ACTIONS]);
        let mut kp = [config.gains.head_kp; NUM_MOTORS];
        let mut kd = [config.gains.head_kd; NUM_MOTORS];
        kp[..NUM_ACTIONS].copy_from_slice(&contract.kp[..NUM_ACTIONS]);
        kd[..NUM_ACTIONS].copy_from_slice(&contract.kd[..NUM_ACTIONS]);
        let settings = Settings {
            q0,
            head_target: contract.head_target(),
            kp,
            kd,
            action_scale: contract.action_scale,
            action_clip: contract.action_clip as f32,
            damping_kd: config.gains.damping_kd,
            stand_duration_s: config.gains.stand_duration_s,
            state_timeout_ns: (config.safety.state_timeout_s * NS_PER_S) as u64,
            map_timeout_ns: (config.safety.map_timeout_s * NS_PER_S) as u64,
            operator_timeout_ns: (config.safety.operator_timeout_s * NS_PER_S) as u64,
            max_missed_deadlines: config.safety.max_missed_deadlines,
            max_tilt: config.safety.max_tilt_rad,
            max_velocity: config.safety.max_velocity_command,
            clamp: ClampOptions {
                margin: config.safety.joint_limit_margin_rad,
                effort_fraction: config.safety.effort_limit_fraction,
            },
        };
        Ok(Self {
            settings,
            limits,
            policy,
            machine: StateMachine::new(StateMachineOptions {
                auto_stand: config.gains.auto_stand,
                auto_walk: config.gains.auto_walk,
                stale_map_action: config.safety.stale_map_action,
            }),
            obs: ObservationBuilder::new(contract.obs_config(), 1)?,
            reset_history: true,
            proprio64: [0.0; PROPRIO_DIM],
            raw_scan: [0.0; SCAN_LEN],
            scan64: [0.0; SCAN_LEN],
            last_action64: [0.0; NUM_ACTIONS],
            terrain: TerrainInput::new(&contract.height_scan)?,
            state: RobotState::default(),
            state_received_ns: None,
            state_fault: false,
            velocity: [0.0; COMMAND_DIM],
            operator_received_ns: None,
            operator_fault: false,
            missed_deadlines: 0,
            pending_request: OperatorRequest::None,
            bad_request: false,
            stand_from: q0,
            stand_elapsed_s: 0.0,
            last_action: [0.0; NUM_ACTIONS],
            io: PolicyIo::default(),
            stages: StageTimes::default(),
            command: RobotCommand::default(),
            status: RuntimeStatus::default(),
        })
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.machine.mode()
    }

    /// The latest status.
    pub fn status(&self) -> &RuntimeStatus {
        &self.status
    }

    /// Records log drops reported by the logger (published in the status).
    pub fn set_log_drops(&mut self, drops: u64) {
        self.status.log_drops = drops;
    }

    /// Records the loop's timing of the previous tick (published in the status): its duration
    /// and whether its command went out more than one period after its scheduled time.
    /// `safety.max-missed-deadlines` consecutive misses raise `DEADLINE_MISSED` at the next tick.
    pub fn record_timing(&mut self, tick_ns: u64, deadline_missed: bool) {
        self.status.last_tick_ns = tick_ns;
        self.status.max_tick_ns = self.status.max_tick_ns.max(tick_ns);
        self.status.deadline_misses += u64::from(deadline_missed);
        self.missed_deadlines = if deadline_missed {
            self.missed_deadlines.saturating_add(1)
        } else {
            0
        };
    }

    /// The command to send when the runtime stops: damping at the latest measured pose.
    pub fn shutdown_command(&mut self, now_ns: u64) -> RobotCommand {
        self.command = safety::damping_command(
            &self.state.q,
            self.settings.damping_kd,
            now_ns,
            self.command.sequence + 1,
        );
        self.command
    }

    /// Takes a robot state received at `now_ns`. A state with a NaN or infinity raises the
    /// `NONFINITE_STATE` fault and is not used. A state whose `sequence` or `time_ns` does not
    /// advance past the last used one (a driver repeating one state, or restarted) is ignored.
    /// The watchdog is fed only by fresh finite states.
    pub fn on_state(&mut self, state: &RobotState, now_ns: u64) {
        let fresh = self.state_received_ns.is_none()
            || (state.sequence > self.state.sequence && state.time_ns > self.state.time_ns);
        if !fresh {
            return;
        }
        if safety::state_is_finite(state) {
            self.state = *state;
            self.state_received_ns = Some(now_ns);
            self.state_fault = false;
        } else {
            self.state_fault = true;
        }
    }

    /// Takes an elevation map received at `now_ns` (filled here, once). An invalid map is
    /// ignored, so the previous one ages towards the stale-map fault.
    pub fn on_map(&mut self, map: &ElevationMap, now_ns: u64) {
        self.terrain.update(map, now_ns);
    }

    /// Takes an operator command received at `now_ns`. A non-finite velocity raises
    /// `NONFINITE_OPERATOR` and zeroes the command; an unknown request raises `BAD_REQUEST` and
    /// is ignored. Once a command has been received, `safety.operator-timeout-s` without another
    /// one raises `OPERATOR_TIMEOUT` and zeroes the velocity command.
    pub fn on_operator(&mut self, command: &OperatorCommand, now_ns: u64) {
        self.operator_received_ns = Some(now_ns);
        if safety::operator_is_finite(command) {
            self.operator_fault = false;
            for k in 0..COMMAND_DIM {
                let m = self.settings.max_velocity[k];
                self.velocity[k] = command.velocity[k].clamp(-m, m);
            }
        } else {
            self.operator_fault = true;
            self.velocity = [0.0; COMMAND_DIM];
        }
        match OperatorRequest::from_u32(command.request) {
            Some(OperatorRequest::None) => {}
            Some(request) => self.pending_request = request,
            None => self.bad_request = true,
        }
    }

    /// Runs one tick at `now_ns` (the runtime's monotonic clock).
    pub fn tick(&mut self, now_ns: u64, dt_s: f64) -> TickOutput<'_> {
        let start = Instant::now();
        self.stages = StageTimes::default();
        let mut faults = 0;
        let robot_present = match self.state_received_ns {
            Some(t) if now_ns.saturating_sub(t) <= self.settings.state_timeout_ns => true,
            Some(_) => {
                faults |= fault::STATE_TIMEOUT;
                false
            }
            None => false,
        };
        if self.state_fault {
            faults |= fault::NONFINITE_STATE;
        }
        if robot_present && safety::tilt(&self.state.base_quat) > self.settings.max_tilt {
            faults |= fault::ATTITUDE;
        }
        if self.operator_fault {
            faults |= fault::NONFINITE_OPERATOR;
        }
        if self
            .operator_received_ns
            .is_some_and(|t| now_ns.saturating_sub(t) > self.settings.operator_timeout_ns)
        {
            faults |= fault::OPERATOR_TIMEOUT;
            self.velocity = [0.0; COMMAND_DIM];
        }
        if self.missed_deadlines >= self.settings.max_missed_deadlines {
            faults |= fault::DEADLINE_MISSED;
        }
        if std::mem::take(&mut self.bad_request) {
            faults |= fault::BAD_REQUEST;
        }
        match self.terrain.received_ns() {
            Some(t) if now_ns.saturating_sub(t) <= self.settings.map_timeout_ns => {}
            _ => faults |= fault::MAP_STALE,
        }
        let patch_start = Instant::now();
        let scan_known = self.state.has_base_estimate == 1
            && self.terrain.sample(
                &self.state.base_pos,
                yaw_of(&self.state.base_quat),
                &mut self.raw_scan,
            );
        self.stages.patch_ns = elapsed_ns(patch_start);
        if !scan_known {
            faults |= fault::MAP_UNKNOWN;
        }
        if self.machine.mode() == Mode::Standing {
            self.stand_elapsed_s += dt_s;
        }
        let events = Events {
            robot_present,
            faults,
            request: std::mem::take(&mut self.pending_request),
            stand_complete: self.stand_elapsed_s >= self.settings.stand_duration_s,
        };
        let mut transitions = [self.machine.step(&events), None];
        if let Some(t) = transitions[0] {
            self.enter(t);
        }

        let mut ran_policy = false;
        if self.machine.mode() == Mode::Walking {
            match self.run_policy() {
                Ok(()) => ran_policy = true,
                Err(bit) => {
                    faults |= bit;
                    let after = Events {
                        faults,
                        request: OperatorRequest::None,
                        ..events
                    };
                    transitions[1] = self.machine.step(&after);
                    if let Some(t) = transitions[1] {
                        self.enter(t);
                    }
                }
            }
        }
        faults |= self.write_command(now_ns);
        self.finish_status(now_ns, faults);
        let st = &mut self.stages;
        st.safety_ns =
            elapsed_ns(start).saturating_sub(st.patch_ns + st.observation_ns + st.inference_ns);
        TickOutput {
            command: &self.command,
            status: &self.status,
            transitions,
            policy_io: ran_policy.then_some(&self.io),
            stages: self.stages,
        }
    }

    fn enter(&mut self, t: Transition) {
        match t.to {
            Mode::Standing => {
                self.stand_from
                    .copy_from_slice(&self.state.q[..NUM_ACTIONS]);
                self.stand_elapsed_s = 0.0;
            }
            Mode::Walking => {
                self.reset_history = true;
                self.last_action = [0.0; NUM_ACTIONS];
                self.last_action64 = [0.0; NUM_ACTIONS];
            }
            Mode::WaitForRobot | Mode::Damping => {}
        }
        self.status.previous_mode = t.from as u32;
        self.status.last_reason = t.reason as u32;
        self.status.transitions += 1;
    }

    /// Builds the observation (with `tgmp_core::obs::ObservationBuilder`, as in training) and
    /// runs the policy; on failure returns the fault bit.
    fn run_policy(&mut self) -> Result<(), u64> {
        let obs_start = Instant::now();
        let gravity = safety::projected_gravity(&self.state.base_quat);
        let frame = FrameInputs {
            base_ang_vel: &self.state.gyro,
            projected_gravity: &gravity,
            q: &self.state.q[..NUM_ACTIONS],
            qdot: &self.state.qdot[..NUM_ACTIONS],
            last_action: &self.last_action64,
        };
        let obs_fault = |_| fault::NONFINITE_STATE;
        // The first policy tick fills the history and starts the gait clock at phase 0, as the
        // training environment's first observation of an episode; later ticks push a frame.
        if std::mem::take(&mut self.reset_history) {
            self.obs.reset(&[0], &frame).map_err(obs_fault)?;
        } else {
            self.obs.push(&frame).map_err(obs_fault)?;
        }
        self.obs
            .write_proprio(&self.velocity, &mut self.proprio64)
            .map_err(obs_fault)?;
        self.obs
            .write_height_scan(&self.raw_scan, &mut self.scan64)
            .map_err(|_| fault::MAP_UNKNOWN)?;
        for (d, s) in self.io.proprio.iter_mut().zip(&self.proprio64) {
            *d = *s as f32;
        }
        for (d, s) in self.io.height_scan.iter_mut().zip(&self.scan64) {
            *d = *s as f32;
        }
        let inference_start = Instant::now();
        self.stages.observation_ns = inference_start.duration_since(obs_start).as_nanos() as u64;
        let result = self
            .policy
            .act(&self.io.proprio, &self.io.height_scan, &mut self.io.action);
        self.stages.inference_ns = elapsed_ns(inference_start);
        result.map_err(|_| fault::POLICY_ERROR)?;
        if !self.io.action.iter().all(|a| a.is_finite()) {
            return Err(fault::NONFINITE_ACTION);
        }
        let clip = self.settings.action_clip;
        for ((last, last64), &a) in self
            .last_action
            .iter_mut()
            .zip(&mut self.last_action64)
            .zip(&self.io.action)
        {
            *last = a.clamp(-clip, clip);
            *last64 = f64::from(*last);
        }
        Ok(())
    }

    /// Fills the command for the current mode; returns the clamp fault bits.
    fn write_command(&mut self, now_ns: u64) -> u64 {
        let s = &self.settings;
        let c = &mut self.command;
        c.time_ns = now_ns;
        c.sequence += 1;
        c.qdot_target = [0.0; NUM_MOTORS];
        c.tau_ff = [0.0; NUM_MOTORS];
        let mode = self.machine.mode();
        match mode {
            Mode::WaitForRobot => {
                c.mode = MotorMode::Passive as u32;
                c.q_target = [0.0; NUM_MOTORS];
                c.kp = [0.0; NUM_MOTORS];
                c.kd = [0.0; NUM_MOTORS];
                return 0;
            }
            Mode::Damping => {
                c.mode = MotorMode::Damping as u32;
                c.q_target = self.state.q;
                c.kp = [0.0; NUM_MOTORS];
                c.kd = [s.damping_kd; NUM_MOTORS];
                return 0;
            }
            Mode::Standing => {
                let alpha = (self.stand_elapsed_s / s.stand_duration_s).min(1.0);
                for i in 0..NUM_ACTIONS {
                    c.q_target[i] = self.stand_from[i] + alpha * (s.q0[i] - self.stand_from[i]);
                }
            }
            Mode::Walking => {
                for i in 0..NUM_ACTIONS {
                    c.q_target[i] = s.q0[i] + s.action_scale * f64::from(self.last_action[i]);
                }
            }
        }
        c.q_target[NUM_ACTIONS..].copy_from_slice(&s.head_target);
        c.mode = MotorMode::Position as u32;
        c.kp = s.kp;
        c.kd = s.kd;
        let count = safety::clamp_targets(
            &mut c.q_target,
            &self.state,
            &s.kp,
            &s.kd,
            self.limits.motors(),
            s.clamp,
        );
        self.status.clamped_targets += u64::from(count.position);
        self.status.clamped_torques += u64::from(count.torque);
        let mut bits = 0;
        if count.position > 0 {
            bits |= fault::TARGET_CLAMPED;
        }
        if count.torque > 0 {
            bits |= fault::TORQUE_CLAMPED;
        }
        bits
    }

    fn finish_status(&mut self, now_ns: u64, faults: u64) {
        let st = &mut self.status;
        st.time_ns = now_ns;
        st.sequence += 1;
        st.tick += 1;
        st.mode = self.machine.mode() as u32;
        st.active_faults = faults;
        st.seen_faults |= faults;
    }
}

fn elapsed_ns(since: Instant) -> u64 {
    since.elapsed().as_nanos() as u64
}

#[cfg(test)]
mod tests;
