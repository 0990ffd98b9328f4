//! The kinematic tree built from a URDF.

use std::collections::HashMap;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use super::diagnose::explain_parse_failure;
use super::error::UrdfError;

/// How a joint moves its child link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis, within position limits.
    Revolute,
    /// Rotation about the axis, unlimited.
    Continuous,
    /// Translation along the axis, within position limits.
    Prismatic,
    /// No motion: the child is rigidly attached.
    Fixed,
}

impl JointKind {
    /// Whether the joint has a degree of freedom.
    #[must_use]
    pub fn is_movable(self) -> bool {
        self != Self::Fixed
    }
}

/// Position, effort and velocity limits of a movable joint (SI units: rad or m, N m or N,
/// rad/s or m/s). A continuous joint has infinite position limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit.
    pub lower: f64,
    /// Upper position limit.
    pub upper: f64,
    /// Effort (torque or force) limit.
    pub effort: f64,
    /// Velocity limit.
    pub velocity: f64,
}

/// One joint of the tree.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The joint's name.
    pub name: String,
    /// How it moves.
    pub kind: JointKind,
    /// Index of the parent link in [`RobotModel::link_names`].
    pub parent: usize,
    /// Index of the child link in [`RobotModel::link_names`].
    pub child: usize,
    /// Child frame at zero joint position, in the parent link frame.
    pub origin: Isometry3<f64>,
    /// Unit motion axis in the joint frame (unused for fixed joints).
    pub axis: Unit<Vector3<f64>>,
    /// Limits (movable joints; a fixed joint carries zeros).
    pub limits: JointLimits,
    /// Index of this joint's coordinate in the joint-position vector, for movable joints.
    pub dof: Option<usize>,
}

/// A kinematic tree: links, joints and the order in which forward kinematics visits them.
///
/// Movable joints (revolute, continuous, prismatic) are the degrees of freedom, numbered in
/// file order; links keep their file order. Build one with [`RobotModel::from_urdf_str`].
#[derive(Debug, Clone)]
pub struct RobotModel {
    pub(super) name: String,
    pub(super) link_names: Vec<String>,
    pub(super) joints: Vec<Joint>,
    /// Indices into `joints` of the movable joints, in dof order.
    pub(super) movable: Vec<usize>,
    pub(super) movable_names: Vec<String>,
    pub(super) root: usize,
    /// Joint indices in an order where every joint's parent link is placed before it.
    pub(super) visit: Vec<usize>,
}

impl RobotModel {
    /// Parses URDF text (with urdf-rs) and builds the tree.
    ///
    /// # Errors
    /// [`UrdfError`] naming the element at fault: unparsable text, an unknown or unsupported
    /// joint type, a joint without parent or child or naming an undefined link, duplicate
    /// names, more than one root, a cycle, a non-finite number, a zero axis, inverted limits.
    pub fn from_urdf_str(text: &str) -> Result<Self, UrdfError> {
        let robot = urdf_rs::read_from_string(text)
            .map_err(|e| explain_parse_failure(text, e.to_string()))?;
        Self::from_urdf_robot(&robot)
    }

    /// Builds the tree from a robot description already parsed by urdf-rs.
    ///
    /// # Errors
    /// As [`RobotModel::from_urdf_str`], except parse errors.
    pub fn from_urdf_robot(robot: &urdf_rs::Robot) -> Result<Self, UrdfError> {
        if robot.links.is_empty() {
            return Err(UrdfError::NoLinks);
        }
        let mut link_index = HashMap::with_capacity(robot.links.len());
        let mut link_names = Vec::with_capacity(robot.links.len());
        for (i, link) in robot.links.iter().enumerate() {
            if link_index.insert(link.name.as_str(), i).is_some() {
                return Err(UrdfError::DuplicateLink {
                    link: link.name.clone(),
                });
            }
            link_names.push(link.name.clone());
        }

        let mut joints = Vec::with_capacity(robot.joints.len());
        let mut joint_names = HashMap::with_capacity(robot.joints.len());
        let mut parent_joint: Vec<Option<usize>> = vec![None; link_names.len()];
        let mut movable = Vec::new();
        for (j, source) in robot.joints.iter().enumerate() {
            if joint_names.insert(source.name.as_str(), j).is_some() {
                return Err(UrdfError::DuplicateJoint {
                    joint: source.name.clone(),
                });
            }
            let dof = movable.len();
            let joint = convert_joint(source, &link_index, dof)?;
            if let Some(previous) = parent_joint[joint.child] {
                return Err(UrdfError::MultipleParents {
                    link: link_names[joint.child].clone(),
                    first: robot.joints[previous].name.clone(),
                    second: source.name.clone(),
                });
            }
            parent_joint[joint.child] = Some(j);
            if joint.kind.is_movable() {
                movable.push(j);
            }
            joints.push(joint);
        }

        let roots: Vec<usize> = (0..link_names.len())
            .filter(|&l| parent_joint[l].is_none())
            .collect();
        let root = match roots.as_slice() {
            [] => {
                return Err(UrdfError::Cycle {
                    link: link_names[0].clone(),
                });
            }
            [root] => *root,
            [first, second, ..] => {
                return Err(UrdfError::MultipleRoots {
                    first: link_names[*first].clone(),
                    second: link_names[*second].clone(),
                });
            }
        };

        let visit = visit_order(&joints, link_names.len(), root);
        if visit.len() != joints.len() {
            let mut reached = vec![false; link_names.len()];
            reached[root] = true;
            for &j in &visit {
                reached[joints[j].child] = true;
            }
            let link = reached.iter().position(|&r| !r).unwrap_or(root);
            return Err(UrdfError::Cycle {
                link: link_names[link].clone(),
            });
        }

        let movable_names = movable.iter().map(|&j| joints[j].name.clone()).collect();
        Ok(Self {
            name: robot.name.clone(),
            link_names,
            joints,
            movable,
            movable_names,
            root,
            visit,
        })
    }

    /// The robot's name attribute.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Link names in file order: the order of forward-kinematics results.
    #[must_use]
    pub fn link_names(&self) -> &[String] {
        &self.link_names
    }

    /// Number of links.
    #[must_use]
    pub fn num_links(&self) -> usize {
        self.link_names.len()
    }

    /// Index of the root link (the frame every pose is expressed in).
    #[must_use]
    pub fn root_index(&self) -> usize {
        self.root
    }

    /// Name of the root link.
    #[must_use]
    pub fn root_link(&self) -> &str {
        &self.link_names[self.root]
    }

    /// Names of the movable joints in file order: the order of the joint-position vector.
    #[must_use]
    pub fn joint_names(&self) -> &[String] {
        &self.movable_names
    }

    /// Number of degrees of freedom (movable joints).
    #[must_use]
    pub fn dof(&self) -> usize {
        self.movable.len()
    }

    /// All joints, fixed ones included, in file order.
    #[must_use]
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The movable joints in dof order.
    pub fn movable_joints(&self) -> impl ExactSizeIterator<Item = &Joint> + '_ {
        self.movable.iter().map(|&j| &self.joints[j])
    }

    /// Index of a link by name.
    #[must_use]
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.link_names.iter().position(|l| l == name)
    }

    /// Dof index of a movable joint by name.
    #[must_use]
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.movable_names.iter().position(|j| j == name)
    }

    /// Limits of the movable joints in dof order.
    #[must_use]
    pub fn joint_limits(&self) -> Vec<JointLimits> {
        self.movable_joints().map(|j| j.limits).collect()
    }
}

/// Joint indices in breadth-first order from the root; joints unreachable from the root
/// (on a cycle) are left out.
fn visit_order(joints: &[Joint], num_links: usize, root: usize) -> Vec<usize> {
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); num_links];
    for (j, joint) in joints.iter().enumerate() {
        children[joint.parent].push(j);
    }
    let mut order = Vec::with_capacity(joints.len());
    let mut frontier = vec![root];
    let mut next = Vec::new();
    while !frontier.is_empty() {
        for &link in &frontier {
            for &j in &children[link] {
                order.push(j);
                next.push(joints[j].child);
            }
        }
        std::mem::swap(&mut frontier, &mut next);
        next.clear();
    }
    order
}

fn finite3(values: [f64; 3], element: impl FnOnce() -> String) -> Result<[f64; 3], UrdfError> {
    match values.iter().find(|v| !v.is_finite()) {
        None => Ok(values),
        Some(&value) => Err(UrdfError::NonFinite {
            element: element(),
            value,
        }),
    }
}

fn convert_joint(
    source: &urdf_rs::Joint,
    link_index: &HashMap<&str, usize>,
    dof: usize,
) -> Result<Joint, UrdfError> {
    let name = &source.name;
    let kind = match &source.joint_type {
        urdf_rs::JointType::Revolute => JointKind::Revolute,
        urdf_rs::JointType::Continuous => JointKind::Continuous,
        urdf_rs::JointType::Prismatic => JointKind::Prismatic,
        urdf_rs::JointType::Fixed => JointKind::Fixed,
        other => {
            return Err(UrdfError::UnsupportedJointType {
                joint: name.clone(),
                joint_type: format!("{other:?}").to_lowercase(),
            });
        }
    };
    let lookup = |role: &'static str, link: &str| {
        link_index
            .get(link)
            .copied()
            .ok_or_else(|| UrdfError::UnknownLink {
                joint: name.clone(),
                role,
                link: link.to_owned(),
            })
    };
    let parent = lookup("parent", &source.parent.link)?;
    let child = lookup("child", &source.child.link)?;

    let xyz = finite3(source.origin.xyz.0, || format!("joint '{name}' origin xyz"))?;
    let rpy = finite3(source.origin.rpy.0, || format!("joint '{name}' origin rpy"))?;
    let origin = Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    );

    let (axis, limits) = if kind.is_movable() {
        let raw = finite3(source.axis.xyz.0, || format!("joint '{name}' axis xyz"))?;
        let axis = Unit::try_new(Vector3::from(raw), 1e-12).ok_or_else(|| UrdfError::ZeroAxis {
            joint: name.clone(),
        })?;
        (axis, convert_limits(name, kind, &source.limit)?)
    } else {
        let zero = JointLimits {
            lower: 0.0,
            upper: 0.0,
            effort: 0.0,
            velocity: 0.0,
        };
        (Vector3::x_axis(), zero)
    };
    Ok(Joint {
        name: name.clone(),
        kind,
        parent,
        child,
        origin,
        axis,
        limits,
        dof: kind.is_movable().then_some(dof),
    })
}

fn convert_limits(
    joint: &str,
    kind: JointKind,
    limit: &urdf_rs::JointLimit,
) -> Result<JointLimits, UrdfError> {
    for (attribute, value) in [
        ("lower", limit.lower),
        ("upper", limit.upper),
        ("effort", limit.effort),
        ("velocity", limit.velocity),
    ] {
        if value.is_nan() {
            return Err(UrdfError::NonFinite {
                element: format!("joint '{joint}' limit {attribute}"),
                value,
            });
        }
    }
    let (lower, upper) = if kind == JointKind::Continuous {
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        (limit.lower, limit.upper)
    };
    if lower > upper {
        return Err(UrdfError::InvertedLimits {
            joint: joint.to_owned(),
            lower,
            upper,
        });
    }
    Ok(JointLimits {
        lower,
        upper,
        effort: limit.effort,
        velocity: limit.velocity,
    })
}
