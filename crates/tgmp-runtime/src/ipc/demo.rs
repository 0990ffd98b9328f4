//! The built-in default job (`tgmp-runtime` with no arguments): a bundled sim2sim recording
//! played back over iceoryx2 as a live robot would publish it, through the whole control loop.
//!
//! A "robot" thread with its own iceoryx2 node publishes the recording's `tgmp/robot/state`,
//! `tgmp/perception/elevation` and `tgmp/operator/command` messages at their recorded times;
//! the control loop ([`super::run`]) runs against them exactly as against the robot (watchdog,
//! state machine, policy, safety, MCAP log) for the recording's number of ticks. Services get a
//! per-process prefix so the demo never talks to a real robot's services. Afterwards the
//! recording itself is replayed through the same pipeline ([`crate::replay`]) with the bundled
//! config (the recording's own paths are the recording machine's), which says whether the
//! bundled policy reproduces the recorded actions bit for bit.

use std::path::{Path, PathBuf};
use std::thread;
use std::time::{Duration, Instant};

use crate::config::{ConfigError, RuntimeConfig, ServicesConfig};
use crate::contract::ContractError;
use crate::controller::{Controller, ControllerError};
use crate::log::channels::{RUN_METADATA, TICK_TOPIC};
use crate::log::json::DecodeError;
use crate::msg::{ElevationMap, OperatorCommand, RobotState};
use crate::policy::{Policy, PolicyLoadError};
use crate::replay::{
    LoggedInput, META_CONFIG, ReplayError, ReplaySummary, read_run_metadata, replay_with_config,
    run_metadata,
};
use crate::robot::{RobotError, RobotLimits};

use super::run_loop::{RunError, RunOptions, RunSummary, run};
use super::services::{self, ServiceError};

/// File names inside the bundle directory.
pub const CONFIG_FILE: &str = "runtime.toml";
/// The recording.
pub const RECORDING_FILE: &str = "recording.mcap";

/// Errors of the demo.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// A bundled file is missing or unreadable.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The recording is not a valid MCAP file.
    #[error("recording {path} is not a valid MCAP file: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The mcap error.
        source: mcap::McapError,
    },
    /// The recording lacks its run metadata.
    #[error("recording {0} has no `{RUN_METADATA}` metadata with the run's config")]
    Metadata(PathBuf),
    /// A recorded message does not decode.
    #[error("recorded message {index} on `{topic}` does not decode: {source}")]
    Decode {
        /// Index in the file.
        index: usize,
        /// Its topic.
        topic: String,
        /// The problem.
        source: DecodeError,
    },
    /// The bundled config is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The robot description could not be loaded.
    #[error(transparent)]
    Robot(#[from] RobotError),
    /// The bundled policy could not be loaded.
    #[error(transparent)]
    Policy(#[from] PolicyLoadError),
    /// The bundled policy does not fit the robot and config.
    #[error("bundled policy contract does not fit: {0}")]
    Contract(#[from] ContractError),
    /// The controller could not be built.
    #[error(transparent)]
    Controller(#[from] ControllerError),
    /// The robot thread's services failed.
    #[error(transparent)]
    Service(#[from] ServiceError),
    /// The control loop failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The robot thread panicked.
    #[error("the demo's robot thread panicked")]
    RobotThread,
    /// The replay of the recording failed.
    #[error(transparent)]
    Replay(#[from] ReplayError),
}

/// What the demo did.
#[derive(Debug, Clone)]
pub struct DemoSummary {
    /// The recording played.
    pub recording: PathBuf,
    /// The live run's log.
    pub log: PathBuf,
    /// Messages the robot thread published.
    pub published: u64,
    /// Ticks in the recording.
    pub recorded_ticks: u64,
    /// The executor that ran the policy (`Executor`'s text).
    pub executor: String,
    /// The live control loop.
    pub run: RunSummary,
    /// The recording replayed through the pipeline with the bundled policy.
    pub replay: ReplaySummary,
}

/// Plays the bundle in `dir` (`runtime.toml`, `recording.mcap`, the policy the config names)
/// and writes the live run's log to `log`.
///
/// # Errors
/// [`DemoError`] naming the file, message or service that failed.
pub fn run_demo(dir: &Path, log: &Path) -> Result<DemoSummary, DemoError> {
    let recording = dir.join(RECORDING_FILE);
    let bytes = std::fs::read(&recording).map_err(|source| DemoError::Read {
        path: recording.clone(),
        source,
    })?;
    let (inputs, recorded_ticks) = read_inputs(&recording, &bytes)?;

    let bundled = RuntimeConfig::from_file(&dir.join(CONFIG_FILE))?;
    let mut config = bundled.clone();
    config.services = prefixed(
        &config.services,
        &format!("tgmp-demo/{}", std::process::id()),
    );
    config.log.path = log.to_owned();
    let limits = RobotLimits::from_urdf_file(&config.robot_urdf)?;
    let policy = Policy::load_with(&config.policy, config.inference)?;
    let contract = policy.contract().clone();
    contract.check(&limits, &config.deployment())?;
    let metadata = run_metadata(&config, &policy);
    let executor = policy.executor().to_string();
    let policy_path = config.policy.clone();
    let mut controller = Controller::new(&config, &contract, limits, policy)?;

    let names = config.services.clone();
    let robot = thread::Builder::new()
        .name("tgmp-demo-robot".into())
        .spawn(move || publish(&names, &inputs))
        .map_err(|source| DemoError::Read {
            path: recording.clone(),
            source,
        })?;
    let options = RunOptions {
        max_ticks: Some(recorded_ticks),
        verbose: false,
    };
    let run_summary = run(&config, &mut controller, &options, metadata)?;
    let published = robot.join().map_err(|_| DemoError::RobotThread)??;

    let replay_out = log.with_extension("replay.mcap");
    let replay_summary =
        replay_with_config(&recording, Some(&policy_path), &replay_out, Some(bundled))?;
    Ok(DemoSummary {
        recording,
        log: log.to_owned(),
        published,
        recorded_ticks,
        executor,
        run: run_summary,
        replay: replay_summary,
    })
}

/// The recorded robot-side inputs with their offsets from the first one, and the number of
/// recorded ticks.
fn read_inputs(
    path: &Path,
    bytes: &[u8],
) -> Result<(Vec<(Duration, LoggedInput)>, u64), DemoError> {
    let mcap_err = |source| DemoError::Mcap {
        path: path.to_owned(),
        source,
    };
    let meta = read_run_metadata(bytes).map_err(mcap_err)?;
    let config = meta.as_ref().and_then(|m| m.get(META_CONFIG));
    let names = match config {
        Some(text) => RuntimeConfig::from_toml_str(text)?.services,
        None => return Err(DemoError::Metadata(path.to_owned())),
    };
    let mut inputs = Vec::new();
    let mut ticks = 0;
    let mut first = None;
    for (index, message) in mcap::MessageStream::new(bytes)
        .map_err(mcap_err)?
        .enumerate()
    {
        let message = message.map_err(mcap_err)?;
        let topic = message.channel.topic.as_str();
        let Some(input) = LoggedInput::decode(&names, topic, &message.data) else {
            if topic == TICK_TOPIC {
                ticks += 1;
            }
            continue;
        };
        let input = input.map_err(|source| DemoError::Decode {
            index,
            topic: topic.to_owned(),
            source,
        })?;
        let t0 = *first.get_or_insert(message.log_time);
        let offset = Duration::from_nanos(message.log_time.saturating_sub(t0));
        inputs.push((offset, input));
    }
    Ok((inputs, ticks))
}

/// `names` with every service under `prefix`.
fn prefixed(names: &ServicesConfig, prefix: &str) -> ServicesConfig {
    let p = |name: &str| format!("{prefix}/{name}");
    ServicesConfig {
        robot_state: p(&names.robot_state),
        robot_command: p(&names.robot_command),
        points: p(&names.points),
        elevation: p(&names.elevation),
        operator: p(&names.operator),
        status: p(&names.status),
    }
}

/// The robot thread: publishes every input at its offset; returns how many it sent.
fn publish(names: &ServicesConfig, inputs: &[(Duration, LoggedInput)]) -> Result<u64, DemoError> {
    let node = services::passive_node("tgmp-demo-robot")?;
    let state_pub = services::publisher::<RobotState>(&node, &names.robot_state)?;
    let map_pub = services::publisher::<ElevationMap>(&node, &names.elevation)?;
    let operator_pub = services::publisher::<OperatorCommand>(&node, &names.operator)?;
    let start = Instant::now();
    let mut sent = 0;
    for (offset, input) in inputs {
        if let Some(wait) = offset.checked_sub(start.elapsed()) {
            thread::sleep(wait);
        }
        match input {
            LoggedInput::State(s) => services::send(&state_pub, &names.robot_state, s.as_ref())?,
            LoggedInput::Map(m) => services::send(&map_pub, &names.elevation, m.as_ref())?,
            LoggedInput::Operator(o) => services::send(&operator_pub, &names.operator, o)?,
        }
        sent += 1;
    }
    Ok(sent)
}
