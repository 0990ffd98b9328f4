"""The batched Kuavo training environment: N robots on the terrain grid, one `step` per policy tick.

Design (see README.md in this folder for the longer story):

* **One model, N states.** The scene model holds one robot on the whole terrain grid; the N robots
  are N MuJoCo states of it, each spawned on its own tile and stepped together by
  `mujoco.rollout`'s C++ thread pool (`MujocoRolloutBackend`). Robots cannot collide with each other
  by construction, and domain randomisation of model fields picks one of a few model variants.
* **No Python loop over robots.** Physics is one backend call per step; everything after it is
  torch over the batch on the backend's device plus one call each into `tgmp` for the ray casts
  (base and foot heights), the height scan, the foothold distances, the end-effector kinematics and
  the actor observation.
* **Torch on the backend's device, Rust on the host.** The state, the step state, rewards,
  terminations, commands, pushes, the assistant, the curriculum, resets and the action pipeline are
  one torch implementation on `PhysicsBackend.device` (the CPU for `mujoco.rollout`, the GPU for
  MuJoCo Warp), in float64 on either backend (Warp's float32 state is promoted as it is read). The
  `tgmp` calls run in Rust on the host: they get host numpy copies of just the poses and values they
  take (zero-copy views on the CPU) and their results go back to the device. Random draws stay on
  the environment's numpy generators (drawn on the host, moved to the device), so a seed gives the
  same streams, and the same checkpoints, on either backend.
* **PD inside the physics.** Actions become position targets `q* = q0 + scale * a` of MuJoCo
  position actuators (= the contract's clamped PD), held for `decimation` physics steps; action
  delay holds the previous targets for the first `delay` physics steps of a policy step.

Everything the learner sees comes back as float32 torch tensors on the environment's `device`
(`EnvObs`), rewards per term are logged as `reward/<name>`.
"""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np
import tgmp
import torch
from numpy.typing import ArrayLike

from tgmp_train.data.robot import RobotSpec
from tgmp_train.envs.assist import Assist
from tgmp_train.envs.backend import PhysicsBackend, make_backend
from tgmp_train.envs.commands import CommandGenerator
from tgmp_train.envs.config import HEAD_JOINTS, NUM_ACTIONS, POLICY_JOINTS, EnvConfig
from tgmp_train.envs.curriculum import next_rows
from tgmp_train.envs.evaluation import check_start_jitter, crossed_goal, jittered_starts, success_rates
from tgmp_train.envs.geometry import ground_below, host, to_device
from tgmp_train.envs.observations import (
    HISTORY_DIM,
    PRIVILEGED_DIM,
    ActorFrame,
    EnvObs,
    ObservationPath,
    scale_privileged,
)
from tgmp_train.envs.pushes import PushSchedule
from tgmp_train.envs.randomization import make_variants, set_policy_gains
from tgmp_train.envs.reference_init import ReferenceFrames
from tgmp_train.envs.rewards import (
    StepState,
    compute_rewards,
    feet_neutral_xy,
    gait_stride_rate,
    scheduled_joint_reference,
    scheduled_stance,
    still_command,
)
from tgmp_train.envs.scene import ROBOT_PREFIX, build_scene
from tgmp_train.envs.terminations import Outcome, evaluation_outcome, termination_flags
from tgmp_train.envs.terrain_grid import TerrainGrid

#: Second entry of the seed of the evaluation start stream (`[EnvConfig.seed, _START_STREAM]`).
_START_STREAM = 0x5747

StyleRewardFn = Callable[["KuavoEnv"], torch.Tensor]


class KuavoEnv:
    """N Kuavo robots on the terrain grid (training) or on the evaluation tiles.

    Args:
        cfg: Environment configuration.
        evaluation: Build the paper's evaluation tiles and protocol instead of the curriculum grid.
        backend: Physics backend; default the one `cfg.sim.backend` names, over the scene's model variants.
        device: Torch device of the returned observations, rewards and flags. The environment's own
            buffers (`q`, `base_pos`, `commands`, ...) live on the backend's device (`sim_device`).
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
        self.backend: PhysicsBackend = backend or make_backend(self.variants.models, cfg.sim, n)
        self.sim_device = self.backend.device
        self._init_geometry()
        if evaluation:
            check_start_jitter(self.grid, cfg.evaluation)
        self._init_buffers()
        self.style_reward: StyleRewardFn | None = None
        self._keep_rows = False
        self.reset()

    # ----------------------------------------------------------------------------------- setup

    def _init_geometry(self) -> None:
        """The tgmp objects: height scanner, observation path, expert-state builder."""
        cfg = self.cfg
        self.robot_spec = RobotSpec.from_urdf(cfg.robot.urdf)
        self.expert_builder = self.robot_spec.state_builder
        self.scanner = tgmp.HeightScanner()
        weights = cfg.rewards.weights
        gait_terms = (
            weights.gait_contact,
            weights.swing_height,
            weights.gait_joint_ref,
            weights.feet_placement,
        )
        if cfg.gait_period_steps == 0 and any(w != 0.0 for w in gait_terms):
            raise ValueError("the gait reward terms need a gait clock: set EnvConfig.gait_period_steps")
        self.observation = ObservationPath(
            self.num_envs, np.asarray(cfg.robot.q0, dtype=np.float64), cfg.gait_period_steps
        )
        self.gait_stride_rate: float | None = None
        stance = cfg.rewards.stance_fraction * cfg.gait_period_steps * self.dt
        self.stance_seconds = stance if cfg.gait_period_steps > 0 else None
        if cfg.rewards.gait_stride:
            if cfg.gait_period_steps == 0:
                raise ValueError(
                    "RewardConfig.gait_stride needs a gait clock: set EnvConfig.gait_period_steps"
                )
            self.gait_stride_rate = gait_stride_rate(self.robot_spec, np.asarray(cfg.robot.q0), stance)
        neutral = feet_neutral_xy(self.robot_spec, np.asarray(cfg.robot.q0))
        self.feet_neutral_xy = torch.as_tensor(neutral, dtype=torch.float64, device=self.sim_device)
        (x0, y0, self._terrain_floor), (x1, y1, _) = self.grid.terrain.bounds
        margin = cfg.termination.terrain_margin
        self._inner_xy = (x0 + margin, y0 + margin, x1 - margin, y1 - margin)
        """The bases' planar range before the grid's edge times an episode out (`_near_terrain_edge`)."""
        self._foot = tgmp.FootGeometry.kuavo()
        ri = cfg.reference_init
        self.reference: ReferenceFrames | None = None
        if ri.fraction > 0.0 and not self.evaluation:
            self.reference = ReferenceFrames.load(ri, self.robot_spec)

    def _init_buffers(self) -> None:
        n, cfg, dev = self.num_envs, self.cfg, self.sim_device
        f64 = {"dtype": torch.float64, "device": dev}
        lay = self.layout
        self.q0 = torch.tensor(cfg.robot.q0, **f64)
        self.action_scale = cfg.robot.action_scale
        self._ctrl = torch.zeros((n, cfg.sim.decimation, self.model.nu), **f64)
        self._xfrc = torch.zeros((n, cfg.sim.decimation, self.model.nbody, 6), **f64)
        head = [self.model.actuator(ROBOT_PREFIX + j.removesuffix("_joint") + "_pd").id for j in HEAD_JOINTS]
        self._head_act = torch.tensor(head, device=dev)
        self._head_target = torch.tensor([0.0, cfg.robot.head_pitch], **f64)
        self._head_qpos = torch.tensor(
            [self.model.joint(ROBOT_PREFIX + j).qposadr[0] for j in HEAD_JOINTS], device=dev
        )
        self._qpos_joints = torch.as_tensor(lay.qpos_joints, device=dev)
        self._qvel_joints = torch.as_tensor(lay.qvel_joints, device=dev)
        self._qpos0 = torch.as_tensor(self.model.qpos0, **f64)
        self.joint_limits = torch.as_tensor(lay.joint_limits, **f64)
        """(26, 2) the policy joints' position limits, rad."""
        self._tiles = self.grid.tiles.to(dev)
        self._added_mass = torch.as_tensor(self.variants.added_mass, **f64)
        self._friction = torch.as_tensor(self.variants.friction, **f64)
        self._com_offset = torch.as_tensor(self.variants.com_offset, **f64)
        self._substep = torch.arange(cfg.sim.decimation, device=dev)
        self.actions = torch.zeros((n, NUM_ACTIONS), **f64)
        self.last_actions = torch.zeros_like(self.actions)
        self.last_last_actions = torch.zeros_like(self.actions)
        self.targets = self.q0.repeat(n, 1)
        self.last_qd = torch.zeros_like(self.actions)
        self.qdd = torch.zeros_like(self.actions)
        self.command_generator = CommandGenerator(
            cfg.commands,
            n,
            self.dt,
            self.rng,
            cfg.evaluation.forward_speed if self.evaluation else None,
            device=dev,
        )
        self.commands = self.command_generator.commands
        self.episode_time = torch.zeros(n, **f64)
        self.episode_steps = torch.zeros(n, dtype=torch.int64, device=dev)
        self.row = torch.zeros(n, dtype=torch.int64, device=dev)
        self.col = torch.arange(n, device=dev) % self.grid.num_cols
        self.tile = self.grid.tile_id(self.row, self.col)
        self.spawn_xy = torch.zeros((n, 2), **f64)
        self.variant = torch.zeros(n, dtype=torch.int64, device=dev)
        self.delay = torch.zeros(n, dtype=torch.int64, device=dev)
        self.pushes = PushSchedule(cfg.domain_rand, n, self.rng, dev)
        self.assist = Assist(cfg.assist, active=not self.evaluation)
        if cfg.assist.joint_reference > 0.0 and cfg.gait_period_steps == 0:
            raise ValueError(
                "AssistConfig.joint_reference (the stepping help) needs a gait clock: "
                "set EnvConfig.gait_period_steps"
            )
        self.assist_force = torch.zeros((n, 3), **f64)
        self.assist_torque = torch.zeros((n, 3), **f64)
        self._assist_helped: torch.Tensor | None = None
        """(N,) bool: the robots the assistant's wrench acted on this step (`AssistConfig.modes`);
        None when it helps every robot."""
        self._gain_level: float | None = None
        self._apply_assist_gains()
        self.feet_air_time = torch.zeros((n, 2), **f64)
        self.touchdown_air_time = torch.zeros((n, 2), **f64)
        self.placement_due = torch.ones((n, 2), dtype=torch.bool, device=dev)
        self._scheduled_swing = torch.zeros((n, 2), dtype=torch.bool, device=dev)
        self.placement_landed = torch.zeros((n, 2), dtype=torch.bool, device=dev)
        self.feet_contact_time = torch.zeros((n, 2), **f64)
        # The last `velocity_window` planar base velocities of each robot (a ring over the step
        # count; a reset robot's rows are zeroed and its count restarts).
        self.velocity_history = torch.zeros((n, cfg.rewards.velocity_window, 2), **f64)
        self.velocity_count = torch.zeros(n, **f64)
        self._velocity_slot = 0
        # Where each robot's current still command began (`stand_position`): its planar base
        # position on that command's first policy step; `standing` marks a robot anchored so.
        self.stand_anchor = torch.zeros((n, 2), **f64)
        self.standing = torch.zeros(n, dtype=torch.bool, device=dev)
        self.episode_sums: dict[str, torch.Tensor] = {}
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
        ids = torch.arange(self.num_envs, device=self.sim_device)
        if not self.evaluation and not self._keep_rows:
            rows = self.rng.integers(0, self.cfg.terrain.initial_max_row + 1, size=self.num_envs)
            self.row[:] = to_device(rows, self.sim_device)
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
                `final_joint_pos`, `final_joint_torque`, `final_joint_acc` ((N, 26) float64
                tensors on `sim_device`: q in rad, tau in Nm, qddot in rad/s^2 at the end of this
                step before any reset: for a robot whose episode ended here, the last state of
                that episode),
                `episode` (name -> (K,) sum of each weighted reward term over the episodes of the
                K robots that ended here, when any did; tensors on `sim_device`),
                `outcome` ((N,) int64 tensor of `Outcome` codes on `sim_device`, evaluation mode only).

        Raises:
            ValueError: Actions have the wrong shape or are not finite.
        """
        self._take_actions(actions)
        self._apply_physics()
        self.episode_time += self.dt
        self.episode_steps += 1
        self._read_state(advance=True)
        self._geometry()
        self.placement_landed = self.placement_landings()
        traversal = self._tiles.traversal[self.tile]
        self.command_generator.update(traversal, _wrap(self._tiles.heading[self.tile] - self.base_yaw))

        s = self.step_state(terminated=torch.zeros_like(self.non_foot_contact))
        flags = termination_flags(s, self.cfg.termination)
        log = _means({f"termination/{k}": v for k, v in flags.items()})
        info: dict = {"log": log}
        terminated, truncated, finished = self._episode_ends(flags, info)
        s.terminated = terminated
        reward = self._rewards(s, log)
        velocity_error = torch.linalg.vector_norm(self.base_lin_vel[:, :2] - self.commands[:, :2], dim=1)
        log.update(self.assist.record(velocity_error, terminated, self._assist_helped))
        self._apply_assist_gains()
        expert = self._expert_state()
        info["expert_state_next"] = self._tensor(expert)
        info["final_joint_pos"] = self.q.clone()
        info["final_joint_torque"] = self.tau.clone()
        info["final_joint_acc"] = self.qdd.clone()

        done_ids = torch.nonzero(finished).flatten()
        if done_ids.numel():
            info["episode"] = {name: v[done_ids] for name, v in self.episode_sums.items()}
            for v in self.episode_sums.values():
                v[done_ids] = 0.0
            if not self.evaluation and self.cfg.terrain.curriculum:
                self._update_curriculum(done_ids)
            self._reset_ids(done_ids)
            self._read_state()
            self._geometry()
            expert[done_ids] = self._expert_state(done_ids)
        log.update(_means({"curriculum/mean_row": self.row}))
        obs = self._observations(expert)
        return obs, self._tensor(reward), terminated.to(self.device), truncated.to(self.device), info

    def place(self, ids: ArrayLike, base_pos: ArrayLike, base_quat: ArrayLike, q: ArrayLike) -> EnvObs:
        """Put robots `ids` in a given pose at rest (tests, demonstrations, evaluation set-ups).

        Episode timers, commands and curriculum are kept; velocities and action history are zeroed.
        Every argument may be a tensor (on any device) or an array.

        Args:
            ids: (K,) robot indices.
            base_pos: (K, 3) base position, world frame, m.
            base_quat: (K, 4) base orientation (w, x, y, z).
            q: (K, 26) policy joint positions, rad (the head keeps its held pose).

        Returns:
            The observations of all robots after the change.
        """
        dev = self.sim_device
        ids = torch.as_tensor(ids, dtype=torch.int64, device=dev)
        qpos = self.backend.qpos[ids].to(torch.float64)
        r = self.layout.qpos_root
        qpos[:, r : r + 3] = torch.as_tensor(base_pos, dtype=torch.float64, device=dev)
        qpos[:, r + 3 : r + 7] = torch.as_tensor(base_quat, dtype=torch.float64, device=dev)
        qpos[:, self._qpos_joints] = torch.as_tensor(q, dtype=torch.float64, device=dev)
        k = ids.numel()
        self.backend.set_state(ids, qpos, torch.zeros((k, self.model.nv), dtype=torch.float64, device=dev))
        self.backend.forward(ids, self._hold_ctrl(self.q0, k))
        self._clear_actions(ids)
        self._read_state()
        self._geometry()
        return self._observations()

    def state_dict(self) -> dict:
        """What a resumed training run needs to continue this environment's streams: the
        curriculum rows, both random generators and the assistant's level (tensors, strings and
        floats only)."""
        return {
            "row": self.row.cpu().clone(),
            "rng": json.dumps(self.rng.bit_generator.state),
            "start_rng": json.dumps(self.start_rng.bit_generator.state),
            **self.assist.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restores :meth:`state_dict`; the next :meth:`reset` keeps the restored rows.

        Raises:
            ValueError: The state is for another number of robots, or its assistant level lies
                outside [0, `AssistConfig.level`].
        """
        row = state["row"]
        if tuple(row.shape) != (self.num_envs,):
            raise ValueError(
                f"environment state holds {row.shape[0]} robots, this environment {self.num_envs}"
            )
        self.row[:] = torch.clamp(row.to(self.sim_device), 0, self.grid.num_rows - 1)
        self.rng.bit_generator.state = json.loads(state["rng"])
        self.start_rng.bit_generator.state = json.loads(state["start_rng"])
        self.assist.load_state_dict(state)
        self._apply_assist_gains()
        self._keep_rows = True

    def success_rates(self) -> dict[str, float]:
        """Success rate per evaluation terrain over the trials finished so far (evaluation mode)."""
        return success_rates(self.outcomes)

    def close(self) -> None:
        """Release the physics thread pool."""
        close = getattr(self.backend, "close", None)
        if close is not None:
            close()

    # -------------------------------------------------------------------------------- stepping

    def _take_actions(self, actions: torch.Tensor) -> None:
        """Checks the policy's actions and shifts the action history."""
        a = actions.detach().to(self.sim_device, torch.float64)
        if tuple(a.shape) != (self.num_envs, NUM_ACTIONS):
            raise ValueError(
                f"actions must have shape ({self.num_envs}, {NUM_ACTIONS}), got {tuple(a.shape)}"
            )
        if not bool(torch.isfinite(a).all()):
            raise ValueError("actions contain NaN or inf")
        self.last_last_actions[:] = self.last_actions
        self.last_actions[:] = self.actions
        self.actions[:] = a

    def _apply_physics(self) -> None:
        """Targets from the actions (held for the action delay), pushes, `decimation` physics steps."""
        new_targets = self.q0 + self.action_scale * self.actions
        self._assist_helped = None
        if self.cfg.assist.modes:
            traversal = self._tiles.traversal[self.tile]
            self._assist_helped = self.command_generator.in_modes(self.cfg.assist.modes, traversal)
        if self.cfg.assist.joint_reference > 0.0 and self.assist.enabled:
            reference = scheduled_joint_reference(
                self.gait_phase, self.q0, self.commands, self.cfg.rewards, self.gait_stride_rate
            )
            new_targets[:, :12] += self.assist.joint_targets(reference - self.q0[:12], self._assist_helped)
        held = self._substep[None, :] < self.delay[:, None]
        self._ctrl[:, :, :NUM_ACTIONS] = torch.where(
            held[:, :, None], self.targets[:, None, :], new_targets[:, None]
        )
        self._ctrl[:, :, self._head_act] = self._head_target
        self.targets[:] = new_targets
        self.pushes.update(self.episode_time)
        self.assist_force, self.assist_torque = self.assist.wrench(
            self.base_quat,
            self.base_ang_vel,
            self.base_lin_vel_world,
            self.commands,
            self.base_yaw,
            self._assist_helped,
        )
        # Only the base is ever pushed: the other bodies' rows stay zero from the allocation.
        self._xfrc[:, :, self.layout.base_body, :3] = (self.pushes.force + self.assist_force)[:, None]
        self._xfrc[:, :, self.layout.base_body, 3:] = (self.pushes.torque + self.assist_torque)[:, None]
        self.backend.step(self._ctrl, self._xfrc)

    def _episode_ends(
        self, flags: dict[str, torch.Tensor], info: dict
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Which episodes end this step: (terminated, truncated, finished), each (N,) bool. In
        evaluation mode the paper's protocol decides: its outcomes go to `info["outcome"]` and
        `outcomes`, and a trial that reached its goal is finished without being either."""
        failed = torch.stack(list(flags.values())).any(dim=0)
        if not self.evaluation:
            timeout = self.episode_time >= self.cfg.termination.episode_length
            truncated = (timeout | self._near_terrain_edge()) & ~failed
            return failed, truncated, failed | truncated
        reached = crossed_goal(self._tiles, self.tile, self.base_pos[:, :2])
        outcome = evaluation_outcome(flags, reached, self.episode_time, self.cfg.evaluation.time_limit)
        info["outcome"] = outcome
        done = outcome != Outcome.RUNNING
        done_ids = host(torch.nonzero(done).flatten())
        kinds = self.grid.tiles.kinds[host(self.tile)[done_ids]]
        self.outcomes.extend(zip(kinds.tolist(), host(outcome)[done_ids].tolist(), strict=True))
        return failed, outcome == Outcome.TIMEOUT, done

    def _near_terrain_edge(self) -> torch.Tensor:
        """(N,) whether a base is within `TerminationConfig.terrain_margin` of the terrain grid's
        outer edge in x or y."""
        x0, y0, x1, y1 = self._inner_xy
        x, y = self.base_pos[:, 0], self.base_pos[:, 1]
        return (x < x0) | (x > x1) | (y < y0) | (y > y1)

    def _rewards(self, s: StepState, log: dict[str, float]) -> torch.Tensor:
        """(N,) total reward of this step; each weighted term logged and summed per episode."""
        reward, terms = compute_rewards(s, self.cfg.rewards, self.dt)
        if self.style_reward is not None and self.cfg.rewards.style_weight != 0.0:
            style = self.style_reward(self).detach().to(self.sim_device, torch.float64)
            terms["style"] = self.cfg.rewards.style_weight * self.dt * style
            reward = reward + terms["style"]
        log.update(_means({f"reward/{name}": value for name, value in terms.items()}))
        for name, value in terms.items():
            self.episode_sums.setdefault(name, torch.zeros_like(value))
            self.episode_sums[name] += value
        return reward

    def _hold_ctrl(self, targets: torch.Tensor, count: int) -> torch.Tensor:
        """(count, nu) controls holding policy joints at `targets` ((26,)) and the head at its pitch."""
        ctrl = torch.zeros((count, self.model.nu), dtype=torch.float64, device=self.sim_device)
        ctrl[:, :NUM_ACTIONS] = targets
        ctrl[:, self._head_act] = self._head_target
        return ctrl

    def _apply_assist_gains(self) -> None:
        """Writes the policy joints' PD gains at the assistant's level into every model variant
        (times the variant's randomised factors) when the level has changed; a no-op without
        gain help."""
        cfg = self.cfg
        if not (cfg.assist.kp or cfg.assist.kd) or self._gain_level == self.assist.level:
            return
        kp, kd = self.assist.gains(np.asarray(cfg.robot.kp), np.asarray(cfg.robot.kd))
        set_policy_gains(self.variants, self.layout.policy_actuators, kp, kd)
        self.backend.refresh_variants()
        self._gain_level = self.assist.level

    def _clear_actions(self, ids: torch.Tensor) -> None:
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
        """Unpack the backend state into base, joint, foot and contact tensors (views of float64
        copies, made once per call, of the backend's positions, velocities and last sensors, on the
        backend's device) and the base frame (`tgmp.base_frame`, on the host).

        Args:
            advance: A policy step has just run: also update joint accelerations and air times.
        """
        lay, n = self.layout, self.num_envs
        sens = self.backend.sensordata
        qpos, qvel, last = (_float64(x) for x in (self.backend.qpos, self.backend.qvel, sens[:, -1]))
        r = lay.qpos_root
        self.base_pos = qpos[:, r : r + 3]
        self.base_quat = qpos[:, r + 3 : r + 7]
        v = lay.qvel_root
        # MuJoCo's free-joint angular velocity is already in the base frame (the gyro's).
        self.base_ang_vel = qvel[:, v + 3 : v + 6]
        self.base_lin_vel_world = qvel[:, v : v + 3]
        # The runtime's base-frame functions (tgmp-core): gravity and yaw from the normalised
        # quaternion.
        gravity, yaw, lin_vel = tgmp.base_frame(host(self.base_quat), host(self.base_lin_vel_world))
        self.projected_gravity = to_device(gravity, self.sim_device)
        self.base_yaw = to_device(yaw, self.sim_device)
        self.base_lin_vel = to_device(lin_vel, self.sim_device)
        self.q = qpos[:, self._qpos_joints]
        self.qd = qvel[:, self._qvel_joints]
        if advance:
            self.qdd = (self.qd - self.last_qd) / self.dt
            self.last_qd[:] = self.qd
        self.tau = last[:, lay.sensor_torque]
        self.foot_pos = last[:, lay.sensor_foot_pos].reshape(n, 2, 3)
        self.foot_quat = last[:, lay.sensor_foot_quat].reshape(n, 2, 4)
        self.sole_pos = last[:, lay.sensor_sole_pos].reshape(n, 2, 3)
        self.foot_vel = last[:, lay.sensor_sole_vel].reshape(n, 2, 3)
        self.foot_force = last[:, lay.sensor_foot_contact].reshape(n, 2, 4)[:, :, 1:]
        threshold = self.cfg.rewards.contact_threshold
        self.foot_contact = torch.linalg.vector_norm(self.foot_force, dim=2) > threshold
        feet_found = sens[:, :, lay.sensor_foot_contact].reshape(n, -1, 2, 4)[..., 0].sum(dim=2)
        robot_found = sens[:, :, lay.sensor_robot_contact][..., 0]
        self.non_foot_contact = torch.any(robot_found > feet_found, dim=1)
        if advance:
            self.feet_air_time += self.dt
            touchdown = self.foot_contact & (self.feet_air_time > self.dt)
            self.touchdown_air_time = torch.where(touchdown, self.feet_air_time, 0.0)
            self.feet_air_time.masked_fill_(self.foot_contact, 0.0)
            self.feet_contact_time += self.dt
            self.feet_contact_time.masked_fill_(~self.foot_contact, 0.0)
            window = self.velocity_history.shape[1]
            self.velocity_history[:, self._velocity_slot] = self.base_lin_vel[:, :2]
            self._velocity_slot = (self._velocity_slot + 1) % window
            self.velocity_count = torch.clamp(self.velocity_count + 1.0, max=window)
            still = still_command(self.commands, self.cfg.rewards)
            anchor = still & ~self.standing
            self.stand_anchor[anchor] = self.base_pos[anchor, :2]
            self.standing = still

    def _geometry(self) -> None:
        """One tgmp batch call each, on the host: downward rays, height scan, foothold distances."""
        n, dev = self.num_envs, self.sim_device
        terrain = self.grid.terrain
        points = torch.cat([self.base_pos[:, None, :], self.sole_pos], dim=1).reshape(-1, 3)
        ground = to_device(ground_below(terrain, host(points)), dev).reshape(n, 3)
        self.base_height = self.base_pos[:, 2] - ground[:, 0]
        # Above a bottomless gap the downward ray misses (height +inf: not a fall by itself); a base
        # below every terrain surface has fallen off or into a gap.
        self.base_height[self.base_pos[:, 2] < self._terrain_floor] = -np.inf
        self.feet_height = self.sole_pos[:, :, 2] - ground[:, 1:]
        scan = self.scanner.scan(terrain, host(self.base_pos), host(self.base_yaw))
        self.height_scan = to_device(scan, dev)
        d_toe, d_sole = tgmp.foothold_distances(
            terrain, host(self.foot_pos.reshape(-1, 3)), host(self.foot_quat.reshape(-1, 4))
        )
        self.d_toe = to_device(d_toe, dev).reshape(n, 2)
        self.d_sole = to_device(d_sole, dev).reshape(n, 2)

    def step_state(self, terminated: torch.Tensor) -> StepState:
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
            joint_limits=self.joint_limits,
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
            feet_air_time=self.feet_air_time,
            feet_contact_time=self.feet_contact_time,
            non_foot_contact=self.non_foot_contact,
            terminated=terminated,
            feet_height=self.feet_height,
            mean_lin_vel=self.velocity_history.sum(dim=1)
            / torch.clamp(self.velocity_count, min=1.0)[:, None],
            gait_phase=self.gait_phase,
            gait_stride_rate=self.gait_stride_rate,
            q0=self.q0,
            feet_xy=self.feet_xy(),
            feet_neutral_xy=self.feet_neutral_xy,
            stance_seconds=self.stance_seconds,
            placement_landed=self.placement_landed,
            stand_offset=torch.where(self.standing[:, None], self.base_pos[:, :2] - self.stand_anchor, 0.0),
        )

    def placement_landings(self) -> torch.Tensor:
        """(N, 2) the landings of this step that the `feet_placement` term pays, and the update
        of what it still owes: a touchdown after at least `RewardConfig.placement_min_air_time`
        in the air is paid if it is the foot's first since its scheduled swing began (the clock's
        schedule of the phase the action was chosen on, `rewards.scheduled_stance`); a foot held
        in stance (a still command under `RewardConfig.gait_still_stance`) is owed nothing after
        its first landing. Without a gait clock every such touchdown counts."""
        landed = self.landed()
        if self.gait_phase is None:
            return landed
        swing = ~scheduled_stance(self.gait_phase, self.commands, self.cfg.rewards)
        self.placement_due |= swing & ~self._scheduled_swing
        self._scheduled_swing = swing
        paid = landed & self.placement_due
        self.placement_due &= ~paid
        return paid

    def landed(self) -> torch.Tensor:
        """(N, 2) whether each foot landed in the last step after at least
        `RewardConfig.placement_min_air_time` in the air (a step, not a contact that flickers)."""
        return self.touchdown_air_time >= self.cfg.rewards.placement_min_air_time

    def feet_xy(self) -> torch.Tensor:
        """(N, 2, 2) the sole centres (left, right) relative to the base in the heading frame, m."""
        rel = self.sole_pos[:, :, :2] - self.base_pos[:, None, :2]
        cos, sin = torch.cos(self.base_yaw)[:, None], torch.sin(self.base_yaw)[:, None]
        return torch.stack(
            [cos * rel[..., 0] + sin * rel[..., 1], cos * rel[..., 1] - sin * rel[..., 0]], dim=2
        )

    # ---------------------------------------------------------------------------------- resets

    def _reset_ids(self, ids: torch.Tensor) -> None:
        cfg, k, dev = self.cfg, ids.numel(), self.sim_device
        self.tile[ids] = self.grid.tile_id(self.row[ids], self.col[ids])
        tile = self.tile[ids]
        if self.evaluation:
            tiles, at = self.grid.tiles, host(tile)
            start, heading, q = (
                to_device(x, dev)
                for x in jittered_starts(
                    cfg.evaluation,
                    tiles.start[at],
                    tiles.heading[at],
                    host(self.q0),
                    self.layout.joint_limits,
                    self.start_rng,
                )
            )
        else:
            # A tile that is crossed starts at its start line; on the others (flat) the robot
            # starts in the middle, with room to walk backward as well as forward.
            traversal = self._tiles.traversal[tile][:, None]
            start = torch.where(traversal, self._tiles.start[tile], self._tiles.center[tile])
            heading, q = self._tiles.heading[tile], self.q0
        qpos = self._qpos0.repeat(k, 1)
        r = self.layout.qpos_root
        qpos[:, r : r + 3] = start
        qpos[:, r + 2] += cfg.robot.base_height + cfg.robot.spawn_clearance
        qpos[:, r + 3] = torch.cos(heading / 2.0)
        qpos[:, r + 6] = torch.sin(heading / 2.0)
        qpos[:, self._qpos_joints] = q
        qpos[:, self._head_qpos] = self._head_target
        qvel = torch.zeros((k, self.model.nv), dtype=torch.float64, device=dev)
        moving, frames = self._reference_starts(qpos, qvel, heading)
        self.backend.set_state(ids, qpos, qvel)
        self.spawn_xy[ids] = start[:, :2]
        variants = to_device(self.rng.integers(0, len(self.variants.models), size=k), dev)
        self.variant[ids] = variants
        self.backend.set_variants(ids, variants)
        self.backend.forward(ids, self._hold_ctrl(self.q0, k))
        if moving.numel():
            self._lower_onto_ground(ids[moving], qpos[moving], qvel[moving])
        dr = cfg.domain_rand
        if dr.enabled:
            lo, hi = dr.action_delay_steps
            self.delay[ids] = to_device(self.rng.integers(lo, hi + 1, size=k), dev)
        self.pushes.reset(ids)
        self._clear_actions(ids)
        self.feet_air_time[ids] = 0.0
        self.touchdown_air_time[ids] = 0.0
        self.placement_due[ids] = True
        self._scheduled_swing[ids] = False
        self.feet_contact_time[ids] = 0.0
        self.velocity_history[ids] = 0.0
        self.velocity_count[ids] = 0.0
        self.standing[ids] = False
        self.episode_time[ids] = 0.0
        self.episode_steps[ids] = 0
        traversal = self._tiles.traversal[self.tile[ids]]
        self.command_generator.resample(ids, traversal)
        if self.reference is not None and cfg.reference_init.match_command:
            flat = ~traversal[moving]
            forward = to_device(self.reference.lin_vel[frames[host(flat)], 0], dev)
            walking = ids[moving[flat]]
            self.commands[walking] = 0.0
            self.commands[walking, 0] = torch.clamp(forward, *cfg.commands.lin_vel_x)
        self.observation.restart(host(ids))

    def _reference_starts(
        self, qpos: torch.Tensor, qvel: torch.Tensor, heading: torch.Tensor
    ) -> tuple[torch.Tensor, np.ndarray]:
        """Overwrites a `ReferenceInitConfig.fraction` share of reset states (K rows of ``qpos``,
        ``qvel``, facing ``heading``) with random motion frames, in place; returns their row indices
        (a tensor) and frame indices (host). The frames are drawn and turned on the host (the
        motions live there). The base height is set afterwards, by `_lower_onto_ground`."""
        dev = self.sim_device
        if self.reference is None:
            return torch.zeros(0, dtype=torch.int64, device=dev), np.zeros(0, dtype=np.int64)
        rows = np.flatnonzero(self.rng.random(heading.shape[0]) < self.cfg.reference_init.fraction)
        frames = self.rng.integers(0, self.reference.num_frames, size=rows.size)
        quat, lin_vel, ang_vel = self.reference.place(frames, host(heading)[rows])
        lay, at = self.layout, to_device(rows, dev)
        qpos[at, lay.qpos_root + 3 : lay.qpos_root + 7] = to_device(quat, dev)
        qpos[at[:, None], self._qpos_joints] = to_device(self.reference.q[frames], dev)
        qvel[at, lay.qvel_root : lay.qvel_root + 3] = to_device(lin_vel, dev)
        qvel[at, lay.qvel_root + 3 : lay.qvel_root + 6] = to_device(ang_vel, dev)
        qvel[at[:, None], self._qvel_joints] = to_device(self.reference.qd[frames], dev)
        return at, frames

    def _lower_onto_ground(self, ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """Moves robots ``ids`` (already forwarded at ``qpos``, ``qvel``) up or down so the lowest
        sole sample point of their feet is `RobotConfig.spawn_clearance` above the ground (the
        sole points and the rays on the host)."""
        last = self.backend.sensordata[ids, -1]
        lay, k, dev = self.layout, ids.numel(), self.sim_device
        points = self._foot.sole_points_world(
            host(_float64(last[:, lay.sensor_foot_pos]).reshape(-1, 3)),
            host(_float64(last[:, lay.sensor_foot_quat]).reshape(-1, 4)),
        ).reshape(k, -1, 3)
        ground = to_device(ground_below(self.grid.terrain, points.reshape(-1, 3)).reshape(k, -1), dev)
        # Points over a gap see no ground (+inf gap); start platforms always have ground under a foot.
        gap = torch.amin(to_device(points[:, :, 2], dev) - ground, dim=1)
        clearance = self.cfg.robot.spawn_clearance
        gap = torch.where(torch.isfinite(gap), gap, clearance)
        qpos[:, lay.qpos_root + 2] += clearance - gap
        self.backend.set_state(ids, qpos, qvel)
        self.backend.forward(ids, self._hold_ctrl(self.q0, k))

    def _update_curriculum(self, ids: torch.Tensor) -> None:
        self.row[ids] = next_rows(
            self.cfg.terrain,
            self._tiles,
            self.grid.num_rows,
            self.row[ids],
            self.tile[ids],
            self.base_pos[ids, :2] - self.spawn_xy[ids],
            torch.abs(self.commands[ids, 0]) * self.episode_time[ids],
            self.rng,
        )

    # ---------------------------------------------------------------------------- observations

    def _noise(self, scale: float, shape: tuple[int, ...]) -> torch.Tensor | float:
        """Uniform observation noise in [-scale, scale) drawn on the host, on the device (0 when
        domain randomisation or this noise is off)."""
        if not self.cfg.domain_rand.enabled or scale == 0.0:
            return 0.0
        return to_device(self.rng.uniform(-scale, scale, size=shape), self.sim_device)

    def _expert_state(self, ids: torch.Tensor | None = None) -> torch.Tensor:
        """(N, 64) s_t = [q, qdot, p_ee root frame] (`tgmp.ExpertStateBuilder`, on the host), or
        (K, 64) of robots ``ids`` only."""
        q, qd = (self.q, self.qd) if ids is None else (self.q[ids], self.qd[ids])
        return to_device(self.expert_builder.build(host(q), host(qd)), self.sim_device)

    def _privileged(self) -> torch.Tensor:
        v = self.variant
        delay_s = self.delay.to(torch.float64) * self.cfg.sim.timestep
        return torch.cat(
            [
                self.base_lin_vel,
                self.tau,
                self.qdd,
                self.foot_vel.reshape(self.num_envs, 6),
                self.foot_force.reshape(self.num_envs, 6),
                self._added_mass[v, None],
                self._friction[v, None],
                self._com_offset[v],
                delay_s[:, None],
                self.pushes.force + self.assist_force,
                self.pushes.torque + self.assist_torque,
                self.feet_height,
                self.feet_air_time,
            ],
            dim=1,
        )

    def _observations(self, expert: torch.Tensor | None = None) -> EnvObs:
        """This step's observations: the (noisy) actor frame and scan through the observation path
        (the builder on the host), the critic's privileged extras beside them; ``expert`` is this
        state's (N, 64) expert state when the caller has it already (computed here otherwise)."""
        dr, n, dev = self.cfg.domain_rand, self.num_envs, self.sim_device
        frame = ActorFrame(
            base_ang_vel=host(self.base_ang_vel + self._noise(dr.noise_ang_vel, (n, 3))),
            projected_gravity=host(self.projected_gravity + self._noise(dr.noise_gravity, (n, 3))),
            q=host(self.q + self._noise(dr.noise_q, (n, NUM_ACTIONS))),
            qdot=host(self.qd + self._noise(dr.noise_qdot, (n, NUM_ACTIONS))),
            last_action=host(self.actions),
        )
        raw = self.height_scan.reshape(n, -1)
        proprio, scan = self.observation.observe(
            frame, host(self.commands), host(raw + self._noise(dr.noise_height, tuple(raw.shape)))
        )
        phase = self.observation.gait_phase()
        self.gait_phase = None if phase is None else to_device(phase, dev)
        proprio, scan = to_device(proprio, dev), to_device(scan, dev)
        critic = torch.cat([proprio, scan, scale_privileged(self._privileged())], dim=1)
        return EnvObs(
            actor=self._tensor(proprio[:, :HISTORY_DIM]),
            command=self._tensor(proprio[:, HISTORY_DIM : HISTORY_DIM + tgmp.COMMAND_DIM]),
            gait_clock=self._tensor(proprio[:, HISTORY_DIM + tgmp.COMMAND_DIM :]),
            height_scan=self._tensor(scan),
            critic=self._tensor(critic),
            expert_state=self._tensor(self._expert_state() if expert is None else expert),
        )

    def _tensor(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` as the learner takes it: float32 on the environment's `device`."""
        return x.to(self.device, torch.float32).contiguous()


def _float64(x: torch.Tensor) -> torch.Tensor:
    """A float64 copy of (a view of) the backend's state, which the next step overwrites."""
    return x.to(torch.float64, copy=True)


def _means(values: dict[str, torch.Tensor]) -> dict[str, float]:
    """The mean of each (N,) float, int or bool tensor, as floats for the log (one transfer)."""
    if not values:
        return {}
    means = torch.stack([v.to(torch.float64) for v in values.values()]).mean(dim=1)
    return dict(zip(values, means.tolist(), strict=True))


def _wrap(angle: torch.Tensor) -> torch.Tensor:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


__all__ = ["EnvObs", "KuavoEnv", "PRIVILEGED_DIM", "POLICY_JOINTS"]
