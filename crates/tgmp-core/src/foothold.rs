//! Foothold distances and the Foothold Penalty (paper section "Foothold Penalty",
//! docs/specification.md section 3).
//!
//! * `d_toe` — the minimum distance from the toe region to the terrain: rays leave the toe
//!   points along the toe directions (forward and forward-down, in the foot frame, so they
//!   tilt with the foot) and the shortest hit counts; `toe_max_distance` when nothing is hit.
//! * `d_sole` — the maximum distance from the sole sample points straight down (world -z) to
//!   the surface; 0 where a point touches or is inside the terrain, `sole_max_distance` where a
//!   point is over a void.
//! * `r_toe = -max(0, ((d_toe_thr - d_toe) / d_toe_thr)^3)` ([`reward_toe`]) and
//!   `r_sole = -clip(d_sole - d_sole_thr, 0, 1) * contact` ([`reward_sole`]); the paper gives no
//!   thresholds, [`DEFAULT_TOE_THRESHOLD`] and [`DEFAULT_SOLE_THRESHOLD`] are this project's.
//!
//! The Kuavo foot ([`FootGeometry::kuavo`]) casts from three toe points across the toe, 2 cm
//! above the sole, forward and 30 degrees below forward: with the foot flat on flat ground the
//! forward rays see nothing and the slanted ones hit 4 cm away, so standing is not penalised,
//! while a toe close to a riser reads the gap to it. The sole is sampled at a 3 x 3 grid over the
//! contact rectangle (heel to toe, across the width). Rays start inside-aware
//! ([`RayMode::Solid`]): a point already in the terrain is at distance 0.

use nalgebra::{Point3, Quaternion, UnitQuaternion, Vector3};
use thiserror::Error;

use crate::kuavo::{FOOT_HALF_WIDTH, FOOT_HEEL_X, FOOT_SOLE_Z, FOOT_TOE_X};
use crate::terrain::{RayCastError, RayMode, Terrain, detmath};

/// Default toe safety distance `d_toe_thr`, metres.
pub const DEFAULT_TOE_THRESHOLD: f64 = 0.03;
/// Default sole support distance `d_sole_thr`, metres.
pub const DEFAULT_SOLE_THRESHOLD: f64 = 0.02;
/// Height of the Kuavo toe ray origins above the sole plane, metres.
pub const TOE_RAY_LIFT: f64 = 0.02;
/// Angle of the Kuavo forward-down toe rays below the foot's forward axis, degrees.
pub const TOE_DOWN_ANGLE_DEG: f64 = 30.0;
/// Length of the toe rays: `d_toe` when they hit nothing, metres.
pub const TOE_MAX_DISTANCE: f64 = 0.3;
/// Length of the sole rays: `d_sole` over a void, metres.
pub const SOLE_MAX_DISTANCE: f64 = 1.0;
/// Height above each sole point (world z) where its downward ray starts, metres; a point up
/// to this deep inside the terrain still reads 0 rather than the distance to a lower surface.
pub const SOLE_RAY_LIFT: f64 = 0.02;

/// Invalid foot geometry or foot poses.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FootholdError {
    /// The geometry has no toe origin, toe direction or sole point.
    #[error("foot geometry needs at least one {0}")]
    EmptyGeometry(&'static str),
    /// A geometry point or direction is not finite, or a direction is zero.
    #[error("foot geometry {what} {index} is invalid: {value:?}")]
    InvalidGeometry {
        /// "toe origin", "toe direction" or "sole point".
        what: &'static str,
        /// Its index.
        index: usize,
        /// The value.
        value: [f64; 3],
    },
    /// A maximum distance or the sole lift is not finite and > 0 (the lift may be 0).
    #[error("foot geometry {what} must be finite and > 0, got {value}")]
    InvalidDistance {
        /// Which setting.
        what: &'static str,
        /// The value.
        value: f64,
    },
    /// Position, quaternion and output buffers differ in length.
    #[error("{what} has {got} entries, expected {expected}")]
    LengthMismatch {
        /// Which buffer.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// A foot position is not finite.
    #[error("foot {index} has a non-finite position {position:?}")]
    NonFinitePosition {
        /// Index of the foot.
        index: usize,
        /// The position.
        position: [f64; 3],
    },
    /// A foot quaternion is zero or not finite.
    #[error("foot {index} has an invalid quaternion {quaternion:?} (w, x, y, z)")]
    InvalidQuaternion {
        /// Index of the foot.
        index: usize,
        /// The quaternion.
        quaternion: [f64; 4],
    },
    /// The terrain refused the rays (cannot happen for validated inputs; kept typed).
    #[error(transparent)]
    RayCast(#[from] RayCastError),
}

/// Where a foot casts its foothold rays, in the foot-link frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FootGeometry {
    toe_origins: Vec<[f64; 3]>,
    toe_directions: Vec<[f64; 3]>,
    sole_points: Vec<[f64; 3]>,
    toe_max_distance: f64,
    sole_max_distance: f64,
    sole_lift: f64,
}

fn check_points(what: &'static str, points: &[[f64; 3]]) -> Result<(), FootholdError> {
    if points.is_empty() {
        return Err(FootholdError::EmptyGeometry(what));
    }
    if let Some(index) = points.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
        return Err(FootholdError::InvalidGeometry {
            what,
            index,
            value: points[index],
        });
    }
    Ok(())
}

impl FootGeometry {
    /// A foot casting every toe direction from every toe origin (toe rays: origins x
    /// directions) and one downward ray per sole point. Directions are normalised.
    ///
    /// # Errors
    /// [`FootholdError::EmptyGeometry`], [`FootholdError::InvalidGeometry`] or
    /// [`FootholdError::InvalidDistance`].
    pub fn new(
        toe_origins: Vec<[f64; 3]>,
        toe_directions: Vec<[f64; 3]>,
        sole_points: Vec<[f64; 3]>,
        toe_max_distance: f64,
        sole_max_distance: f64,
        sole_lift: f64,
    ) -> Result<Self, FootholdError> {
        check_points("toe origin", &toe_origins)?;
        check_points("toe direction", &toe_directions)?;
        check_points("sole point", &sole_points)?;
        let mut unit_directions = Vec::with_capacity(toe_directions.len());
        for (index, d) in toe_directions.iter().enumerate() {
            let Some(u) = crate::terrain::unit(*d) else {
                return Err(FootholdError::InvalidGeometry {
                    what: "toe direction",
                    index,
                    value: *d,
                });
            };
            unit_directions.push(u);
        }
        for (what, value) in [
            ("toe_max_distance", toe_max_distance),
            ("sole_max_distance", sole_max_distance),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(FootholdError::InvalidDistance { what, value });
            }
        }
        if !(sole_lift.is_finite() && sole_lift >= 0.0) {
            return Err(FootholdError::InvalidDistance {
                what: "sole_lift",
                value: sole_lift,
            });
        }
        Ok(Self {
            toe_origins,
            toe_directions: unit_directions,
            sole_points,
            toe_max_distance,
            sole_max_distance,
            sole_lift,
        })
    }

    /// The Kuavo 4Pro foot (see the module docs), from the constants of [`crate::kuavo`].
    pub fn kuavo() -> Self {
        let toe_z = FOOT_SOLE_Z + TOE_RAY_LIFT;
        let toe_origins = [-FOOT_HALF_WIDTH, 0.0, FOOT_HALF_WIDTH]
            .map(|y| [FOOT_TOE_X, y, toe_z])
            .to_vec();
        let (s, c) = detmath::sin_cos(detmath::to_radians(TOE_DOWN_ANGLE_DEG));
        let toe_directions = vec![[1.0, 0.0, 0.0], [c, 0.0, -s]];
        let mid_x = 0.5 * (FOOT_TOE_X + FOOT_HEEL_X);
        let mut sole_points = Vec::with_capacity(9);
        for x in [FOOT_HEEL_X, mid_x, FOOT_TOE_X] {
            for y in [-FOOT_HALF_WIDTH, 0.0, FOOT_HALF_WIDTH] {
                sole_points.push([x, y, FOOT_SOLE_Z]);
            }
        }
        Self {
            toe_origins,
            toe_directions,
            sole_points,
            toe_max_distance: TOE_MAX_DISTANCE,
            sole_max_distance: SOLE_MAX_DISTANCE,
            sole_lift: SOLE_RAY_LIFT,
        }
    }

    /// Toe ray origins, foot frame, metres.
    pub fn toe_origins(&self) -> &[[f64; 3]] {
        &self.toe_origins
    }

    /// Unit toe ray directions, foot frame.
    pub fn toe_directions(&self) -> &[[f64; 3]] {
        &self.toe_directions
    }

    /// Sole sample points, foot frame, metres.
    pub fn sole_points(&self) -> &[[f64; 3]] {
        &self.sole_points
    }

    /// `d_toe` when no toe ray hits, metres.
    pub fn toe_max_distance(&self) -> f64 {
        self.toe_max_distance
    }

    /// `d_sole` for a sole point over a void, metres.
    pub fn sole_max_distance(&self) -> f64 {
        self.sole_max_distance
    }

    /// Start height of the sole rays above their points, metres.
    pub fn sole_lift(&self) -> f64 {
        self.sole_lift
    }

    /// Computes `d_toe[n]` and `d_sole[n]` for feet at world positions `foot_pos[n]` with
    /// orientations `foot_quat[n]` (w, x, y, z; normalised here), in parallel over all rays.
    ///
    /// # Errors
    /// [`FootholdError::LengthMismatch`], [`FootholdError::NonFinitePosition`] or
    /// [`FootholdError::InvalidQuaternion`], naming the first bad foot.
    pub fn distances(
        &self,
        terrain: &Terrain,
        foot_pos: &[[f64; 3]],
        foot_quat: &[[f64; 4]],
        d_toe: &mut [f64],
        d_sole: &mut [f64],
    ) -> Result<(), FootholdError> {
        let n = foot_pos.len();
        for (what, got) in [
            ("foot_quat", foot_quat.len()),
            ("d_toe", d_toe.len()),
            ("d_sole", d_sole.len()),
        ] {
            if got != n {
                return Err(FootholdError::LengthMismatch {
                    what,
                    expected: n,
                    got,
                });
            }
        }
        let toe_rays = self.toe_origins.len() * self.toe_directions.len();
        let sole_rays = self.sole_points.len();
        let per_foot = toe_rays + sole_rays;
        let mut origins = Vec::with_capacity(n * per_foot);
        let mut directions = Vec::with_capacity(n * per_foot);
        let lift = Vector3::new(0.0, 0.0, self.sole_lift);
        for (index, (p, q)) in foot_pos.iter().zip(foot_quat).enumerate() {
            let (position, rotation) = foot_pose(index, p, q)?;
            for o in &self.toe_origins {
                let origin = position + rotation * Vector3::from(*o);
                for d in &self.toe_directions {
                    origins.push(origin.into());
                    directions.push((rotation * Vector3::from(*d)).into());
                }
            }
            for s in &self.sole_points {
                origins.push((position + rotation * Vector3::from(*s) + lift).into());
                directions.push([0.0, 0.0, -1.0]);
            }
        }
        let max_distance = self
            .toe_max_distance
            .max(self.sole_max_distance + self.sole_lift);
        let mut hits = vec![0.0; origins.len()];
        terrain.ray_cast_with_mode(
            &origins,
            &directions,
            max_distance,
            RayMode::Solid,
            &mut hits,
        )?;
        for (k, foot) in hits.chunks_exact(per_foot).enumerate() {
            let (toe, sole) = foot.split_at(toe_rays);
            d_toe[k] = toe.iter().copied().fold(self.toe_max_distance, f64::min);
            d_sole[k] = sole
                .iter()
                .map(|&h| (h - self.sole_lift).clamp(0.0, self.sole_max_distance))
                .fold(0.0, f64::max);
        }
        Ok(())
    }

    /// World positions of the sole sample points of feet at `foot_pos[n]` with orientations
    /// `foot_quat[n]` (w, x, y, z; normalised here): `out[n * S + s]` is point `s` of foot `n`.
    ///
    /// # Errors
    /// [`FootholdError::LengthMismatch`] (`out` must hold N x S points),
    /// [`FootholdError::NonFinitePosition`] or [`FootholdError::InvalidQuaternion`], naming the
    /// first bad foot.
    pub fn sole_points_world(
        &self,
        foot_pos: &[[f64; 3]],
        foot_quat: &[[f64; 4]],
        out: &mut [[f64; 3]],
    ) -> Result<(), FootholdError> {
        let per_foot = self.sole_points.len();
        for (what, expected, got) in [
            ("foot_quat", foot_pos.len(), foot_quat.len()),
            ("out", foot_pos.len() * per_foot, out.len()),
        ] {
            if got != expected {
                return Err(FootholdError::LengthMismatch {
                    what,
                    expected,
                    got,
                });
            }
        }
        for (index, ((p, q), points)) in foot_pos
            .iter()
            .zip(foot_quat)
            .zip(out.chunks_exact_mut(per_foot))
            .enumerate()
        {
            let (position, rotation) = foot_pose(index, p, q)?;
            for (point, s) in points.iter_mut().zip(&self.sole_points) {
                *point = (position + rotation * Vector3::from(*s)).into();
            }
        }
        Ok(())
    }
}

/// The checked pose of foot `index`: a finite position and a normalisable quaternion.
fn foot_pose(
    index: usize,
    p: &[f64; 3],
    q: &[f64; 4],
) -> Result<(Point3<f64>, UnitQuaternion<f64>), FootholdError> {
    if p.iter().any(|v| !v.is_finite()) {
        return Err(FootholdError::NonFinitePosition {
            index,
            position: *p,
        });
    }
    let norm_sq = q.iter().map(|v| v * v).sum::<f64>();
    if !norm_sq.is_finite() || norm_sq < 1e-24 {
        return Err(FootholdError::InvalidQuaternion {
            index,
            quaternion: *q,
        });
    }
    let rotation = UnitQuaternion::new_normalize(Quaternion::new(q[0], q[1], q[2], q[3]));
    Ok((Point3::from(*p), rotation))
}

impl Default for FootGeometry {
    fn default() -> Self {
        Self::kuavo()
    }
}

/// The toe penalty `r_toe = -max(0, ((threshold - d_toe) / threshold)^3)`; `threshold > 0`.
pub fn reward_toe(d_toe: f64, threshold: f64) -> f64 {
    let x = (threshold - d_toe) / threshold;
    -(x * x * x).max(0.0)
}

/// The sole penalty `r_sole = -clip(d_sole - threshold, 0, 1) * contact`, `contact` in {0, 1}
/// (or a contact probability).
pub fn reward_sole(d_sole: f64, threshold: f64, contact: f64) -> f64 {
    -(d_sole - threshold).clamp(0.0, 1.0) * contact
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sole_points_in_the_world_are_the_foot_frame_points_moved_with_the_foot() {
        let g = FootGeometry::kuavo();
        let s = g.sole_points().len();
        // A quarter turn about z: foot x -> world y, foot y -> world -x.
        let (c, h) = (
            std::f64::consts::FRAC_PI_4.cos(),
            std::f64::consts::FRAC_PI_4.sin(),
        );
        let mut out = vec![[0.0; 3]; 2 * s];
        g.sole_points_world(
            &[[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]],
            &[[1.0, 0.0, 0.0, 0.0], [2.0 * c, 0.0, 0.0, 2.0 * h]],
            &mut out,
        )
        .unwrap();
        for (k, p) in g.sole_points().iter().enumerate() {
            let moved = out[k];
            assert!(
                (moved[0] - (p[0] + 1.0)).abs() < 1e-12 && (moved[2] - (p[2] + 3.0)).abs() < 1e-12
            );
            let turned = out[s + k];
            assert!((turned[0] + p[1]).abs() < 1e-12 && (turned[1] - p[0]).abs() < 1e-12);
            assert!((turned[2] - p[2]).abs() < 1e-12);
        }
        let mut short = vec![[0.0; 3]; s];
        assert!(matches!(
            g.sole_points_world(
                &[[0.0; 3], [0.0; 3]],
                &[[1.0, 0.0, 0.0, 0.0]; 2],
                &mut short
            ),
            Err(FootholdError::LengthMismatch { what: "out", .. })
        ));
        assert!(matches!(
            g.sole_points_world(
                &[[f64::NAN, 0.0, 0.0]],
                &[[1.0, 0.0, 0.0, 0.0]],
                &mut out[..s]
            ),
            Err(FootholdError::NonFinitePosition { index: 0, .. })
        ));
    }

    #[test]
    fn toe_penalty_matches_the_formula() {
        assert_eq!(reward_toe(0.0, 0.03), -1.0);
        assert_eq!(reward_toe(0.03, 0.03), 0.0);
        assert_eq!(reward_toe(0.2, 0.03), 0.0);
        let d: f64 = 0.015;
        assert!((reward_toe(d, 0.03) + 0.125).abs() < 1e-15);
    }

    #[test]
    fn sole_penalty_needs_contact_and_saturates() {
        assert_eq!(reward_sole(0.5, 0.02, 0.0), 0.0);
        assert!((reward_sole(0.12, 0.02, 1.0) + 0.1).abs() < 1e-15);
        assert_eq!(reward_sole(5.0, 0.02, 1.0), -1.0);
        assert_eq!(reward_sole(0.01, 0.02, 1.0), 0.0);
    }

    #[test]
    fn kuavo_geometry_is_valid() {
        let g = FootGeometry::kuavo();
        let rebuilt = FootGeometry::new(
            g.toe_origins().to_vec(),
            g.toe_directions().to_vec(),
            g.sole_points().to_vec(),
            g.toe_max_distance(),
            g.sole_max_distance(),
            g.sole_lift(),
        )
        .unwrap();
        assert_eq!(rebuilt.toe_origins(), g.toe_origins());
        assert_eq!(g.sole_points().len(), 9);
    }
}
