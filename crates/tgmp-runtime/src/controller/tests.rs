use super::*;
use crate::config::StaleMapAction;
use crate::robot::tests::kuavo_limits;
use crate::state_machine::TransitionReason;

/// A stand-in policy: returns `action` (and counts its calls).
struct Fixed {
    action: [f32; NUM_ACTIONS],
    calls: usize,
}

impl ActionSource for Fixed {
    fn act(
        &mut self,
        proprio: &[f32; PROPRIO_DIM],
        _scan: &[f32; SCAN_LEN],
        action: &mut [f32; NUM_ACTIONS],
    ) -> Result<(), PolicyRunError> {
        assert!(proprio.iter().all(|v| v.is_finite()));
        self.calls += 1;
        *action = self.action;
        Ok(())
    }
}

const DT: f64 = 0.02;
const DT_NS: u64 = 20_000_000;

fn config(auto_walk: bool, stale: StaleMapAction) -> RuntimeConfig {
    let mut c = RuntimeConfig::default();
    c.gains.auto_walk = auto_walk;
    c.gains.stand_duration_s = 0.1;
    c.safety.stale_map_action = stale;
    c
}

fn contract() -> PolicyContract {
    PolicyContract::kuavo_default(vec![80.0; 26], vec![2.0; 26], 0.25)
}

fn controller(cfg: &RuntimeConfig, action: [f32; NUM_ACTIONS]) -> Controller<Fixed> {
    let c = contract();
    let limits = kuavo_limits();
    c.check(&limits, &cfg.deployment()).unwrap();
    Controller::new(cfg, &c, limits, Fixed { action, calls: 0 }).unwrap()
}

fn state(t: u64) -> RobotState {
    let mut s = RobotState {
        time_ns: t,
        sequence: t,
        has_base_estimate: 1,
        base_pos: [0.0, 0.0, 0.85],
        ..RobotState::default()
    };
    // Knees bent a little so the pose is inside the limits.
    s.q[3] = 0.3;
    s.q[9] = 0.3;
    s
}

fn flat_map() -> Box<ElevationMap> {
    let mut m = ElevationMap::zeroed_box();
    m.origin = [-2.0, -2.0];
    m.resolution = 0.05;
    m.rows = 80;
    m.cols = 80;
    m
}

/// Feeds a state and a map every tick for `ticks` ticks from `t0`; returns the last time.
fn run(ctl: &mut Controller<Fixed>, t0: u64, ticks: u64) -> u64 {
    let mut t = t0;
    for _ in 0..ticks {
        t += DT_NS;
        ctl.on_state(&state(t), t);
        ctl.on_map(&flat_map(), t);
        ctl.tick(t, DT);
    }
    t
}

#[test]
fn waits_stands_up_then_walks() {
    let cfg = config(true, StaleMapAction::Stand);
    let mut ctl = controller(&cfg, [0.4; NUM_ACTIONS]);
    let out = ctl.tick(DT_NS, DT);
    assert_eq!(out.command.mode, MotorMode::Passive as u32);
    assert_eq!(out.command.kp, [0.0; NUM_MOTORS]);
    assert!(out.policy_io.is_none());

    // First state: standing, interpolating from the measured pose.
    let t = 2 * DT_NS;
    ctl.on_state(&state(t), t);
    ctl.on_map(&flat_map(), t);
    let out = *ctl.tick(t, DT).command;
    assert_eq!(ctl.mode(), Mode::Standing);
    let q0 = tgmp_core::kuavo::DEFAULT_Q0;
    // Elapsed is 0 at the first standing tick: the target is the measured pose.
    assert_eq!(out.q_target[3], 0.3);
    assert_eq!(out.mode, MotorMode::Position as u32);
    let mid = {
        let t = t + DT_NS;
        ctl.on_state(&state(t), t);
        ctl.tick(t, DT).command.q_target[3]
    };
    let expected = 0.3 + 0.2 * (q0[3] - 0.3);
    assert!((mid - expected).abs() < 1e-12, "{mid} vs {expected}");

    // Standing completes after 0.1 s, then auto-walk runs the policy.
    let t = run(&mut ctl, t + DT_NS, 5);
    assert_eq!(ctl.mode(), Mode::Walking);
    let t = run(&mut ctl, t, 1);
    let out = ctl.tick(t, DT);
    let io = out.policy_io.expect("the policy ran");
    assert_eq!(io.action, [0.4; NUM_ACTIONS]);
    let limits = kuavo_limits();
    for (i, lim) in limits.motors()[..NUM_ACTIONS].iter().enumerate() {
        let want = (q0[i] + 0.25 * f64::from(0.4f32)).clamp(lim.lower, lim.upper);
        let got = out.command.q_target[i];
        assert!(
            got == want || out.status.clamped_torques > 0,
            "joint {i}: {got} vs {want}"
        );
    }
    assert_eq!(
        out.command.q_target[26..],
        [0.0, tgmp_core::kuavo::DEFAULT_HEAD_PITCH]
    );
    assert_eq!(out.command.kp[0], 80.0);
    assert_eq!(out.command.kp[27], cfg.gains.head_kp);
    assert!(out.status.transitions >= 2);
}

fn walking(cfg: &RuntimeConfig, action: [f32; NUM_ACTIONS]) -> (Controller<Fixed>, u64) {
    let mut ctl = controller(cfg, action);
    let t = run(&mut ctl, 0, 10);
    assert_eq!(ctl.mode(), Mode::Walking);
    (ctl, t)
}

#[test]
fn watchdog_damps_within_the_deadline() {
    let cfg = config(true, StaleMapAction::Stand);
    let (mut ctl, last_state) = walking(&cfg, [0.0; NUM_ACTIONS]);
    let timeout = (cfg.safety.state_timeout_s * 1e9) as u64;
    let mut t = last_state;
    loop {
        t += DT_NS / 4;
        ctl.on_map(&flat_map(), t);
        let out = ctl.tick(t, DT / 4.0);
        if out.command.mode == MotorMode::Damping as u32 {
            assert!(out.status.active_faults & fault::STATE_TIMEOUT != 0);
            assert_eq!(out.command.kp, [0.0; NUM_MOTORS]);
            assert_eq!(out.command.kd, [cfg.gains.damping_kd; NUM_MOTORS]);
            break;
        }
        assert!(
            t - last_state <= timeout,
            "still not damping after {} ns",
            t - last_state
        );
    }
    assert!(t - last_state > timeout);
    // Latched: new states do not leave damping without an operator Start.
    let t = run(&mut ctl, t, 5);
    assert_eq!(ctl.mode(), Mode::Damping);
    let start = OperatorCommand {
        request: OperatorRequest::Start as u32,
        ..OperatorCommand::default()
    };
    ctl.on_operator(&start, t);
    run(&mut ctl, t, 1);
    assert_eq!(ctl.mode(), Mode::Standing);
}

#[test]
fn nan_state_damps_and_is_never_forwarded() {
    let cfg = config(true, StaleMapAction::Stand);
    let (mut ctl, t) = walking(&cfg, [0.1; NUM_ACTIONS]);
    let mut bad = state(t + DT_NS);
    bad.q[5] = f64::NAN;
    ctl.on_state(&bad, t + DT_NS);
    let out = ctl.tick(t + DT_NS, DT);
    assert_eq!(out.command.mode, MotorMode::Damping as u32);
    assert!(out.status.active_faults & fault::NONFINITE_STATE != 0);
    assert!(out.command.q_target.iter().all(|v| v.is_finite()));
}

#[test]
fn nan_action_damps_in_the_same_tick() {
    let cfg = config(true, StaleMapAction::Stand);
    let mut action = [0.0; NUM_ACTIONS];
    action[7] = f32::NAN;
    let mut ctl = controller(&cfg, action);
    let mut t = 0;
    let mut damped = None;
    for _ in 0..20 {
        t += DT_NS;
        ctl.on_state(&state(t), t);
        ctl.on_map(&flat_map(), t);
        let out = ctl.tick(t, DT);
        assert!(out.command.q_target.iter().all(|v| v.is_finite()));
        assert_ne!(out.command.mode, MotorMode::Position as u32 + 10);
        if out.status.active_faults & fault::NONFINITE_ACTION != 0 {
            assert_eq!(out.command.mode, MotorMode::Damping as u32);
            let [a, b] = out.transitions;
            assert_eq!(a.map(|t| t.to), Some(Mode::Walking));
            assert_eq!(b.map(|t| t.to), Some(Mode::Damping));
            assert!(out.policy_io.is_none());
            damped = Some(t);
            break;
        }
    }
    assert!(damped.is_some(), "the NaN action never raised a fault");
    assert_eq!(ctl.policy.calls, 1);
}

#[test]
fn stale_map_follows_the_configured_action() {
    for (action, mode) in [
        (StaleMapAction::Stand, Mode::Standing),
        (StaleMapAction::Damp, Mode::Damping),
    ] {
        let cfg = config(true, action);
        let (mut ctl, mut t) = walking(&cfg, [0.0; NUM_ACTIONS]);
        let map_timeout = (cfg.safety.map_timeout_s * 1e9) as u64;
        let last_map = t;
        while ctl.mode() == Mode::Walking {
            t += DT_NS;
            ctl.on_state(&state(t), t);
            ctl.tick(t, DT);
        }
        assert_eq!(ctl.mode(), mode);
        assert!(t - last_map > map_timeout && t - last_map <= map_timeout + DT_NS);
        assert!(ctl.status().active_faults & fault::MAP_STALE != 0);
    }
}

#[test]
fn unknown_cells_under_the_scan_are_a_map_fault() {
    let cfg = config(true, StaleMapAction::Stand);
    let (mut ctl, t) = walking(&cfg, [0.0; NUM_ACTIONS]);
    let mut map = flat_map();
    map.heights[..80 * 80].fill(f32::NAN);
    ctl.on_state(&state(t + DT_NS), t + DT_NS);
    ctl.on_map(&map, t + DT_NS);
    let out = ctl.tick(t + DT_NS, DT);
    assert!(out.status.active_faults & fault::MAP_UNKNOWN != 0);
    assert_eq!(ctl.mode(), Mode::Standing);
}

#[test]
fn attitude_beyond_the_limit_damps() {
    let cfg = config(true, StaleMapAction::Stand);
    let (mut ctl, t) = walking(&cfg, [0.0; NUM_ACTIONS]);
    let mut s = state(t + DT_NS);
    let a = cfg.safety.max_tilt_rad + 0.05;
    s.base_quat = [(a / 2.0).cos(), (a / 2.0).sin(), 0.0, 0.0];
    ctl.on_state(&s, t + DT_NS);
    ctl.on_map(&flat_map(), t + DT_NS);
    let out = ctl.tick(t + DT_NS, DT);
    assert!(out.status.active_faults & fault::ATTITUDE != 0);
    assert_eq!(out.command.mode, MotorMode::Damping as u32);
}

#[test]
fn large_actions_are_clamped_and_counted() {
    let cfg = config(true, StaleMapAction::Stand);
    let (mut ctl, t) = walking(&cfg, [50.0; NUM_ACTIONS]);
    let t = run(&mut ctl, t, 1);
    let out = ctl.tick(t, DT);
    assert!(out.status.clamped_targets > 0 && out.status.clamped_torques > 0);
    assert!(out.status.active_faults & (fault::TARGET_CLAMPED | fault::TORQUE_CLAMPED) != 0);
    let limits = kuavo_limits();
    for (i, lim) in limits.motors().iter().enumerate() {
        let q = out.command.q_target[i];
        assert!(q >= lim.lower && q <= lim.upper, "joint {i}: {q}");
    }
    assert_eq!(ctl.mode(), Mode::Walking, "clamping is not a mode change");
}

#[test]
fn operator_commands_and_requests() {
    let cfg = config(false, StaleMapAction::Stand);
    let mut ctl = controller(&cfg, [0.0; NUM_ACTIONS]);
    let t = run(&mut ctl, 0, 10);
    assert_eq!(ctl.mode(), Mode::Standing, "no auto-walk");
    let cmd = OperatorCommand {
        velocity: [5.0, 0.1, -0.2],
        request: OperatorRequest::Start as u32,
        ..OperatorCommand::default()
    };
    ctl.on_operator(&cmd, t);
    let t = run(&mut ctl, t, 1);
    assert_eq!(ctl.mode(), Mode::Walking);
    let out = ctl.tick(t + 1, DT);
    let io = out.policy_io.unwrap();
    // The command is clamped to max-velocity-command (1.0 for v_x), then scaled by the
    // contract's command scale.
    let scale = contract().observation.command_scale;
    let expected = [1.0 * scale[0], 0.1 * scale[1], -0.2 * scale[2]].map(|v| v as f32);
    assert_eq!(&io.proprio[420..423], &expected);
    let bad = OperatorCommand {
        velocity: [f64::NAN, 0.0, 0.0],
        request: 99,
        ..OperatorCommand::default()
    };
    ctl.on_operator(&bad, t + 2);
    let out = ctl.tick(t + 2, DT);
    assert!(out.status.active_faults & fault::NONFINITE_OPERATOR != 0);
    assert!(out.status.active_faults & fault::BAD_REQUEST != 0);
    assert_eq!(ctl.mode(), Mode::Standing);
}

#[test]
fn identical_inputs_give_identical_commands() {
    let cfg = config(true, StaleMapAction::Stand);
    let mut a = controller(&cfg, [0.3; NUM_ACTIONS]);
    let mut b = controller(&cfg, [0.3; NUM_ACTIONS]);
    let mut t = 0;
    for k in 0..40u64 {
        t += DT_NS;
        let mut s = state(t);
        s.q[0] = 0.001 * k as f64;
        s.gyro = [0.01 * k as f64, 0.0, -0.02];
        for c in [&mut a, &mut b] {
            c.on_state(&s, t);
            c.on_map(&flat_map(), t);
        }
        let ca = *a.tick(t, DT).command;
        let cb = *b.tick(t, DT).command;
        assert_eq!(ca.q_target.map(f64::to_bits), cb.q_target.map(f64::to_bits));
    }
}

#[test]
fn the_head_is_held_at_the_contracts_pitch() {
    let cfg = config(false, StaleMapAction::Stand);
    let limits = kuavo_limits();
    for pitch in [0.0, 0.3] {
        let mut c = contract();
        c.head_pitch = pitch;
        c.check(&limits, &cfg.deployment()).unwrap();
        let fixed = Fixed {
            action: [0.0; NUM_ACTIONS],
            calls: 0,
        };
        let mut ctl = Controller::new(&cfg, &c, limits.clone(), fixed).unwrap();
        let t = DT_NS;
        ctl.on_state(&state(t), t);
        ctl.on_map(&flat_map(), t);
        let out = *ctl.tick(t, DT).command;
        assert_eq!(ctl.mode(), Mode::Standing);
        assert_eq!(out.q_target[NUM_ACTIONS..], [0.0, pitch]);
    }
}

#[test]
fn a_silent_operator_zeroes_the_velocity_and_stands() {
    let cfg = config(true, StaleMapAction::Stand);
    let (mut ctl, t) = walking(&cfg, [0.0; NUM_ACTIONS]);
    let cmd = OperatorCommand {
        velocity: [0.5, 0.0, 0.0],
        ..OperatorCommand::default()
    };
    ctl.on_operator(&cmd, t);
    let timeout = (cfg.safety.operator_timeout_s * 1e9) as u64;
    let mut now = t;
    while ctl.mode() == Mode::Walking {
        now = run(&mut ctl, now, 1);
        assert!(
            now - t <= timeout + DT_NS,
            "still walking after {} ns",
            now - t
        );
    }
    assert!(now - t > timeout, "stood after {} ns", now - t);
    let status = ctl.status();
    assert_eq!(status.last_reason, TransitionReason::OperatorTimeout as u32);
    assert!(status.active_faults & fault::OPERATOR_TIMEOUT != 0);
    assert_eq!(ctl.velocity, [0.0; COMMAND_DIM]);
    // Auto-walk waits for the operator; a fresh command walks again.
    let now = run(&mut ctl, now, 10);
    assert_eq!(ctl.mode(), Mode::Standing);
    ctl.on_operator(&cmd, now);
    run(&mut ctl, now, 1);
    assert_eq!(ctl.mode(), Mode::Walking);
}

#[test]
fn a_repeated_state_is_as_silent_as_no_state() {
    let cfg = config(true, StaleMapAction::Stand);
    let (mut ctl, last) = walking(&cfg, [0.0; NUM_ACTIONS]);
    let frozen = state(last);
    let mut t = last;
    while ctl.mode() == Mode::Walking {
        t += DT_NS;
        ctl.on_state(&frozen, t);
        ctl.on_map(&flat_map(), t);
        ctl.tick(t, DT);
        assert!(
            t - last < 1_000_000_000,
            "a frozen driver still feeds the watchdog"
        );
    }
    assert_eq!(ctl.mode(), Mode::Damping);
    assert!(ctl.status().active_faults & fault::STATE_TIMEOUT != 0);
    // A state whose sequence advances but whose time does not is no fresher.
    let mut stamp = frozen;
    stamp.sequence += 100;
    ctl.on_state(&stamp, t + DT_NS);
    ctl.tick(t + DT_NS, DT);
    assert!(ctl.status().active_faults & fault::STATE_TIMEOUT != 0);
}

#[test]
fn consecutive_missed_deadlines_damp() {
    let cfg = config(true, StaleMapAction::Stand);
    let n = cfg.safety.max_missed_deadlines;
    let (mut ctl, mut t) = walking(&cfg, [0.0; NUM_ACTIONS]);
    for _ in 0..3 {
        for _ in 0..n - 1 {
            ctl.record_timing(0, true);
            t = run(&mut ctl, t, 1);
        }
        ctl.record_timing(0, false);
        t = run(&mut ctl, t, 1);
        assert_eq!(ctl.mode(), Mode::Walking, "misses that are not consecutive");
    }
    for _ in 0..n {
        ctl.record_timing(0, true);
    }
    run(&mut ctl, t, 1);
    assert_eq!(ctl.mode(), Mode::Damping);
    let status = ctl.status();
    assert!(status.active_faults & fault::DEADLINE_MISSED != 0);
    assert_eq!(status.deadline_misses, u64::from(3 * (n - 1) + n));
}

#[test]
fn the_gait_clock_starts_at_phase_zero_when_the_policy_takes_over() {
    let cfg = config(true, StaleMapAction::Stand);
    let mut c = contract();
    c.observation.gait_period_steps = 4;
    let limits = kuavo_limits();
    let fixed = Fixed {
        action: [0.0; NUM_ACTIONS],
        calls: 0,
    };
    let mut ctl = Controller::new(&cfg, &c, limits, fixed).unwrap();
    let mut clocks = Vec::new();
    let mut t = 0;
    while clocks.len() < 6 {
        t += DT_NS;
        ctl.on_state(&state(t), t);
        ctl.on_map(&flat_map(), t);
        if let Some(io) = ctl.tick(t, DT).policy_io {
            clocks.push([io.proprio[PROPRIO_DIM - 2], io.proprio[PROPRIO_DIM - 1]]);
        }
        assert!(t < 100 * DT_NS, "the policy never took over");
    }
    let expected = [
        [0.0, 1.0],
        [1.0, 0.0],
        [0.0, -1.0],
        [-1.0, 0.0],
        [0.0, 1.0],
        [1.0, 0.0],
    ];
    for (k, (got, want)) in clocks.iter().zip(expected).enumerate() {
        assert!(
            (got[0] - want[0]).abs() < 1e-6 && (got[1] - want[1]).abs() < 1e-6,
            "tick {k}: {got:?}, expected {want:?}"
        );
    }
}
