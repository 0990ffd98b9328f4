//! The inter-process runtime: iceoryx2 services, the control loop process, the perception
//! process and the built-in demo.

pub mod demo;
pub mod notices;
pub mod perception;
pub mod run_loop;
pub mod services;

pub use run_loop::{RunError, RunOptions, RunSummary, run};
pub use services::ServiceError;
