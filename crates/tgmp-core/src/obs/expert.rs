//! The expert state `s_t = [q, qdot, p_ee]` (docs/specification.md section 2).

use super::builder::check_array;
use super::error::ObsError;
use crate::kuavo::{END_EFFECTORS, POLICY_JOINTS};
use crate::robot::{KinematicsError, LinkPoint, RobotModel};

/// Assembles expert states `[q (J), qdot (J), p_ee (E x 3, root frame)]` for a batch, with
/// the end-effector positions from the robot's forward kinematics. Model joints outside the
/// state (the Kuavo's head) are held at 0. Scratch buffers grow with the batch size and are then
/// reused, so repeated calls with one batch size do not allocate.
#[derive(Debug, Clone)]
pub struct ExpertStateBuilder {
    model: RobotModel,
    joint_dofs: Vec<usize>,
    points: Vec<LinkPoint>,
    full_q: Vec<f64>,
    positions: Vec<f64>,
}

impl ExpertStateBuilder {
    /// A builder for the state joints `joints` (model joint names, in state order) and the
    /// end effectors `(link, point in link frame)`.
    ///
    /// # Errors
    /// [`ObsError::Kinematics`] naming a joint or link the model lacks.
    pub fn new(
        model: RobotModel,
        joints: &[&str],
        end_effectors: &[(&str, [f64; 3])],
    ) -> Result<Self, ObsError> {
        let joint_dofs = joints
            .iter()
            .map(|&name| {
                model
                    .joint_index(name)
                    .ok_or_else(|| KinematicsError::UnknownJoint {
                        joint: name.to_owned(),
                    })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let points = model.link_points(end_effectors)?;
        Ok(Self {
            model,
            joint_dofs,
            points,
            full_q: Vec::new(),
            positions: Vec::new(),
        })
    }

    /// The Kuavo 4Pro expert state: the 26 policy joints and the four end effectors of
    /// [`crate::kuavo::END_EFFECTORS`] (64 values).
    ///
    /// # Errors
    /// As [`ExpertStateBuilder::new`].
    pub fn kuavo(model: RobotModel) -> Result<Self, ObsError> {
        Self::new(model, &POLICY_JOINTS, &END_EFFECTORS)
    }

    /// Joints in the state (J).
    #[must_use]
    pub fn num_joints(&self) -> usize {
        self.joint_dofs.len()
    }

    /// End effectors in the state (E).
    #[must_use]
    pub fn num_end_effectors(&self) -> usize {
        self.points.len()
    }

    /// Values per state: `2 J + 3 E`.
    #[must_use]
    pub fn state_dim(&self) -> usize {
        2 * self.num_joints() + 3 * self.num_end_effectors()
    }

    /// The robot model.
    #[must_use]
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// Writes the expert states of a batch into `out` (`N x state_dim`); `q` and `qdot` hold
    /// `N x J` values, `N` is taken from `out`.
    ///
    /// # Errors
    /// [`ObsError::NotMultiple`] if `out` is not a whole number of states, [`ObsError::Length`]
    /// for mismatched inputs, [`ObsError::NonFinite`] for a NaN or
    /// infinite input.
    pub fn build(&mut self, q: &[f64], qdot: &[f64], out: &mut [f64]) -> Result<(), ObsError> {
        let dim = self.state_dim();
        if dim == 0 || !out.len().is_multiple_of(dim) {
            return Err(ObsError::NotMultiple {
                name: "expert state",
                got: out.len(),
                multiple_of: dim,
            });
        }
        let batch = out.len() / dim;
        let joints = self.num_joints();
        check_array("q", q, batch * joints)?;
        check_array("qdot", qdot, batch * joints)?;

        let dof = self.model.dof();
        self.full_q.clear();
        self.full_q.resize(batch * dof, 0.0);
        for (full, row) in self
            .full_q
            .chunks_exact_mut(dof.max(1))
            .zip(q.chunks_exact(joints.max(1)))
        {
            for (&d, &value) in self.joint_dofs.iter().zip(row) {
                full[d] = value;
            }
        }
        let ee = 3 * self.num_end_effectors();
        self.positions.clear();
        self.positions.resize(batch * ee, 0.0);
        self.model
            .point_positions(&self.points, &self.full_q, &mut self.positions)?;

        for (i, row) in out.chunks_exact_mut(dim).enumerate() {
            row[..joints].copy_from_slice(&q[i * joints..(i + 1) * joints]);
            row[joints..2 * joints].copy_from_slice(&qdot[i * joints..(i + 1) * joints]);
            row[2 * joints..].copy_from_slice(&self.positions[i * ee..(i + 1) * ee]);
        }
        Ok(())
    }
}
