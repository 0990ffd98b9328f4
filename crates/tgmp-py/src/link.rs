//! `tgmp.RobotLink`: the robot side of the runtime's iceoryx2 services, for simulators.
//!
//! A simulator (the sim2sim bridge) uses it in place of the robot driver and the LiDAR driver:
//! it publishes `tgmp/robot/state` and `tgmp/perception/points`, receives `tgmp/robot/command`
//! and `tgmp/runtime/status`, and may act as the operator. The payloads are the runtime's own
//! `#[repr(C)]` types (`tgmp_runtime::msg`), so the layouts are defined once and iceoryx2
//! refuses a process built from another layout. It runs the robot side's command watchdog
//! (`tgmp_runtime::safety::CommandWatchdog`, docs/specification.md section 6) on the commands it
//! receives, so a simulator damps as a robot driver must when the runtime goes silent.

use std::path::PathBuf;
use std::time::Instant;

use iceoryx2::node::Node;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::service::ipc;
use numpy::{IntoPyArray, PyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use tgmp_runtime::config::{RuntimeConfig, ServicesConfig};
use tgmp_runtime::ipc::services::{self, ServiceError};
use tgmp_runtime::msg::{
    MotorMode, NUM_MOTORS, OperatorCommand, OperatorRequest, POINT_CAPACITY, PointCloud,
    RobotCommand, RobotState, RuntimeStatus,
};
use tgmp_runtime::safety::CommandWatchdog;
use tgmp_runtime::state_machine::Mode;

use crate::arrays::FloatArray;
use crate::errors::LinkError;

fn link_err(e: ServiceError) -> PyErr {
    LinkError::new_err(e.to_string())
}

/// Reads a finite float array of exactly `len` values.
fn fixed<const N: usize>(obj: &Bound<'_, PyAny>, name: &'static str) -> PyResult<[f64; N]> {
    let a = FloatArray::extract(obj, name)?;
    a.expect_shape(&[Some(N)], &format!("({N},)"))?;
    a.expect_finite()?;
    let mut out = [0.0; N];
    out.copy_from_slice(a.values());
    Ok(out)
}

fn array<'py>(py: Python<'py>, values: &[f64]) -> Bound<'py, PyArray1<f64>> {
    values.to_vec().into_pyarray(py)
}

/// The newest sample `sub` holds (older queued ones are dropped), None when it holds none.
fn latest<T: std::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend>(
    sub: &Subscriber<ipc::Service, T, ()>,
    name: &str,
) -> PyResult<Option<T>> {
    let mut latest = None;
    while let Some(sample) = sub
        .receive()
        .map_err(|e| LinkError::new_err(format!("{name}: {e}")))?
    {
        latest = Some(*sample);
    }
    Ok(latest)
}

/// The robot side of the runtime's services (see the module docs).
#[pyclass(name = "RobotLink", module = "tgmp._tgmp", unsendable)]
pub(crate) struct PyRobotLink {
    names: ServicesConfig,
    state_pub: Publisher<ipc::Service, RobotState, ()>,
    points_pub: Publisher<ipc::Service, PointCloud, ()>,
    operator_pub: Publisher<ipc::Service, OperatorCommand, ()>,
    command_sub: Subscriber<ipc::Service, RobotCommand, ()>,
    status_sub: Subscriber<ipc::Service, RuntimeStatus, ()>,
    state_seq: u64,
    points_seq: u64,
    operator_seq: u64,
    cloud: Box<PointCloud>,
    watchdog: CommandWatchdog,
    damping_kd: f64,
    clock: Instant,
    // Declared last: ports are dropped before their node.
    _node: Node<ipc::Service>,
}

#[pymethods]
impl PyRobotLink {
    /// Opens the services named in the runtime config `config` (TOML; the defaults when None)
    /// as node `name`, with its command watchdog (`safety.robot-command-timeout-s`,
    /// `gains.damping-kd`). The node does not take over SIGINT: Python keeps Ctrl-C.
    #[new]
    #[pyo3(signature = (config=None, name="tgmp-sim"))]
    fn new(config: Option<PathBuf>, name: &str) -> PyResult<Self> {
        let config = match config {
            Some(path) => {
                RuntimeConfig::from_file(&path).map_err(|e| PyValueError::new_err(e.to_string()))?
            }
            None => RuntimeConfig::default(),
        };
        let names: ServicesConfig = config.services;
        let node = services::passive_node(name).map_err(link_err)?;
        Ok(Self {
            state_pub: services::publisher(&node, &names.robot_state).map_err(link_err)?,
            points_pub: services::publisher(&node, &names.points).map_err(link_err)?,
            operator_pub: services::publisher(&node, &names.operator).map_err(link_err)?,
            command_sub: services::subscriber(&node, &names.robot_command).map_err(link_err)?,
            status_sub: services::subscriber(&node, &names.status).map_err(link_err)?,
            names,
            state_seq: 0,
            points_seq: 0,
            operator_seq: 0,
            cloud: PointCloud::zeroed_box(),
            watchdog: CommandWatchdog::new(config.safety.robot_command_timeout_s),
            damping_kd: config.gains.damping_kd,
            clock: Instant::now(),
            _node: node,
        })
    }

    /// Publishes one `tgmp/robot/state`: joint arrays (28,) in wire order (26 policy joints,
    /// then the two head joints), `base_quat` (4,) w x y z, `gyro` and `accel` (3,) in the base
    /// frame; `base_pos` and `base_lin_vel` (3,) in the world frame, both or neither.
    #[pyo3(signature = (time_ns, q, qdot, tau, base_quat, gyro, accel, base_pos=None, base_lin_vel=None))]
    #[allow(clippy::too_many_arguments)]
    fn publish_state(
        &mut self,
        time_ns: u64,
        q: &Bound<'_, PyAny>,
        qdot: &Bound<'_, PyAny>,
        tau: &Bound<'_, PyAny>,
        base_quat: &Bound<'_, PyAny>,
        gyro: &Bound<'_, PyAny>,
        accel: &Bound<'_, PyAny>,
        base_pos: Option<&Bound<'_, PyAny>>,
        base_lin_vel: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let mut state = RobotState {
            time_ns,
            sequence: self.state_seq,
            q: fixed::<NUM_MOTORS>(q, "q")?,
            qdot: fixed::<NUM_MOTORS>(qdot, "qdot")?,
            tau: fixed::<NUM_MOTORS>(tau, "tau")?,
            base_quat: fixed::<4>(base_quat, "base_quat")?,
            gyro: fixed::<3>(gyro, "gyro")?,
            accel: fixed::<3>(accel, "accel")?,
            ..RobotState::default()
        };
        match (base_pos, base_lin_vel) {
            (Some(p), Some(v)) => {
                state.base_pos = fixed::<3>(p, "base_pos")?;
                state.base_lin_vel = fixed::<3>(v, "base_lin_vel")?;
                state.has_base_estimate = 1;
            }
            (None, None) => {}
            _ => {
                return Err(PyValueError::new_err(
                    "give both base_pos and base_lin_vel or neither",
                ));
            }
        }
        services::send(&self.state_pub, &self.names.robot_state, &state).map_err(link_err)?;
        self.state_seq += 1;
        Ok(())
    }

    /// Publishes one `tgmp/perception/points`: `points (N, 3)` in the sensor frame (N at most
    /// `POINT_CAPACITY`), with the sensor's world pose `sensor_pos (3,)`, `sensor_quat (4,)`
    /// (w x y z). Non-finite points are sent as they are: the perception process skips and
    /// counts them.
    fn publish_points(
        &mut self,
        time_ns: u64,
        sensor_pos: &Bound<'_, PyAny>,
        sensor_quat: &Bound<'_, PyAny>,
        points: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let p = FloatArray::extract(points, "points")?;
        p.expect_shape(&[None, Some(3)], "(N, 3)")?;
        let n = p.shape()[0];
        if n > POINT_CAPACITY {
            return Err(PyValueError::new_err(format!(
                "points holds {n} points, more than the message capacity {POINT_CAPACITY}"
            )));
        }
        let cloud = &mut *self.cloud;
        cloud.time_ns = time_ns;
        cloud.sequence = self.points_seq;
        cloud.sensor_pos = fixed::<3>(sensor_pos, "sensor_pos")?;
        cloud.sensor_quat = fixed::<4>(sensor_quat, "sensor_quat")?;
        cloud.count = n as u32;
        for (dst, src) in cloud.points.iter_mut().zip(p.values().chunks_exact(3)) {
            *dst = [src[0] as f32, src[1] as f32, src[2] as f32];
        }
        services::send(&self.points_pub, &self.names.points, cloud).map_err(link_err)?;
        self.points_seq += 1;
        Ok(())
    }

    /// Publishes one `tgmp/operator/command`: the velocity command `(vx, vy, wz)` and a
    /// request, one of "none", "start", "stop", "damp".
    #[pyo3(signature = (time_ns, velocity, request="none"))]
    fn send_operator(
        &mut self,
        time_ns: u64,
        velocity: &Bound<'_, PyAny>,
        request: &str,
    ) -> PyResult<()> {
        let request = match request {
            "none" => OperatorRequest::None,
            "start" => OperatorRequest::Start,
            "stop" => OperatorRequest::Stop,
            "damp" => OperatorRequest::Damp,
            other => {
                return Err(PyValueError::new_err(format!(
                    "request must be one of none, start, stop, damp; got {other:?}"
                )));
            }
        };
        let cmd = OperatorCommand {
            time_ns,
            sequence: self.operator_seq,
            velocity: fixed::<3>(velocity, "velocity")?,
            request: request as u32,
            reserved: 0,
        };
        services::send(&self.operator_pub, &self.names.operator, &cmd).map_err(link_err)?;
        self.operator_seq += 1;
        Ok(())
    }

    /// The newest `tgmp/robot/command` received since the last call (older queued ones are
    /// dropped, as a 1 kHz PD would), as a dict of `time_ns`, `sequence`, `q_target`,
    /// `qdot_target`, `kp`, `kd`, `tau_ff` ((28,) each) and `mode` ("passive", "position",
    /// "damping"); None when nothing arrived or the newest is not fresh (its `sequence` not above
    /// the last fresh one: it neither feeds the watchdog nor may be applied). A command with an
    /// unknown mode raises LinkError.
    fn receive_command<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(cmd) = latest(&self.command_sub, &self.names.robot_command)? else {
            return Ok(None);
        };
        let now_ns = self.clock.elapsed().as_nanos() as u64;
        if !self.watchdog.on_command(&cmd, now_ns) {
            return Ok(None);
        }
        let mode = match MotorMode::from_u32(cmd.mode) {
            Some(MotorMode::Passive) => "passive",
            Some(MotorMode::Position) => "position",
            Some(MotorMode::Damping) => "damping",
            None => {
                return Err(LinkError::new_err(format!(
                    "command {} has unknown motor mode {}",
                    cmd.sequence, cmd.mode
                )));
            }
        };
        let d = PyDict::new(py);
        d.set_item("time_ns", cmd.time_ns)?;
        d.set_item("sequence", cmd.sequence)?;
        d.set_item("q_target", array(py, &cmd.q_target))?;
        d.set_item("qdot_target", array(py, &cmd.qdot_target))?;
        d.set_item("kp", array(py, &cmd.kp))?;
        d.set_item("kd", array(py, &cmd.kd))?;
        d.set_item("tau_ff", array(py, &cmd.tau_ff))?;
        d.set_item("mode", mode)?;
        Ok(Some(d))
    }

    /// True when a command has arrived but no fresh one within `command_timeout_s` (wall
    /// clock): the driver must damp every motor (`tau = -damping_kd * qdot`) until
    /// `receive_command` returns a fresh one.
    fn command_expired(&self) -> bool {
        self.watchdog
            .expired(self.clock.elapsed().as_nanos() as u64)
    }

    /// The watchdog's timeout, s (`safety.robot-command-timeout-s` of the config).
    #[getter]
    fn command_timeout_s(&self) -> f64 {
        self.watchdog.timeout_s()
    }

    /// The damping gain the driver applies when the watchdog expires (`gains.damping-kd`).
    #[getter]
    fn damping_kd(&self) -> f64 {
        self.damping_kd
    }

    /// The newest `tgmp/runtime/status` since the last call as a dict (`tick`, `mode` name,
    /// `active_faults`, `seen_faults`, `transitions`, `deadline_misses`, `clamped_targets`,
    /// `clamped_torques`, `max_tick_ns`), or None.
    fn receive_status<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(s) = latest(&self.status_sub, &self.names.status)? else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("tick", s.tick)?;
        d.set_item("mode", Mode::from_u32(s.mode).map_or("unknown", Mode::name))?;
        d.set_item("active_faults", s.active_faults)?;
        d.set_item("seen_faults", s.seen_faults)?;
        d.set_item("transitions", s.transitions)?;
        d.set_item("deadline_misses", s.deadline_misses)?;
        d.set_item("clamped_targets", s.clamped_targets)?;
        d.set_item("clamped_torques", s.clamped_torques)?;
        d.set_item("max_tick_ns", s.max_tick_ns)?;
        Ok(Some(d))
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // iceoryx2 warns on stderr when no config file exists; keep stderr for real problems (as
    // the runtime binary does).
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    m.add_class::<PyRobotLink>()?;
    m.add("POINT_CAPACITY", POINT_CAPACITY)?;
    Ok(())
}
