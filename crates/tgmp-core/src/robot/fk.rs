//! Forward kinematics: link poses and link-fixed points in the root-link frame.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use rayon::prelude::*;

use super::error::KinematicsError;
use super::model::{JointKind, RobotModel};

/// Values per link pose: `[x, y, z, qw, qx, qy, qz]`.
pub const POSE_DIM: usize = 7;

/// Configurations handed to one rayon task (keeps per-task scratch allocation negligible).
const MIN_CONFIGS_PER_TASK: usize = 16;

/// A point fixed to a link, resolved against a model: see [`RobotModel::link_points`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkPoint {
    /// Link index in [`RobotModel::link_names`].
    pub link: usize,
    /// The point in that link's frame, metres.
    pub point: Point3<f64>,
}

impl RobotModel {
    /// Poses of every link in the root-link frame for one joint configuration, written into
    /// `poses` (one per link, in [`RobotModel::link_names`] order). Allocates nothing.
    ///
    /// # Errors
    /// [`KinematicsError::JointCount`] if `q` does not hold [`RobotModel::dof`] values or
    /// [`KinematicsError::OutputLength`] if `poses` does not hold one entry per link.
    /// Non-finite joint positions are not checked here (see [`RobotModel::forward_kinematics`]).
    pub fn link_poses(
        &self,
        q: &[f64],
        poses: &mut [Isometry3<f64>],
    ) -> Result<(), KinematicsError> {
        if poses.len() != self.num_links() {
            return Err(KinematicsError::OutputLength {
                got: poses.len(),
                per_item: self.num_links(),
            });
        }
        check_joint_count(q.len(), 1, self.dof())?;
        self.poses_unchecked(q, poses);
        Ok(())
    }

    /// Forward kinematics of a batch. `q` holds `N x dof` joint positions (row-major) and
    /// `out` receives `N x num_links x 7` values `[x, y, z, qw, qx, qy, qz]`, links in
    /// [`RobotModel::link_names`] order, in the root-link frame; `N` is
    /// `out.len() / (num_links * 7)`. Quaternions are unit with `qw >= 0`. Runs on rayon's pool.
    ///
    /// # Errors
    /// [`KinematicsError::OutputLength`] if `out` is not a whole number of results,
    /// [`KinematicsError::JointCount`] if `q` does not hold `N x dof` values and
    /// [`KinematicsError::NonFiniteJoint`] for a NaN or infinite joint position.
    pub fn forward_kinematics(&self, q: &[f64], out: &mut [f64]) -> Result<(), KinematicsError> {
        let per_item = self.num_links() * POSE_DIM;
        let batch = self.batch_size(q, out.len(), per_item)?;
        self.for_each_config(q, out, per_item, batch, |poses, out| {
            for (pose, slot) in poses.iter().zip(out.chunks_exact_mut(POSE_DIM)) {
                write_pose(pose, slot);
            }
        });
        Ok(())
    }

    /// Resolves `(link name, point in link frame)` pairs against the model.
    ///
    /// # Errors
    /// [`KinematicsError::UnknownLink`] for a link the model lacks,
    /// [`KinematicsError::NonFinitePoint`] for a NaN or infinite coordinate.
    pub fn link_points(
        &self,
        points: &[(&str, [f64; 3])],
    ) -> Result<Vec<LinkPoint>, KinematicsError> {
        points
            .iter()
            .enumerate()
            .map(|(index, &(link, p))| {
                let link_idx =
                    self.link_index(link)
                        .ok_or_else(|| KinematicsError::UnknownLink {
                            link: link.to_owned(),
                        })?;
                if p.iter().any(|v| !v.is_finite()) {
                    return Err(KinematicsError::NonFinitePoint {
                        index,
                        link: link.to_owned(),
                    });
                }
                Ok(LinkPoint {
                    link: link_idx,
                    point: Point3::from(p),
                })
            })
            .collect()
    }

    /// The expert state's four end effectors of the Kuavo 4Pro
    /// ([`crate::kuavo::END_EFFECTORS`]: left sole centre, right sole centre, left hand, right hand).
    ///
    /// # Errors
    /// [`KinematicsError::UnknownLink`] if the model lacks one of their links.
    pub fn kuavo_end_effectors(&self) -> Result<Vec<LinkPoint>, KinematicsError> {
        self.link_points(&crate::kuavo::END_EFFECTORS)
    }

    /// Positions of link-fixed `points` in the root-link frame for a batch: `q` holds
    /// `N x dof` values and `out` receives `N x points.len() x 3`, with `N` taken from
    /// `out.len()`. Runs on rayon's pool.
    ///
    /// # Errors
    /// As [`RobotModel::forward_kinematics`]; `points` must come from this model's
    /// [`RobotModel::link_points`] (an out-of-range link index gives
    /// [`KinematicsError::UnknownLink`]).
    pub fn point_positions(
        &self,
        points: &[LinkPoint],
        q: &[f64],
        out: &mut [f64],
    ) -> Result<(), KinematicsError> {
        if let Some(bad) = points.iter().find(|p| p.link >= self.num_links()) {
            return Err(KinematicsError::UnknownLink {
                link: format!("#{}", bad.link),
            });
        }
        let per_item = points.len() * 3;
        if per_item == 0 {
            return Ok(());
        }
        let batch = self.batch_size(q, out.len(), per_item)?;
        self.for_each_config(q, out, per_item, batch, |poses, out| {
            for (p, slot) in points.iter().zip(out.chunks_exact_mut(3)) {
                let world = poses[p.link] * p.point;
                slot.copy_from_slice(&[world.x, world.y, world.z]);
            }
        });
        Ok(())
    }

    /// Positions of the Kuavo end effectors ([`RobotModel::kuavo_end_effectors`]) for a batch:
    /// `out` receives `N x 4 x 3` values.
    ///
    /// # Errors
    /// As [`RobotModel::point_positions`] and [`RobotModel::kuavo_end_effectors`].
    pub fn end_effector_positions(
        &self,
        q: &[f64],
        out: &mut [f64],
    ) -> Result<(), KinematicsError> {
        let points = self.kuavo_end_effectors()?;
        self.point_positions(&points, q, out)
    }

    /// Checks the buffer sizes and joint values of a batch call and returns the batch size.
    fn batch_size(
        &self,
        q: &[f64],
        out_len: usize,
        per_item: usize,
    ) -> Result<usize, KinematicsError> {
        if !out_len.is_multiple_of(per_item) {
            return Err(KinematicsError::OutputLength {
                got: out_len,
                per_item,
            });
        }
        let batch = out_len / per_item;
        check_joint_count(q.len(), batch, self.dof())?;
        if let Some(index) = q.iter().position(|v| !v.is_finite()) {
            return Err(KinematicsError::NonFiniteJoint {
                index,
                value: q[index],
            });
        }
        Ok(batch)
    }

    /// Runs `write(poses, out_chunk)` for every configuration of a checked batch, in parallel.
    fn for_each_config<F>(
        &self,
        q: &[f64],
        out: &mut [f64],
        per_item: usize,
        batch: usize,
        write: F,
    ) where
        F: Fn(&[Isometry3<f64>], &mut [f64]) + Sync,
    {
        let dof = self.dof();
        let n_links = self.num_links();
        out.par_chunks_mut(per_item)
            .enumerate()
            .with_min_len(MIN_CONFIGS_PER_TASK)
            .for_each_init(
                || vec![Isometry3::identity(); n_links],
                |poses, (i, out)| {
                    debug_assert!(i < batch);
                    self.poses_unchecked(&q[i * dof..(i + 1) * dof], poses);
                    write(poses, out);
                },
            );
    }

    /// Link poses for one configuration whose sizes have been checked.
    pub(crate) fn poses_unchecked(&self, q: &[f64], poses: &mut [Isometry3<f64>]) {
        poses[self.root] = Isometry3::identity();
        for &j in &self.visit {
            let joint = &self.joints[j];
            let frame = poses[joint.parent] * joint.origin;
            poses[joint.child] = match (joint.kind, joint.dof) {
                (JointKind::Revolute | JointKind::Continuous, Some(d)) => {
                    frame * UnitQuaternion::from_axis_angle(&joint.axis, q[d])
                }
                (JointKind::Prismatic, Some(d)) => {
                    frame * Translation3::from(joint.axis.into_inner() * q[d])
                }
                _ => frame,
            };
        }
    }
}

fn check_joint_count(got: usize, batch: usize, dof: usize) -> Result<(), KinematicsError> {
    if got == batch * dof {
        Ok(())
    } else {
        Err(KinematicsError::JointCount {
            got,
            expected: batch * dof,
            batch,
            dof,
        })
    }
}

/// Writes `[x, y, z, qw, qx, qy, qz]` with the quaternion's sign chosen so that `qw >= 0`.
fn write_pose(pose: &Isometry3<f64>, out: &mut [f64]) {
    let t = &pose.translation.vector;
    let q = pose.rotation.quaternion();
    let sign = if q.w < 0.0 { -1.0 } else { 1.0 };
    out.copy_from_slice(&[
        t.x,
        t.y,
        t.z,
        sign * q.w,
        sign * q.i,
        sign * q.j,
        sign * q.k,
    ]);
}

#[cfg(test)]
mod tests {
    use super::*;

    const ARM: &str = r#"<robot name="arm">
        <link name="base"/><link name="upper"/><link name="fore"/>
        <joint name="shoulder" type="revolute">
          <parent link="base"/><child link="upper"/>
          <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 1 0"/>
          <limit lower="-2" upper="2" effort="10" velocity="3"/>
        </joint>
        <joint name="elbow" type="revolute">
          <parent link="upper"/><child link="fore"/>
          <origin xyz="0 0 -0.3" rpy="0 0 0"/><axis xyz="0 1 0"/>
          <limit lower="-2" upper="2" effort="10" velocity="3"/>
        </joint>
      </robot>"#;

    #[test]
    fn batch_matches_single_configuration_calls() {
        let model = RobotModel::from_urdf_str(ARM).unwrap();
        let q: Vec<f64> = (0..200).map(|i| (f64::from(i) * 0.37).sin()).collect();
        let mut batch = vec![0.0; 100 * 3 * POSE_DIM];
        model.forward_kinematics(&q, &mut batch).unwrap();
        let mut poses = vec![Isometry3::identity(); 3];
        for i in 0..100 {
            model.link_poses(&q[2 * i..2 * i + 2], &mut poses).unwrap();
            for (l, pose) in poses.iter().enumerate() {
                let mut expected = [0.0; POSE_DIM];
                write_pose(pose, &mut expected);
                let got = &batch[(i * 3 + l) * POSE_DIM..(i * 3 + l + 1) * POSE_DIM];
                assert_eq!(got, expected);
            }
        }
    }

    #[test]
    fn quaternions_are_written_with_nonnegative_w() {
        let model = RobotModel::from_urdf_str(ARM).unwrap();
        let mut out = vec![0.0; 3 * POSE_DIM];
        // shoulder at 3 rad: half angle above pi/2 makes nalgebra's w negative for some inputs.
        model.forward_kinematics(&[1.9, 1.9], &mut out).unwrap();
        for link in out.chunks_exact(POSE_DIM) {
            assert!(link[3] >= 0.0, "{link:?}");
            let norm: f64 = link[3..].iter().map(|v| v * v).sum();
            assert!((norm - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn rejects_bad_batch_sizes() {
        let model = RobotModel::from_urdf_str(ARM).unwrap();
        let mut out = vec![0.0; 2 * 3 * POSE_DIM];
        assert_eq!(
            model.forward_kinematics(&[0.0; 3], &mut out),
            Err(KinematicsError::JointCount {
                got: 3,
                expected: 4,
                batch: 2,
                dof: 2
            })
        );
        let mut ragged = vec![0.0; 3 * POSE_DIM + 1];
        assert!(matches!(
            model.forward_kinematics(&[0.0; 2], &mut ragged),
            Err(KinematicsError::OutputLength { .. })
        ));
        let mut one = vec![0.0; 3 * POSE_DIM];
        assert!(matches!(
            model.forward_kinematics(&[0.0, f64::NAN], &mut one),
            Err(KinematicsError::NonFiniteJoint { index: 1, value }) if value.is_nan()
        ));
    }
}
