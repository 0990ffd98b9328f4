//! Helpers of the process tests: temporary directories, test policies (made by
//! `make_test_policy.py` with the repository's virtualenv), configs with per-test service names,
//! and reading MCAP logs.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

use tgmp_runtime::contract::PolicyContract;

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The Python that builds the test ONNX policies: `$TGMP_PYTHON`, else the repository's
/// `.venv/bin/python`. `None` (with the reason printed) when it is absent; under CI (`$CI` set)
/// an absent interpreter fails the test instead, so that CI never passes by skipping.
pub fn python() -> Option<PathBuf> {
    let p = std::env::var_os("TGMP_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join(".venv/bin/python"));
    if p.exists() {
        return Some(p);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "{} is absent: CI must provide the Python that builds test ONNX policies (TGMP_PYTHON)",
        p.display()
    );
    eprintln!(
        "skipping: {} is absent (needed to build test ONNX policies; set TGMP_PYTHON)",
        p.display()
    );
    None
}

/// A fresh directory under the system temp dir, removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("tgmp-rt-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }

    pub fn path(&self, file: &str) -> PathBuf {
        self.0.join(file)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The contract the test policies carry by default.
pub fn contract() -> PolicyContract {
    PolicyContract::kuavo_default(vec![80.0; 26], vec![2.0; 26], 0.25)
}

/// Writes an ONNX test policy with `contract` (and extra script flags) to `out`.
pub fn make_policy(
    py: &Path,
    dir: &TempDir,
    contract: &PolicyContract,
    out: &Path,
    flags: &[&str],
) {
    let json = dir.path(&format!(
        "{}.json",
        out.file_stem().unwrap().to_string_lossy()
    ));
    std::fs::write(&json, contract.to_json()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/make_test_policy.py");
    let status = Command::new(py)
        .arg(script)
        .arg("--contract")
        .arg(&json)
        .arg("--out")
        .arg(out)
        .args(flags)
        .status()
        .unwrap();
    assert!(status.success(), "make_test_policy.py failed");
}

/// A runtime config with service names unique to `test`, the given policy and extra TOML.
pub fn write_config(dir: &TempDir, test: &str, policy: &Path, extra: &str) -> PathBuf {
    let prefix = format!("tgmp-test/{}/{test}", std::process::id());
    let urdf = repo().join("assets/robots/kuavo_s45/kuavo_s45.urdf");
    let text = format!(
        r#"robot-urdf = "{urdf}"
policy = "{policy}"
{extra}
[services]
robot-state = "{prefix}/robot/state"
robot-command = "{prefix}/robot/command"
points = "{prefix}/perception/points"
elevation = "{prefix}/perception/elevation"
operator = "{prefix}/operator/command"
status = "{prefix}/runtime/status"
"#,
        urdf = urdf.display(),
        policy = policy.display(),
    );
    let path = dir.path("runtime.toml");
    std::fs::write(&path, text).unwrap();
    path
}

pub fn runtime() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tgmp-runtime"))
}

/// Runs `tgmp-runtime ARGS` to completion and returns its (stdout, stderr); fails the test,
/// showing both, when it exits non-zero.
pub fn runtime_ok<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> (String, String) {
    let out = runtime().args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stdout}{stderr}");
    (stdout, stderr)
}

pub fn publisher() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tgmp-state-publisher"))
}

/// Waits for a child at most `limit`; kills it and fails when it does not exit.
pub fn wait_for(mut child: Child, limit: Duration) -> Output {
    let start = Instant::now();
    while start.elapsed() < limit {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    let out = child.wait_with_output().unwrap();
    panic!(
        "process did not exit within {limit:?}; stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Sends SIGINT to a child (through `kill`, to avoid a libc dependency).
pub fn interrupt(child: &Child) {
    signal(child, "-INT");
}

/// Sends SIGTERM to a child.
pub fn terminate(child: &Child) {
    signal(child, "-TERM");
}

fn signal(child: &Child, which: &str) {
    let status = Command::new("kill")
        .args([which, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

/// Calls `each` every 20 ms with the newest runtime status (None while none arrived) until it
/// returns true; fails after `limit`.
pub fn until_status(
    sub: &iceoryx2::port::subscriber::Subscriber<
        iceoryx2::prelude::ipc::Service,
        tgmp_runtime::msg::RuntimeStatus,
        (),
    >,
    limit: Duration,
    mut each: impl FnMut(Option<&tgmp_runtime::msg::RuntimeStatus>) -> bool,
) {
    let start = Instant::now();
    let mut latest = None;
    loop {
        while let Some(s) = sub.receive().unwrap() {
            latest = Some(*s);
        }
        if each(latest.as_ref()) {
            return;
        }
        assert!(
            start.elapsed() < limit,
            "the runtime's status never met the condition; last {latest:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Every message of an MCAP file as (topic, log time, JSON value), in file order; panics when a
/// message does not decode.
pub fn read_log(path: &Path) -> Vec<(String, u64, serde_json::Value)> {
    let bytes = std::fs::read(path).unwrap();
    assert!(
        mcap::read::Summary::read(&bytes).unwrap().is_some(),
        "{} has no summary: not finished",
        path.display()
    );
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            (m.channel.topic.clone(), m.log_time, v)
        })
        .collect()
}
