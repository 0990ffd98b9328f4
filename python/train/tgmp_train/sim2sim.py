"""Sim2sim: the MuJoCo Kuavo in place of the robot, driven by the deployment runtime.

The bridge stands where the robot driver and the LiDAR driver stand on the real robot. Through
``tgmp.RobotLink`` (the runtime's own payload types over iceoryx2) it

- publishes ``tgmp/robot/state`` at ``state_hz`` (joint positions, velocities and torques in wire
  order, base orientation, IMU gyro and specific force, and the simulator's base position and
  velocity as the odometry estimate);
- publishes ``tgmp/perception/points`` at ``lidar_hz``: a Mid-360-like scan (``tgmp.Lidar``) of
  the terrain from the head sensor (``tgmp.kuavo_lidar_mount`` at the simulated head angles), in
  the sensor frame with its world pose;
- applies the newest ``tgmp/robot/command`` with a PD at ``physics_hz`` (``tau = kp (q* - q) +
  kd (qdot* - qdot) + tau_ff``, clipped to the URDF effort limits; damping ``-kd qdot``; passive
  zero), as the robot's 1 kHz joint loop does;
- runs the command watchdog every robot driver must run (docs/specification.md section 6, in
  ``tgmp.RobotLink``): once commands have arrived, no fresh one within
  ``safety.robot-command-timeout-s`` damps every motor with ``gains.damping-kd`` until one does;
- acts as the operator: requests ``start`` once the runtime reports standing and sends the
  velocity command.

MuJoCo runs at ``physics_hz`` with the training scene's joint dynamics (armature, damping,
friction loss) but no position actuators: the torques come from the runtime's commands only.
With ``runtime`` set, :func:`run` also starts ``tgmp-runtime perception`` and ``tgmp-runtime
run`` as their own processes, so the whole deployment stack runs as on the robot, and stops them
with SIGINT at the end (the runtime finishes its MCAP log).

``python -m tgmp_train.sim2sim --runtime-config assets/sim2sim/runtime.toml
--runtime target/debug/tgmp-runtime --terrain flat --duration 10 --log sim2sim.mcap``
"""

from __future__ import annotations

import dataclasses
import logging
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import tgmp
import torch
import tyro

from tgmp_train.envs import terminations
from tgmp_train.envs.config import (
    HEAD_JOINTS,
    POLICY_JOINTS,
    EnvConfig,
    RobotConfig,
    SimConfig,
    TerminationConfig,
)
from tgmp_train.envs.scene import ROBOT_PREFIX, build_scene

logger = logging.getLogger("tgmp_train.sim2sim")

GRAVITY = np.array([0.0, 0.0, -9.81])
WIRE_JOINTS: tuple[str, ...] = (*POLICY_JOINTS, *HEAD_JOINTS)


#: The runtime config's ``[services]`` keys and the default names below ``tgmp/``.
SERVICES: tuple[tuple[str, str], ...] = (
    ("robot-state", "robot/state"),
    ("robot-command", "robot/command"),
    ("points", "perception/points"),
    ("elevation", "perception/elevation"),
    ("operator", "operator/command"),
    ("status", "runtime/status"),
)


def services_toml(prefix: str) -> str:
    """A runtime config's ``[services]`` table with every service below ``prefix`` instead of
    ``tgmp``: processes of one run (a test, a benchmark) then meet only each other."""
    return "[services]\n" + "\n".join(f'{key} = "{prefix}/{name}"' for key, name in SERVICES) + "\n"


@dataclass
class Sim2SimConfig:
    """One sim2sim run."""

    runtime_config: Path
    """Runtime TOML (service names; with ``runtime``, also the policy and the perception map)."""
    terrain: str = "flat"
    """Terrain kind; evaluation kinds take the paper's evaluation parameters."""
    seed: int = 0
    """Seed of the terrain and the LiDAR pattern."""
    duration: float = 10.0
    """Simulated seconds."""
    physics_hz: float = 1000.0
    """MuJoCo steps per second; the PD is evaluated every step."""
    state_hz: float = 500.0
    """``tgmp/robot/state`` messages per second."""
    lidar_hz: float = 10.0
    """LiDAR frames per second (each holds ``points_per_second / lidar_hz`` beams)."""
    velocity: tuple[float, float, float] = (0.5, 0.0, 0.0)
    """Velocity command (vx, vy, wz) sent with the start request, m/s and rad/s."""
    start_after: float = 2.5
    """Simulated seconds after the first command before ``start`` is requested (standing first)."""
    realtime: bool = True
    """Pace the simulation to the wall clock (the runtime ticks on the wall clock)."""
    gantry: bool = True
    """Hold the base at its spawn pose, feet just off the ground, until the runtime reports
    ``walking`` (a real Kuavo hangs in its gantry while it stands up to q0): on the robot maker's
    deployed gains the PD alone cannot hold q0 on the ground, the policy balances the robot."""
    runtime: Path | None = None
    """``tgmp-runtime`` binary: when given, the perception process and the control loop are started."""
    log: Path | None = None
    """MCAP log of the control loop (``tgmp-runtime run --log``)."""
    perception_log: Path | None = None
    """MCAP log of the perception process: every point cloud and map (``tgmp-runtime perception --log``)."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """Robot description and joint dynamics (the training environment's)."""


@dataclass
class Sim2SimResult:
    """What a run did."""

    sim_time: float
    """Simulated seconds."""
    wall_time: float
    """Wall-clock seconds of the loop."""
    commands: int
    """Commands received from the runtime."""
    states: int
    """State messages published."""
    clouds: int
    """LiDAR frames published."""
    distance: float
    """Base displacement along the start heading, m."""
    fell: bool
    """The robot fell by the training environment's rule (``SimRobot.fallen``)."""
    last_mode: str
    """Last runtime mode seen on ``tgmp/runtime/status`` ("" when none arrived)."""
    watchdog_trips: int = 0
    """Times the command watchdog expired and the bridge damped the motors."""
    watchdog_t: float | None = None
    """Simulated time of the first watchdog trip, s (None when none)."""
    runtime_exit: int | None = None
    """Exit status of ``tgmp-runtime run`` (when started)."""


class SimRobot:
    """One MuJoCo Kuavo on one terrain tile, torque-driven by runtime commands.

    Args:
        robot: Robot description and joint dynamics.
        termination: The training environment's fall thresholds (:meth:`fallen`).
        terrain: The terrain (its first tile's start pose is used).
        physics_hz: Physics rate.

    Attributes:
        held: The base is held at its spawn pose after every step (the gantry), joints free.
    """

    def __init__(
        self, robot: RobotConfig, termination: TerminationConfig, terrain: tgmp.Terrain, physics_hz: float
    ) -> None:
        sim = SimConfig(timestep=1.0 / physics_hz, decimation=1)
        _, self.model, self.layout = build_scene(robot, sim, terrain.to_mjcf(), friction=1.0)
        # The scene's position actuators are the training PD; here the runtime's command is the
        # PD, applied as generalised forces.
        self.model.actuator_gainprm[:] = 0.0
        self.model.actuator_biasprm[:] = 0.0
        self.data = mujoco.MjData(self.model)
        joints = [self.model.joint(ROBOT_PREFIX + name) for name in WIRE_JOINTS]
        self.qpos_adr = np.array([j.qposadr[0] for j in joints])
        self.dof_adr = np.array([j.dofadr[0] for j in joints])
        self.effort = np.array([self.model.jnt_actfrcrange[j.id][1] for j in joints])
        self.root_q = self.layout.qpos_root
        self.root_v = self.layout.qvel_root
        self.dt = self.model.opt.timestep
        self.tau = np.zeros(len(WIRE_JOINTS))
        self.mode = "passive"
        self._command: dict | None = None
        self._last_lin_vel = np.zeros(3)
        self.accel = -GRAVITY.copy()

        tile = terrain.tile_info or terrain.tiles[0]
        sx, sy, sz = tile.start
        self.heading = float(tile.heading)
        self.start_xy = np.array([sx, sy])
        q0 = np.concatenate([np.asarray(robot.q0, dtype=np.float64), np.zeros(len(HEAD_JOINTS))])
        self.data.qpos[self.qpos_adr] = q0
        z = sz + robot.base_height + robot.spawn_clearance
        self.data.qpos[self.root_q : self.root_q + 3] = [sx, sy, z]
        half = 0.5 * self.heading
        self.data.qpos[self.root_q + 3 : self.root_q + 7] = [np.cos(half), 0.0, 0.0, np.sin(half)]
        self.terrain = terrain
        self.termination = termination
        self.held = False
        self._spawn = self.data.qpos[self.root_q : self.root_q + 7].copy()
        mujoco.mj_forward(self.model, self.data)

    @property
    def base_pos(self) -> np.ndarray:
        """Base position in the world, (3,)."""
        return self.data.qpos[self.root_q : self.root_q + 3].copy()

    @property
    def base_quat(self) -> np.ndarray:
        """Base orientation w x y z, (4,)."""
        return self.data.qpos[self.root_q + 3 : self.root_q + 7].copy()

    def rotation(self) -> np.ndarray:
        """Base-to-world rotation, (3, 3)."""
        m = np.zeros(9)
        mujoco.mju_quat2Mat(m, self.base_quat)
        return m.reshape(3, 3)

    def set_command(self, command: dict) -> None:
        """Holds a runtime command until the next one."""
        self._command = command
        self.mode = command["mode"]

    def damp(self, kd: float) -> None:
        """Damps every motor (``tau = -kd qdot``) until the next command, as on a watchdog trip."""
        self.set_command({"mode": "damping", "kd": np.full(len(self.qpos_adr), kd)})

    def step(self) -> None:
        """Evaluates the PD on the held command and advances the physics by one step."""
        q = self.data.qpos[self.qpos_adr]
        qd = self.data.qvel[self.dof_adr]
        c = self._command
        if c is None or self.mode == "passive":
            tau = np.zeros_like(q)
        elif self.mode == "damping":
            tau = -c["kd"] * qd
        else:
            tau = c["kp"] * (c["q_target"] - q) + c["kd"] * (c["qdot_target"] - qd) + c["tau_ff"]
        self.tau = np.clip(tau, -self.effort, self.effort)
        self.data.qfrc_applied[:] = 0.0
        self.data.qfrc_applied[self.dof_adr] = self.tau
        mujoco.mj_step(self.model, self.data)
        if self.held:
            self.data.qpos[self.root_q : self.root_q + 7] = self._spawn
            self.data.qvel[self.root_v : self.root_v + 6] = 0.0
            mujoco.mj_forward(self.model, self.data)
        lin_vel = self.data.qvel[self.root_v : self.root_v + 3].copy()
        world_acc = (lin_vel - self._last_lin_vel) / self.dt
        self._last_lin_vel = lin_vel
        self.accel = self.rotation().T @ (world_acc - GRAVITY)

    def publish_state(self, link: tgmp.RobotLink, time_ns: int) -> None:
        """Sends the current state on ``tgmp/robot/state``."""
        v = self.root_v
        link.publish_state(
            time_ns,
            self.data.qpos[self.qpos_adr],
            self.data.qvel[self.dof_adr],
            self.tau,
            self.base_quat,
            self.data.qvel[v + 3 : v + 6].copy(),
            self.accel,
            base_pos=self.base_pos,
            base_lin_vel=self.data.qvel[v : v + 3].copy(),
        )

    def sensor_pose(self) -> np.ndarray:
        """World pose of the LiDAR `[x, y, z, qw, qx, qy, qz]` at the measured head angles."""
        head_yaw, head_pitch = self.data.qpos[self.qpos_adr[len(POLICY_JOINTS) :]]
        mount = np.asarray(tgmp.kuavo_lidar_mount(float(head_yaw), float(head_pitch)))
        pos = self.base_pos + self.rotation() @ mount[:3]
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, self.base_quat, mount[3:])
        return np.concatenate([pos, quat])

    def fallen(self) -> bool:
        """The training environment's fall rule (:func:`tgmp_train.envs.terminations.fallen`)."""
        down = np.array([[0.0, 0.0, -1.0]])
        height = self.terrain.ray_cast(self.base_pos[None], down)
        projected_gravity = down @ self.rotation()
        rule = terminations.fallen(
            torch.from_numpy(height), torch.from_numpy(projected_gravity), self.termination
        )
        return bool(rule[0])

    def progress(self) -> float:
        """Base displacement from the start along the start heading, m."""
        d = self.base_pos[:2] - self.start_xy
        return float(d @ np.array([np.cos(self.heading), np.sin(self.heading)]))


def make_terrain(kind: str, seed: int, env: EnvConfig) -> tgmp.Terrain:
    """The tile of `kind`, with the paper's evaluation parameters for evaluation kinds."""
    params = env.evaluation.params.get(kind, {})
    return tgmp.Terrain.generate(kind, seed=seed, **params)


def simulate(cfg: Sim2SimConfig, link: tgmp.RobotLink) -> Sim2SimResult:
    """Runs the bridge loop for ``cfg.duration`` simulated seconds.

    Args:
        cfg: The run.
        link: The robot side of the runtime's services.

    Returns:
        What happened.
    """
    terrain = make_terrain(cfg.terrain, cfg.seed, cfg.env)
    robot = SimRobot(cfg.env.robot, cfg.env.termination, terrain, cfg.physics_hz)
    robot.held = cfg.gantry
    lidar = tgmp.Lidar(seed=cfg.seed)
    steps = round(cfg.duration * cfg.physics_hz)
    state_every = max(1, round(cfg.physics_hz / cfg.state_hz))
    lidar_every = max(1, round(cfg.physics_hz / cfg.lidar_hz))
    operator_every = max(1, round(cfg.physics_hz / 10.0))
    frame = 1.0 / cfg.lidar_hz
    velocity = np.asarray(cfg.velocity, dtype=np.float64)
    commands = states = clouds = 0
    first_command_t: float | None = None
    last_mode = ""
    watchdog_trips = 0
    watchdog_t: float | None = None
    fell = False
    wall0 = time.monotonic()
    for k in range(steps):
        t = k * robot.dt
        command = link.receive_command()
        if command is not None:
            robot.set_command(command)
            commands += 1
            if first_command_t is None:
                first_command_t = t
        elif link.command_expired() and robot.mode != "damping":
            robot.damp(link.damping_kd)
            watchdog_trips += 1
            if watchdog_t is None:
                watchdog_t = t
            logger.warning("no fresh command for %.2f s at t = %.2f s: damping", link.command_timeout_s, t)
        status = link.receive_status()
        if status is not None:
            last_mode = status["mode"]
            if robot.held and last_mode == "walking":
                robot.held = False
                logger.info("walking at t = %.2f s: the gantry lets go", t)
        now_ns = time.monotonic_ns()
        if k % state_every == 0:
            robot.publish_state(link, now_ns)
            states += 1
        if k % lidar_every == 0:
            pose = robot.sensor_pose()
            points = lidar.scan(terrain, pose, duration=frame)
            link.publish_points(now_ns, pose[:3], pose[3:], points)
            clouds += 1
        if k % operator_every == 0 and first_command_t is not None and t - first_command_t >= cfg.start_after:
            request = "start" if last_mode == "standing" else "none"
            link.send_operator(now_ns, velocity, request)
        robot.step()
        if not fell and robot.fallen():
            fell = True
            logger.warning("the robot fell at t = %.2f s", t)
        if cfg.realtime:
            ahead = (k + 1) * robot.dt - (time.monotonic() - wall0)
            if ahead > 0.002:
                time.sleep(ahead)
    return Sim2SimResult(
        sim_time=steps * robot.dt,
        wall_time=time.monotonic() - wall0,
        commands=commands,
        states=states,
        clouds=clouds,
        distance=robot.progress(),
        fell=fell,
        last_mode=last_mode,
        watchdog_trips=watchdog_trips,
        watchdog_t=watchdog_t,
    )


def run(cfg: Sim2SimConfig) -> Sim2SimResult:
    """Runs sim2sim; with ``cfg.runtime``, starts and stops the perception process and the loop.

    Raises:
        RuntimeError: A runtime process exited before the simulation ended (its stderr is in the
            message).
    """
    link = tgmp.RobotLink(cfg.runtime_config)
    if cfg.runtime is None:
        return simulate(cfg, link)
    base = [str(cfg.runtime)]
    perception_cmd = [*base, "perception", "-c", str(cfg.runtime_config)]
    if cfg.perception_log is not None:
        perception_cmd += ["--log", str(cfg.perception_log)]
    perception = subprocess.Popen(perception_cmd, stderr=subprocess.PIPE)
    loop_cmd = [*base, "run", "-c", str(cfg.runtime_config)]
    if cfg.log is not None:
        loop_cmd += ["--log", str(cfg.log)]
    loop = subprocess.Popen(loop_cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        result = simulate(cfg, link)
        for name, proc in (("perception", perception), ("run", loop)):
            if proc.poll() is not None:
                _, err = proc.communicate()
                raise RuntimeError(f"tgmp-runtime {name} exited early ({proc.returncode}): {err}")
    finally:
        for proc in (loop, perception):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        out, err = loop.communicate(timeout=30)
        perception.communicate(timeout=30)
    logger.info("tgmp-runtime run: %s%s", out.strip(), err.strip())
    return dataclasses.replace(result, runtime_exit=loop.returncode)


def execute(cfg: Sim2SimConfig) -> None:
    """``tgmp-train sim2sim``: runs the episode and prints its figures."""
    result = run(cfg)
    for name, value in dataclasses.asdict(result).items():
        print(f"{name:14s} {value}")


def main(args: list[str] | None = None) -> None:
    """Command-line entry point (``python -m tgmp_train.sim2sim``)."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    execute(tyro.cli(Sim2SimConfig, args=args))


if __name__ == "__main__":
    main()
