//! The batched actor-observation builder: frame scaling, 5-frame history, `proprio` output.

use super::config::{ObsConfig, frame_offsets};
use super::error::ObsError;
use super::{
    ACTOR_FRAME_DIM, COMMAND_DIM, GAIT_CLOCK_DIM, HISTORY_LEN, NUM_ACTIONS, PROPRIO_DIM, SCAN_LEN,
};

/// The most robots one builder takes: 32 times the paper's 2,048, a 5-frame history of about
/// 220 MB. Larger counts are refused before anything is allocated.
pub const MAX_ENVS: usize = 65_536;

/// One frame of raw (unscaled) actor inputs for a set of robots, row-major, one row per robot.
#[derive(Debug, Clone, Copy)]
pub struct FrameInputs<'a> {
    /// Base angular velocity in the base frame, rad/s: `rows x 3`.
    pub base_ang_vel: &'a [f64],
    /// Unit gravity direction in the base frame: `rows x 3` (`[0, 0, -1]` when upright).
    pub projected_gravity: &'a [f64],
    /// Policy joint positions, rad: `rows x 26`.
    pub q: &'a [f64],
    /// Policy joint velocities, rad/s: `rows x 26`.
    pub qdot: &'a [f64],
    /// The previous action: `rows x 26`.
    pub last_action: &'a [f64],
}

impl FrameInputs<'_> {
    /// Checks every array for `rows` rows of finite values.
    fn check(&self, rows: usize) -> Result<(), ObsError> {
        check_array("base_ang_vel", self.base_ang_vel, rows * 3)?;
        check_array("projected_gravity", self.projected_gravity, rows * 3)?;
        check_array("q", self.q, rows * NUM_ACTIONS)?;
        check_array("qdot", self.qdot, rows * NUM_ACTIONS)?;
        check_array("last_action", self.last_action, rows * NUM_ACTIONS)
    }
}

/// Checks that `values` holds `expected` finite numbers.
pub(super) fn check_array(
    name: &'static str,
    values: &[f64],
    expected: usize,
) -> Result<(), ObsError> {
    if values.len() != expected {
        return Err(ObsError::Length {
            name,
            got: values.len(),
            expected,
        });
    }
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(ObsError::NonFinite {
            name,
            index,
            value: values[index],
        }),
    }
}

/// Builds the actor observation of N robots (docs/specification.md section 2).
///
/// Each robot has a ring of [`HISTORY_LEN`] scaled and clipped actor frames. [`Self::push`]
/// appends one frame per robot (dropping the oldest), [`Self::reset`] fills the whole history
/// of some robots with their current frame (so a reset robot sees a steady past), and
/// [`Self::write_proprio`] writes `[O_t (oldest first), c_t, g_t]` into a caller's buffer. After
/// construction nothing allocates. A `push` of all robots followed by a `reset` of some leaves
/// the reset robots' whole history at their reset frame, so an environment may step all robots
/// and then restart some.
///
/// The gait clock counts ticks: `reset` sets a robot's count to 0 and `push` adds one to
/// every robot's, so the observation written right after a reset is at phase 0 and each
/// `push` advances the phase by `1 / gait_period_steps`. A caller that restarts a robot resets
/// it after that tick's push (the training environment) or instead of it (the runtime), never
/// before: a push after the reset would start the clock at `1 / gait_period_steps`.
#[derive(Debug, Clone)]
pub struct ObservationBuilder {
    config: ObsConfig,
    scales: [f64; ACTOR_FRAME_DIM],
    num_envs: usize,
    /// `num_envs x HISTORY_LEN x ACTOR_FRAME_DIM`: slot `s` of robot `i` at `(i * HISTORY_LEN + s)`.
    history: Vec<f64>,
    /// The slot holding every robot's newest frame.
    newest: usize,
    /// Ticks since each robot's reset, modulo the gait period (0 without a clock).
    ticks: Vec<u32>,
}

impl ObservationBuilder {
    /// A builder for `num_envs` robots; the history starts at zero until the first reset.
    ///
    /// # Errors
    /// [`ObsError::EnvCount`] for zero robots or more than [`MAX_ENVS`] (the history would not be
    /// allocated: a failed allocation aborts the process), [`ObsError::Config`] for an invalid config.
    pub fn new(config: ObsConfig, num_envs: usize) -> Result<Self, ObsError> {
        if num_envs == 0 || num_envs > MAX_ENVS {
            return Err(ObsError::EnvCount {
                num_envs,
                max: MAX_ENVS,
            });
        }
        config.validate()?;
        Ok(Self {
            scales: config.frame_scales(),
            config,
            num_envs,
            history: vec![0.0; num_envs * HISTORY_LEN * ACTOR_FRAME_DIM],
            newest: HISTORY_LEN - 1,
            ticks: vec![0; num_envs],
        })
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &ObsConfig {
        &self.config
    }

    /// Number of robots.
    #[must_use]
    pub fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// Scales and clips one robot's raw inputs (row `row` of `inputs`) into `frame`.
    pub fn build_frame(
        &self,
        inputs: &FrameInputs<'_>,
        row: usize,
        frame: &mut [f64; ACTOR_FRAME_DIM],
    ) {
        let [ang, grav, pos, vel, act, end] = frame_offsets();
        frame[ang..grav].copy_from_slice(&inputs.base_ang_vel[row * 3..row * 3 + 3]);
        frame[grav..pos].copy_from_slice(&inputs.projected_gravity[row * 3..row * 3 + 3]);
        let joints = row * NUM_ACTIONS..(row + 1) * NUM_ACTIONS;
        for ((out, q), q0) in frame[pos..vel]
            .iter_mut()
            .zip(&inputs.q[joints.clone()])
            .zip(&self.config.q0)
        {
            *out = q - q0;
        }
        frame[vel..act].copy_from_slice(&inputs.qdot[joints.clone()]);
        frame[act..end].copy_from_slice(&inputs.last_action[joints]);
        let clip = self.config.clip;
        for (value, scale) in frame.iter_mut().zip(&self.scales) {
            *value = (*value * scale).clamp(-clip, clip);
        }
    }

    /// Appends one frame per robot: `inputs` has `num_envs` rows.
    ///
    /// # Errors
    /// [`ObsError::Length`] or [`ObsError::NonFinite`] for a bad input (nothing is written).
    pub fn push(&mut self, inputs: &FrameInputs<'_>) -> Result<(), ObsError> {
        inputs.check(self.num_envs)?;
        self.newest = (self.newest + 1) % HISTORY_LEN;
        let mut frame = [0.0; ACTOR_FRAME_DIM];
        for env in 0..self.num_envs {
            self.build_frame(inputs, env, &mut frame);
            let start = (env * HISTORY_LEN + self.newest) * ACTOR_FRAME_DIM;
            self.history[start..start + ACTOR_FRAME_DIM].copy_from_slice(&frame);
        }
        let period = self.config.gait_period_steps;
        if period > 0 {
            for tick in &mut self.ticks {
                *tick = (*tick + 1) % period;
            }
        }
        Ok(())
    }

    /// The gait phase of robot `env` in `[0, 1)`, or `None` when the config has no clock.
    ///
    /// # Panics
    /// If `env` is not below [`Self::num_envs`].
    #[must_use]
    pub fn gait_phase(&self, env: usize) -> Option<f64> {
        let period = self.config.gait_period_steps;
        (period > 0).then(|| f64::from(self.ticks[env]) / f64::from(period))
    }

    /// Fills the whole history of robots `envs` with their current frame: row `k` of `inputs`
    /// belongs to robot `envs[k]`.
    ///
    /// # Errors
    /// [`ObsError::EnvIndex`] for an index out of range, [`ObsError::Length`] or
    /// [`ObsError::NonFinite`] for a bad input (nothing is written).
    pub fn reset(&mut self, envs: &[usize], inputs: &FrameInputs<'_>) -> Result<(), ObsError> {
        inputs.check(envs.len())?;
        if let Some(&index) = envs.iter().find(|&&e| e >= self.num_envs) {
            return Err(ObsError::EnvIndex {
                index,
                num_envs: self.num_envs,
            });
        }
        let mut frame = [0.0; ACTOR_FRAME_DIM];
        for (row, &env) in envs.iter().enumerate() {
            self.build_frame(inputs, row, &mut frame);
            let start = env * HISTORY_LEN * ACTOR_FRAME_DIM;
            for slot in self.history[start..start + HISTORY_LEN * ACTOR_FRAME_DIM]
                .chunks_exact_mut(ACTOR_FRAME_DIM)
            {
                slot.copy_from_slice(&frame);
            }
            self.ticks[env] = 0;
        }
        Ok(())
    }

    /// Writes `proprio = [O_t, c_t, g_t]` of every robot into `out` (`num_envs x 425`): the
    /// history oldest frame first, the command `command` (`num_envs x 3`, `[v_x, v_y, w_z]`)
    /// scaled and clipped, and the gait clock `[sin 2 pi phase, cos 2 pi phase]` (zeros without
    /// a clock).
    ///
    /// # Errors
    /// [`ObsError::Length`] for a wrong-sized buffer, [`ObsError::NonFinite`] for a bad command.
    pub fn write_proprio(&self, command: &[f64], out: &mut [f64]) -> Result<(), ObsError> {
        check_array("command", command, self.num_envs * COMMAND_DIM)?;
        if out.len() != self.num_envs * PROPRIO_DIM {
            return Err(ObsError::Length {
                name: "proprio",
                got: out.len(),
                expected: self.num_envs * PROPRIO_DIM,
            });
        }
        let clip = self.config.clip;
        for (env, row) in out.chunks_exact_mut(PROPRIO_DIM).enumerate() {
            let ring = &self.history
                [env * HISTORY_LEN * ACTOR_FRAME_DIM..(env + 1) * HISTORY_LEN * ACTOR_FRAME_DIM];
            for age in 0..HISTORY_LEN {
                let slot = (self.newest + 1 + age) % HISTORY_LEN;
                row[age * ACTOR_FRAME_DIM..(age + 1) * ACTOR_FRAME_DIM]
                    .copy_from_slice(&ring[slot * ACTOR_FRAME_DIM..(slot + 1) * ACTOR_FRAME_DIM]);
            }
            let cmd = &command[env * COMMAND_DIM..(env + 1) * COMMAND_DIM];
            let (head, clock) = row.split_at_mut(PROPRIO_DIM - GAIT_CLOCK_DIM);
            for ((value, c), scale) in head[HISTORY_LEN * ACTOR_FRAME_DIM..]
                .iter_mut()
                .zip(cmd)
                .zip(&self.config.command_scale)
            {
                *value = (c * scale).clamp(-clip, clip);
            }
            let (sin, cos) = self.gait_phase(env).map_or((0.0, 0.0), |phase| {
                (std::f64::consts::TAU * phase).sin_cos()
            });
            clock.copy_from_slice(&[sin, cos]);
        }
        Ok(())
    }

    /// Clips and scales raw height scans (terrain z minus base z, `num_envs x 63`, the 9 x 7
    /// grid flattened x first) into the policy's `height_scan` input `out` (same shape).
    ///
    /// # Errors
    /// [`ObsError::Length`] for wrong sizes, [`ObsError::NonFinite`] for a NaN or infinite
    /// height (an unknown cell must be filled before it reaches the policy).
    pub fn write_height_scan(&self, raw: &[f64], out: &mut [f64]) -> Result<(), ObsError> {
        check_array("height_scan", raw, self.num_envs * SCAN_LEN)?;
        if out.len() != raw.len() {
            return Err(ObsError::Length {
                name: "height_scan output",
                got: out.len(),
                expected: raw.len(),
            });
        }
        let [low, high] = self.config.height_scan_clip;
        for (o, r) in out.iter_mut().zip(raw) {
            *o = r.clamp(low, high) * self.config.height_scan_scale;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every input of one robot set to `value`.
    struct Constant {
        three: [f64; 3],
        joints: [f64; NUM_ACTIONS],
    }

    impl Constant {
        fn new(value: f64) -> Self {
            Self {
                three: [value; 3],
                joints: [value; NUM_ACTIONS],
            }
        }

        fn inputs(&self) -> FrameInputs<'_> {
            FrameInputs {
                base_ang_vel: &self.three,
                projected_gravity: &self.three,
                q: &self.joints,
                qdot: &self.joints,
                last_action: &self.joints,
            }
        }
    }

    #[test]
    fn history_is_oldest_first() {
        let config = ObsConfig {
            q0: [0.0; NUM_ACTIONS],
            ang_vel_scale: 1.0,
            joint_vel_scale: 1.0,
            ..ObsConfig::default()
        };
        let mut builder = ObservationBuilder::new(config, 1).unwrap();
        builder.reset(&[0], &Constant::new(0.0).inputs()).unwrap();
        for step in 1..=7_u8 {
            builder
                .push(&Constant::new(f64::from(step)).inputs())
                .unwrap();
        }
        let mut out = [0.0; PROPRIO_DIM];
        builder.write_proprio(&[0.0; 3], &mut out).unwrap();
        for age in 0..HISTORY_LEN {
            let expected = (3 + age) as f64;
            let frame = &out[age * ACTOR_FRAME_DIM..(age + 1) * ACTOR_FRAME_DIM];
            assert!(frame.iter().all(|&x| x == expected), "age {age}: {frame:?}");
        }
        assert_eq!(out[PROPRIO_DIM - GAIT_CLOCK_DIM..], [0.0, 0.0]);
    }

    #[test]
    fn gait_clock_starts_at_zero_after_a_reset_and_wraps() {
        let config = ObsConfig {
            gait_period_steps: 4,
            ..ObsConfig::default()
        };
        let mut builder = ObservationBuilder::new(config, 2).unwrap();
        let (a, b) = (Constant::new(0.0), Constant::new(0.0));
        let both = FrameInputs {
            base_ang_vel: &[a.three, b.three].concat(),
            projected_gravity: &[a.three, b.three].concat(),
            q: &[a.joints, b.joints].concat(),
            qdot: &[a.joints, b.joints].concat(),
            last_action: &[a.joints, b.joints].concat(),
        };
        builder.reset(&[0, 1], &both).unwrap();
        let mut out = [0.0; 2 * PROPRIO_DIM];
        let clock = |out: &[f64], env: usize| {
            let end = (env + 1) * PROPRIO_DIM;
            [out[end - 2], out[end - 1]]
        };
        builder.write_proprio(&[0.0; 6], &mut out).unwrap();
        assert_eq!(clock(&out, 0), [0.0, 1.0]);
        for _ in 0..5 {
            builder.push(&both).unwrap();
        }
        builder.reset(&[1], &a.inputs()).unwrap();
        builder.write_proprio(&[0.0; 6], &mut out).unwrap();
        assert_eq!(builder.gait_phase(0), Some(0.25));
        let [sin, cos] = clock(&out, 0);
        assert!(
            (sin - 1.0).abs() < 1e-15 && cos.abs() < 1e-15,
            "{sin} {cos}"
        );
        assert_eq!(builder.gait_phase(1), Some(0.0));
        assert_eq!(clock(&out, 1), [0.0, 1.0]);
    }
}
