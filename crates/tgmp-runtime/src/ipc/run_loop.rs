//! The control loop process: subscribe to state, map and operator; tick the controller at the
//! policy rate; publish commands and status; log everything.
//!
//! The loop sleeps in `Node::wait` until the next tick's scheduled time, so SIGINT and SIGTERM
//! end it within one period. Every way out once the robot is being driven sends one damping
//! command first: the normal end (`--ticks`), SIGINT/SIGTERM, an error returned from the loop
//! (a failed receive) and a panic unwinding through it (a drop guard, [`DampOnExit`], sends it).
//! Then the logger finishes its file. A tick whose command goes out more than one period after
//! its scheduled time misses its deadline; `safety.max-missed-deadlines` consecutive misses
//! damp (the controller's `DEADLINE_MISSED` fault). Nothing in a tick writes to the terminal:
//! failed sends and (with `verbose`) transitions go to the [`Reporter`] thread.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::ipc;

use crate::config::RuntimeConfig;
use crate::controller::{ActionSource, Controller};
use crate::latency::{Stage, StageLatencies};
use crate::log::json::TickRecord;
use crate::log::{LogError, LogSummary, Logger};
use crate::msg::{ElevationMap, OperatorCommand, RobotCommand, RobotState, RuntimeStatus};
use crate::state_machine::Mode;

use super::notices::Reporter;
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
    /// The terminal-notice thread could not be started.
    #[error("cannot start the notice thread: {0}")]
    Notices(std::io::Error),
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
    /// Ticks whose command went out more than one period after their scheduled time.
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
    // Declared after the logger, so dropped (damping) before it on an error or a panic.
    let epoch = Instant::now();
    let now_ns = || epoch.elapsed().as_nanos() as u64;
    let mut exit = DampOnExit {
        controller,
        publisher: &command_pub,
        name: &names.robot_command,
        epoch,
        done: false,
    };
    let controller = &mut *exit.controller;

    let dt = config.policy_dt();
    let period = Duration::from_secs_f64(dt);
    let mut next = Instant::now();
    let mut summary = RunSummary::default();
    let mut latencies = StageLatencies::default();
    let status_every = u64::from(config.rates.status_every_ticks);
    let mut reporter = Reporter::start(options.verbose).map_err(RunError::Notices)?;
    loop {
        let wait = next.saturating_duration_since(Instant::now());
        if node.wait(wait).is_err() {
            break;
        }
        let start = Instant::now();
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
            Err(e) => reporter.send_failed(e),
        }
        let transitioned = out.transitions.iter().any(Option::is_some);
        let publish_status = transitioned || out.status.tick.is_multiple_of(status_every);
        if publish_status && let Err(e) = services::send(&status_pub, &names.status, out.status) {
            reporter.send_failed(e);
        }
        let log_start = Instant::now();
        latencies.record(
            Stage::Publish,
            log_start.duration_since(publish_start).as_nanos() as u64,
        );
        let missed = log_start.saturating_duration_since(next) > period;
        if let Some(l) = &logger {
            l.tick(&TickRecord {
                time_ns: now,
                dt_s: dt,
                tick: out.status.tick,
                mode: out.status.mode,
                deadline_missed: missed,
                io: out.policy_io.copied(),
            });
            l.command(out.command);
            for t in out.transitions.iter().flatten() {
                l.transition(now, t);
            }
            if publish_status {
                l.status(out.status);
            }
        }
        for t in out.transitions.iter().flatten() {
            reporter.transition(t);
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

    if let Some((last, sent)) = exit.damp() {
        summary.commands += u64::from(sent);
        if let Some(l) = &logger {
            l.command(&last);
        }
    }
    reporter.finish();
    let status = *exit.controller.status();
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

/// Sends the damping command once, when the loop ends by any path while the robot is being
/// driven (not in `WaitForRobot`): explicitly at the normal end, on drop for an error return or a
/// panic unwinding out of [`run`].
struct DampOnExit<'a, P: ActionSource> {
    controller: &'a mut Controller<P>,
    publisher: &'a Publisher<ipc::Service, RobotCommand, ()>,
    name: &'a str,
    epoch: Instant,
    done: bool,
}

impl<P: ActionSource> DampOnExit<'_, P> {
    /// Sends the damping command unless it was sent or the robot was never driven; returns it
    /// with whether sending succeeded.
    fn damp(&mut self) -> Option<(RobotCommand, bool)> {
        if self.done || self.controller.mode() == Mode::WaitForRobot {
            return None;
        }
        self.done = true;
        let last = self
            .controller
            .shutdown_command(self.epoch.elapsed().as_nanos() as u64);
        let sent = match services::send(self.publisher, self.name, &last) {
            Ok(()) => true,
            Err(e) => {
                eprintln!("tgmp-runtime: the damping command was not sent: {e}");
                false
            }
        };
        Some((last, sent))
    }
}

impl<P: ActionSource> Drop for DampOnExit<'_, P> {
    fn drop(&mut self) {
        if self.damp().is_some() {
            eprintln!("tgmp-runtime: the loop ended abnormally; damping command sent");
        }
    }
}

fn recv_err(name: &str, e: impl std::error::Error + Send + Sync + 'static) -> ServiceError {
    ServiceError::Receive {
        name: name.to_owned(),
        source: Box::new(e),
    }
}
