//! The URDF reader on mutated copies of the robot's URDF (`assets/robots/kuavo_s45`): it
//! returns the model or a `UrdfError`, never panics, hangs or allocates without bound. The
//! mutations are those of [`fuzz`]; `cargo test` runs a short corpus, and a long run raises
//! the case count:
//!
//! ```text
//! PROPTEST_CASES=200000 cargo test -p tgmp-core --test fuzz_urdf urdf_reader -- --nocapture
//! ```
//!
//! (about 10 minutes: 40,000 cases took 104 s on a shared 2-core machine; the test prints the
//! cases run and their time).

mod fuzz;

use std::time::Duration;

use tgmp_core::robot::RobotModel;

#[global_allocator]
static ALLOC: fuzz::Counting = fuzz::Counting;

const URDF: &str = include_str!("../../../assets/robots/kuavo_s45/kuavo_s45.urdf");

#[test]
fn urdf_reader_survives_mutations() {
    fuzz::run(
        "urdf",
        URDF.as_bytes(),
        true,
        256,
        Duration::from_secs(10),
        |bytes| RobotModel::from_urdf_str(&String::from_utf8_lossy(&bytes)).map(drop),
    );
}

#[test]
fn the_seed_parses() {
    RobotModel::from_urdf_str(URDF).unwrap();
}
