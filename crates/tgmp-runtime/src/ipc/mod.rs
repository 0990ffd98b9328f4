//! The inter-process runtime: iceoryx2 services, the control loop process and the perception
//! process.

pub mod perception;
pub mod run_loop;
pub mod services;

pub use run_loop::{RunError, RunOptions, RunSummary, run};
pub use services::ServiceError;
