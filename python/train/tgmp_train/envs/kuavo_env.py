"""The batched Kuavo training environment: N robots on the terrain grid, one `step` per policy tick.

Design (see README.md in this folder for the longer story):

* **One model, N states.** The scene model holds one robot on the whole terrain grid; the N robots
  are N MuJoCo states of it, each spawned on its own tile and stepped together by
  `mujoco.rollout`'s C++ thread pool (`MujocoRolloutBackend`). Robots cannot collide with each other
  by construction, and domain randomisation of model fields picks one of a few model variants.
* **No Python loop over robots.** Physics is one rollout call per step; everything after it is
  numpy over the batch plus one call each into `tgmp` for the ray casts (base and foot heights), the
  height scan, the foothold distances, the end-effector kinematics and the actor observation.
* **PD inside the physics.** Actions become position targets `q* = q0 + scale * a` of MuJoCo
  position actuators (= the contract's clamped PD), held for `decimation` physics steps; action
  delay holds the previous targets for the first `delay` physics steps of a policy step.

Everything the learner sees comes back as torch tensors (`EnvObs`), rewards per term are logged as
`reward/<name>`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import tgmp
import torch

from tgmp_train.envs.backend import MujocoRolloutBackend, PhysicsBackend
from tgmp_train.envs.config import HEAD_JOINTS, NUM_ACTIONS, POLICY_JOINTS, EnvConfig
from tgmp_train.envs.randomization import make_variants
from tgmp_train.envs.rewards import StepState, compute_rewards
from tgmp_train.envs.scene import ROBOT_PREFIX, build_scene
from tgmp_train.envs.terminations import Outcome, evaluation_outcome, termination_flags
from tgmp_train.envs.terrain_grid import TerrainGrid

#: Length of the privileged critic extras (tgmp-core `obs::PRIVILEGED_TERMS`).
PRIVILEGED_DIM = tgmp.PRIVILEGED_DIM

#: The flattened actor history O_t (tgmp-core `obs::HISTORY_DIM`).
HISTORY_DIM = tgmp.HISTORY_DIM

#: Per-value scale of the privileged extras, from the term table (SI units -> order 1).
_PRIVILEGED_SCALE = np.concatenate([np.full(size, scale) for _, size, scale, _ in tgmp.PRIVILEGED_TERMS])

#: Rays start this far above the point they measure (so a point slightly below ground still hits), m.
_RAY_LIFT = 1.0
#: Longest downward ray, m.
_RAY_MAX = 5.0
#: Second entry of the seed of the evaluation start stream (`[EnvConfig.seed, _START_STREAM]`).
_START_STREAM = 0x5747
#: Half-extent of the robot's standing footprint around the base, m (feet ~0.25 m long, ~0.2 m
#: apart): the part of the start platform a jittered start must keep under the robot.
_FOOTPRINT = 0.25
#: Largest height difference to the tile's start z that still counts as the start platform, m.
_PLATFORM_TOL = 1e-6

StyleRewardFn = Callable[["KuavoEnv"], torch.Tensor]


@dataclass
class EnvObs:
    """Observations of N robots (float32 torch tensors on the environment's device).

    Attributes:
        actor: (N, 420) the actor's history O_t = [o_{t-4} .. o_t], scaled and clipped by
            `tgmp.ObservationBuilder` (docs/specification.md section 2; the runtime's own code).
        command: (N, 3) velocity command c_t = [v_x, v_y, w_z] as the policy sees it (scaled).
        height_scan: (N, 63) height scan (`tgmp.HeightScanner.scan`: terrain z minus base z, plus
            observation noise), clipped and scaled by `ObservationBuilder.height_scan`, row-major
            (9 x 7, x first).
        critic: (N, 420 + 3 + 63 + PRIVILEGED_DIM) [O_t, c_t, h_t, privileged extras].
        expert_state: (N, 64) s_t = [q, qdot, p_ee (4 x 3, root frame)].
    """

    actor: torch.Tensor
    command: torch.Tensor
    height_scan: torch.Tensor
    critic: torch.Tensor
    expert_state: torch.Tensor

    @property
    def proprio(self) -> torch.Tensor:
        """(N, 423) the exported policy's `proprio` input [O_t, c_t] (docs/specification.md section 5)."""
        return torch.cat([self.actor, self.command], dim=1)


class KuavoEnv:
    """N Kuavo robots on the terrain grid (training) or on the evaluation tiles.

    Args:
        cfg: Environment configuration.
        evaluation: Build the paper's evaluation tiles and protocol instead of the curriculum grid.
        backend: Physics backend; default `MujocoRolloutBackend` over the scene's model variants.
        device: Torch device of the returned tensors.
    """

    def __init__(
        self,
        cfg: EnvConfig,
        evaluation: bool = False,
        backend: PhysicsBackend | None = None,
        device: str | torch.device = "cpu",
    ):
        self.cfg = cfg
        self.evaluation = evaluation
        self.device = torch.device(device)
        self.num_envs = n = cfg.num_envs
        self.rng = np.random.default_rng(cfg.seed)
        # Evaluation start offsets: a stream of their own, so the sequence of starts depends only on
        # the seed and the order of resets, not on the other draws of the environment.
        self.start_rng = np.random.default_rng([cfg.seed, _START_STREAM])
        self.dt = cfg.sim.timestep * cfg.sim.decimation
        dr = cfg.domain_rand
        if not 0 <= dr.action_delay_steps[0] <= dr.action_delay_steps[1] <= cfg.sim.decimation:
            raise ValueError(
                f"DomainRandConfig.action_delay_steps {dr.action_delay_steps} must lie in [0, decimation]"
            )

        if evaluation:
            self.grid = TerrainGrid.evaluation(cfg.evaluation, cfg.terrain.tile_size, cfg.terrain.seed)
        else:
            self.grid = TerrainGrid.training(cfg.terrain)
        self.spec, self.model, self.layout = build_scene(
            cfg.robot, cfg.sim, self.grid.mjcf(), cfg.terrain.friction
        )
        self.variants = make_variants(
            self.model, self.layout, dr, min(n, cfg.sim.max_model_variants), cfg.terrain.friction, self.rng
        )
        self.backend: PhysicsBackend = backend or MujocoRolloutBackend(
            self.variants.models, cfg.sim.decimation, n, cfg.sim.nthread
        )
        self._init_geometry()
        if evaluation:
            self._check_start_jitter()
        self._init_buffers()
        self.style_reward: StyleRewardFn | None = None
        self._keep_rows = False
        self.reset()

    # ----------------------------------------------------------------------------------- setup

    def _init_geometry(self) -> None:
        """The tgmp objects: height scanner, actor observation builder, expert-state builder."""
        cfg = self.cfg
        self.kinematics = tgmp.RobotModel.from_urdf(str(cfg.robot.urdf))
        self.expert_builder = tgmp.ExpertStateBuilder(self.kinematics)
        self.scanner = tgmp.HeightScanner()
        self.obs_builder = tgmp.ObservationBuilder(
            self.num_envs, q0=np.asarray(cfg.robot.q0, dtype=np.float64)
        )
        self._pending_history_reset = np.zeros(0, dtype=np.int64)
        self._terrain_floor = self.grid.terrain.bounds[0][2]

    def _check_start_jitter(self) -> None:
        """Check the evaluation start jitter keeps the robot's footprint on every start platform.

        Casts one downward ray at each corner of the footprint-expanded jitter rectangle around each
        tile's start; every corner must hit the ground at the start's height.

        Raises:
            ValueError: A jitter half-width is negative or not finite, or a jittered start can leave
                a tile's start platform (the message names the tile kind).
        """
        ev = self.cfg.evaluation
        widths = {
            "start_jitter_longitudinal": ev.start_jitter_longitudinal,
            "start_jitter_lateral": ev.start_jitter_lateral,
            "start_jitter_yaw": ev.start_jitter_yaw,
            "start_joint_noise": ev.start_joint_noise,
        }
        for name, value in widths.items():
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"EvalConfig.{name} must be finite and >= 0, got {value}")
        tiles = self.grid.tiles
        corners = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])
        half = np.array([ev.start_jitter_longitudinal, ev.start_jitter_lateral]) + _FOOTPRINT
        local = corners * half  # (4, 2) along / across the heading
        c, s = np.cos(tiles.heading), np.sin(tiles.heading)
        dx = c[:, None] * local[None, :, 0] - s[:, None] * local[None, :, 1]
        dy = s[:, None] * local[None, :, 0] + c[:, None] * local[None, :, 1]
        origins = np.repeat(tiles.start[:, None, :], 4, axis=1)
        origins[:, :, 0] += dx
        origins[:, :, 1] += dy
        origins[:, :, 2] += _RAY_LIFT
        origins = origins.reshape(-1, 3)
        down = np.tile(np.array([0.0, 0.0, -1.0]), (origins.shape[0], 1))
        dist = self.grid.terrain.ray_cast(origins, down, _RAY_MAX).reshape(-1, 4)
        ground = origins[:, 2].reshape(-1, 4) - dist
        off = ~(np.abs(ground - tiles.start[:, 2:3]) <= _PLATFORM_TOL)  # NaN-safe: a miss is off
        if np.any(off):
            bad = sorted(set(tiles.kinds[np.any(off, axis=1)].tolist()))
            raise ValueError(
                f"EvalConfig start jitter (longitudinal {ev.start_jitter_longitudinal} m, lateral "
                f"{ev.start_jitter_lateral} m, plus a {_FOOTPRINT} m footprint) leaves the start "
                f"platform of the evaluation tile(s) {bad}"
            )

    def _init_buffers(self) -> None:
        n, cfg = self.num_envs, self.cfg
        self.q0 = np.asarray(cfg.robot.q0, dtype=np.float64)
        self.action_scale = cfg.robot.action_scale
        self._ctrl = np.zeros((n, cfg.sim.decimation, self.model.nu))
        self._xfrc = np.zeros((n, cfg.sim.decimation, self.model.nbody, 6))
        head = [self.model.actuator(ROBOT_PREFIX + j.removesuffix("_joint") + "_pd").id for j in HEAD_JOINTS]
        self._head_act = np.array(head)
        self._head_target = np.array([0.0, cfg.robot.head_pitch])
        self._head_qpos = np.array([self.model.joint(ROBOT_PREFIX + j).qposadr[0] for j in HEAD_JOINTS])
        self._substep = np.arange(cfg.sim.decimation)
        self.actions = np.zeros((n, NUM_ACTIONS))
        self.last_actions = np.zeros((n, NUM_ACTIONS))
        self.last_last_actions = np.zeros((n, NUM_ACTIONS))
        self.targets = np.tile(self.q0, (n, 1))
        self.last_qd = np.zeros((n, NUM_ACTIONS))
        self.qdd = np.zeros((n, NUM_ACTIONS))
        self.commands = np.zeros((n, 3))
        self.flat_mode = np.zeros(n, dtype=np.int64)
        self.command_timer = np.zeros(n)
        self.episode_time = np.zeros(n)
        self.episode_steps = np.zeros(n, dtype=np.int64)
        self.row = np.zeros(n, dtype=np.int64)
        self.col = np.arange(n) % self.grid.num_cols
        self.tile = self.grid.tile_id(self.row, self.col)
        self.spawn_xy = np.zeros((n, 2))
        self.variant = np.zeros(n, dtype=np.int64)
        self.delay = np.zeros(n, dtype=np.int64)
        self.push_force = np.zeros((n, 3))
        self.push_torque = np.zeros((n, 3))
        self.push_start = np.full(n, np.inf)
        self.push_end = np.zeros(n)
        self.feet_air_time = np.zeros((n, 2))
        self.touchdown_air_time = np.zeros((n, 2))
        self.episode_sums: dict[str, np.ndarray] = {}
        self.outcomes: list[tuple[str, int]] = []

    # ---------------------------------------------------------------------------------- public

    def set_style_reward(self, fn: StyleRewardFn | None, weight: float) -> None:
        """Add the style reward (training issue): `fn(env)` -> (N,) tensor, weighted by `weight`.

        It is evaluated after the physics of each step, before resets, and logged as `reward/style`.
        """
        self.style_reward = fn
        self.cfg.rewards.style_weight = weight

    def reset(self) -> EnvObs:
        """Reset every robot (new tiles from the curriculum's start rows, new commands).

        In evaluation mode every reset, here and when a trial ends in `step`, starts the robot at a
        randomised pose on its tile's start platform (`EvalConfig.start_jitter_*`,
        `EvalConfig.start_joint_noise`, drawn from `start_rng`, seeded by `EnvConfig.seed`).

        Returns:
            The first observations.
        """
        ids = np.arange(self.num_envs)
        if not self.evaluation and not self._keep_rows:
            self.row[:] = self.rng.integers(0, self.cfg.terrain.initial_max_row + 1, size=self.num_envs)
        self._keep_rows = False
        self._reset_ids(ids)
        self._read_state()
        self._geometry()
        return self._observations()

    def step(self, actions: torch.Tensor) -> tuple[EnvObs, torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        """Apply actions for one policy step (decimation physics steps) and reset finished robots.

        Args:
            actions: (N, 26) actions; targets are q0 + action_scale * a.

        Returns:
            obs: Observations after the step (of the new episode for robots that were reset).
            reward: (N,) total reward.
            terminated: (N,) bool, ended by a termination (failure).
            truncated: (N,) bool, ended by the time-out.
            info: `log` (dict of floats: `reward/<name>`, curriculum level, termination rates),
                `expert_state_next` ((N, 64) s_{t+1} before any reset, for the discriminator),
                `final_joint_pos`, `final_joint_torque`, `final_joint_acc` ((N, 26) float64 numpy
                q in rad, tau in Nm, qddot in rad/s^2 at the end of this step before any reset: for a
                robot whose episode ended here, the last state of that episode),
                `episode` (name -> (K,) sum of each weighted reward term over the episodes of the
                K robots that ended here, when any did),
                `outcome` ((N,) int `Outcome`, evaluation mode only).

        Raises:
            ValueError: Actions have the wrong shape or are not finite.
        """
        a = actions.detach().to("cpu", torch.float64).numpy()
        if a.shape != (self.num_envs, NUM_ACTIONS):
            raise ValueError(f"actions must have shape ({self.num_envs}, {NUM_ACTIONS}), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("actions contain NaN or inf")
        self.last_last_actions[:] = self.last_actions
        self.last_actions[:] = self.actions
        self.actions[:] = a
        self._apply_physics()
        self.episode_time += self.dt
        self.episode_steps += 1
        self._read_state(advance=True)
        self._geometry()
        self._update_commands()

        s = self.step_state(terminated=np.zeros(self.num_envs, dtype=bool))
        flags = termination_flags(s, self.cfg.termination)
        failed = np.logical_or.reduce(list(flags.values()))
        log: dict[str, float] = {f"termination/{k}": float(v.mean()) for k, v in flags.items()}
        info: dict = {"log": log}
        if self.evaluation:
            reached = self._reached()
            outcome = evaluation_outcome(flags, reached, self.episode_time, self.cfg.evaluation.time_limit)
            info["outcome"] = outcome
            done_ids = np.flatnonzero(outcome != Outcome.RUNNING)
            kinds = self.grid.tiles.kinds[self.tile[done_ids]]
            self.outcomes.extend(zip(kinds.tolist(), outcome[done_ids].tolist(), strict=True))
            terminated = failed
            truncated = outcome == Outcome.TIMEOUT
            finished = outcome != Outcome.RUNNING
        else:
            terminated = failed
            truncated = (self.episode_time >= self.cfg.termination.episode_length) & ~failed
            finished = terminated | truncated
        s.terminated = terminated
        reward, terms = compute_rewards(s, self.cfg.rewards, self.dt)
        if self.style_reward is not None and self.cfg.rewards.style_weight != 0.0:
            style = self.style_reward(self).detach().to("cpu", torch.float64).numpy()
            terms["style"] = self.cfg.rewards.style_weight * self.dt * style
            reward = reward + terms["style"]
        for name, value in terms.items():
            log[f"reward/{name}"] = float(value.mean())
            self.episode_sums.setdefault(name, np.zeros(self.num_envs))
            self.episode_sums[name] += value
        info["expert_state_next"] = self._tensor(self._expert_state())
        info["final_joint_pos"] = self.q.copy()
        info["final_joint_torque"] = self.tau.copy()
        info["final_joint_acc"] = self.qdd.copy()

        done_ids = np.flatnonzero(finished)
        if done_ids.size:
            info["episode"] = {name: v[done_ids].copy() for name, v in self.episode_sums.items()}
            for v in self.episode_sums.values():
                v[done_ids] = 0.0
            if not self.evaluation and self.cfg.terrain.curriculum:
                self._update_curriculum(done_ids)
            self._reset_ids(done_ids)
            self._read_state()
            self._geometry()
        log["curriculum/mean_row"] = float(self.row.mean())
        obs = self._observations()
        return (
            obs,
            self._tensor(reward),
            torch.from_numpy(terminated).to(self.device),
            torch.from_numpy(truncated).to(self.device),
            info,
        )

    def place(self, ids: np.ndarray, base_pos: np.ndarray, base_quat: np.ndarray, q: np.ndarray) -> EnvObs:
        """Put robots `ids` in a given pose at rest (tests, demonstrations, evaluation set-ups).

        Episode timers, commands and curriculum are kept; velocities and action history are zeroed.

        Args:
            ids: (K,) robot indices.
            base_pos: (K, 3) base position, world frame, m.
            base_quat: (K, 4) base orientation (w, x, y, z).
            q: (K, 26) policy joint positions, rad (the head keeps its held pose).

        Returns:
            The observations of all robots after the change.
        """
        ids = np.asarray(ids)
        qpos = np.array(self.backend.qpos[ids])
        r = self.layout.qpos_root
        qpos[:, r : r + 3] = base_pos
        qpos[:, r + 3 : r + 7] = base_quat
        qpos[:, self.layout.qpos_joints] = q
        self.backend.set_state(ids, qpos, np.zeros((ids.size, self.model.nv)))
        self.backend.forward(ids, self._hold_ctrl(self.q0, ids.size))
        self._clear_actions(ids)
        self._read_state()
        self._geometry()
        return self._observations()

    def state_dict(self) -> dict:
        """What a resumed training run needs to continue this environment's streams: the
        curriculum rows and both random generators (tensors and strings only)."""
        return {
            "row": torch.from_numpy(self.row.copy()),
            "rng": json.dumps(self.rng.bit_generator.state),
            "start_rng": json.dumps(self.start_rng.bit_generator.state),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restores :meth:`state_dict`; the next :meth:`reset` keeps the restored rows.

        Raises:
            ValueError: The state is for another number of robots.
        """
        row = state["row"].numpy()
        if row.shape != (self.num_envs,):
            raise ValueError(
                f"environment state holds {row.shape[0]} robots, this environment {self.num_envs}"
            )
        self.row[:] = np.clip(row, 0, self.grid.num_rows - 1)
        self.rng.bit_generator.state = json.loads(state["rng"])
        self.start_rng.bit_generator.state = json.loads(state["start_rng"])
        self._keep_rows = True

    def success_rates(self) -> dict[str, float]:
        """Success rate per evaluation terrain over the trials finished so far (evaluation mode)."""
        rates: dict[str, list[int]] = {}
        for kind, outcome in self.outcomes:
            rates.setdefault(kind, []).append(int(outcome == Outcome.SUCCESS))
        return {kind: float(np.mean(v)) for kind, v in rates.items()}

    def close(self) -> None:
        """Release the physics thread pool."""
        close = getattr(self.backend, "close", None)
        if close is not None:
            close()

    # -------------------------------------------------------------------------------- stepping

    def _apply_physics(self) -> None:
        new_targets = self.q0 + self.action_scale * self.actions
        held = self._substep[None, :] < self.delay[:, None]
        self._ctrl[:, :, :NUM_ACTIONS] = np.where(
            held[:, :, None], self.targets[:, None, :], new_targets[:, None]
        )
        self._ctrl[:, :, self._head_act] = self._head_target
        self.targets[:] = new_targets
        self._update_pushes()
        self._xfrc[:] = 0.0
        self._xfrc[:, :, self.layout.base_body, :3] = self.push_force[:, None]
        self._xfrc[:, :, self.layout.base_body, 3:] = self.push_torque[:, None]
        self.backend.step(self._ctrl, self._xfrc)

    def _hold_ctrl(self, targets: np.ndarray, count: int) -> np.ndarray:
        """(count, nu) controls holding policy joints at `targets` ((26,)) and the head at its pitch."""
        ctrl = np.zeros((count, self.model.nu))
        ctrl[:, :NUM_ACTIONS] = targets
        ctrl[:, self._head_act] = self._head_target
        return ctrl

    def _update_pushes(self) -> None:
        dr = self.cfg.domain_rand
        if not dr.enabled or dr.push_interval <= 0.0:
            return
        t = self.episode_time
        ended = t >= self.push_end
        self.push_force[ended] = 0.0
        self.push_torque[ended] = 0.0
        start = np.flatnonzero(t >= self.push_start)
        if start.size:
            k = start.size
            angle = self.rng.uniform(-np.pi, np.pi, size=k)
            magnitude = self.rng.uniform(*dr.push_force, size=k)
            self.push_force[start] = np.stack(
                [magnitude * np.cos(angle), magnitude * np.sin(angle), np.zeros(k)], axis=1
            )
            axis = self.rng.normal(size=(k, 3))
            axis /= np.linalg.norm(axis, axis=1, keepdims=True)
            self.push_torque[start] = axis * self.rng.uniform(*dr.push_torque, size=(k, 1))
            self.push_end[start] = t[start] + dr.push_duration
            self.push_start[start] = t[start] + self.rng.exponential(dr.push_interval, size=k)

    def _clear_actions(self, ids: np.ndarray) -> None:
        """Forgets the action history of robots ``ids``: targets back to q0, no velocity history.

        Args:
            ids: Robot indices (K,).
        """
        self.actions[ids] = 0.0
        self.last_actions[ids] = 0.0
        self.last_last_actions[ids] = 0.0
        self.targets[ids] = self.q0
        self.last_qd[ids] = 0.0
        self.qdd[ids] = 0.0

    def _read_state(self, advance: bool = False) -> None:
        """Unpack the backend state into base, joint, foot and contact arrays.

        Args:
            advance: A policy step has just run: also update joint accelerations and air times.
        """
        lay = self.layout
        qpos, qvel = self.backend.qpos, self.backend.qvel
        sens = self.backend.sensordata
        last = sens[:, -1]
        r = lay.qpos_root
        self.base_pos = qpos[:, r : r + 3].copy()
        self.base_quat = qpos[:, r + 3 : r + 7].copy()
        v = lay.qvel_root
        # The runtime's base-frame functions (tgmp-core): gravity and yaw from the normalised
        # quaternion. MuJoCo's free-joint angular velocity is already in the base frame (the gyro's).
        self.projected_gravity, self.base_yaw, self.base_lin_vel = tgmp.base_frame(
            self.base_quat, np.ascontiguousarray(qvel[:, v : v + 3])
        )
        self.base_ang_vel = qvel[:, v + 3 : v + 6].copy()
        self.q = qpos[:, lay.qpos_joints].copy()
        self.qd = qvel[:, lay.qvel_joints].copy()
        if advance:
            self.qdd = (self.qd - self.last_qd) / self.dt
            self.last_qd[:] = self.qd
        self.tau = last[:, lay.sensor_torque].copy()
        n = self.num_envs
        self.foot_pos = last[:, lay.sensor_foot_pos].reshape(n, 2, 3).copy()
        self.foot_quat = last[:, lay.sensor_foot_quat].reshape(n, 2, 4).copy()
        self.sole_pos = last[:, lay.sensor_sole_pos].reshape(n, 2, 3).copy()
        self.foot_vel = last[:, lay.sensor_sole_vel].reshape(n, 2, 3).copy()
        contact = last[:, lay.sensor_foot_contact].reshape(n, 2, 4)
        self.foot_force = contact[:, :, 1:].copy()
        self.foot_contact = np.linalg.norm(self.foot_force, axis=2) > self.cfg.rewards.contact_threshold
        feet_found = sens[:, :, lay.sensor_foot_contact].reshape(n, -1, 2, 4)[..., 0].sum(axis=2)
        robot_found = sens[:, :, lay.sensor_robot_contact][..., 0]
        self.non_foot_contact = np.any(robot_found > feet_found, axis=1)
        if advance:
            self.feet_air_time += self.dt
            touchdown = self.foot_contact & (self.feet_air_time > self.dt)
            self.touchdown_air_time = np.where(touchdown, self.feet_air_time, 0.0)
            self.feet_air_time[self.foot_contact] = 0.0

    def _geometry(self) -> None:
        """One tgmp batch call each: downward rays, height scan, foothold distances."""
        n = self.num_envs
        terrain = self.grid.terrain
        points = np.concatenate([self.base_pos[:, None, :], self.sole_pos], axis=1).reshape(-1, 3)
        origins = points + np.array([0.0, 0.0, _RAY_LIFT])
        down = np.tile(np.array([0.0, 0.0, -1.0]), (origins.shape[0], 1))
        dist = terrain.ray_cast(origins, down, _RAY_MAX)
        ground = np.where(np.isfinite(dist), origins[:, 2] - dist, -np.inf).reshape(n, 3)
        self.base_height = self.base_pos[:, 2] - ground[:, 0]
        # Above a bottomless gap the downward ray misses (height +inf: not a fall by itself); a base
        # below every terrain surface has fallen off or into a gap.
        self.base_height[self.base_pos[:, 2] < self._terrain_floor] = -np.inf
        self.feet_height = self.sole_pos[:, :, 2] - ground[:, 1:]
        self.height_scan = self.scanner.scan(terrain, self.base_pos, self.base_yaw)
        d_toe, d_sole = tgmp.foothold_distances(
            terrain, self.foot_pos.reshape(-1, 3), self.foot_quat.reshape(-1, 4)
        )
        self.d_toe, self.d_sole = d_toe.reshape(n, 2), d_sole.reshape(n, 2)

    def step_state(self, terminated: np.ndarray) -> StepState:
        """The state the reward and termination terms read (after `_read_state` and `_geometry`)."""
        return StepState(
            base_lin_vel=self.base_lin_vel,
            base_ang_vel=self.base_ang_vel,
            projected_gravity=self.projected_gravity,
            base_height=self.base_height,
            q=self.q,
            qd=self.qd,
            qdd=self.qdd,
            tau=self.tau,
            joint_limits=self.layout.joint_limits,
            action=self.actions,
            last_action=self.last_actions,
            last_last_action=self.last_last_actions,
            command=self.commands,
            foot_vel=self.foot_vel,
            foot_force=self.foot_force,
            foot_contact=self.foot_contact,
            d_toe=self.d_toe,
            d_sole=self.d_sole,
            touchdown_air_time=self.touchdown_air_time,
            non_foot_contact=self.non_foot_contact,
            terminated=terminated,
        )

    # ---------------------------------------------------------------------------------- resets

    def _reset_ids(self, ids: np.ndarray) -> None:
        cfg, k = self.cfg, ids.size
        self.tile[ids] = self.grid.tile_id(self.row[ids], self.col[ids])
        tiles = self.grid.tiles
        start = tiles.start[self.tile[ids]]
        heading = tiles.heading[self.tile[ids]]
        q = np.tile(self.q0, (k, 1))
        if self.evaluation:
            start, heading, q = self._evaluation_starts(start, heading)
        qpos = np.zeros((k, self.model.nq))
        qpos[:] = self.model.qpos0
        r = self.layout.qpos_root
        qpos[:, r : r + 3] = start
        qpos[:, r + 2] += cfg.robot.base_height + cfg.robot.spawn_clearance
        qpos[:, r + 3] = np.cos(heading / 2.0)
        qpos[:, r + 6] = np.sin(heading / 2.0)
        qpos[:, self.layout.qpos_joints] = q
        qpos[:, self._head_qpos] = self._head_target
        self.backend.set_state(ids, qpos, np.zeros((k, self.model.nv)))
        self.spawn_xy[ids] = start[:, :2]
        variants = self.rng.integers(0, len(self.variants.models), size=k)
        self.variant[ids] = variants
        self.backend.set_variants(ids, variants)
        self.backend.forward(ids, self._hold_ctrl(self.q0, k))
        dr = cfg.domain_rand
        if dr.enabled:
            lo, hi = dr.action_delay_steps
            self.delay[ids] = self.rng.integers(lo, hi + 1, size=k)
            if dr.push_interval > 0.0:
                self.push_start[ids] = self.rng.exponential(dr.push_interval, size=k)
        self.push_end[ids] = 0.0
        self.push_force[ids] = 0.0
        self.push_torque[ids] = 0.0
        self._clear_actions(ids)
        self.feet_air_time[ids] = 0.0
        self.touchdown_air_time[ids] = 0.0
        self.episode_time[ids] = 0.0
        self.episode_steps[ids] = 0
        self._resample_commands(ids)
        self._pending_history_reset = np.union1d(self._pending_history_reset, ids)

    def _evaluation_starts(
        self, start: np.ndarray, heading: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Randomised starts of evaluation trials around the tiles' start poses (`EvalConfig`).

        Draws, from `start_rng`, a (K, 2) offset uniform in +-(longitudinal, lateral) half-widths in
        the tile-heading frame, a (K,) yaw offset and (K, 26) joint noise, in that order.

        Args:
            start: (K, 3) the tiles' start positions (x, y, ground z), m.
            heading: (K,) the tiles' start yaws, rad.

        Returns:
            start: (K, 3) jittered start positions (same ground z: the platform is flat).
            heading: (K,) jittered start yaws, rad.
            q: (K, 26) start joint positions, rad, q0 plus noise clipped to the joint limits.
        """
        ev, k = self.cfg.evaluation, start.shape[0]
        half = np.array([ev.start_jitter_longitudinal, ev.start_jitter_lateral])
        along, across = (self.start_rng.uniform(-1.0, 1.0, size=(k, 2)) * half).T
        yaw = self.start_rng.uniform(-1.0, 1.0, size=k) * ev.start_jitter_yaw
        noise = self.start_rng.uniform(-1.0, 1.0, size=(k, NUM_ACTIONS)) * ev.start_joint_noise
        c, s = np.cos(heading), np.sin(heading)
        start = start.copy()
        start[:, 0] += c * along - s * across
        start[:, 1] += s * along + c * across
        limits = self.layout.joint_limits
        q = np.clip(self.q0 + noise, limits[:, 0], limits[:, 1])
        return start, heading + yaw, q

    def _update_curriculum(self, ids: np.ndarray) -> None:
        cfg = self.cfg.terrain
        tiles = self.grid.tiles
        tile = self.tile[ids]
        heading = np.stack([np.cos(tiles.heading[tile]), np.sin(tiles.heading[tile])], axis=1)
        progress = np.sum((self.base_pos[ids, :2] - self.spawn_xy[ids]) * heading, axis=1)
        length = np.sum(np.abs(tiles.size[tile] * heading), axis=1)
        commanded = np.abs(self.commands[ids, 0]) * self.episode_time[ids]
        traversal = tiles.traversal[tile]
        up = traversal & (progress > cfg.promote_fraction * length)
        down = traversal & (progress < cfg.demote_fraction * commanded) & ~up
        row = self.row[ids] + up.astype(np.int64) - down.astype(np.int64)
        solved = row >= self.grid.num_rows
        row[solved] = self.rng.integers(0, self.grid.num_rows, size=int(solved.sum()))
        self.row[ids] = np.clip(row, 0, self.grid.num_rows - 1)

    def _resample_commands(self, ids: np.ndarray) -> None:
        cfg = self.cfg.commands
        k = ids.size
        traversal = self.grid.tiles.traversal[self.tile[ids]]
        if self.evaluation:
            speed = np.full(k, self.cfg.evaluation.forward_speed)
        else:
            speed = self.rng.uniform(*cfg.traverse_speed, size=k)
        mode = self.rng.integers(0, len(cfg.flat_modes), size=k)
        vx_max, vx_min = cfg.lin_vel_x[1], cfg.lin_vel_x[0]
        vx = self.rng.uniform(0.0, 1.0, size=k)
        vy = self.rng.uniform(*cfg.lin_vel_y, size=k)
        wz = self.rng.uniform(0.0, 1.0, size=k)
        names = np.array(cfg.flat_modes)[mode]
        flat_vx = np.select(
            [names == "forward", names == "backward"], [vx * vx_max, vx * vx_min], default=0.5 * vx * vx_max
        )
        flat_vy = np.where((names == "forward") | (names == "backward"), vy, 0.0)
        flat_wz = np.select(
            [names == "turn_left", names == "turn_right"],
            [wz * cfg.ang_vel_z[1], wz * cfg.ang_vel_z[0]],
            default=0.0,
        )
        stand = self.rng.uniform(size=k) < cfg.standing_fraction
        self.commands[ids, 0] = np.where(traversal, speed, np.where(stand, 0.0, flat_vx))
        self.commands[ids, 1] = np.where(traversal, 0.0, np.where(stand, 0.0, flat_vy))
        self.commands[ids, 2] = np.where(traversal, 0.0, np.where(stand, 0.0, flat_wz))
        self.flat_mode[ids] = mode
        self.command_timer[ids] = cfg.resample_time

    def _update_commands(self) -> None:
        """Traversal tiles hold the tile heading (yaw-rate command from the heading error);
        flat tiles draw new commands every `resample_time` seconds."""
        cfg = self.cfg.commands
        tiles = self.grid.tiles
        traversal = tiles.traversal[self.tile]
        error = _wrap(tiles.heading[self.tile] - self.base_yaw)
        hold = np.clip(cfg.heading_gain * error, *cfg.ang_vel_z)
        self.commands[:, 2] = np.where(traversal, hold, self.commands[:, 2])
        self.command_timer -= self.dt
        due = np.flatnonzero(~traversal & (self.command_timer <= 0.0))
        if due.size:
            self._resample_commands(due)

    def _reached(self) -> np.ndarray:
        tiles = self.grid.tiles
        tile = self.tile
        offset = self.base_pos[:, :2] - tiles.goal[tile, :2]
        crossed = np.sum(offset * tiles.goal_direction[tile], axis=1) >= 0.0
        return crossed & tiles.traversal[tile]

    # ---------------------------------------------------------------------------- observations

    def _noise(self, scale: float, shape: tuple[int, ...]) -> np.ndarray | float:
        if not self.cfg.domain_rand.enabled or scale == 0.0:
            return 0.0
        return self.rng.uniform(-scale, scale, size=shape)

    def _expert_state(self) -> np.ndarray:
        """(N, 64) s_t = [q, qdot, p_ee root frame] (`tgmp.ExpertStateBuilder`)."""
        return self.expert_builder.build(np.ascontiguousarray(self.q), np.ascontiguousarray(self.qd))

    def _privileged(self) -> np.ndarray:
        v = self.variant
        delay_s = self.delay * self.cfg.sim.timestep
        return np.concatenate(
            [
                self.base_lin_vel,
                self.tau,
                self.qdd,
                self.foot_vel.reshape(self.num_envs, 6),
                self.foot_force.reshape(self.num_envs, 6),
                self.variants.added_mass[v, None],
                self.variants.friction[v, None],
                self.variants.com_offset[v],
                delay_s[:, None],
                self.push_force,
                self.push_torque,
                self.feet_height,
                self.feet_air_time,
            ],
            axis=1,
        )

    def _observations(self) -> EnvObs:
        """Push this step's (noisy) actor frame, restart the history of reset robots, assemble."""
        dr, n = self.cfg.domain_rand, self.num_envs
        frame = (
            np.ascontiguousarray(self.base_ang_vel + self._noise(dr.noise_ang_vel, (n, 3))),
            np.ascontiguousarray(self.projected_gravity + self._noise(dr.noise_gravity, (n, 3))),
            np.ascontiguousarray(self.q + self._noise(dr.noise_q, (n, NUM_ACTIONS))),
            np.ascontiguousarray(self.qd + self._noise(dr.noise_qdot, (n, NUM_ACTIONS))),
            np.ascontiguousarray(self.actions),
        )
        self.obs_builder.push(*frame)
        ids = self._pending_history_reset
        if ids.size:
            self.obs_builder.reset(ids.tolist(), *(np.ascontiguousarray(x[ids]) for x in frame))
            self._pending_history_reset = np.zeros(0, dtype=np.int64)
        proprio = self.obs_builder.proprio(np.ascontiguousarray(self.commands))
        raw = self.height_scan.reshape(n, -1)
        scan = self.obs_builder.height_scan(
            np.ascontiguousarray(raw + self._noise(dr.noise_height, raw.shape))
        )
        privileged = np.clip(
            self._privileged() * _PRIVILEGED_SCALE, -tgmp.PRIVILEGED_CLIP, tgmp.PRIVILEGED_CLIP
        )
        critic = np.concatenate([proprio, scan, privileged], axis=1)
        return EnvObs(
            actor=self._tensor(proprio[:, :HISTORY_DIM]),
            command=self._tensor(proprio[:, HISTORY_DIM:]),
            height_scan=self._tensor(scan),
            critic=self._tensor(critic),
            expert_state=self._tensor(self._expert_state()),
        )

    def _tensor(self, x: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)).to(self.device)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


__all__ = ["EnvObs", "KuavoEnv", "PRIVILEGED_DIM", "POLICY_JOINTS"]
