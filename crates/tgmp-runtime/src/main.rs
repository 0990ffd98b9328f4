//! The tgmp control loop (being written).

fn main() {}
