//! The `tgmp-runtime` binary: the control loop, the perception process, replay and checks.
//!
//! Everything that can be refused (config, URDF, policy file, contract) is checked before any
//! service is opened, so a bad setup exits non-zero before a single command is sent.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Arg, ArgAction, ArgMatches, Command, value_parser};

use tgmp_runtime::config::RuntimeConfig;
use tgmp_runtime::contract::PolicyContract;
use tgmp_runtime::controller::Controller;
use tgmp_runtime::ipc::demo::run_demo;
use tgmp_runtime::ipc::perception::run_perception;
use tgmp_runtime::ipc::{RunOptions, run};
use tgmp_runtime::log::recover::{default_output, recover};
use tgmp_runtime::policy::Policy;
use tgmp_runtime::replay::{replay, run_metadata};
use tgmp_runtime::robot::RobotLimits;
use tgmp_runtime::state_machine::{Mode, fault};

/// Exit code of a setup error (config, URDF, policy, contract).
const EXIT_SETUP: u8 = 2;
/// Exit code of a runtime error (services, log).
const EXIT_RUNTIME: u8 = 1;
/// Exit code of a replay whose actions differ from the log with the logged policy.
const EXIT_REPLAY_DIFFERS: u8 = 3;

fn cli() -> Command {
    let config = || {
        Arg::new("config")
            .long("config")
            .short('c')
            .value_parser(value_parser!(PathBuf))
            .help("runtime TOML config")
    };
    Command::new("tgmp-runtime")
        .about("The tgmp deployment runtime: ONNX policy, safety state machine, iceoryx2 services, MCAP logs.")
        .subcommand(
            Command::new("run")
                .about("Run the control loop")
                .arg(config().required(true))
                .arg(
                    Arg::new("ticks")
                        .long("ticks")
                        .value_parser(value_parser!(u64))
                        .help("stop after this many ticks (default: until Ctrl-C)"),
                )
                .arg(
                    Arg::new("log")
                        .long("log")
                        .value_parser(value_parser!(PathBuf))
                        .help("MCAP log file (overrides log.path)"),
                )
                .arg(Arg::new("verbose").long("verbose").short('v').action(ArgAction::SetTrue)),
        )
        .subcommand(
            Command::new("check")
                .about("Load the config, robot and policy, check the contract, print it")
                .arg(config().required(true)),
        )
        .subcommand(
            Command::new("replay")
                .about("Feed a log's inputs through the pipeline again")
                .arg(Arg::new("log").required(true).value_parser(value_parser!(PathBuf)))
                .arg(
                    Arg::new("policy")
                        .long("policy")
                        .value_parser(value_parser!(PathBuf))
                        .help("another policy to run instead of the logged one"),
                )
                .arg(
                    Arg::new("out")
                        .long("out")
                        .required(true)
                        .value_parser(value_parser!(PathBuf))
                        .help("MCAP file for the replayed run"),
                ),
        )
        .subcommand(
            Command::new("recover")
                .about("Write the complete chunks of a log cut short (killed, power cut) to a finished MCAP file")
                .arg(Arg::new("log").required(true).value_parser(value_parser!(PathBuf)))
                .arg(
                    Arg::new("out")
                        .long("out")
                        .value_parser(value_parser!(PathBuf))
                        .help("the recovered MCAP file (default: LOG with .recovered.mcap)"),
                ),
        )
        .subcommand(
            Command::new("perception")
                .about("Run the perception process: points in, elevation maps out")
                .arg(config())
                .arg(
                    Arg::new("count")
                        .long("count")
                        .value_parser(value_parser!(u64))
                        .help("stop after publishing this many maps"),
                )
                .arg(
                    Arg::new("log")
                        .long("log")
                        .value_parser(value_parser!(PathBuf))
                        .help("MCAP log of the received point clouds and the published maps"),
                ),
        )
        .subcommand(
            Command::new("demo")
                .about("The built-in default: replay the bundled sim2sim recording over iceoryx2 through the loop")
                .arg(
                    Arg::new("bundle")
                        .long("bundle")
                        .value_parser(value_parser!(PathBuf))
                        .help("directory with runtime.toml, recording.mcap and the policy (default: assets/sim2sim)"),
                )
                .arg(
                    Arg::new("log")
                        .long("log")
                        .value_parser(value_parser!(PathBuf))
                        .help("MCAP log of the live run (default: in the temp directory)"),
                ),
        )
        .subcommand(
            Command::new("contract-template")
                .about("Print the Kuavo 4Pro default policy contract (JSON) with uniform gains")
                .arg(Arg::new("kp").long("kp").default_value("100.0").value_parser(value_parser!(f64)))
                .arg(Arg::new("kd").long("kd").default_value("2.0").value_parser(value_parser!(f64)))
                .arg(
                    Arg::new("action-scale")
                        .long("action-scale")
                        .default_value("0.25")
                        .value_parser(value_parser!(f64)),
                ),
        )
}

fn main() -> ExitCode {
    // iceoryx2 warns on stderr when no config file exists; keep stderr for real problems.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let matches = cli().get_matches();
    match matches.subcommand() {
        Some(("run", m)) => cmd_run(m),
        Some(("check", m)) => cmd_check(m),
        Some(("replay", m)) => cmd_replay(m),
        Some(("recover", m)) => cmd_recover(m),
        Some(("perception", m)) => cmd_perception(m),
        Some(("contract-template", m)) => cmd_template(m),
        Some(("demo", m)) => cmd_demo(m.get_one::<PathBuf>("bundle"), m.get_one::<PathBuf>("log")),
        _ => {
            print_overview();
            cmd_demo(None, None)
        }
    }
}

fn print_overview() {
    let config = RuntimeConfig::default();
    println!(
        "tgmp-runtime {}: the tgmp deployment runtime",
        env!("CARGO_PKG_VERSION")
    );
    println!();
    println!("Subcommands:");
    println!("  run --config FILE [--ticks N] [--log OUT.mcap]   the control loop");
    println!(
        "  check --config FILE                              check config, robot, policy contract"
    );
    println!(
        "  replay LOG.mcap [--policy P.onnx] --out NEW.mcap replay a log through the pipeline"
    );
    println!(
        "  recover LOG.mcap [--out FIXED.mcap]              recover the complete chunks of a cut log"
    );
    println!("  perception [--config FILE] [--count N] [--log L]  points -> elevation maps");
    println!("  contract-template [--kp --kd --action-scale]     print a default policy contract");
    println!("  demo [--bundle DIR] [--log OUT.mcap]             the built-in default (below)");
    println!();
    println!("Services (iceoryx2 publish-subscribe):");
    let s = &config.services;
    for (name, what) in [
        (&s.robot_state, "RobotState, robot -> runtime"),
        (&s.robot_command, "RobotCommand, runtime -> robot"),
        (&s.points, "PointCloud, LiDAR -> perception"),
        (&s.elevation, "ElevationMap, perception -> runtime"),
        (&s.operator, "OperatorCommand, operator -> runtime"),
        (&s.status, "RuntimeStatus, runtime -> anyone"),
    ] {
        println!("  {name:<28} {what}");
    }
    println!();
    println!(
        "Defaults: policy at {} Hz, watchdog {} s, stale map {} s -> {:?}, robot {}",
        config.rates.policy_hz,
        config.safety.state_timeout_s,
        config.safety.map_timeout_s,
        config.safety.stale_map_action,
        config.robot_urdf.display()
    );
    println!();
    println!(
        "With no subcommand: the demo. A bundled sim2sim recording is published over iceoryx2"
    );
    println!("as a live robot would, through the whole control loop, then replayed from the file.");
    println!();
}

/// The bundled sim2sim run of the source tree.
fn default_bundle() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/sim2sim")
}

fn cmd_demo(bundle: Option<&PathBuf>, log: Option<&PathBuf>) -> ExitCode {
    let dir = bundle.cloned().unwrap_or_else(default_bundle);
    let log = log.cloned().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("tgmp-demo-{}.mcap", std::process::id()))
    });
    println!(
        "demo: playing {} over iceoryx2 ...",
        dir.join("recording.mcap").display()
    );
    let s = match run_demo(&dir, &log) {
        Ok(s) => s,
        Err(e) => return setup_error(&format!("demo: {e}")),
    };
    let run = &s.run;
    let mode = Mode::from_u32(run.final_mode).map_or("unknown", Mode::name);
    let faults: Vec<_> = fault::names(run.seen_faults).collect();
    println!("inference: {}", s.executor);
    println!(
        "live loop: {} ticks ({} recorded), {} messages published by the robot thread, {} commands sent",
        run.ticks, s.recorded_ticks, s.published, run.commands
    );
    println!(
        "           final mode {mode}, faults seen [{}], {} deadline misses",
        faults.join(", "),
        run.deadline_misses
    );
    print!("{}", run.latencies.table());
    if let Some(l) = &run.log {
        println!(
            "log: {} ({} messages, {} dropped)",
            s.log.display(),
            l.messages,
            l.drops
        );
    }
    let r = &s.replay;
    println!(
        "replay of the recording with the bundled policy: {} ticks, {} with the policy, {} bit-identical actions, max |diff| {:e}",
        r.ticks, r.policy_ticks, r.identical, r.max_abs_diff
    );
    if r.bit_identical() {
        println!("actions match the recording: yes (bit for bit)");
        ExitCode::SUCCESS
    } else {
        println!("actions match the recording: NO");
        ExitCode::from(EXIT_REPLAY_DIFFERS)
    }
}

/// Config, robot and policy, checked against each other; an error message on failure.
fn load_setup(config_path: &Path) -> Result<(RuntimeConfig, RobotLimits, Policy), String> {
    let config = RuntimeConfig::from_file(config_path).map_err(|e| e.to_string())?;
    let limits = RobotLimits::from_urdf_file(&config.robot_urdf).map_err(|e| e.to_string())?;
    let policy = Policy::load_with(&config.policy, config.inference).map_err(|e| e.to_string())?;
    policy
        .contract()
        .check(&limits, &config.deployment())
        .map_err(|e| {
            format!(
                "policy {}: contract does not fit: {e}",
                config.policy.display()
            )
        })?;
    Ok((config, limits, policy))
}

fn setup_error(message: &str) -> ExitCode {
    eprintln!("tgmp-runtime: {message}");
    ExitCode::from(EXIT_SETUP)
}

fn cmd_run(m: &ArgMatches) -> ExitCode {
    let Some(path) = m.get_one::<PathBuf>("config") else {
        return setup_error("--config is required");
    };
    let (mut config, limits, policy) = match load_setup(path) {
        Ok(setup) => setup,
        Err(e) => return setup_error(&e),
    };
    if let Some(log) = m.get_one::<PathBuf>("log") {
        config.log.path = log.clone();
    }
    let contract = policy.contract().clone();
    let metadata = run_metadata(&config, &policy);
    println!("tgmp-runtime: inference {}", policy.executor());
    let mut controller = match Controller::new(&config, &contract, limits, policy) {
        Ok(c) => c,
        Err(e) => return setup_error(&e.to_string()),
    };
    let options = RunOptions {
        max_ticks: m.get_one::<u64>("ticks").copied(),
        verbose: m.get_flag("verbose"),
    };
    match run(&config, &mut controller, &options, metadata) {
        Ok(s) => {
            let mode = Mode::from_u32(s.final_mode).map_or("unknown", Mode::name);
            let faults: Vec<_> = fault::names(s.seen_faults).collect();
            println!(
                "tgmp-runtime: {} ticks, {} commands, final mode {mode}, faults seen [{}], {} deadline misses, max tick {:.1} us",
                s.ticks,
                s.commands,
                faults.join(", "),
                s.deadline_misses,
                s.max_tick_ns as f64 / 1e3
            );
            print!("{}", s.latencies.table());
            if let Some(log) = s.log {
                println!(
                    "tgmp-runtime: log {} messages, {} dropped",
                    log.messages, log.drops
                );
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("tgmp-runtime: {e}");
            ExitCode::from(EXIT_RUNTIME)
        }
    }
}

fn cmd_check(m: &ArgMatches) -> ExitCode {
    let Some(path) = m.get_one::<PathBuf>("config") else {
        return setup_error("--config is required");
    };
    match load_setup(path) {
        Ok((config, _, policy)) => {
            println!(
                "policy {} fits robot {}",
                config.policy.display(),
                config.robot_urdf.display()
            );
            println!("{}", policy.contract_json());
            ExitCode::SUCCESS
        }
        Err(e) => setup_error(&e),
    }
}

fn cmd_replay(m: &ArgMatches) -> ExitCode {
    let (Some(log), Some(out)) = (m.get_one::<PathBuf>("log"), m.get_one::<PathBuf>("out")) else {
        return setup_error("LOG and --out are required");
    };
    let policy = m.get_one::<PathBuf>("policy");
    match replay(log, policy.map(PathBuf::as_path), out) {
        Ok(s) => {
            if !s.log.is_finished() {
                eprintln!(
                    "replay: {} is not a finished log: replayed {}; `tgmp-runtime recover` writes its complete part to a finished file",
                    log.display(),
                    s.log
                );
            }
            println!(
                "replay: {} ticks, {} with the policy, {} bit-identical, {} mode mismatches, {} policy mismatches, max |diff| {:e}",
                s.ticks,
                s.policy_ticks,
                s.identical,
                s.mode_mismatches,
                s.policy_mismatches,
                s.max_abs_diff
            );
            if let Some(t) = s.first_difference {
                println!("replay: first differing tick {t}");
            }
            if policy.is_none() && !s.bit_identical() {
                eprintln!("replay: the logged policy did not reproduce the logged actions");
                return ExitCode::from(EXIT_REPLAY_DIFFERS);
            }
            ExitCode::SUCCESS
        }
        Err(e) => setup_error(&e.to_string()),
    }
}

fn cmd_recover(m: &ArgMatches) -> ExitCode {
    let Some(log) = m.get_one::<PathBuf>("log") else {
        return setup_error("LOG is required");
    };
    let out = m
        .get_one::<PathBuf>("out")
        .cloned()
        .unwrap_or_else(|| default_output(log));
    match recover(log, &out) {
        Ok(extent) => {
            println!("recover: {}: {extent}", log.display());
            println!(
                "recover: wrote {} ({} messages, {} chunks recovered, {} bytes dropped)",
                out.display(),
                extent.messages,
                extent.chunks,
                extent.dropped_bytes()
            );
            if extent.attachments > 0 {
                println!(
                    "recover: {} attachments were not carried over",
                    extent.attachments
                );
            }
            ExitCode::SUCCESS
        }
        Err(e) => setup_error(&format!("recover: {e}")),
    }
}

fn cmd_perception(m: &ArgMatches) -> ExitCode {
    let config = match m.get_one::<PathBuf>("config") {
        Some(path) => match RuntimeConfig::from_file(path) {
            Ok(c) => c,
            Err(e) => return setup_error(&e.to_string()),
        },
        None => RuntimeConfig::default(),
    };
    let log = m.get_one::<PathBuf>("log").map(PathBuf::as_path);
    match run_perception(&config, m.get_one::<u64>("count").copied(), log) {
        Ok(s) => {
            println!(
                "perception: {} clouds ({} rejected), {} points fused, {} maps published, {} withheld (LiDAR silent)",
                s.clouds, s.rejected, s.fused_points, s.published, s.withheld
            );
            if let Some(l) = s.log {
                println!(
                    "perception: log {} messages, {} dropped",
                    l.messages, l.drops
                );
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("tgmp-runtime perception: {e}");
            ExitCode::from(EXIT_RUNTIME)
        }
    }
}

fn cmd_template(m: &ArgMatches) -> ExitCode {
    let get = |k: &str| m.get_one::<f64>(k).copied().unwrap_or_default();
    let contract = PolicyContract::kuavo_default(
        vec![get("kp"); 26],
        vec![get("kd"); 26],
        get("action-scale"),
    );
    match contract.validate() {
        Ok(()) => {
            println!("{}", contract.to_json());
            ExitCode::SUCCESS
        }
        Err(e) => setup_error(&e.to_string()),
    }
}
