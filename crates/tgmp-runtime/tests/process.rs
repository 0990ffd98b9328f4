//! Process tests: the runtime and a state publisher as separate processes over real iceoryx2
//! shared memory; logs read back with the mcap crate.

mod common;

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use common::*;
use serde_json::Value;

/// The runtime's period in these tests (the contract's default 50 Hz), ns.
const PERIOD_NS: u64 = 20_000_000;

fn transitions(log: &[(String, u64, Value)]) -> Vec<&Value> {
    log.iter()
        .filter(|(t, _, _)| t == "tgmp/runtime/events")
        .map(|(_, _, v)| v)
        .collect()
}

fn walking_config() -> &'static str {
    "[gains]\nauto-walk = true\nstand-duration-s = 0.3\n"
}

/// Whether the JSON array `v[key]` holds the fault `name`.
fn has_fault(v: &Value, key: &str, name: &str) -> bool {
    v[key].as_array().unwrap().iter().any(|f| f == name)
}

/// A test directory with a test policy made with `flags` and a walking config plus `extra`.
fn walking_setup(py: &Path, test: &str, flags: &[&str], extra: &str) -> (TempDir, PathBuf) {
    let dir = TempDir::new(test);
    let policy = dir.path("policy.onnx");
    make_policy(py, &dir, &contract(), &policy, flags);
    let config = write_config(&dir, test, &policy, &format!("{}{extra}", walking_config()));
    (dir, config)
}

/// Runs the runtime for `ticks` ticks, logging to `log`, against a state publisher started
/// with `publisher_args` (and `--report report` when given); asserts that the runtime exits 0,
/// then stops the publisher (SIGINT, on which it writes its report and exits) if its own
/// `--duration` has not run out yet, and waits for it. A publisher that must see every command
/// is given a duration longer than the run: on a loaded machine the runtime's start can take
/// seconds, and a publisher whose clock ran out first misses the last commands.
fn run_with_publisher(
    config: &Path,
    publisher_args: &[&str],
    report: Option<&Path>,
    ticks: u64,
    log: &Path,
) {
    let mut publisher = publisher();
    publisher.arg("--config").arg(config).args(publisher_args);
    if let Some(r) = report {
        publisher.arg("--report").arg(r);
    }
    let mut publisher = publisher.spawn().unwrap();
    let rt = runtime()
        .args(["run", "--ticks", &ticks.to_string(), "--config"])
        .arg(config)
        .arg("--log")
        .arg(log)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = wait_for(rt, Duration::from_secs(30));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    if publisher.try_wait().unwrap().is_none() {
        interrupt(&publisher);
    }
    let out = wait_for(publisher, Duration::from_secs(30));
    assert!(out.status.success(), "the state publisher failed");
}

#[test]
fn commands_arrive_at_the_policy_rate_and_the_log_decodes() {
    let Some(py) = python() else { return };
    let (dir, config) = walking_setup(&py, "rate", &[], "");
    let report = dir.path("report.json");
    let log = dir.path("run.mcap");
    run_with_publisher(&config, &["--duration", "60"], Some(&report), 120, &log);

    let r: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let times: Vec<u64> = r["receive_ns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert!(r["all_finite"].as_bool().unwrap());
    // 120 ticks plus the damping command sent on exit.
    assert_eq!(times.len(), 121, "commands received");
    let mut gaps: Vec<u64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    gaps.sort_unstable();
    let median = gaps[gaps.len() / 2];
    assert!(
        median.abs_diff(PERIOD_NS) < PERIOD_NS / 4,
        "median command interval {median} ns, policy period {PERIOD_NS} ns"
    );
    let modes: Vec<u64> = r["modes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(modes.last(), Some(&2), "the last command damps");
    assert!(modes.contains(&1), "position commands were sent");

    let log = read_log(&log);
    let ticks: Vec<&Value> = log
        .iter()
        .filter(|(t, _, _)| t == "tgmp/runtime/tick")
        .map(|(_, _, v)| v)
        .collect();
    assert_eq!(ticks.len(), 120);
    let walking = ticks
        .iter()
        .filter(|v| v["policy_ran"].as_bool().unwrap())
        .count();
    assert!(walking > 50, "policy ran on {walking} ticks");
    let commands = log
        .iter()
        .filter(|(t, _, _)| t.ends_with("robot/command"))
        .count();
    assert_eq!(commands, 121);
    assert!(log.iter().any(|(t, _, _)| t.ends_with("robot/state")));
    assert!(
        log.iter()
            .any(|(t, _, v)| t.ends_with("perception/elevation") && v["column_count"] == 80)
    );
    let reasons: Vec<&str> = transitions(&log)
        .iter()
        .map(|v| v["reason"].as_str().unwrap())
        .collect();
    assert_eq!(reasons, ["robot_ready", "stand_complete"]);
}

#[test]
fn a_killed_publisher_damps_within_the_deadline_and_sigint_finishes_the_log() {
    let Some(py) = python() else { return };
    let (dir, config) = walking_setup(&py, "watchdog", &[], "");
    let log = dir.path("run.mcap");
    let rt = runtime()
        .args(["run", "--config"])
        .arg(&config)
        .arg("--log")
        .arg(&log)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut publisher = publisher()
        .arg("--config")
        .arg(&config)
        .args(["--duration", "60"])
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    publisher.kill().unwrap();
    publisher.wait().unwrap();
    std::thread::sleep(Duration::from_millis(700));
    interrupt(&rt);
    let out = wait_for(rt, Duration::from_secs(20));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let log = read_log(&log);
    let last_state = log
        .iter()
        .filter(|(t, _, _)| t.ends_with("robot/state"))
        .map(|(_, time, _)| *time)
        .max()
        .expect("states were logged");
    // The watchdog: every tick later than the timeout after the last state damps. (On a loaded
    // machine a starved publisher may trip the watchdog earlier; damping is latched, so the
    // check holds either way.)
    let timeout_ns = 50_000_000;
    let late: Vec<&Value> = log
        .iter()
        .filter(|(t, time, _)| {
            t.ends_with("robot/command") && time.saturating_sub(last_state) > timeout_ns
        })
        .map(|(_, _, v)| v)
        .collect();
    assert!(
        !late.is_empty(),
        "the runtime stopped before the watchdog deadline"
    );
    assert!(
        late.iter().all(|v| v["mode"] == 2),
        "a command after the deadline does not damp"
    );
    let events = transitions(&log);
    let damp = events
        .iter()
        .find(|v| v["to"] == "damping")
        .expect("a transition to damping was logged");
    assert_eq!(damp["reason"], "fault");
    assert!(has_fault(damp, "fault_names", "state_timeout"));
    assert!(log.iter().any(|(t, _, v)| {
        t.ends_with("runtime/status") && has_fault(v, "seen_fault_names", "state_timeout")
    }));
}

#[test]
fn a_nan_state_damps() {
    let Some(py) = python() else { return };
    let (dir, config) = walking_setup(&py, "nanstate", &[], "");
    let log = dir.path("run.mcap");
    run_with_publisher(
        &config,
        &["--duration", "3", "--nan-after", "1.2"],
        None,
        100,
        &log,
    );
    let log = read_log(&log);
    let last = *transitions(&log).last().unwrap();
    assert_eq!(last["to"], "damping");
    assert!(has_fault(last, "fault_names", "nonfinite_state"));
    // The NaN state is logged as it arrived (as the string "NaN").
    assert!(
        log.iter()
            .any(|(t, _, v)| t.ends_with("robot/state") && v["qdot"][0] == "NaN")
    );
}

#[test]
fn a_nan_policy_output_damps_and_never_reaches_the_motors() {
    let Some(py) = python() else { return };
    let (dir, config) = walking_setup(&py, "nanpolicy", &["--nan"], "");
    let log = dir.path("run.mcap");
    let report = dir.path("report.json");
    run_with_publisher(&config, &["--duration", "3"], Some(&report), 60, &log);
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert!(
        r["all_finite"].as_bool().unwrap(),
        "a NaN reached the command"
    );
    let log = read_log(&log);
    let reasons: Vec<(&str, &str)> = transitions(&log)
        .iter()
        .map(|v| (v["to"].as_str().unwrap(), v["reason"].as_str().unwrap()))
        .collect();
    assert_eq!(
        reasons,
        [
            ("standing", "robot_ready"),
            ("walking", "stand_complete"),
            ("damping", "fault")
        ]
    );
    let last = *transitions(&log).last().unwrap();
    assert!(has_fault(last, "fault_names", "nonfinite_action"));
}

#[test]
fn a_stale_map_stands_or_damps_as_configured() {
    let Some(py) = python() else { return };
    for (action, mode) in [("stand", "standing"), ("damp", "damping")] {
        let extra = format!("[safety]\nstale-map-action = \"{action}\"\nmap-timeout-s = 0.3\n");
        let (dir, config) = walking_setup(&py, &format!("stale-{action}"), &[], &extra);
        let log = dir.path("run.mcap");
        let publisher_args = ["--duration", "3", "--map-until", "1.2"];
        run_with_publisher(&config, &publisher_args, None, 100, &log);
        let log = read_log(&log);
        let last = *transitions(&log).last().unwrap();
        assert_eq!(
            (
                last["to"].as_str().unwrap(),
                last["reason"].as_str().unwrap()
            ),
            (mode, "map_fault")
        );
        assert!(has_fault(last, "fault_names", "map_stale"));
    }
}

#[test]
fn bad_setups_exit_nonzero_before_anything_is_sent() {
    let Some(py) = python() else { return };
    let dir = TempDir::new("setup");
    let good = dir.path("good.onnx");
    make_policy(&py, &dir, &contract(), &good, &[]);
    let mut swapped = contract();
    swapped.joint_names.swap(0, 6);
    let swapped_path = dir.path("swapped.onnx");
    make_policy(&py, &dir, &swapped, &swapped_path, &[]);
    let mut fast = contract();
    fast.policy_dt = 0.01;
    let fast_path = dir.path("fast.onnx");
    make_policy(&py, &dir, &fast, &fast_path, &[]);
    let wide_path = dir.path("wide.onnx");
    make_policy(
        &py,
        &dir,
        &contract(),
        &wide_path,
        &["--proprio-dim", "400"],
    );
    let bare_path = dir.path("bare.onnx");
    make_policy(&py, &dir, &contract(), &bare_path, &["--no-contract"]);
    let corrupt = dir.path("corrupt.onnx");
    std::fs::write(&corrupt, b"\x08\x07garbage that is not protobuf").unwrap();

    let cases: Vec<(&str, std::path::PathBuf, &str, &str)> = vec![
        (
            "unknown key",
            good.clone(),
            "polcy-hz = 3\n",
            "unknown field",
        ),
        (
            "missing onnx",
            dir.path("missing.onnx"),
            "",
            "cannot read policy",
        ),
        ("corrupt onnx", corrupt, "", "not a valid ONNX model"),
        ("no contract", bare_path, "", "tgmp.contract"),
        (
            "joint order",
            swapped_path,
            "",
            "contract joint 0 is `leg_r1_joint`",
        ),
        ("input size", wide_path, "", "proprio"),
        ("policy dt", fast_path, "", "policy_dt = 0.01"),
    ];
    for (what, policy, extra, message) in cases {
        let config = write_config(&dir, "setup", &policy, extra);
        let log = dir.path("never.mcap");
        let out = runtime()
            .args(["run", "--ticks", "5", "--config"])
            .arg(&config)
            .arg("--log")
            .arg(&log)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{what}: {stderr}");
        assert!(
            stderr.contains(message),
            "{what}: stderr `{stderr}` lacks `{message}`"
        );
        assert!(!log.exists(), "{what}: the runtime started before refusing");
    }
}

#[test]
fn replay_reproduces_the_logged_actions_bit_for_bit() {
    let Some(py) = python() else { return };
    let (dir, config) = walking_setup(&py, "replay", &["--seed", "4"], "");
    let other = dir.path("other.onnx");
    make_policy(&py, &dir, &contract(), &other, &["--seed", "5"]);
    let log = dir.path("run.mcap");
    run_with_publisher(&config, &["--duration", "3"], None, 100, &log);

    let same = dir.path("same.mcap");
    runtime_ok(&[
        "replay".as_ref(),
        log.as_os_str(),
        "--out".as_ref(),
        same.as_os_str(),
    ]);
    let original = read_log(&log);
    let replayed = read_log(&same);
    let actions = |l: &[(String, u64, Value)]| -> Vec<Value> {
        l.iter()
            .filter(|(t, _, v)| t == "tgmp/runtime/tick" && v["policy_ran"] == true)
            .map(|(_, _, v)| v["action"].clone())
            .collect()
    };
    let (a, b) = (actions(&original), actions(&replayed));
    assert!(a.len() > 40, "policy ran on {} ticks", a.len());
    assert_eq!(a, b, "replayed actions differ");

    let diff = dir.path("other.mcap");
    let (stdout, _) = runtime_ok(&[
        "replay".as_ref(),
        log.as_os_str(),
        "--policy".as_ref(),
        other.as_os_str(),
        "--out".as_ref(),
        diff.as_os_str(),
    ]);
    assert!(stdout.contains("first differing tick"), "{stdout}");
    assert_ne!(actions(&read_log(&diff)), a);
}

#[test]
fn the_perception_process_turns_points_into_elevation_maps() {
    use tgmp_runtime::config::RuntimeConfig;
    use tgmp_runtime::ipc::services;
    use tgmp_runtime::msg::{ElevationMap, PointCloud};

    let dir = TempDir::new("perception");
    let config_path = write_config(
        &dir,
        "perception",
        &dir.path("unused.onnx"),
        "[perception]\npublish-hz = 10.0\n",
    );
    let config = RuntimeConfig::from_file(&config_path).unwrap();
    let node = services::node("tgmp-perception-test").unwrap();
    let points_pub = services::publisher::<PointCloud>(&node, &config.services.points).unwrap();
    let map_sub = services::subscriber::<ElevationMap>(&node, &config.services.elevation).unwrap();
    let child = runtime()
        .args(["perception", "--count", "8", "--config"])
        .arg(&config_path)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();

    // A sensor 1.2 m above a step: ground at z = 0 for x < 1 m, z = 0.2 m beyond, on a grid of
    // points 2 cm apart in [0.5, 2] x [-0.5, 0.5] m (sensor frame = world frame rotated by 0).
    let mut cloud = PointCloud::zeroed_box();
    cloud.sensor_pos = [0.0, 0.0, 1.2];
    cloud.sensor_quat = [1.0, 0.0, 0.0, 0.0];
    let mut n = 0;
    for i in 0..75 {
        for j in 0..50 {
            let x = 0.5 + 0.02 * f64::from(i);
            let y = -0.5 + 0.02 * f64::from(j);
            let z = if x < 1.0 { 0.0 } else { 0.2 };
            cloud.points[n] = [x as f32, y as f32, (z - 1.2) as f32];
            n += 1;
        }
    }
    cloud.count = n as u32;
    let mut maps = Vec::new();
    let start = std::time::Instant::now();
    // The process publishes only while clouds arrive: feed it until it has sent its 8 maps.
    let mut child = child;
    while child.try_wait().unwrap().is_none() && start.elapsed() < Duration::from_secs(20) {
        cloud.sequence += 1;
        services::send(&points_pub, &config.services.points, &*cloud).unwrap();
        std::thread::sleep(Duration::from_millis(50));
        while let Some(m) = map_sub.receive().unwrap() {
            let mut copy = ElevationMap::zeroed_box();
            *copy = *m;
            maps.push(copy);
        }
    }
    let out = wait_for(child, Duration::from_secs(20));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let map = maps.last().expect("no map arrived");
    let heights = map.valid_heights().unwrap();
    let at = |x: f64, y: f64| {
        let i = ((x - map.origin[0]) / map.resolution).round() as usize;
        let j = ((y - map.origin[1]) / map.resolution).round() as usize;
        heights[i * map.cols as usize + j]
    };
    assert!(at(0.7, 0.0).abs() < 0.01, "ground {}", at(0.7, 0.0));
    assert!((at(1.5, 0.2) - 0.2).abs() < 0.01, "step {}", at(1.5, 0.2));
    assert!(at(-1.0, 0.0).is_nan(), "unseen cells are unknown");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("maps published"), "{stdout}");
}

/// The built-in default job: the bundled recording, published by a robot thread over iceoryx2,
/// through the whole loop; then replayed from the file with the bundled policy, bit for bit.
#[test]
fn the_default_job_replays_the_bundled_recording() {
    let dir = TempDir::new("demo");
    let log = dir.path("demo.mcap");
    let child = runtime()
        .arg("demo")
        .arg("--log")
        .arg(&log)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = wait_for(child, Duration::from_secs(120));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "demo failed: {stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("actions match the recording: yes"),
        "{stdout}"
    );
    let ticks = read_log(&log)
        .iter()
        .filter(|(t, _, v)| t == "tgmp/runtime/tick" && v["policy_ran"] == true)
        .count();
    assert!(
        ticks > 100,
        "the policy ran in {ticks} ticks of the live loop"
    );
}

/// The mode values of `tgmp_runtime::state_machine::Mode` the tests wait for.
const STANDING: u32 = 1;
const WALKING: u32 = 2;

/// A status subscriber on `config`'s status service, in this process.
fn status_subscriber(
    node: &iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
    config: &Path,
) -> iceoryx2::port::subscriber::Subscriber<
    iceoryx2::prelude::ipc::Service,
    tgmp_runtime::msg::RuntimeStatus,
    (),
> {
    let config = tgmp_runtime::config::RuntimeConfig::from_file(config).unwrap();
    tgmp_runtime::ipc::services::subscriber(node, &config.services.status).unwrap()
}

/// Starts `tgmp-runtime run` on `config`, logging to `log`, until a signal.
fn spawn_runtime(config: &Path, log: &Path) -> std::process::Child {
    runtime()
        .args(["run", "--config"])
        .arg(config)
        .arg("--log")
        .arg(log)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn a_silent_operator_stops_walking_and_sigterm_damps() {
    use tgmp_runtime::ipc::services;
    use tgmp_runtime::msg::OperatorCommand;

    let Some(py) = python() else { return };
    let (dir, config) = walking_setup(&py, "operator", &[], "");
    let log = dir.path("run.mcap");
    let names = tgmp_runtime::config::RuntimeConfig::from_file(&config)
        .unwrap()
        .services;
    let node = services::node("tgmp-operator-test").unwrap();
    let status = status_subscriber(&node, &config);
    let operator = services::publisher::<OperatorCommand>(&node, &names.operator).unwrap();
    let publisher = publisher()
        .arg("--config")
        .arg(&config)
        .args(["--duration", "30"])
        .spawn()
        .unwrap();
    let rt = spawn_runtime(&config, &log);
    // The operator commands a velocity until the robot walks, then goes silent.
    let mut sequence = 0;
    until_status(&status, Duration::from_secs(20), |s| {
        sequence += 1;
        let cmd = OperatorCommand {
            sequence,
            velocity: [0.3, 0.0, 0.0],
            ..OperatorCommand::default()
        };
        services::send(&operator, &names.operator, &cmd).unwrap();
        s.is_some_and(|s| s.mode == WALKING)
    });
    until_status(&status, Duration::from_secs(20), |s| {
        s.is_some_and(|s| s.mode == STANDING)
    });
    terminate(&rt);
    let out = wait_for(rt, Duration::from_secs(20));
    let mut publisher = publisher;
    publisher.kill().unwrap();
    publisher.wait().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let log = read_log(&log);
    let last = *transitions(&log).last().unwrap();
    assert_eq!(
        (
            last["from"].as_str().unwrap(),
            last["to"].as_str().unwrap(),
            last["reason"].as_str().unwrap()
        ),
        ("walking", "standing", "operator_timeout")
    );
    assert!(has_fault(last, "fault_names", "operator_timeout"));
    let last_command = log
        .iter()
        .rfind(|(t, _, _)| t.ends_with("robot/command"))
        .unwrap();
    assert_eq!(
        last_command.2["mode"], 2,
        "SIGTERM ends with the damping command"
    );
}

#[test]
fn a_driver_repeating_one_state_trips_the_watchdog() {
    let Some(py) = python() else { return };
    let (dir, config) = walking_setup(&py, "frozen", &[], "");
    let log = dir.path("run.mcap");
    let args = ["--duration", "4", "--freeze-after", "1.5"];
    run_with_publisher(&config, &args, None, 150, &log);
    let log = read_log(&log);
    let last = *transitions(&log).last().unwrap();
    assert_eq!(last["to"], "damping");
    assert!(has_fault(last, "fault_names", "state_timeout"));
}

#[test]
fn the_runtime_stands_when_the_lidar_goes_silent() {
    use tgmp_runtime::ipc::services;
    use tgmp_runtime::msg::PointCloud;

    let Some(py) = python() else { return };
    let (dir, config) = walking_setup(&py, "lidar", &[], "");
    let log = dir.path("run.mcap");
    let names = tgmp_runtime::config::RuntimeConfig::from_file(&config)
        .unwrap()
        .services;
    let node = services::node("tgmp-lidar-test").unwrap();
    let status = status_subscriber(&node, &config);
    let points = services::publisher::<PointCloud>(&node, &names.points).unwrap();
    // The robot's state comes from the publisher, the map only from the perception process.
    let mut publisher = publisher()
        .arg("--config")
        .arg(&config)
        .args(["--duration", "30", "--map-hz", "0"])
        .spawn()
        .unwrap();
    let perception = runtime()
        .args(["perception", "--config"])
        .arg(&config)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let rt = spawn_runtime(&config, &log);
    // Flat ground around the robot, seen from 1.2 m above the origin.
    let mut cloud = PointCloud::zeroed_box();
    cloud.sensor_pos = [0.0, 0.0, 1.2];
    cloud.sensor_quat = [1.0, 0.0, 0.0, 0.0];
    let mut n = 0;
    for i in 0..97 {
        for j in 0..97 {
            let x = -1.2 + 0.025 * f64::from(i);
            let y = -1.2 + 0.025 * f64::from(j);
            cloud.points[n] = [x as f32, y as f32, -1.2];
            n += 1;
        }
    }
    cloud.count = n as u32;
    until_status(&status, Duration::from_secs(20), |s| {
        cloud.sequence += 1;
        services::send(&points, &names.points, &*cloud).unwrap();
        s.is_some_and(|s| s.mode == WALKING)
    });
    // The LiDAR stops; the perception process keeps running.
    until_status(&status, Duration::from_secs(20), |s| {
        s.is_some_and(|s| s.mode != WALKING)
    });
    interrupt(&rt);
    interrupt(&perception);
    let out = wait_for(rt, Duration::from_secs(20));
    let perception = wait_for(perception, Duration::from_secs(20));
    publisher.kill().unwrap();
    publisher.wait().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&perception.stdout);
    assert!(stdout.contains("withheld"), "{stdout}");

    let log = read_log(&log);
    let last = *transitions(&log).last().unwrap();
    assert_eq!(
        (
            last["from"].as_str().unwrap(),
            last["to"].as_str().unwrap(),
            last["reason"].as_str().unwrap()
        ),
        ("walking", "standing", "map_fault")
    );
    assert!(has_fault(last, "fault_names", "map_stale"));
}

#[test]
fn a_sigkilled_runtime_is_damped_by_the_robot_side_watchdog() {
    let Some(py) = python() else { return };
    let (dir, config) = walking_setup(&py, "robotwatchdog", &[], "");
    let log = dir.path("run.mcap");
    let report = dir.path("report.json");
    let node = tgmp_runtime::ipc::services::node("tgmp-robot-watchdog-test").unwrap();
    let status = status_subscriber(&node, &config);
    let publisher = publisher()
        .arg("--config")
        .arg(&config)
        .args(["--duration", "4"])
        .arg("--report")
        .arg(&report)
        .spawn()
        .unwrap();
    let mut rt = spawn_runtime(&config, &log);
    until_status(&status, Duration::from_secs(20), |s| {
        s.is_some_and(|s| s.mode == WALKING)
    });
    rt.kill().unwrap();
    rt.wait().unwrap();
    let out = wait_for(publisher, Duration::from_secs(30));
    assert!(out.status.success());

    let r: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let modes = r["modes"].as_array().unwrap();
    assert_eq!(
        modes.last().unwrap(),
        1,
        "a SIGKILLed runtime sends no damping command"
    );
    assert!(r["watchdog_trips"].as_u64().unwrap() >= 1, "{r}");
    assert_eq!(r["applied_mode"], 2, "the robot side damps: {r}");
}

#[test]
fn a_second_runtime_on_the_same_services_is_refused() {
    let Some(py) = python() else { return };
    let (dir, config) = walking_setup(&py, "single", &[], "");
    let node = tgmp_runtime::ipc::services::node("tgmp-single-test").unwrap();
    let status = status_subscriber(&node, &config);
    let first = spawn_runtime(&config, &dir.path("first.mcap"));
    until_status(&status, Duration::from_secs(20), |s| s.is_some());
    let second_log = dir.path("second.mcap");
    let second = runtime()
        .args(["run", "--ticks", "5", "--config"])
        .arg(&config)
        .arg("--log")
        .arg(&second_log)
        .output()
        .unwrap();
    interrupt(&first);
    let first = wait_for(first, Duration::from_secs(20));
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("already running"), "{stderr}");
    assert!(!second_log.exists(), "the second runtime started");
    assert!(first.status.success());
}

#[test]
fn a_runtime_killed_with_sigkill_restarts_on_the_same_services() {
    let Some(py) = python() else { return };
    let (dir, config) = walking_setup(&py, "restart", &[], "");
    // An iceoryx2 config of this directory only (its own file prefix) that leaves dead nodes
    // alone: the restart must clean them up itself.
    let prefix = format!("tgmprestart{}_", std::process::id());
    std::fs::create_dir_all(dir.path("config")).unwrap();
    std::fs::write(
        dir.path("config/iceoryx2.toml"),
        format!(
            "[global]\nprefix = \"{prefix}\"\n\n[global.node]\n\
             cleanup-dead-nodes-on-creation = false\ncleanup-dead-nodes-on-destruction = false\n\n\
             [global.service]\ncleanup-dead-nodes-on-open = false\n"
        ),
    )
    .unwrap();
    let start = |log: &str, ticks: Option<u64>| {
        let mut c = runtime();
        c.current_dir(&dir.0).args(["run", "--config"]).arg(&config);
        if let Some(n) = ticks {
            c.args(["--ticks", &n.to_string()]);
        }
        c.arg("--log")
            .arg(dir.path(log))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let mut first = start("first.mcap", None);
    let begin = std::time::Instant::now();
    while !dir.path("first.mcap").exists() {
        assert!(begin.elapsed() < Duration::from_secs(20), "never started");
        std::thread::sleep(Duration::from_millis(20));
    }
    let own_files = |root: &Path| -> usize {
        walk(root)
            .iter()
            .filter(|p| {
                p.file_name()
                    .unwrap()
                    .to_string_lossy()
                    .starts_with(&prefix)
            })
            .count()
    };
    let root = Path::new("/tmp/iceoryx2");
    assert!(
        own_files(root) > 0,
        "the test's iceoryx2 config is not in effect"
    );
    first.kill().unwrap();
    first.wait().unwrap();
    let second = wait_for(start("second.mcap", Some(10)), Duration::from_secs(30));
    let stdout = String::from_utf8_lossy(&second.stdout);
    assert!(
        second.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&second.stderr)
    );
    assert!(stdout.contains("10 ticks"), "{stdout}");
}

/// Every file under `dir`, recursively (empty when it does not exist).
fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(walk(&p));
            }
            out.push(p);
        }
    }
    out
}

/// A stand-in policy for the in-process runs below: zero actions, after `delay`, or a panic.
struct TestPolicy {
    delay: Duration,
    panic: bool,
}

impl tgmp_runtime::controller::ActionSource for TestPolicy {
    fn act(
        &mut self,
        _proprio: &[f32; tgmp_core::obs::PROPRIO_DIM],
        _height_scan: &[f32; tgmp_core::obs::SCAN_LEN],
        action: &mut [f32; tgmp_core::obs::NUM_ACTIONS],
    ) -> Result<(), tgmp_runtime::policy::PolicyRunError> {
        assert!(!self.panic, "a bug in the policy");
        std::thread::sleep(self.delay);
        *action = [0.0; tgmp_core::obs::NUM_ACTIONS];
        Ok(())
    }
}

/// Runs the loop in this process with `policy` for at most `ticks` ticks against a state
/// publisher process (which writes `report`); the loop's result, or the panic it unwound with.
fn run_in_process(
    test: &str,
    policy: TestPolicy,
    ticks: u64,
    log: bool,
) -> (
    TempDir,
    std::thread::Result<Result<tgmp_runtime::ipc::RunSummary, tgmp_runtime::ipc::RunError>>,
    Value,
) {
    use tgmp_runtime::config::RuntimeConfig;
    use tgmp_runtime::controller::Controller;
    use tgmp_runtime::ipc::{RunOptions, run};
    use tgmp_runtime::robot::RobotLimits;

    let dir = TempDir::new(test);
    let path = write_config(&dir, test, &dir.path("unused.onnx"), walking_config());
    let mut config = RuntimeConfig::from_file(&path).unwrap();
    if log {
        config.log.path = dir.path("run.mcap");
    }
    let limits = RobotLimits::from_urdf_file(&config.robot_urdf).unwrap();
    let contract = contract();
    contract.check(&limits, &config.deployment()).unwrap();
    let mut controller = Controller::new(&config, &contract, limits, policy).unwrap();
    let report = dir.path("report.json");
    let publisher = publisher()
        .arg("--config")
        .arg(&path)
        .args(["--duration", "4"])
        .arg("--report")
        .arg(&report)
        .spawn()
        .unwrap();
    let options = RunOptions {
        max_ticks: Some(ticks),
        verbose: false,
    };
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        run(&config, &mut controller, &options, Default::default())
    }));
    let _ = wait_for(publisher, Duration::from_secs(30));
    let r = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    (dir, result, r)
}

#[test]
fn a_panic_in_the_loop_sends_the_damping_command_first() {
    let policy = TestPolicy {
        delay: Duration::ZERO,
        panic: true,
    };
    let (_dir, result, report) = run_in_process("panic", policy, 150, false);
    assert!(result.is_err(), "the policy did not panic");
    let modes = report["modes"].as_array().unwrap();
    assert!(modes.contains(&Value::from(1)), "{report}");
    assert_eq!(modes.last().unwrap(), 2, "the last command damps: {report}");
}

#[test]
fn consecutive_missed_deadlines_damp_and_are_reported() {
    // Each policy step takes longer than two 20 ms periods: every walking tick misses.
    let policy = TestPolicy {
        delay: Duration::from_millis(45),
        panic: false,
    };
    let (dir, result, _) = run_in_process("deadline", policy, 60, true);
    let summary = result.unwrap().unwrap();
    assert!(summary.deadline_misses >= 5, "{}", summary.deadline_misses);
    let log = read_log(&dir.path("run.mcap"));
    let last = *transitions(&log).last().unwrap();
    assert_eq!(
        (last["from"].as_str().unwrap(), last["to"].as_str().unwrap()),
        ("walking", "damping")
    );
    assert!(has_fault(last, "fault_names", "deadline_missed"));
    assert!(log.iter().any(|(t, _, v)| {
        t.ends_with("runtime/status") && has_fault(v, "seen_fault_names", "deadline_missed")
    }));
    assert!(
        log.iter()
            .any(|(t, _, v)| t == "tgmp/runtime/tick" && v["deadline_missed"] == true)
    );
}
