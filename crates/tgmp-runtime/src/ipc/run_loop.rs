//! The control loop process: subscribe to state, map and operator; tick the controller at the
//! policy rate; publish commands and status; log everything.
//!
//! The loop sleeps in `Node::wait` until the next tick's scheduled time, so SIGINT and SIGTERM
//! end it within one period. On the way out it sends one damping command (if the robot was
//! being driven), then lets the logger finish its file.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use crate::config::RuntimeConfig;
use crate::controller::{ActionSource, Controller};
use crate::latency::{Stage, StageLatencies};
use crate::log::{LogError, LogSummary, Logger};
use crate::msg::{ElevationMap, OperatorCommand, RobotCommand, RobotState, RuntimeStatus};
use crate::state_machine::{Mode, fault};

use super::services::{self, ServiceError};

/// Errors of the loop.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// An iceoryx2 service or port failed.
    #[error(transparent)]
    Service(#[from] ServiceError),
    /// The log could not be created or finished.
    #[error(transparent)]
    Log(#[from] LogError),
}

/// Options of one run beyond the config.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Stop after this many ticks (`None`: until SIGINT/SIGTERM).
    pub max_ticks: Option<u64>,
    /// Print every transition to stderr.
    pub verbose: bool,
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    /// Ticks run.
    pub ticks: u64,
    /// Commands sent.
    pub commands: u64,
    /// Mode at the end.
    pub final_mode: u32,
    /// Every fault seen.
    pub seen_faults: u64,
    /// Ticks that started more than one period late.
    pub deadline_misses: u64,
    /// Longest tick, ns.
    pub max_tick_ns: u64,
    /// Latency per stage of the ticks (see [`crate::latency::Stage`]).
    pub latencies: StageLatencies,
    /// The log, when one was written.
    pub log: Option<LogSummary>,
}

/// Runs the loop until `options.max_ticks` or a termination signal.
///
/// `metadata` goes into the log's `tgmp.run` record (resolved config, contract).
///
/// # Errors
/// [`RunError`] when a service cannot be opened or the log cannot be written; a failure to
/// send one command is counted in the summary, not fatal.
pub fn run<P: ActionSource>(
    config: &RuntimeConfig,
    controller: &mut Controller<P>,
    options: &RunOptions,
    metadata: BTreeMap<String, String>,
) -> Result<RunSummary, RunError> {
    let names = &config.services;
    let node = services::node("tgmp-runtime")?;
    let state_sub = services::subscriber::<RobotState>(&node, &names.robot_state)?;
    let map_sub = services::subscriber::<ElevationMap>(&node, &names.elevation)?;
    let operator_sub = services::subscriber::<OperatorCommand>(&node, &names.operator)?;
    let command_pub = services::publisher::<RobotCommand>(&node, &names.robot_command)?;
    let status_pub = services::publisher::<RuntimeStatus>(&node, &names.status)?;
    let mut logger = if config.log.path.as_os_str().is_empty() {
        None
    } else {
        Some(Logger::create(
            &config.log.path,
            &config.log,
            names,
            metadata,
        )?)
    };

    let dt = config.policy_dt();
    let period = Duration::from_secs_f64(dt);
    let epoch = Instant::now();
    let now_ns = || epoch.elapsed().as_nanos() as u64;
    let mut next = Instant::now();
    let mut summary = RunSummary::default();
    let mut latencies = StageLatencies::default();
    let status_every = u64::from(config.rates.status_every_ticks);
    loop {
        let wait = next.saturating_duration_since(Instant::now());
        if node.wait(wait).is_err() {
            break;
        }
        let start = Instant::now();
        let missed = start.saturating_duration_since(next) > period;
        let now = now_ns();
        while let Some(sample) = state_sub
            .receive()
            .map_err(|e| recv_err(&names.robot_state, e))?
        {
            controller.on_state(&sample, now);
            if let Some(l) = &logger {
                l.state(now, &sample);
            }
        }
        while let Some(sample) = map_sub
            .receive()
            .map_err(|e| recv_err(&names.elevation, e))?
        {
            controller.on_map(&sample, now);
            if let Some(l) = &mut logger {
                l.map(now, &sample);
            }
        }
        while let Some(sample) = operator_sub
            .receive()
            .map_err(|e| recv_err(&names.operator, e))?
        {
            controller.on_operator(&sample, now);
            if let Some(l) = &logger {
                l.operator(now, &sample);
            }
        }
        if let Some(l) = &logger {
            controller.set_log_drops(l.drops());
        }
        let tick_start = Instant::now();
        latencies.record(
            Stage::Receive,
            tick_start.duration_since(start).as_nanos() as u64,
        );
        let out = controller.tick(now, dt);
        let stages = out.stages;
        latencies.record(Stage::Patch, stages.patch_ns);
        if out.policy_io.is_some() {
            latencies.record(Stage::Observation, stages.observation_ns);
            latencies.record(Stage::Inference, stages.inference_ns);
        }
        latencies.record(Stage::Safety, stages.safety_ns);
        let publish_start = Instant::now();
        match services::send(&command_pub, &names.robot_command, out.command) {
            Ok(()) => summary.commands += 1,
            Err(e) => eprintln!("tgmp-runtime: {e}"),
        }
        let transitioned = out.transitions.iter().any(Option::is_some);
        let publish_status = transitioned || out.status.tick.is_multiple_of(status_every);
        if publish_status && let Err(e) = services::send(&status_pub, &names.status, out.status) {
            eprintln!("tgmp-runtime: {e}");
        }
        let log_start = Instant::now();
        latencies.record(
            Stage::Publish,
            log_start.duration_since(publish_start).as_nanos() as u64,
        );
        if let Some(l) = &logger {
            l.tick(now, dt, out.status.tick, out.status.mode, out.policy_io);
            l.command(out.command);
            for t in out.transitions.iter().flatten() {
                l.transition(now, t);
            }
            if publish_status {
                l.status(out.status);
            }
        }
        if options.verbose {
            for t in out.transitions.iter().flatten() {
                eprintln!(
                    "tgmp-runtime: {} -> {} ({}; faults: {})",
                    t.from.name(),
                    t.to.name(),
                    t.reason.name(),
                    fault::names(t.faults).collect::<Vec<_>>().join(", ")
                );
            }
        }
        latencies.record(Stage::Log, log_start.elapsed().as_nanos() as u64);
        summary.ticks += 1;
        let tick_ns = start.elapsed().as_nanos() as u64;
        latencies.record(Stage::Tick, tick_ns);
        controller.record_timing(tick_ns, missed);
        if options.max_ticks.is_some_and(|m| summary.ticks >= m) {
            break;
        }
        next += period;
        if missed {
            // Skip the ticks that were missed instead of bursting to catch up.
            next = Instant::now() + period;
        }
    }

    if controller.mode() != Mode::WaitForRobot {
        let last = controller.shutdown_command(now_ns());
        if services::send(&command_pub, &names.robot_command, &last).is_ok() {
            summary.commands += 1;
        }
        if let Some(l) = &logger {
            l.command(&last);
        }
    }
    let status = *controller.status();
    if let Some(l) = &logger {
        l.status(&status);
    }
    summary.latencies = latencies;
    summary.final_mode = status.mode;
    summary.seen_faults = status.seen_faults;
    summary.deadline_misses = status.deadline_misses;
    summary.max_tick_ns = status.max_tick_ns;
    if let Some(l) = logger {
        summary.log = Some(l.finish()?);
    }
    Ok(summary)
}

fn recv_err(name: &str, e: impl std::error::Error + Send + Sync + 'static) -> ServiceError {
    ServiceError::Receive {
        name: name.to_owned(),
        source: Box::new(e),
    }
}
