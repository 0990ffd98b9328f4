//! A simulated Livox Mid-360-like LiDAR cast against a `tgmp_core` terrain.
//!
//! The sensor covers 360 degrees in azimuth and `[min-elevation, max-elevation]` (default -7
//! to +52 degrees) in its own frame (x forward, z up). Beam `k` of the sensor's life points at
//! the `k`-th element of Roberts' R2 low-discrepancy sequence, mapped to the field of view with
//! equal solid angle per area (`sin(elevation)` uniform): like the real sensor's rosette, the
//! pattern never repeats and fills the field of view more densely the longer one integrates.
//! The seed shifts the sequence and seeds the noise generator (ChaCha8), so a seed gives the
//! same points on every machine.
//!
//! Each beam is one ray of [`tgmp_core::terrain::Terrain::ray_cast`] from the sensor origin.
//! A hit closer than `min-range` or beyond `max-range` gives no point; a hit is dropped with
//! probability `dropout`; the kept range gets Gaussian noise of standard deviation
//! `range-noise`. Points are returned in the sensor frame. The pose is held for the whole
//! scan (no motion distortion).
//!
//! Mount on the Kuavo 4Pro: the `radar` frame of the reference URDF, fixed on `zhead_2_link`
//! at xyz (0.02178, 0, 0.10542) m, rpy (0, 0.229686, 0) rad; with the head joints at zero it
//! sits at (0.00328, 0, 0.70682) m in `base_link`, pitched 13.16 degrees nose-down
//! ([`kuavo_radar_mount`]). The URDF does not say which way up the sensor sits in that frame,
//! and the answer decides what the robot can see ([`MountOrientation`]):
//!
//! - [`MountOrientation::Upright`] (sensor z = `radar` z): the lowest beams point 20.2 degrees
//!   below the horizon straight ahead, so from a standing height (sensor about 1.56 m above
//!   flat ground) ground closer than about 4.2 m is never in view, and descending terrain
//!   (stairs down, a 15-degree slope down) is hidden behind its own edge;
//! - [`MountOrientation::Inverted`] (sensor rolled by 180 degrees about `radar` x, as head
//!   LiDARs on humanoids are usually fitted): the field of view spans 6 degrees above to 65
//!   degrees below the horizon straight ahead, and flat ground is in view from about 0.7 m
//!   ahead of the sensor, which covers the height-scan patch.
//!
//! Inverted is the default: it is the only one of the two under which the paper's 0.8 x 0.6 m
//! patch in front of the robot is observable at all (the paper's robot walks down stairs on
//! this map), so it is the one consistent with the robot the paper describes. On a new robot,
//! check it once: standing on flat ground, the points the sensor returns from the floor 1-2 m
//! ahead have sensor-frame z > 0 when the sensor is inverted and are absent when upright.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tgmp_core::terrain::Terrain;

use crate::error::LidarError;
use crate::pose::SensorPose;

/// Head-yaw joint origin in `base_link` (URDF `zhead_1_joint`), metres.
pub const KUAVO_HEAD_YAW_ORIGIN: [f64; 3] = [-0.018_499_853, 0.0, 0.6014];
/// `radar` origin in `zhead_2_link` (URDF joint `radar`), metres.
pub const KUAVO_RADAR_OFFSET: [f64; 3] = [0.021_779_933_788_194_3, 0.0, 0.105_417_258_037_133];
/// Pitch of the `radar` frame in `zhead_2_link` (URDF rpy), radians.
pub const KUAVO_RADAR_PITCH: f64 = 0.229_686_043_245_049;

/// Roberts' R2 sequence: `1 / g` and `1 / g^2`, `g` the plastic number.
const R2_STEP: [f64; 2] = [0.754_877_666_246_692_8, 0.569_840_290_998_053_3];

/// Which way up the sensor sits in the URDF `radar` frame (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MountOrientation {
    /// Sensor frame = `radar` frame.
    Upright,
    /// Sensor frame = `radar` frame rolled by 180 degrees about its x axis (the default).
    #[default]
    Inverted,
}

/// The pose of the Kuavo's LiDAR sensor frame in `base_link` for head yaw and pitch
/// (radians; the runtime holds both at 0). Chain: `zhead_1_joint` (origin
/// [`KUAVO_HEAD_YAW_ORIGIN`], about z) -> `zhead_2_joint` (about y) -> `radar`
/// ([`KUAVO_RADAR_OFFSET`], pitch [`KUAVO_RADAR_PITCH`]) -> `orientation`.
#[must_use]
pub fn kuavo_radar_mount(
    head_yaw: f64,
    head_pitch: f64,
    orientation: MountOrientation,
) -> Isometry3<f64> {
    let yaw = Isometry3::from_parts(
        Translation3::from(Vector3::from(KUAVO_HEAD_YAW_ORIGIN)),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), head_yaw),
    );
    let pitch = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), head_pitch),
    );
    let radar = Isometry3::from_parts(
        Translation3::from(Vector3::from(KUAVO_RADAR_OFFSET)),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), KUAVO_RADAR_PITCH),
    );
    let roll = match orientation {
        MountOrientation::Upright => 0.0,
        MountOrientation::Inverted => std::f64::consts::PI,
    };
    let flip = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll),
    );
    yaw * pitch * radar * flip
}

/// Field of view, rate and noise of a [`Lidar`]. TOML keys in kebab-case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct LidarConfig {
    /// Beams per second. Default 200 000 (Mid-360).
    pub points_per_second: f64,
    /// Lowest beam elevation in the sensor frame, degrees. Default -7.
    pub min_elevation_deg: f64,
    /// Highest beam elevation in the sensor frame, degrees. Default 52.
    pub max_elevation_deg: f64,
    /// Closest range that gives a point, metres. Default 0.1.
    pub min_range: f64,
    /// Farthest range that gives a point, metres. Default 40.
    pub max_range: f64,
    /// Standard deviation of the Gaussian range noise, metres. Default 0.02.
    pub range_noise: f64,
    /// Probability that a hit gives no point, in [0, 1). Default 0.02.
    pub dropout: f64,
    /// Seed of the pattern offset and of the noise. Default 0.
    pub seed: u64,
}

impl Default for LidarConfig {
    fn default() -> Self {
        Self {
            points_per_second: 200_000.0,
            min_elevation_deg: -7.0,
            max_elevation_deg: 52.0,
            min_range: 0.1,
            max_range: 40.0,
            range_noise: 0.02,
            dropout: 0.02,
            seed: 0,
        }
    }
}

impl LidarConfig {
    /// Checks every field.
    ///
    /// # Errors
    /// [`LidarError::InvalidConfig`] naming the first bad field.
    pub fn validate(&self) -> Result<(), LidarError> {
        let bad = |field, value, reason| {
            Err(LidarError::InvalidConfig {
                field,
                value,
                reason,
            })
        };
        if !(self.points_per_second.is_finite() && self.points_per_second > 0.0) {
            return bad(
                "points-per-second",
                self.points_per_second,
                "must be positive and finite",
            );
        }
        let (lo, hi) = (self.min_elevation_deg, self.max_elevation_deg);
        if !(lo.is_finite() && hi.is_finite() && -90.0 <= lo && lo < hi && hi <= 90.0) {
            return bad(
                "min-elevation-deg",
                lo,
                "need -90 <= min-elevation-deg < max-elevation-deg <= 90",
            );
        }
        if !(self.min_range.is_finite() && self.min_range >= 0.0) {
            return bad("min-range", self.min_range, "must be finite and >= 0");
        }
        if !(self.max_range.is_finite() && self.max_range > self.min_range) {
            return bad(
                "max-range",
                self.max_range,
                "must be finite and above min-range",
            );
        }
        if !(self.range_noise.is_finite() && self.range_noise >= 0.0) {
            return bad("range-noise", self.range_noise, "must be finite and >= 0");
        }
        if !(self.dropout.is_finite() && (0.0..1.0).contains(&self.dropout)) {
            return bad("dropout", self.dropout, "must lie in [0, 1)");
        }
        Ok(())
    }
}

/// What one scan produced.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ScanReport {
    /// Beams cast.
    pub beams: usize,
    /// Points returned.
    pub points: usize,
    /// Beams with no hit within the range limits.
    pub misses: usize,
    /// Hits dropped by the dropout model.
    pub dropped: usize,
}

/// A simulated Mid-360-like sensor (see the module docs). Keeps its pattern position and
/// noise state between scans, and its ray buffers (no allocation once warmed up).
#[derive(Debug, Clone)]
pub struct Lidar {
    config: LidarConfig,
    /// Current position in the R2 sequence.
    phase: [f64; 2],
    /// Fractional beam carried over from the previous scan's duration.
    carry: f64,
    rng: ChaCha8Rng,
    sin_lo: f64,
    sin_span: f64,
    origins: Vec<[f64; 3]>,
    directions: Vec<[f64; 3]>,
    sensor_directions: Vec<[f64; 3]>,
    distances: Vec<f64>,
}

impl Lidar {
    /// A sensor at the start of its pattern.
    ///
    /// # Errors
    /// [`LidarError::InvalidConfig`] naming the first bad field.
    pub fn new(config: LidarConfig) -> Result<Self, LidarError> {
        config.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let phase = [rng.random::<f64>(), rng.random::<f64>()];
        let sin_lo = config.min_elevation_deg.to_radians().sin();
        let sin_span = config.max_elevation_deg.to_radians().sin() - sin_lo;
        Ok(Self {
            config,
            phase,
            carry: 0.0,
            rng,
            sin_lo,
            sin_span,
            origins: Vec::new(),
            directions: Vec::new(),
            sensor_directions: Vec::new(),
            distances: Vec::new(),
        })
    }

    /// The configuration.
    #[must_use]
    pub const fn config(&self) -> &LidarConfig {
        &self.config
    }

    /// Beams a scan of `duration` seconds casts next (the rate times the duration, with the
    /// fraction carried from scan to scan).
    #[must_use]
    pub fn beams_for(&self, duration: f64) -> usize {
        let beams = (self.config.points_per_second * duration.max(0.0) + self.carry).floor();
        if beams.is_finite() { beams as usize } else { 0 }
    }

    fn next_direction(&mut self) -> [f64; 3] {
        for (p, step) in self.phase.iter_mut().zip(R2_STEP) {
            *p += step;
            if *p >= 1.0 {
                *p -= 1.0;
            }
        }
        let azimuth = std::f64::consts::TAU * self.phase[0];
        let sin_el = self.sin_lo + self.sin_span * self.phase[1];
        let cos_el = (1.0 - sin_el * sin_el).max(0.0).sqrt();
        [cos_el * azimuth.cos(), cos_el * azimuth.sin(), sin_el]
    }

    fn gaussian(&mut self) -> f64 {
        // Box-Muller on (0, 1] x [0, 1).
        let u1 = 1.0 - self.rng.random::<f64>();
        let u2 = self.rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Scans for `duration` seconds from `pose` (the sensor frame in the world) against
    /// `terrain`, replacing `out` with the returned points in the sensor frame.
    ///
    /// # Errors
    /// [`LidarError::InvalidPose`] for a non-finite pose or a quaternion whose norm is off 1
    /// by more than 1e-6, [`LidarError::InvalidDuration`] for a non-finite or negative
    /// duration; `out` is then empty and the sensor state unchanged.
    pub fn scan(
        &mut self,
        terrain: &Terrain,
        pose: &SensorPose,
        duration: f64,
        out: &mut Vec<[f64; 3]>,
    ) -> Result<ScanReport, LidarError> {
        out.clear();
        let as_array = [
            pose.position[0],
            pose.position[1],
            pose.position[2],
            pose.quaternion[0],
            pose.quaternion[1],
            pose.quaternion[2],
            pose.quaternion[3],
        ];
        let iso = pose
            .to_isometry(1e-6)
            .map_err(|_| LidarError::InvalidPose {
                pose: as_array,
                reason: "position and quaternion must be finite, the quaternion unit (within 1e-6)",
            })?;
        if !(duration.is_finite() && duration >= 0.0) {
            return Err(LidarError::InvalidDuration { duration });
        }
        let beams = self.beams_for(duration);
        self.carry = (self.config.points_per_second * duration + self.carry) - beams as f64;
        let origin = [pose.position[0], pose.position[1], pose.position[2]];
        self.origins.clear();
        self.origins.resize(beams, origin);
        self.sensor_directions.clear();
        self.directions.clear();
        for _ in 0..beams {
            let d = self.next_direction();
            let w = iso.rotation * Vector3::from(d);
            self.sensor_directions.push(d);
            self.directions.push([w.x, w.y, w.z]);
        }
        self.distances.clear();
        self.distances.resize(beams, f64::INFINITY);
        terrain
            .ray_cast(
                &self.origins,
                &self.directions,
                self.config.max_range,
                &mut self.distances,
            )
            .map_err(|_| LidarError::InvalidPose {
                pose: as_array,
                reason: "ray cast refused the pose",
            })?;
        let mut report = ScanReport {
            beams,
            ..ScanReport::default()
        };
        for k in 0..beams {
            let range = self.distances[k];
            if !(range >= self.config.min_range && range <= self.config.max_range) {
                report.misses += 1;
                continue;
            }
            if self.config.dropout > 0.0 && self.rng.random::<f64>() < self.config.dropout {
                report.dropped += 1;
                continue;
            }
            let noisy = range + self.config.range_noise * self.gaussian();
            let d = self.sensor_directions[k];
            out.push([d[0] * noisy, d[1] * noisy, d[2] * noisy]);
        }
        report.points = out.len();
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat() -> Terrain {
        Terrain::from_boxes(&[[0.0, 0.0, -0.5]], &[[50.0, 50.0, 0.5]], None).unwrap()
    }

    #[test]
    fn the_mount_matches_the_urdf_chain() {
        for orientation in [MountOrientation::Upright, MountOrientation::Inverted] {
            let mount = kuavo_radar_mount(0.0, 0.0, orientation);
            let t = mount.translation.vector;
            approx::assert_relative_eq!(t.x, 0.003_280_080_788_194_3, epsilon = 1e-12);
            approx::assert_relative_eq!(t.z, 0.706_817_258_037_133, epsilon = 1e-12);
            let forward = mount.rotation * Vector3::x();
            approx::assert_relative_eq!(forward.z, -KUAVO_RADAR_PITCH.sin(), epsilon = 1e-12);
            let up = mount.rotation * Vector3::z();
            let sign = if orientation == MountOrientation::Upright {
                1.0
            } else {
                -1.0
            };
            approx::assert_relative_eq!(up.z, sign * KUAVO_RADAR_PITCH.cos(), epsilon = 1e-12);
        }
    }

    #[test]
    fn flat_ground_points_lie_on_the_ground() {
        let config = LidarConfig {
            range_noise: 0.0,
            dropout: 0.0,
            ..LidarConfig::default()
        };
        let mut lidar = Lidar::new(config).unwrap();
        let pose = SensorPose::new([0.0, 0.0, 1.5], [1.0, 0.0, 0.0, 0.0]);
        let mut points = Vec::new();
        let report = lidar.scan(&flat(), &pose, 0.1, &mut points).unwrap();
        assert_eq!(report.beams, 20_000);
        assert!(report.points > 0 && report.points + report.misses == report.beams);
        for p in &points {
            approx::assert_relative_eq!(p[2], -1.5, epsilon = 1e-9);
            let elevation = (p[2] / (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()).asin();
            assert!(elevation >= (-7.0_f64).to_radians() - 1e-12);
        }
        // About the share of the field of view below the horizon reaching the ground within
        // 40 m: sin(-7 deg) ... sin(-2.15 deg) out of sin(-7) ... sin(52 deg).
        let share = report.points as f64 / report.beams as f64;
        let lo = (-7.0_f64).to_radians().sin();
        let expected = ((-1.5_f64 / 40.0).asin().sin() - lo) / (52.0_f64.to_radians().sin() - lo);
        assert!((share - expected).abs() < 0.01, "{share} vs {expected}");
    }

    #[test]
    fn the_pattern_never_repeats_and_the_seed_fixes_it() {
        let pose = SensorPose::new([0.0, 0.0, 1.5], [1.0, 0.0, 0.0, 0.0]);
        let mut a = Lidar::new(LidarConfig::default()).unwrap();
        let mut b = Lidar::new(LidarConfig::default()).unwrap();
        let (mut pa, mut pb, mut pa2) = (Vec::new(), Vec::new(), Vec::new());
        a.scan(&flat(), &pose, 0.01, &mut pa).unwrap();
        b.scan(&flat(), &pose, 0.01, &mut pb).unwrap();
        assert_eq!(pa, pb);
        a.scan(&flat(), &pose, 0.01, &mut pa2).unwrap();
        assert_ne!(pa, pa2);
        let mut c = Lidar::new(LidarConfig {
            seed: 7,
            ..LidarConfig::default()
        })
        .unwrap();
        let mut pc = Vec::new();
        c.scan(&flat(), &pose, 0.01, &mut pc).unwrap();
        assert_ne!(pa, pc);
    }

    #[test]
    fn range_noise_has_the_configured_spread() {
        let config = LidarConfig {
            range_noise: 0.05,
            dropout: 0.25,
            ..LidarConfig::default()
        };
        let mut lidar = Lidar::new(config).unwrap();
        let pose = SensorPose::new([0.0, 0.0, 1.5], [1.0, 0.0, 0.0, 0.0]);
        let mut points = Vec::new();
        let report = lidar.scan(&flat(), &pose, 0.5, &mut points).unwrap();
        let hits = report.points + report.dropped;
        let dropped = report.dropped as f64 / hits as f64;
        assert!((dropped - 0.25).abs() < 0.02, "dropout share {dropped}");
        // Range error along each beam: measured range minus the true range to z = -1.5.
        let errors: Vec<f64> = points
            .iter()
            .map(|p| {
                let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                r - (-1.5 / (p[2] / r))
            })
            .collect();
        let n = errors.len() as f64;
        let mean = errors.iter().sum::<f64>() / n;
        let std = (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!(
            mean.abs() < 0.005 && (std - 0.05).abs() < 0.005,
            "{mean} {std}"
        );
    }

    #[test]
    fn rejects_a_bad_pose_and_config() {
        let mut lidar = Lidar::new(LidarConfig::default()).unwrap();
        let mut points = vec![[1.0; 3]];
        let pose = SensorPose::new([0.0, 0.0, 1.5], [0.5, 0.0, 0.0, 0.0]);
        assert!(lidar.scan(&flat(), &pose, 0.1, &mut points).is_err());
        assert!(points.is_empty());
        let bad = LidarConfig {
            dropout: 1.0,
            ..LidarConfig::default()
        };
        assert!(matches!(
            Lidar::new(bad),
            Err(LidarError::InvalidConfig {
                field: "dropout",
                ..
            })
        ));
    }
}
