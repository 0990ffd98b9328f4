//! The tgmp deployment runtime: what runs on the robot's control computer.
//!
//! The library holds every stage of the control loop as plain code that the binary, the replay
//! tool, the tests and the Python bindings share:
//!
//! - [`config`]: the TOML configuration (unknown keys are errors);
//! - [`msg`]: the `#[repr(C)]` payloads of the iceoryx2 services (docs/specification.md section 6);
//! - [`nonfinite`]: how the logs write floats, NaN and infinities included;
//! - [`contract`] and [`policy`]: the exported ONNX policy, its `tgmp.contract` metadata checked
//!   against the robot and config, and inference (the allocation-free native executor, checked
//!   against tract at load, or tract);
//! - [`robot`]: the wire motors and their limits from the URDF;
//! - [`terrain_input`]: the height scan from the elevation map (tgmp-perception's fill and
//!   patch sampling); `proprio` comes from `tgmp_core::obs::ObservationBuilder`, as in training;
//! - [`state_machine`] and [`safety`]: modes, faults and target clamping;
//! - [`controller`]: one control tick from the latest inputs to a checked command.
//!
//! With the default `ipc` feature it adds the inter-process parts ([`ipc`]: iceoryx2 services,
//! the loop, the perception process; [`log`]: the MCAP logger; [`replay`]) and the
//! `tgmp-runtime` binary. Without it (as the Python bindings build it) it pulls
//! neither iceoryx2 nor mcap.
//!
//! ```
//! use tgmp_runtime::config::RuntimeConfig;
//!
//! let config = RuntimeConfig::from_toml_str("[rates]\npolicy-hz = 50.0\n")?;
//! assert_eq!(config.policy_dt(), 0.02);
//! # Ok::<(), tgmp_runtime::config::ConfigError>(())
//! ```

pub mod config;
pub mod contract;
pub mod controller;
pub mod latency;
pub mod msg;
pub mod nonfinite;
pub mod policy;
pub mod robot;
pub mod safety;
pub mod state_machine;
pub mod terrain_input;

#[cfg(feature = "ipc")]
pub mod ipc;
#[cfg(feature = "ipc")]
pub mod log;
#[cfg(feature = "ipc")]
pub mod replay;
