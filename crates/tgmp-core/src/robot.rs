//! Robot kinematics from a URDF: a kinematic tree and batched forward kinematics.
//!
//! [`RobotModel::from_urdf_str`] reads any URDF with revolute, continuous, prismatic and fixed
//! joints (origins with `rpy`, links in any file order) into a tree rooted at the one link that
//! is no joint's child. Forward kinematics gives the pose of every link in the root-link frame,
//! for one configuration ([`RobotModel::link_poses`]) or a batch spread over rayon's pool
//! ([`RobotModel::forward_kinematics`]), and the positions of points fixed to links
//! ([`RobotModel::point_positions`], e.g. the expert state's end effectors).
//!
//! The crate does no file I/O: the URDF arrives as a string.
//!
//! ```
//! use tgmp_core::robot::RobotModel;
//!
//! let urdf = r#"<robot name="arm">
//!   <link name="base"/> <link name="tip"/>
//!   <joint name="j" type="revolute">
//!     <parent link="base"/> <child link="tip"/>
//!     <origin xyz="0 0 1" rpy="0 0 0"/> <axis xyz="0 0 1"/>
//!     <limit lower="-1" upper="1" effort="10" velocity="2"/>
//!   </joint>
//! </robot>"#;
//! let model = RobotModel::from_urdf_str(urdf)?;
//! let mut poses = vec![0.0; model.num_links() * 7];
//! model.forward_kinematics(&[0.5], &mut poses)?;
//! assert_eq!(poses[7 + 2], 1.0); // the tip is 1 m above the base
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod diagnose;
mod error;
mod fk;
mod model;

pub use error::{KinematicsError, UrdfError};
pub use fk::{LinkPoint, POSE_DIM};
pub use model::{Joint, JointKind, JointLimits, RobotModel};
