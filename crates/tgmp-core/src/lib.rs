//! Deterministic geometry shared by tgmp's training and deployment.
//!
//! Everything that both the Python training code and the Rust runtime compute about the
//! robot and the terrain lives here, once: URDF kinematics ([`robot`]), the Kuavo 4Pro
//! constants ([`kuavo`]), terrain generation and batched ray casts ([`terrain`]), the
//! 9 x 7 height scan ([`scan`]), the foothold distances ([`foothold`]) and the observation
//! layout of the policy contract ([`obs`]).
//!
//! The crate performs no I/O, logs nothing and keeps no threads beyond a call (batch
//! calls use rayon's pool). All geometry is `f64`.

pub mod foothold;
pub mod kuavo;
pub mod obs;
pub mod robot;
pub mod scan;
pub mod terrain;
