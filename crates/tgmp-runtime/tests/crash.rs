//! Crash tests: a runtime killed by SIGKILL mid-run, against a state publisher over real
//! iceoryx2 services; its cut log recovered and replayed by the binary.

mod common;

use std::process::Stdio;
use std::time::{Duration, Instant};

use common::*;
use serde_json::Value;
use tgmp_runtime::config::RuntimeConfig;
use tgmp_runtime::ipc::services;
use tgmp_runtime::msg::RuntimeStatus;

/// The runtime's period in these tests (the contract's default 50 Hz), ns.
const PERIOD_NS: u64 = 20_000_000;
/// `log.max-chunk-age-s` of the test, ns.
const CHUNK_AGE_NS: u64 = 250_000_000;

/// (tick, time_ns) of every tick record of a log.
fn ticks(log: &[(String, u64, Value)]) -> Vec<(u64, u64)> {
    log.iter()
        .filter(|(t, _, _)| t == "tgmp/runtime/tick")
        .map(|(_, _, v)| (v["tick"].as_u64().unwrap(), v["time_ns"].as_u64().unwrap()))
        .collect()
}

#[test]
fn a_sigkilled_runtime_loses_at_most_one_chunk_interval_of_its_log() {
    let Some(py) = python() else { return };
    let dir = TempDir::new("sigkill");
    let policy = dir.path("policy.onnx");
    make_policy(&py, &dir, &contract(), &policy, &[]);
    let extra = format!(
        "[gains]\nauto-walk = true\nstand-duration-s = 0.3\n[rates]\nstatus-every-ticks = 1\n\
         [log]\nmax-chunk-age-s = {}\n",
        CHUNK_AGE_NS as f64 / 1e9
    );
    let config_path = write_config(&dir, "sigkill", &policy, &extra);
    let config = RuntimeConfig::from_file(&config_path).unwrap();
    // The runtime publishes its status every tick: the last one seen is its clock at the kill.
    let node = services::node("tgmp-crash-test").unwrap();
    let status = services::subscriber::<RuntimeStatus>(&node, &config.services.status).unwrap();
    let log = dir.path("run.mcap");
    let mut publisher = publisher()
        .arg("--config")
        .arg(&config_path)
        .args(["--duration", "60", "--rate", "200"])
        .spawn()
        .unwrap();
    let mut rt = runtime()
        .args(["run", "--config"])
        .arg(&config_path)
        .arg("--log")
        .arg(&log)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut last: Option<RuntimeStatus> = None;
    let start = Instant::now();
    while last.is_none_or(|s| s.tick < 150) {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the runtime did not run 150 ticks"
        );
        while let Ok(Some(s)) = status.receive() {
            last = Some(*s);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    rt.kill().unwrap();
    rt.wait().unwrap();
    while let Ok(Some(s)) = status.receive() {
        last = Some(*s);
    }
    let killed_at = last.unwrap();
    publisher.kill().unwrap();
    publisher.wait().unwrap();

    let bytes = std::fs::read(&log).unwrap();
    assert!(
        mcap::read::footer(&bytes).is_err(),
        "a killed runtime finished its log"
    );
    let fixed = dir.path("fixed.mcap");
    let (stdout, _) = runtime_ok(&[
        "recover".as_ref(),
        log.as_os_str(),
        "--out".as_ref(),
        fixed.as_os_str(),
    ]);
    assert!(stdout.contains("complete chunks"), "{stdout}");
    let recovered = read_log(&fixed);
    let recovered_ticks = ticks(&recovered);
    let (first, _) = recovered_ticks[0];
    assert!(
        recovered_ticks
            .iter()
            .enumerate()
            .all(|(k, (t, _))| *t == first + k as u64),
        "recovered ticks are not consecutive: only the tail may be lost"
    );
    let &(last_tick, last_time) = recovered_ticks.last().unwrap();
    let lost_ns = killed_at.time_ns.saturating_sub(last_time);
    eprintln!(
        "killed at tick {} ({} ns); recovered up to tick {last_tick}: {} ticks, {:.1} ms lost; {stdout}",
        killed_at.tick,
        killed_at.time_ns,
        killed_at.tick - last_tick,
        lost_ns as f64 / 1e6
    );
    // A chunk is closed once it is `max-chunk-age-s` old, so what the kill loses is at most
    // that much of the log, plus the writer thread's wake-up (a few periods on a loaded host).
    assert!(
        lost_ns <= CHUNK_AGE_NS + 3 * PERIOD_NS,
        "{lost_ns} ns of log lost, the chunk age is {CHUNK_AGE_NS} ns"
    );
    assert!(
        recovered
            .iter()
            .any(|(t, _, _)| t.ends_with("perception/elevation"))
    );

    // Replay reads the cut log up to its last complete chunk, says so, and reproduces it.
    let replayed = dir.path("replayed.mcap");
    let (_, stderr) = runtime_ok(&[
        "replay".as_ref(),
        log.as_os_str(),
        "--out".as_ref(),
        replayed.as_os_str(),
    ]);
    assert!(stderr.contains("is not a finished log"), "{stderr}");
    assert!(stderr.contains("tgmp-runtime recover"), "{stderr}");
    assert_eq!(ticks(&read_log(&replayed)).len(), recovered_ticks.len());
}
