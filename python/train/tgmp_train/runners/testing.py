"""A small constructed environment that implements :class:`~tgmp_train.runners.protocol.VecEnv`.

**For tests and smoke runs of the training code only: it is not a robot and not a physics
simulation.** It lets the runner, PPO, the discriminator and the export be exercised in seconds
without MuJoCo, with observations of the real sizes (425, 63, 64) and a task that PPO can learn:

- 26 "joints" follow first-order dynamics towards the targets ``q0 + action_scale * a``;
- a fixed linear map of ``q - q0`` gives a planar "base velocity" ``(v_x, v_y, w_z)`` that should
  track the command ``c`` (reward terms ``lin_vel_tracking`` = 5 exp(-|v_xy - c_xy|^2),
  ``ang_vel_tracking`` = 3 exp(-(w_z - c_z)^2), group ``task``);
- ``action_rate`` (group ``reg``) penalises action changes, ``termination`` (-200, ``reg``) fires
  when a joint leaves ``|q - q0| < joint_bound``; ``foothold_toe`` (group ``foothold``) penalises one
  "ankle" joint going below ``q0 - toe_bound``;
- each robot gets a random step height (its height scan) and the expert state is
  ``[q, qdot, p_ee]`` with ``p_ee`` a fixed linear function of ``q``.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

from tgmp_train.runners.protocol import (
    ACTOR_FRAME_DIM,
    COMMAND_DIM,
    GAIT_CLOCK_DIM,
    HISTORY_LEN,
    NUM_ACTIONS,
    SCAN_DIM,
    Observations,
    StepResult,
)

#: Privileged observations of the test environment: true velocity (3) and step height (1).
TEST_ENV_PRIVILEGED_DIM: int = 4


class LinearTrackingEnv:
    """Constructed velocity-tracking task with the project's observation sizes (tests only).

    Args:
        num_envs: N.
        max_episode_length: Steps before a time-out.
        seed: Seed of the environment's generator.
        device: Device of the returned tensors.
        joint_bound: Joint deviation from q0 that terminates an episode, rad.
        group_weights: Weight of each reward group (``task``, ``reg``, ``foothold``); 1 when absent.
        command_range: Half-widths of the uniform command draws ``(v_x, v_y, w_z)``.
    """

    step_dt: float = 0.02
    #: Rewards are integrated over the step (multiplied by dt), as in the Kuavo environment.
    reward_scale: float = 0.02
    #: Group of each reward term (the group weights multiply them).
    reward_groups: Mapping[str, str] = {
        "lin_vel_tracking": "task",
        "ang_vel_tracking": "task",
        "action_rate": "reg",
        "termination": "reg",
        "foothold_toe": "foothold",
    }
    action_scale: float = 0.25
    gain: float = 10.0
    toe_bound: float = 0.3

    def __init__(
        self,
        num_envs: int = 16,
        max_episode_length: int = 100,
        seed: int = 0,
        device: str = "cpu",
        joint_bound: float = 0.8,
        group_weights: Mapping[str, float] | None = None,
        command_range: tuple[float, float, float] = (0.5, 0.3, 0.5),
    ) -> None:
        self.command_range = torch.tensor(command_range)
        self.group_weights = {"task": 1.0, "reg": 1.0, "foothold": 1.0, **(group_weights or {})}
        self.num_envs = num_envs
        self.num_privileged_obs = TEST_ENV_PRIVILEGED_DIM
        self.max_episode_length = max_episode_length
        self.device = torch.device(device)
        self.joint_bound = joint_bound
        self.generator = torch.Generator().manual_seed(seed)
        fixed = torch.Generator().manual_seed(1234)
        self.q0 = 0.1 * torch.randn(NUM_ACTIONS, generator=fixed)
        self.velocity_map = 3.0 * torch.randn(3, NUM_ACTIONS, generator=fixed) / NUM_ACTIONS**0.5
        self.ee_map = torch.randn(12, NUM_ACTIONS, generator=fixed) / NUM_ACTIONS**0.5
        self.ee_offset = torch.randn(12, generator=fixed)
        n = num_envs
        self.q = torch.zeros(n, NUM_ACTIONS)
        self.qdot = torch.zeros(n, NUM_ACTIONS)
        self.last_action = torch.zeros(n, NUM_ACTIONS)
        self.command = torch.zeros(n, COMMAND_DIM)
        self.step_height = torch.zeros(n)
        self.history = torch.zeros(n, HISTORY_LEN, ACTOR_FRAME_DIM)
        self.steps = torch.zeros(n, dtype=torch.long)
        self.episode_sums: dict[str, torch.Tensor] = {}

    def _rand(self, *shape: int) -> torch.Tensor:
        return torch.rand(*shape, generator=self.generator)

    def _reset_ids(self, ids: torch.Tensor) -> None:
        k = ids.numel()
        if k == 0:
            return
        self.q[ids] = self.q0 + 0.05 * (self._rand(k, NUM_ACTIONS) - 0.5)
        self.qdot[ids] = 0.0
        self.last_action[ids] = 0.0
        self.command[ids] = (2.0 * self._rand(k, COMMAND_DIM) - 1.0) * self.command_range
        self.step_height[ids] = 0.2 * (self._rand(k) - 0.5)
        self.steps[ids] = 0
        self.history[ids] = self._frame()[ids].unsqueeze(1).expand(-1, HISTORY_LEN, -1)

    def _velocity(self) -> torch.Tensor:
        return (self.q - self.q0) @ self.velocity_map.T

    def _frame(self) -> torch.Tensor:
        n = self.num_envs
        gravity = torch.tensor([0.0, 0.0, -1.0]).expand(n, 3)
        ang_vel = torch.zeros(n, 3)
        ang_vel[:, 2] = self._velocity()[:, 2]
        return torch.cat([ang_vel, gravity, self.q - self.q0, 0.1 * self.qdot, self.last_action], dim=-1)

    def _expert_state(self) -> torch.Tensor:
        ee = (self.q - self.q0) @ self.ee_map.T + self.ee_offset
        return torch.cat([self.q, self.qdot, ee], dim=-1)

    def _obs(self) -> Observations:
        clock = torch.zeros(self.num_envs, GAIT_CLOCK_DIM)
        proprio = torch.cat([self.history.flatten(start_dim=1), self.command, clock], dim=-1)
        scan = self.step_height[:, None].expand(-1, SCAN_DIM).clone()
        privileged = torch.cat([self._velocity(), self.step_height[:, None]], dim=-1)
        state = self._expert_state()
        dev = self.device
        return Observations(proprio.to(dev), scan.to(dev), privileged.to(dev), state.to(dev))

    def reset(self) -> Observations:
        """See :meth:`VecEnv.reset`."""
        self._reset_ids(torch.arange(self.num_envs))
        return self._obs()

    def step(self, actions: torch.Tensor) -> StepResult:
        """See :meth:`VecEnv.step`."""
        actions = actions.detach().to("cpu").clamp(-5.0, 5.0)
        target = self.q0 + self.action_scale * actions
        q_new = self.q + self.step_dt * self.gain * (target - self.q)
        self.qdot = (q_new - self.q) / self.step_dt
        self.q = q_new
        action_rate = (actions - self.last_action).square().sum(dim=-1)
        self.last_action = actions
        self.steps += 1
        velocity = self._velocity()
        lin_err = (velocity[:, :2] - self.command[:, :2]).square().sum(dim=-1)
        ang_err = (velocity[:, 2] - self.command[:, 2]).square()
        terminated = ((self.q - self.q0).abs() > self.joint_bound).any(dim=-1)
        time_outs = (self.steps >= self.max_episode_length) & ~terminated
        dones = terminated | time_outs
        toe = torch.clamp(-(self.q[:, 4] - self.q0[4]) - self.toe_bound, min=0.0)
        rewards = {
            "lin_vel_tracking": 5.0 * torch.exp(-lin_err / 0.25),
            "ang_vel_tracking": 3.0 * torch.exp(-ang_err / 0.25),
            "action_rate": -0.005 * action_rate,
            "termination": -200.0 * terminated.float(),
            "foothold_toe": -toe,
        }
        self.history = torch.cat([self.history[:, 1:], self._frame()[:, None]], dim=1)
        next_state = self._expert_state()
        ended = dones.nonzero().squeeze(-1)
        self._reset_ids(ended)
        weighted = {
            k: self.reward_scale * self.group_weights[self.reward_groups[k]] * v for k, v in rewards.items()
        }
        episode_sums = {}
        for k, v in weighted.items():
            sums = self.episode_sums.setdefault(k, torch.zeros(self.num_envs))
            sums += v
            if ended.numel():
                episode_sums[k] = sums[ended].numpy().copy()
                sums[ended] = 0.0
        log = {f"reward/{k}": v.mean().item() for k, v in weighted.items()}
        log["env/mean_step_height"] = self.step_height.mean().item()
        dev = self.device
        return StepResult(
            obs=self._obs(),
            reward=sum(weighted.values()).to(dev),
            dones=dones.to(dev),
            time_outs=time_outs.to(dev),
            next_expert_state=next_state.to(dev),
            log=log,
            episode_sums=episode_sums,
        )

    def policy_contract(self) -> dict:
        """A contract describing this test environment (not a robot's)."""
        return {
            "version": 1,
            "joint_names": [f"test_joint_{i}" for i in range(NUM_ACTIONS)],
            "q0": self.q0.tolist(),
            "action_scale": self.action_scale,
            "policy_dt": self.step_dt,
        }
