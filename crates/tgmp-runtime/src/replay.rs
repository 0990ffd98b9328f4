//! Replay of a runtime log through the same pipeline.
//!
//! The log's `tgmp.run` metadata holds the resolved config and the contract; its messages, read
//! in file order (the order the loop handled them), are fed to a fresh [`Controller`]: each
//! received state, map and operator command with its receive time, and a tick at every
//! `tgmp/runtime/tick` record's time, followed by the record's deadline miss. With the logged
//! policy the actions come out bit for bit as logged; with another policy the new actions are
//! written to a new log for comparison.
//!
//! A log cut short (its process killed) replays up to its last complete chunk
//! ([`crate::log::LogReader`]); [`ReplaySummary::log`] says what was dropped.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use crate::config::{ConfigError, RuntimeConfig, ServicesConfig};
use crate::contract::ContractError;
use crate::controller::Controller;
use crate::log::channels::{RUN_METADATA, TICK_TOPIC};
use crate::log::foxglove::Grid;
use crate::log::json::{self, DecodeError, TickRecord};
use crate::log::{Extent, LogError, LogReader, Logger};
use crate::msg::{ElevationMap, OperatorCommand, RobotState};
use crate::policy::{Policy, PolicyLoadError};
use crate::robot::{RobotError, RobotLimits};

/// Metadata key of the resolved config (TOML).
pub const META_CONFIG: &str = "config";
/// Metadata key of the policy contract (JSON).
pub const META_CONTRACT: &str = "contract";
/// Metadata key of the policy file.
pub const META_POLICY: &str = "policy";
/// Metadata key of the executor that ran the policy (`Executor`'s text).
pub const META_EXECUTOR: &str = "executor";

/// The `tgmp.run` metadata of a run: the resolved `config` (TOML), the policy's contract (JSON),
/// the policy file (`config.policy`) and the executor that ran it.
pub fn run_metadata(config: &RuntimeConfig, policy: &Policy) -> BTreeMap<String, String> {
    let mut meta = BTreeMap::new();
    meta.insert(
        META_CONFIG.to_owned(),
        toml::to_string(config).unwrap_or_default(),
    );
    meta.insert(META_CONTRACT.to_owned(), policy.contract_json().to_owned());
    meta.insert(META_POLICY.to_owned(), config.policy.display().to_string());
    meta.insert(META_EXECUTOR.to_owned(), policy.executor().to_string());
    meta
}

/// The `tgmp.run` metadata of a log's bytes (of its complete records, when it is cut short),
/// None when it has none.
///
/// # Errors
/// The mcap error when the bytes do not start as an MCAP file.
pub fn read_run_metadata(
    bytes: &[u8],
) -> Result<Option<BTreeMap<String, String>>, mcap::McapError> {
    let mut meta = None;
    for record in LogReader::new(bytes)?.skip_chunks() {
        if let mcap::records::Record::Metadata(m) = record
            && m.name == RUN_METADATA
        {
            meta = Some(m.metadata);
        }
    }
    Ok(meta)
}

/// A robot-side input as logged: what the loop received on one of its subscriptions.
#[derive(Debug, Clone)]
pub enum LoggedInput {
    /// `tgmp/robot/state`.
    State(Box<RobotState>),
    /// `tgmp/perception/elevation`.
    Map(Box<ElevationMap>),
    /// `tgmp/operator/command`.
    Operator(OperatorCommand),
}

impl LoggedInput {
    /// The input a logged message on `topic` carries under the service names `services`; None
    /// for any other topic.
    ///
    /// # Errors
    /// The [`DecodeError`] of a message on an input topic that does not decode.
    pub fn decode(
        services: &ServicesConfig,
        topic: &str,
        data: &[u8],
    ) -> Option<Result<Self, DecodeError>> {
        Some(if topic == services.robot_state {
            json::decode(data).map(|s| Self::State(Box::new(s)))
        } else if topic == services.elevation {
            json::decode::<Grid>(data)
                .and_then(|g| g.to_map())
                .map(Self::Map)
        } else if topic == services.operator {
            json::decode(data).map(Self::Operator)
        } else {
            return None;
        })
    }
}

/// Errors of a replay.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The log could not be read.
    #[error("cannot read log {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The log is not a readable MCAP file.
    #[error("log {path} is not a valid MCAP file: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The mcap error.
        source: mcap::McapError,
    },
    /// The log has no `tgmp.run` metadata (or it lacks a key).
    #[error("log {path} has no `{RUN_METADATA}` metadata entry `{key}`")]
    Metadata {
        /// The file.
        path: PathBuf,
        /// The missing key.
        key: &'static str,
    },
    /// The logged config does not parse.
    #[error("the logged config is invalid: {0}")]
    Config(#[from] ConfigError),
    /// The robot description could not be loaded.
    #[error(transparent)]
    Robot(#[from] RobotError),
    /// The policy could not be loaded.
    #[error(transparent)]
    Policy(#[from] PolicyLoadError),
    /// The policy's contract does not fit the logged robot and config.
    #[error("policy contract does not fit the logged run: {0}")]
    Contract(#[from] ContractError),
    /// A logged message does not decode.
    #[error("message {index} on `{topic}` does not decode: {source}")]
    Decode {
        /// Index of the message in the file.
        index: u64,
        /// Its topic.
        topic: String,
        /// The problem.
        source: DecodeError,
    },
    /// The output log failed.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The controller could not be built from the contract.
    #[error(transparent)]
    Controller(#[from] crate::controller::ControllerError),
}

/// How the replayed actions compare with the logged ones.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReplaySummary {
    /// What was read of the log: all of it, or (for a log cut short) its complete chunks.
    pub log: Extent,
    /// Ticks replayed.
    pub ticks: u64,
    /// Ticks where both the log and the replay ran the policy.
    pub policy_ticks: u64,
    /// Of those, ticks whose 26 actions are bit-identical.
    pub identical: u64,
    /// Ticks whose mode differs between log and replay.
    pub mode_mismatches: u64,
    /// Ticks where only one of log and replay ran the policy.
    pub policy_mismatches: u64,
    /// Largest absolute action difference, over the ticks both ran the policy.
    pub max_abs_diff: f32,
    /// First tick whose action differs.
    pub first_difference: Option<u64>,
}

impl ReplaySummary {
    /// True when every tick matched: same modes, and bit-identical actions.
    pub fn bit_identical(&self) -> bool {
        self.mode_mismatches == 0
            && self.policy_mismatches == 0
            && self.identical == self.policy_ticks
    }
}

/// Replays `log` (with `policy` instead of the logged one when given) and writes the replay's
/// log to `out`.
///
/// # Errors
/// [`ReplayError`] naming the file, metadata key or message that failed.
pub fn replay(log: &Path, policy: Option<&Path>, out: &Path) -> Result<ReplaySummary, ReplayError> {
    replay_with_config(log, policy, out, None)
}

/// [`replay`] with `config` in place of the logged config when given (for a log made on
/// another machine, whose logged paths do not exist here; its service names must be the
/// logged ones, as they select the messages).
///
/// # Errors
/// As [`replay`].
pub fn replay_with_config(
    log: &Path,
    policy: Option<&Path>,
    out: &Path,
    config: Option<RuntimeConfig>,
) -> Result<ReplaySummary, ReplayError> {
    let bytes = std::fs::read(log).map_err(|source| ReplayError::Read {
        path: log.to_owned(),
        source,
    })?;
    let mcap_err = |source| ReplayError::Mcap {
        path: log.to_owned(),
        source,
    };
    let meta = read_run_metadata(&bytes).map_err(mcap_err)?;
    let meta = meta.ok_or_else(|| ReplayError::Metadata {
        path: log.to_owned(),
        key: META_CONFIG,
    })?;
    let get = |key: &'static str| {
        meta.get(key).ok_or_else(|| ReplayError::Metadata {
            path: log.to_owned(),
            key,
        })
    };
    let mut config = match config {
        Some(c) => c,
        None => RuntimeConfig::from_toml_str(get(META_CONFIG)?)?,
    };
    let policy_path = match policy {
        Some(p) => p.to_owned(),
        None => PathBuf::from(get(META_POLICY)?),
    };
    let limits = RobotLimits::from_urdf_file(&config.robot_urdf)?;
    let policy = Policy::load_with(&policy_path, config.inference)?;
    let contract = policy.contract().clone();
    contract.check(&limits, &config.deployment())?;
    config.policy = policy_path.clone();
    config.log.path = out.to_owned();

    let mut new_meta = run_metadata(&config, &policy);
    new_meta.insert("replay_of".to_owned(), log.display().to_string());
    let mut logger = Logger::create_blocking(out, &config.log, &config.services, new_meta)?;
    let mut controller = Controller::new(&config, &contract, limits, policy)?;

    let services = &config.services;
    let mut summary = ReplaySummary::default();
    let mut diff_tick = None;
    let mut reader = LogReader::new(&bytes).map_err(mcap_err)?;
    let mut topics = HashMap::new();
    let mut index = 0;
    for record in reader.by_ref() {
        let (header, data) = match record {
            mcap::records::Record::Channel(c) => {
                topics.insert(c.id, c.topic);
                continue;
            }
            mcap::records::Record::Message { header, data } => (header, data),
            _ => continue,
        };
        let topic = topics.get(&header.channel_id).ok_or_else(|| {
            mcap_err(mcap::McapError::UnknownChannel(
                header.sequence,
                header.channel_id,
            ))
        })?;
        let t = header.log_time;
        let decode_err = move |source| ReplayError::Decode {
            index,
            topic: topic.clone(),
            source,
        };
        index += 1;
        if let Some(input) = LoggedInput::decode(services, topic, &data) {
            match input.map_err(decode_err)? {
                LoggedInput::State(state) => {
                    controller.on_state(&state, t);
                    logger.state(t, &state);
                }
                LoggedInput::Map(map) => {
                    controller.on_map(&map, t);
                    logger.map(t, &map);
                }
                LoggedInput::Operator(cmd) => {
                    controller.on_operator(&cmd, t);
                    logger.operator(t, &cmd);
                }
            }
        } else if topic == TICK_TOPIC {
            let logged: TickRecord = json::decode(&data).map_err(decode_err)?;
            let out = controller.tick(logged.time_ns, logged.dt_s);
            summary.ticks += 1;
            if out.status.mode != logged.mode {
                summary.mode_mismatches += 1;
            }
            match (out.policy_io, logged.io.as_ref()) {
                (Some(now), Some(then)) => {
                    summary.policy_ticks += 1;
                    let same = now
                        .action
                        .iter()
                        .zip(&then.action)
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                    if same {
                        summary.identical += 1;
                    } else {
                        diff_tick.get_or_insert(logged.tick);
                    }
                    for (a, b) in now.action.iter().zip(&then.action) {
                        summary.max_abs_diff = summary.max_abs_diff.max((a - b).abs());
                    }
                }
                (None, None) => {}
                _ => summary.policy_mismatches += 1,
            }
            logger.tick(&TickRecord {
                tick: out.status.tick,
                mode: out.status.mode,
                io: out.policy_io.copied(),
                ..logged
            });
            logger.command(out.command);
            for tr in out.transitions.iter().flatten() {
                logger.transition(logged.time_ns, tr);
            }
            // The deadline policy counts the live loop's misses, as logged.
            controller.record_timing(0, logged.deadline_missed);
        }
    }
    summary.first_difference = diff_tick;
    summary.log = reader.extent().clone();
    logger.status(controller.status());
    logger.finish()?;
    Ok(summary)
}
