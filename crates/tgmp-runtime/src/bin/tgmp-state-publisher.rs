//! A stand-in robot for tests and demos: publishes `tgmp/robot/state` (the Kuavo standing at
//! `q0`, base 0.852 m above flat ground) and a flat `tgmp/perception/elevation` map, records the
//! `tgmp/robot/command` messages it receives, and writes them as JSON at exit.
//!
//! ```text
//! tgmp-state-publisher [--config FILE] [--rate HZ] [--map-hz HZ] [--map-until S]
//!                      [--duration S] [--nan-after S] [--freeze-after S] [--start-after S]
//!                      [--report FILE]
//! ```
//!
//! `--config` takes the service names and the robot side's command watchdog
//! (`safety.robot-command-timeout-s`, `gains.damping-kd`) from a runtime config (defaults
//! otherwise). As a robot driver must, it runs the watchdog ([`CommandWatchdog`]): once commands
//! have arrived, a gap without a fresh one longer than the timeout makes the applied command the
//! damping one until a fresh command arrives; the report counts these trips.
//! `--freeze-after` repeats one state (same sequence and time) from then on, as a hung driver
//! would.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Arg, Command, value_parser};

use tgmp_core::kuavo::{DEFAULT_BASE_HEIGHT, DEFAULT_Q0};
use tgmp_runtime::config::{RuntimeConfig, ServicesConfig};
use tgmp_runtime::ipc::services::{self, ServiceError};
use tgmp_runtime::msg::{
    ElevationMap, MotorMode, NUM_ACTIONS, OperatorCommand, OperatorRequest, RobotCommand,
    RobotState,
};
use tgmp_runtime::safety::{CommandWatchdog, damping_command};

/// Half extent of the published flat map around the origin, m.
const MAP_HALF_EXTENT: f64 = 2.0;
/// Cell size of the published map, m.
const MAP_RESOLUTION: f64 = 0.05;

fn main() -> ExitCode {
    // iceoryx2 warns on stderr when no config file exists; keep stderr for real problems.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let m = Command::new("tgmp-state-publisher")
        .about("Publishes a standing Kuavo's state and a flat map; records the commands it gets")
        .arg(
            Arg::new("rate")
                .long("rate")
                .default_value("500")
                .value_parser(value_parser!(f64)),
        )
        .arg(
            Arg::new("map-hz")
                .long("map-hz")
                .default_value("10")
                .value_parser(value_parser!(f64)),
        )
        .arg(
            Arg::new("duration")
                .long("duration")
                .default_value("3")
                .value_parser(value_parser!(f64)),
        )
        .arg(
            Arg::new("config")
                .long("config")
                .value_parser(value_parser!(PathBuf)),
        )
        .arg(
            Arg::new("map-until")
                .long("map-until")
                .value_parser(value_parser!(f64)),
        )
        .arg(
            Arg::new("nan-after")
                .long("nan-after")
                .value_parser(value_parser!(f64)),
        )
        .arg(
            Arg::new("freeze-after")
                .long("freeze-after")
                .value_parser(value_parser!(f64)),
        )
        .arg(
            Arg::new("start-after")
                .long("start-after")
                .value_parser(value_parser!(f64)),
        )
        .arg(
            Arg::new("report")
                .long("report")
                .value_parser(value_parser!(PathBuf)),
        )
        .get_matches();
    let get = |k: &str| m.get_one::<f64>(k).copied();
    let config = match m.get_one::<PathBuf>("config") {
        Some(path) => match RuntimeConfig::from_file(path) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("tgmp-state-publisher: {e}");
                return ExitCode::FAILURE;
            }
        },
        None => RuntimeConfig::default(),
    };
    let options = Options {
        services: config.services,
        command_timeout_s: config.safety.robot_command_timeout_s,
        damping_kd: config.gains.damping_kd,
        freeze_after: get("freeze-after"),
        map_until: get("map-until"),
        rate: get("rate").unwrap_or(500.0),
        map_hz: get("map-hz").unwrap_or(10.0),
        duration: get("duration").unwrap_or(3.0),
        nan_after: get("nan-after"),
        start_after: get("start-after"),
    };
    match publish(&options) {
        Ok(report) => {
            if let Some(path) = m.get_one::<PathBuf>("report")
                && let Err(e) = std::fs::write(path, report.to_string())
            {
                eprintln!("tgmp-state-publisher: cannot write {}: {e}", path.display());
                return ExitCode::FAILURE;
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("tgmp-state-publisher: {e}");
            ExitCode::FAILURE
        }
    }
}

struct Options {
    services: ServicesConfig,
    command_timeout_s: f64,
    damping_kd: f64,
    freeze_after: Option<f64>,
    map_until: Option<f64>,
    rate: f64,
    map_hz: f64,
    duration: f64,
    nan_after: Option<f64>,
    start_after: Option<f64>,
}

fn publish(o: &Options) -> Result<serde_json::Value, ServiceError> {
    let names = &o.services;
    let node = services::node("tgmp-state-publisher")?;
    let state_pub = services::publisher::<RobotState>(&node, &names.robot_state)?;
    let map_pub = services::publisher::<ElevationMap>(&node, &names.elevation)?;
    let operator_pub = services::publisher::<OperatorCommand>(&node, &names.operator)?;
    let command_sub = services::subscriber::<RobotCommand>(&node, &names.robot_command)?;

    let mut state = RobotState {
        has_base_estimate: 1,
        base_pos: [0.0, 0.0, DEFAULT_BASE_HEIGHT],
        ..RobotState::default()
    };
    state.q[..NUM_ACTIONS].copy_from_slice(&DEFAULT_Q0);
    let mut map = ElevationMap::zeroed_box();
    let cells = (2.0 * MAP_HALF_EXTENT / MAP_RESOLUTION).round() as u32;
    map.origin = [-MAP_HALF_EXTENT, -MAP_HALF_EXTENT];
    map.resolution = MAP_RESOLUTION;
    map.rows = cells;
    map.cols = cells;

    let start = Instant::now();
    let state_period = Duration::from_secs_f64(1.0 / o.rate);
    let map_period = (o.map_hz > 0.0).then(|| Duration::from_secs_f64(1.0 / o.map_hz));
    let mut next_state = start;
    let mut next_map = start;
    let mut started = false;
    let (mut times, mut modes, mut finite) = (Vec::new(), Vec::new(), true);
    let mut watchdog = CommandWatchdog::new(o.command_timeout_s);
    let mut applied = RobotCommand::default();
    let mut trips = 0u64;
    while start.elapsed().as_secs_f64() < o.duration {
        let now = Instant::now();
        let t = start.elapsed().as_secs_f64();
        if now >= next_state {
            if o.freeze_after.is_none_or(|s| t < s) {
                state.time_ns = start.elapsed().as_nanos() as u64;
                state.sequence += 1;
            }
            if o.nan_after.is_some_and(|s| t >= s) {
                state.qdot[0] = f64::NAN;
            }
            services::send(&state_pub, &names.robot_state, &state)?;
            next_state += state_period;
        }
        let maps_on = o.map_until.is_none_or(|s| t < s);
        if let Some(p) = map_period.filter(|_| maps_on)
            && now >= next_map
        {
            map.time_ns = start.elapsed().as_nanos() as u64;
            map.sequence += 1;
            services::send(&map_pub, &names.elevation, &*map)?;
            next_map += p;
        }
        if !started && o.start_after.is_some_and(|s| t >= s) {
            let cmd = OperatorCommand {
                time_ns: start.elapsed().as_nanos() as u64,
                sequence: 1,
                request: OperatorRequest::Start as u32,
                ..OperatorCommand::default()
            };
            services::send(&operator_pub, &names.operator, &cmd)?;
            started = true;
        }
        while let Some(cmd) = command_sub.receive().map_err(|e| ServiceError::Receive {
            name: names.robot_command.clone(),
            source: Box::new(e),
        })? {
            let received = start.elapsed().as_nanos() as u64;
            times.push(received);
            modes.push(cmd.mode);
            if watchdog.on_command(&cmd, received) {
                applied = *cmd;
            }
            finite &= cmd
                .q_target
                .iter()
                .chain(&cmd.kp)
                .chain(&cmd.kd)
                .all(|v| v.is_finite());
        }
        let now_ns = start.elapsed().as_nanos() as u64;
        if watchdog.expired(now_ns) && applied.mode != MotorMode::Damping as u32 {
            applied = damping_command(&state.q, o.damping_kd, now_ns, applied.sequence);
            trips += 1;
        }
        let wake = map_period
            .filter(|_| maps_on)
            .map_or(next_state, |_| next_state.min(next_map));
        if node
            .wait(wake.saturating_duration_since(Instant::now()))
            .is_err()
        {
            break;
        }
    }
    Ok(serde_json::json!({
        "commands": times.len(),
        "receive_ns": times,
        "modes": modes,
        "all_finite": finite,
        "watchdog_trips": trips,
        "applied_mode": applied.mode,
    }))
}
