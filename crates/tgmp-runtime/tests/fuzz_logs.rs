//! The readers of runtime logs on mutated copies of the bundled recording
//! (`assets/sim2sim/recording.mcap`) and of messages of each logged channel written by the
//! runtime's encoder: the cut-log reader (`LogReader`, with and without chunk decoding), the
//! replay's reading of a log (its run metadata, the logged config and every logged input and
//! tick record), and the JSON decoder of each message type. Each returns its value or a typed
//! error, never panics, hangs or allocates without bound. The mutations are those of
//! [`fuzz`]; `cargo test` runs a short corpus, and a long run raises the case count (sized for
//! about 10 minutes each from a measured run: 50,000 mcap cases took 216 s, 22,000 replay cases
//! 506 s, 300,000 cases of each of the six message types 44-49 s, on one core of a 2-core AMD
//! EPYC with a training run on the other):
//!
//! ```text
//! PROPTEST_CASES=140000 cargo test -p tgmp-runtime --test fuzz_logs mcap -- --nocapture
//! PROPTEST_CASES=26000 cargo test -p tgmp-runtime --test fuzz_logs replay -- --nocapture
//! PROPTEST_CASES=650000 cargo test -p tgmp-runtime --test fuzz_logs json -- --nocapture
//! ```
//!
//! (a test prints the cases run, their time, the slowest case and the allocation peak).

#[path = "../../tgmp-core/tests/fuzz/mod.rs"]
mod fuzz;

use std::path::Path;
use std::time::Duration;

use mcap::records::Record;
use serde::de::DeserializeOwned;
use tgmp_runtime::config::RuntimeConfig;
use tgmp_runtime::controller::PolicyIo;
use tgmp_runtime::log::LogReader;
use tgmp_runtime::log::channels::TICK_TOPIC;
use tgmp_runtime::log::foxglove::{Grid, PointCloud};
use tgmp_runtime::log::json::{self, DecodeError, TickRecord};
use tgmp_runtime::log::recover::End;
use tgmp_runtime::msg::{self, ElevationMap, OperatorCommand, RobotCommand, RobotState};
use tgmp_runtime::replay::{LoggedInput, META_CONFIG, read_run_metadata};

#[global_allocator]
static ALLOC: fuzz::Counting = fuzz::Counting;

fn recording() -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/sim2sim/recording.mcap"))
        .unwrap()
}

/// Every record of `bytes` that [`LogReader`] yields, and where it stopped.
fn read_log(bytes: &[u8], chunks: bool) -> Result<(), mcap::McapError> {
    let mut reader = LogReader::new(bytes)?;
    if !chunks {
        reader = reader.skip_chunks();
    }
    for record in reader.by_ref() {
        drop(record);
    }
    let extent = reader.extent();
    assert_ne!(
        extent.end,
        End::Reading,
        "the reader stopped without saying why"
    );
    assert!(extent.complete_bytes <= extent.bytes && extent.bytes == bytes.len() as u64);
    Ok(())
}

#[test]
fn mcap_reader_survives_mutations() {
    let seed = recording();
    read_log(&seed, true).unwrap();
    fuzz::run("mcap", &seed, false, 48, Duration::from_secs(10), |bytes| {
        read_log(&bytes, true)?;
        read_log(&bytes, false)
    });
}

/// What went wrong in [`replay_read`].
#[derive(Debug, thiserror::Error)]
enum ReplayReadError {
    #[error(transparent)]
    Mcap(#[from] mcap::McapError),
    #[error("no run metadata")]
    Metadata,
    #[error(transparent)]
    Config(#[from] tgmp_runtime::config::ConfigError),
    #[error(transparent)]
    Decode(#[from] DecodeError),
}

/// What a replay reads of a log before and while it feeds the controller: the run metadata,
/// the logged config, then every logged input and tick record in file order.
fn replay_read(bytes: &[u8]) -> Result<(), ReplayReadError> {
    let meta = read_run_metadata(bytes)?.ok_or(ReplayReadError::Metadata)?;
    let config =
        RuntimeConfig::from_toml_str(meta.get(META_CONFIG).ok_or(ReplayReadError::Metadata)?)?;
    let mut topics = std::collections::HashMap::new();
    for record in LogReader::new(bytes)? {
        match record {
            Record::Channel(c) => {
                topics.insert(c.id, c.topic);
            }
            Record::Message { header, data } => {
                let Some(topic) = topics.get(&header.channel_id) else {
                    continue;
                };
                if let Some(input) = LoggedInput::decode(&config.services, topic, &data) {
                    input?;
                } else if topic == TICK_TOPIC {
                    json::decode::<TickRecord>(&data)?;
                }
            }
            _ => {}
        }
    }
    Ok(())
}

#[test]
fn replay_reader_survives_mutations() {
    let seed = recording();
    replay_read(&seed).unwrap();
    fuzz::run(
        "replay",
        &seed,
        false,
        48,
        Duration::from_secs(10),
        |bytes| replay_read(&bytes),
    );
}

/// Runs the fuzz cases of the decoder of `M` from `message`, as the runtime encodes it.
fn fuzz_decode<M: DeserializeOwned + 'static>(
    target: &str,
    message: Vec<u8>,
    check: fn(M) -> Result<(), DecodeError>,
) {
    check(json::decode(&message).unwrap()).unwrap();
    fuzz::run(
        target,
        &message,
        true,
        64,
        Duration::from_secs(10),
        move |bytes| json::decode::<M>(&bytes).and_then(check),
    );
}

fn accept<M>(_: M) -> Result<(), DecodeError> {
    Ok(())
}

#[test]
fn json_decoders_survive_mutations() {
    let mut state = RobotState {
        time_ns: 1_000_000,
        sequence: 7,
        ..RobotState::default()
    };
    state.q[3] = 0.25;
    state.tau[2] = f64::NAN;
    state.gyro = [f64::INFINITY, -1.5, -0.0];
    fuzz_decode(
        "json RobotState",
        json::encode(&state),
        accept::<RobotState>,
    );

    let mut command = RobotCommand::default();
    command.q_target[0] = 0.5;
    command.kp[1] = f64::NAN;
    fuzz_decode(
        "json RobotCommand",
        json::encode(&command),
        accept::<RobotCommand>,
    );

    let operator = OperatorCommand {
        velocity: [0.3, f64::NAN, f64::NEG_INFINITY],
        request: 1,
        ..OperatorCommand::default()
    };
    fuzz_decode(
        "json OperatorCommand",
        json::encode(&operator),
        accept::<OperatorCommand>,
    );

    let mut io = PolicyIo::default();
    io.proprio[0] = f32::NAN;
    io.action[25] = 0.125;
    let tick = TickRecord {
        time_ns: 5,
        dt_s: 0.02,
        tick: 1,
        mode: 2,
        deadline_missed: true,
        io: Some(io),
    };
    fuzz_decode("json TickRecord", json::encode(&tick), accept::<TickRecord>);

    let mut map = ElevationMap::zeroed_box();
    map.origin = [-1.0, 2.5];
    map.resolution = 0.05;
    map.rows = 3;
    map.cols = 4;
    map.heights[..12].copy_from_slice(&[0.5; 12]);
    map.heights[5] = f32::NAN;
    fuzz_decode(
        "json Grid",
        json::encode(&Grid::from_map(&map)),
        |g: Grid| g.to_map().map(drop),
    );

    let mut cloud = msg::PointCloud::zeroed_box();
    cloud.sensor_quat = [1.0, 0.0, 0.0, 0.0];
    cloud.count = 3;
    cloud.points[1] = [f32::NAN, 1.0, 2.0];
    fuzz_decode(
        "json PointCloud",
        json::encode(&PointCloud::from(&*cloud)),
        accept::<PointCloud>,
    );
}
