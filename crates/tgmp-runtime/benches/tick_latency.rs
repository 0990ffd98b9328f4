//! Per-stage latency of the control tick, and heap allocations per tick.
//!
//! ```text
//! cargo bench -p tgmp-runtime --bench tick_latency -- POLICY.onnx [TICKS]
//! ```
//!
//! Runs `TICKS` (default 10,000) ticks back to back (far above the real 50 Hz) with a walking
//! controller fed a changing state and a flat map, in three passes (so that each keeps only its
//! own network in the cache, as the control computer does): the stages one by one, the whole
//! tick, then tract and the native executor's AVX2 build on the first pass's inputs. Prints
//! p50 / p99 / max per stage:
//! observation, patch (height scan), inference (the executor the runtime picks), safety (checks
//! and clamping), publish (iceoryx2 loan + send of the command), the whole tick
//! (`Controller::tick` + publish), tract on the same inputs as the baseline, and the AVX2 build. A counting
//! global allocator reports the heap allocations of each stage per tick. Finally it measures the
//! one-way iceoryx2 latency of a `RobotState` between two threads (shared memory, busy-polling
//! subscriber). Prints `skipped` and exits 0 when no policy is given.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use tgmp_core::kuavo::{DEFAULT_BASE_HEIGHT, DEFAULT_Q0};
use tgmp_core::obs::{
    FrameInputs, NUM_ACTIONS, NUM_MOTORS, ObservationBuilder, PROPRIO_DIM, SCAN_LEN,
};
use tgmp_runtime::config::RuntimeConfig;
use tgmp_runtime::controller::Controller;
use tgmp_runtime::ipc::services;
use tgmp_runtime::msg::{ElevationMap, RobotCommand, RobotState};
use tgmp_runtime::policy::kernels::Isa;
use tgmp_runtime::policy::{Inference, Policy};
use tgmp_runtime::robot::RobotLimits;
use tgmp_runtime::safety::{self, ClampOptions};
use tgmp_runtime::state_machine::{Mode, fault};
use tgmp_runtime::terrain_input::{TerrainInput, yaw_of};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller upholds `alloc`'s contract, passed through.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: as for `realloc` of the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Latencies (ns) and allocations of one stage.
#[derive(Default)]
struct Stage {
    ns: Vec<u64>,
    allocations: u64,
}

impl Stage {
    fn time<T>(&mut self, f: impl FnOnce() -> T) -> T {
        let a0 = ALLOCATIONS.load(Ordering::Relaxed);
        let t0 = Instant::now();
        let out = f();
        self.ns.push(t0.elapsed().as_nanos() as u64);
        self.allocations += ALLOCATIONS.load(Ordering::Relaxed) - a0;
        out
    }

    fn report(&mut self, name: &str, calls: usize) {
        self.ns.sort_unstable();
        let q = |p: f64| self.ns[((self.ns.len() - 1) as f64 * p).round() as usize] as f64 / 1e3;
        println!(
            "{name:<12} p50 {:>8.2} us   p99 {:>8.2} us   max {:>9.2} us   allocations/call {:.2}",
            q(0.5),
            q(0.99),
            q(1.0),
            self.allocations as f64 / calls as f64
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let Some(policy_path) = args.first() else {
        println!(
            "tick_latency: skipped (pass a policy: cargo bench --bench tick_latency -- POLICY.onnx)"
        );
        return;
    };
    let ticks: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(10_000);
    let mut config = RuntimeConfig::default();
    config.gains.auto_walk = true;
    config.gains.stand_duration_s = 0.02;
    let prefix = format!("tgmp-bench/{}", std::process::id());
    config.services.robot_command = format!("{prefix}/robot/command");
    let urdf = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/robots/kuavo_s45/kuavo_s45.urdf");
    let limits = RobotLimits::from_urdf_file(&urdf).expect("URDF");
    let policy = Policy::load(std::path::Path::new(policy_path)).expect("policy");
    let contract = policy.contract().clone();
    contract
        .check(&limits, &config.deployment())
        .expect("contract fits the default config");
    println!("executor: {}", policy.executor());
    let mut stage_policy = Policy::load(std::path::Path::new(policy_path)).expect("policy");
    let mut tract_policy =
        Policy::load_with(std::path::Path::new(policy_path), Inference::Tract).expect("policy");
    let mut avx2_policy =
        Policy::load_native(std::path::Path::new(policy_path), Isa::Avx2).expect("policy");
    println!("same network with AVX2 only: {}", avx2_policy.executor());
    let mut controller =
        Controller::new(&config, &contract, limits.clone(), policy).expect("controller");

    let node = services::node("tgmp-bench").expect("node");
    let command_pub = services::publisher::<RobotCommand>(&node, &config.services.robot_command)
        .expect("publisher");
    let command_sub = services::subscriber::<RobotCommand>(&node, &config.services.robot_command)
        .expect("subscriber");

    let mut map = ElevationMap::zeroed_box();
    map.origin = [-5.0, -5.0];
    map.resolution = 0.05;
    map.rows = 200;
    map.cols = 200;
    let mut state = RobotState {
        has_base_estimate: 1,
        base_pos: [0.0, 0.0, DEFAULT_BASE_HEIGHT],
        ..RobotState::default()
    };
    state.q[..NUM_ACTIONS].copy_from_slice(&DEFAULT_Q0);
    let dt = config.policy_dt();
    let dt_ns = (dt * 1e9) as u64;

    // Reach walking first (and let every buffer reach its steady-state size).
    let mut t = 0u64;
    for _ in 0..20 {
        t += dt_ns;
        // Each state a fresh one (the controller ignores a state whose sequence and time do not
        // advance, and damps when none arrived within its state timeout).
        state.sequence += 1;
        state.time_ns = t;
        controller.on_state(&state, t);
        controller.on_map(&map, t);
        controller.tick(t, dt);
    }
    let seen = controller.status().seen_faults;
    assert_eq!(
        controller.mode(),
        Mode::Walking,
        "faults seen: {:?}",
        fault::names(seen).collect::<Vec<_>>()
    );

    let mut obs = ObservationBuilder::new(contract.obs_config(), 1).expect("observation builder");
    let mut terrain = TerrainInput::new(&contract.height_scan).expect("scan pattern");
    terrain.update(&map, t);
    let mut kp = [20.0; NUM_MOTORS];
    let mut kd = [1.0; NUM_MOTORS];
    kp[..NUM_ACTIONS].copy_from_slice(&contract.kp);
    kd[..NUM_ACTIONS].copy_from_slice(&contract.kd);
    let clamp = ClampOptions {
        margin: 0.0,
        effort_fraction: 1.0,
    };
    let (mut p_buf, mut s_buf, mut a_buf) = (
        [0.0f32; PROPRIO_DIM],
        [0.0f32; SCAN_LEN],
        [0.0f32; NUM_ACTIONS],
    );
    let mut targets = [0.0; NUM_MOTORS];
    let (mut p64, mut raw64, mut s64, mut last64) = (
        [0.0; PROPRIO_DIM],
        [0.0; SCAN_LEN],
        [0.0; SCAN_LEN],
        [0.0; NUM_ACTIONS],
    );
    let mut stages: Vec<(&str, Stage)> = [
        "observation",
        "patch",
        "inference",
        "safety",
        "publish",
        "whole tick",
        "map update",
        "tract (same)",
        "avx2 (same)",
    ]
    .into_iter()
    .map(|n| (n, Stage::default()))
    .collect();
    // Pass 1: the stages one by one, keeping each tick's policy inputs and action.
    let mut inputs = Vec::with_capacity(ticks);
    let mut actions = Vec::with_capacity(ticks);
    let wiggle = |state: &mut RobotState, k: usize| {
        let phase = k as f64 * 0.01;
        state.q[3] = DEFAULT_Q0[3] + 0.05 * phase.sin();
        state.gyro = [0.1 * phase.cos(), 0.05, -0.02];
        state.base_pos[0] = 0.2 * phase.sin();
    };
    for k in 0..ticks {
        t += dt_ns;
        wiggle(&mut state, k);
        stages[0].1.time(|| {
            let gravity = safety::projected_gravity(&state.base_quat);
            for (d, a) in last64.iter_mut().zip(&a_buf) {
                *d = f64::from(*a);
            }
            let frame = FrameInputs {
                base_ang_vel: &state.gyro,
                projected_gravity: &gravity,
                q: &state.q[..NUM_ACTIONS],
                qdot: &state.qdot[..NUM_ACTIONS],
                last_action: &last64,
            };
            obs.push(&frame).expect("frame");
            obs.write_proprio(&[0.3, 0.0, 0.1], &mut p64)
                .expect("proprio");
            for (d, v) in p_buf.iter_mut().zip(&p64) {
                *d = *v as f32;
            }
        });
        stages[1].1.time(|| {
            terrain.sample(&state.base_pos, yaw_of(&state.base_quat), &mut raw64);
            obs.write_height_scan(&raw64, &mut s64).expect("scan");
            for (d, v) in s_buf.iter_mut().zip(&s64) {
                *d = *v as f32;
            }
        });
        stages[2].1.time(|| {
            stage_policy
                .run(&p_buf, &s_buf, &mut a_buf)
                .expect("inference")
        });
        inputs.push((p_buf, s_buf));
        actions.push(a_buf);
        stages[3].1.time(|| {
            let ok = safety::state_is_finite(&state) && safety::tilt(&state.base_quat) < 1.0;
            for i in 0..NUM_ACTIONS {
                targets[i] = DEFAULT_Q0[i] + 0.25 * f64::from(a_buf[i]);
            }
            (
                ok,
                safety::clamp_targets(&mut targets, &state, &kp, &kd, limits.motors(), clamp),
            )
        });
        let cmd = RobotCommand::default();
        stages[4].1.time(|| {
            services::send(&command_pub, &config.services.robot_command, &cmd).expect("send")
        });
        while let Ok(Some(_)) = command_sub.receive() {}
    }
    // Pass 2: the whole tick as the control loop runs it (one policy in the cache).
    for k in 0..ticks {
        t += dt_ns;
        wiggle(&mut state, k);
        if k % 10 == 0 {
            // A new map every 10 ticks (the perception rate is below the control rate).
            stages[6].1.time(|| controller.on_map(&map, t));
        }
        state.sequence += 1;
        state.time_ns = t;
        stages[5].1.time(|| {
            controller.on_state(&state, t);
            let out = controller.tick(t, dt);
            services::send(&command_pub, &config.services.robot_command, out.command)
                .expect("send");
        });
        while let Ok(Some(_)) = command_sub.receive() {}
    }
    // Pass 3: the baseline, tract, on pass 1's inputs. Pass 4: the native executor's AVX2
    // build (what a control computer without AVX-512 runs), which must give the same bits.
    let (max_deviation, _) = rerun(&mut tract_policy, &mut stages[7].1, &inputs, &actions);
    let (_, avx2_differ) = rerun(&mut avx2_policy, &mut stages[8].1, &inputs, &actions);
    assert_eq!(
        controller.mode(),
        Mode::Walking,
        "the benchmark left walking"
    );
    println!("tick_latency: {ticks} ticks, policy {policy_path}");
    println!("largest |inference - tract| over the run: {max_deviation:.2e}");
    println!("ticks whose AVX2 action differs in any bit: {avx2_differ}");
    for (name, stage) in &mut stages {
        let count = stage.ns.len();
        stage.report(name, count);
    }
    one_way_latency(&prefix);
}

/// Times `policy` on recorded `inputs` into `stage`; returns the largest difference from the
/// recorded `actions` and the number of inputs whose action differs in any bit.
fn rerun(
    policy: &mut Policy,
    stage: &mut Stage,
    inputs: &[([f32; PROPRIO_DIM], [f32; SCAN_LEN])],
    actions: &[[f32; NUM_ACTIONS]],
) -> (f32, usize) {
    let (mut max_deviation, mut differ) = (0.0f32, 0);
    let mut action = [0.0f32; NUM_ACTIONS];
    for ((p, s), recorded) in inputs.iter().zip(actions) {
        stage.time(|| policy.run(p, s, &mut action).expect("inference"));
        for (a, b) in action.iter().zip(recorded) {
            max_deviation = max_deviation.max((a - b).abs());
        }
        differ += usize::from(
            action
                .iter()
                .zip(recorded)
                .any(|(a, b)| a.to_bits() != b.to_bits()),
        );
    }
    (max_deviation, differ)
}

/// One-way latency of a `RobotState` from a publishing thread to a busy-polling subscriber.
fn one_way_latency(prefix: &str) {
    const SAMPLES: usize = 10_000;
    let name = format!("{prefix}/latency/state");
    let node = services::node("tgmp-bench-rx").expect("node");
    let sub = services::subscriber::<RobotState>(&node, &name).expect("subscriber");
    let epoch = Instant::now();
    let pub_name = name.clone();
    let sender = std::thread::spawn(move || {
        let node = services::node("tgmp-bench-tx").expect("node");
        let publisher = services::publisher::<RobotState>(&node, &pub_name).expect("publisher");
        std::thread::sleep(Duration::from_millis(50));
        let mut s = RobotState::default();
        for k in 0..SAMPLES {
            s.sequence = k as u64;
            s.time_ns = epoch.elapsed().as_nanos() as u64;
            services::send(&publisher, &pub_name, &s).expect("send");
            std::thread::sleep(Duration::from_micros(100));
        }
    });
    let mut latencies = Vec::with_capacity(SAMPLES);
    let deadline = Instant::now() + Duration::from_secs(30);
    while latencies.len() < SAMPLES && Instant::now() < deadline {
        if let Ok(Some(sample)) = sub.receive() {
            latencies.push(epoch.elapsed().as_nanos() as u64 - sample.time_ns);
        }
    }
    sender.join().expect("sender");
    latencies.sort_unstable();
    let q = |p: f64| latencies[((latencies.len() - 1) as f64 * p).round() as usize] as f64 / 1e3;
    println!(
        "iceoryx2 one-way RobotState ({} B): {} samples, p50 {:.2} us, p99 {:.2} us, max {:.2} us",
        std::mem::size_of::<RobotState>(),
        latencies.len(),
        q(0.5),
        q(0.99),
        q(1.0)
    );
}
