//! The observation builder and the expert state against hand-computed layouts.

use approx::assert_relative_eq;
use tgmp_core::kuavo::{DEFAULT_Q0, END_EFFECTORS};
use tgmp_core::obs::{
    ACTOR_FRAME_DIM, ExpertStateBuilder, FrameInputs, HISTORY_DIM, HISTORY_LEN, MAX_ENVS,
    NUM_ACTIONS, ObsConfig, ObsError, ObservationBuilder, PROPRIO_DIM, SCAN_LEN, frame_offsets,
};
use tgmp_core::robot::RobotModel;

const URDF: &str = include_str!("../../../assets/robots/kuavo_s45/kuavo_s45.urdf");

/// Raw inputs of `n` robots whose values encode (robot, step, term, index).
struct Raw {
    ang: Vec<f64>,
    grav: Vec<f64>,
    q: Vec<f64>,
    qdot: Vec<f64>,
    act: Vec<f64>,
}

impl Raw {
    fn new(n: usize, step: usize) -> Self {
        let value = |env: usize, term: usize, i: usize| {
            0.01 * (env as f64 + 1.0) + 0.1 * step as f64 + 0.001 * term as f64 + 1e-5 * i as f64
        };
        let fill = |len: usize, term: usize| -> Vec<f64> {
            (0..n * len)
                .map(|k| value(k / len, term, k % len))
                .collect()
        };
        Self {
            ang: fill(3, 0),
            grav: fill(3, 1),
            q: fill(NUM_ACTIONS, 2),
            qdot: fill(NUM_ACTIONS, 3),
            act: fill(NUM_ACTIONS, 4),
        }
    }

    fn rows(&self, rows: &[usize]) -> Self {
        let pick = |v: &[f64], len: usize| -> Vec<f64> {
            rows.iter()
                .flat_map(|&r| v[r * len..(r + 1) * len].to_vec())
                .collect()
        };
        Self {
            ang: pick(&self.ang, 3),
            grav: pick(&self.grav, 3),
            q: pick(&self.q, NUM_ACTIONS),
            qdot: pick(&self.qdot, NUM_ACTIONS),
            act: pick(&self.act, NUM_ACTIONS),
        }
    }

    fn inputs(&self) -> FrameInputs<'_> {
        FrameInputs {
            base_ang_vel: &self.ang,
            projected_gravity: &self.grav,
            q: &self.q,
            qdot: &self.qdot,
            last_action: &self.act,
        }
    }

    /// The expected scaled frame of robot `env`, written out term by term.
    fn expected_frame(&self, config: &ObsConfig, env: usize) -> Vec<f64> {
        let mut frame = Vec::with_capacity(ACTOR_FRAME_DIM);
        frame.extend(
            self.ang[env * 3..env * 3 + 3]
                .iter()
                .map(|w| w * config.ang_vel_scale),
        );
        frame.extend(
            self.grav[env * 3..env * 3 + 3]
                .iter()
                .map(|g| g * config.gravity_scale),
        );
        let joints = env * NUM_ACTIONS..(env + 1) * NUM_ACTIONS;
        frame.extend(
            self.q[joints.clone()]
                .iter()
                .zip(&config.q0)
                .map(|(q, q0)| (q - q0) * config.joint_pos_scale),
        );
        frame.extend(
            self.qdot[joints.clone()]
                .iter()
                .map(|v| v * config.joint_vel_scale),
        );
        frame.extend(
            self.act[joints]
                .iter()
                .map(|a| a * config.last_action_scale),
        );
        frame
            .iter()
            .map(|v| v.clamp(-config.clip, config.clip))
            .collect()
    }
}

fn proprio(builder: &ObservationBuilder, command: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; builder.num_envs() * PROPRIO_DIM];
    builder.write_proprio(command, &mut out).unwrap();
    out
}

#[test]
fn frames_are_scaled_term_by_term_and_history_rolls() {
    let config = ObsConfig::default();
    let n = 3;
    let mut builder = ObservationBuilder::new(config.clone(), n).unwrap();
    let raws: Vec<Raw> = (0..8).map(|step| Raw::new(n, step)).collect();
    builder.reset(&[0, 1, 2], &raws[0].inputs()).unwrap();
    for raw in &raws[1..] {
        builder.push(&raw.inputs()).unwrap();
    }
    let command = [0.5, -0.2, 0.3, 1.0, 0.0, -1.0, 0.0, 0.1, 0.0];
    let out = proprio(&builder, &command);
    for env in 0..n {
        let row = &out[env * PROPRIO_DIM..(env + 1) * PROPRIO_DIM];
        for age in 0..HISTORY_LEN {
            // Oldest first: after pushes of steps 1..=7 the history holds steps 3..=7.
            let expected = raws[3 + age].expected_frame(&config, env);
            let got = &row[age * ACTOR_FRAME_DIM..(age + 1) * ACTOR_FRAME_DIM];
            for (g, e) in got.iter().zip(&expected) {
                assert_relative_eq!(*g, *e, epsilon = 1e-15);
            }
        }
        for k in 0..3 {
            assert_relative_eq!(
                row[HISTORY_DIM + k],
                command[env * 3 + k] * config.command_scale[k]
            );
        }
    }
}

#[test]
fn reset_fills_the_history_of_the_chosen_robots_only() {
    let config = ObsConfig::default();
    let mut builder = ObservationBuilder::new(config.clone(), 3).unwrap();
    builder.reset(&[0, 1, 2], &Raw::new(3, 0).inputs()).unwrap();
    builder.push(&Raw::new(3, 1).inputs()).unwrap();
    let before = proprio(&builder, &[0.0; 9]);
    let fresh = Raw::new(3, 5);
    builder.reset(&[1], &fresh.rows(&[1]).inputs()).unwrap();
    let after = proprio(&builder, &[0.0; 9]);
    let expected = fresh.expected_frame(&config, 1);
    for age in 0..HISTORY_LEN {
        let start = PROPRIO_DIM + age * ACTOR_FRAME_DIM;
        assert_eq!(&after[start..start + ACTOR_FRAME_DIM], expected.as_slice());
    }
    assert_eq!(after[..PROPRIO_DIM], before[..PROPRIO_DIM]);
    assert_eq!(after[2 * PROPRIO_DIM..], before[2 * PROPRIO_DIM..]);
    // Pushing the same frame right after the reset leaves the reset robot unchanged.
    let mut all = Raw::new(3, 6);
    let q1 = fresh.rows(&[1]);
    all.ang[3..6].copy_from_slice(&q1.ang);
    all.grav[3..6].copy_from_slice(&q1.grav);
    all.q[NUM_ACTIONS..2 * NUM_ACTIONS].copy_from_slice(&q1.q);
    all.qdot[NUM_ACTIONS..2 * NUM_ACTIONS].copy_from_slice(&q1.qdot);
    all.act[NUM_ACTIONS..2 * NUM_ACTIONS].copy_from_slice(&q1.act);
    builder.push(&all.inputs()).unwrap();
    let pushed = proprio(&builder, &[0.0; 9]);
    assert_eq!(
        pushed[PROPRIO_DIM..2 * PROPRIO_DIM],
        after[PROPRIO_DIM..2 * PROPRIO_DIM]
    );
}

#[test]
fn values_are_clipped() {
    let config = ObsConfig {
        clip: 0.5,
        ..ObsConfig::default()
    };
    let mut builder = ObservationBuilder::new(config, 1).unwrap();
    let mut raw = Raw::new(1, 0);
    raw.qdot.fill(1e3);
    raw.q.copy_from_slice(&DEFAULT_Q0);
    raw.q[0] -= 7.0;
    builder.reset(&[0], &raw.inputs()).unwrap();
    let out = proprio(&builder, &[10.0, 0.0, -10.0]);
    let [_, _, pos, vel, act, _] = frame_offsets();
    assert_eq!(out[pos], -0.5);
    assert!(out[vel..act].iter().all(|&v| v == 0.5));
    assert_eq!(out[HISTORY_DIM], 0.5);
    assert_eq!(out[HISTORY_DIM + 2], -0.5);
}

#[test]
fn bad_inputs_are_rejected_without_writing() {
    let mut builder = ObservationBuilder::new(ObsConfig::default(), 2).unwrap();
    let good = Raw::new(2, 0);
    builder.reset(&[0, 1], &good.inputs()).unwrap();
    let before = proprio(&builder, &[0.0; 6]);
    let mut bad = Raw::new(2, 1);
    bad.qdot[30] = f64::NAN;
    assert!(matches!(
        builder.push(&bad.inputs()),
        Err(ObsError::NonFinite {
            name: "qdot",
            index: 30,
            ..
        })
    ));
    assert!(matches!(
        builder.push(&Raw::new(3, 1).inputs()),
        Err(ObsError::Length {
            name: "base_ang_vel",
            got: 9,
            expected: 6
        })
    ));
    assert_eq!(
        builder.reset(&[2], &good.rows(&[0]).inputs()),
        Err(ObsError::EnvIndex {
            index: 2,
            num_envs: 2
        })
    );
    assert_eq!(proprio(&builder, &[0.0; 6]), before);
    for num_envs in [0, MAX_ENVS + 1, usize::MAX] {
        assert_eq!(
            ObservationBuilder::new(ObsConfig::default(), num_envs).unwrap_err(),
            ObsError::EnvCount {
                num_envs,
                max: MAX_ENVS
            }
        );
    }
    assert_eq!(
        ObservationBuilder::new(ObsConfig::default(), MAX_ENVS)
            .unwrap()
            .num_envs(),
        MAX_ENVS
    );
    let mut short = vec![0.0; PROPRIO_DIM];
    assert!(builder.write_proprio(&[0.0; 6], &mut short).is_err());
}

#[test]
fn height_scan_is_clipped_to_the_configured_range() {
    let config = ObsConfig::default();
    let builder = ObservationBuilder::new(config.clone(), 1).unwrap();
    let raw: Vec<f64> = (0..SCAN_LEN).map(|i| -3.0 + 0.06 * i as f64).collect();
    let mut out = vec![0.0; SCAN_LEN];
    builder.write_height_scan(&raw, &mut out).unwrap();
    let [low, high] = config.height_scan_clip;
    for (o, r) in out.iter().zip(&raw) {
        assert_eq!(*o, r.clamp(low, high));
    }
    let mut with_nan = raw.clone();
    with_nan[10] = f64::NAN;
    assert!(builder.write_height_scan(&with_nan, &mut out).is_err());
}

#[test]
fn expert_state_is_q_qdot_and_end_effectors() {
    let model = RobotModel::from_urdf_str(URDF).unwrap();
    let mut expert = ExpertStateBuilder::kuavo(model.clone()).unwrap();
    assert_eq!(expert.state_dim(), 64);
    let n = 5;
    let q: Vec<f64> = (0..n * 26)
        .map(|i| 0.3 * ((i as f64) * 0.7).sin())
        .collect();
    let qdot: Vec<f64> = (0..n * 26).map(|i| (i as f64) * 0.01).collect();
    let mut out = vec![0.0; n * 64];
    expert.build(&q, &qdot, &mut out).unwrap();
    let points = model.link_points(&END_EFFECTORS).unwrap();
    for i in 0..n {
        let row = &out[i * 64..(i + 1) * 64];
        assert_eq!(&row[..26], &q[i * 26..(i + 1) * 26]);
        assert_eq!(&row[26..52], &qdot[i * 26..(i + 1) * 26]);
        let mut full = q[i * 26..(i + 1) * 26].to_vec();
        full.extend([0.0, 0.0]); // the head joints
        let mut ee = vec![0.0; 12];
        model.point_positions(&points, &full, &mut ee).unwrap();
        assert_eq!(&row[52..], ee.as_slice());
    }
    assert!(expert.build(&q[..26], &qdot, &mut out).is_err());
    let missing = ExpertStateBuilder::new(model, &["no_such_joint"], &[]);
    assert!(missing.is_err());
}
