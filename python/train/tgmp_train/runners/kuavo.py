"""The MuJoCo Kuavo environment (``tgmp_train.envs.KuavoEnv``) behind the runner's VecEnv protocol.

:class:`KuavoVecEnv` only re-packs what :class:`~tgmp_train.envs.KuavoEnv` returns:

- ``proprio`` = ``EnvObs.proprio`` (N, 425), ``height_scan`` (N, 63), ``expert_state`` (N, 64);
- ``privileged`` = ``EnvObs.privileged``, the privileged extras at the end of ``EnvObs.critic``
  (N, ``PRIVILEGED_DIM``; the critic network takes ``proprio`` and the scan itself);
- ``reward`` = the environment's total, whose term table was scaled by the group weights
  (:func:`group_weighted_config`): ``w1 r_task + w2 r_reg + w4 r_foothold``;
- ``next_expert_state`` = ``info["expert_state_next"]``; ``log`` = ``info["log"]``.

:meth:`KuavoVecEnv.policy_contract` builds the ``tgmp.contract`` of the configuration with
``tgmp.PolicyContract`` (the runtime's own contract code): gains, action scale and head pitch from
the robot config, ``q0``, scales and clips from the environment's ``tgmp.ObservationBuilder`` (the
runtime's own observation code) and the grid of its ``tgmp.HeightScanner``; everything the layout
fixes (joint names, history, frame terms, action clip, version) comes from Rust.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math

import tgmp
import torch

from tgmp_train.envs import EnvConfig, KuavoEnv
from tgmp_train.envs.config import term_group
from tgmp_train.envs.kuavo_env import PRIVILEGED_DIM, EnvObs
from tgmp_train.runners.on_policy import RewardGroupWeights
from tgmp_train.runners.protocol import Observations, StepResult


def group_weighted_config(cfg: EnvConfig, weights: RewardGroupWeights) -> EnvConfig:
    """A copy of ``cfg`` whose reward table is multiplied by the group weights w1, w2, w4.

    Args:
        cfg: Environment configuration.
        weights: Group weights (``task``, ``reg``, ``foothold`` are used here).

    Returns:
        The scaled copy (``cfg`` is left unchanged).
    """
    cfg = copy.deepcopy(cfg)
    group_weight = {"task": weights.task, "reg": weights.reg, "foothold": weights.foothold}
    table = cfg.rewards.weights
    for f in dataclasses.fields(table):
        scale = group_weight[term_group(f.name)]
        setattr(table, f.name, getattr(table, f.name) * scale)
    return cfg


class KuavoVecEnv:
    """Adapter of :class:`KuavoEnv` to :class:`~tgmp_train.runners.protocol.VecEnv`.

    Args:
        env: The environment (already built and reset).
    """

    def __init__(self, env: KuavoEnv) -> None:
        self.env = env
        self.num_envs = env.num_envs
        self.num_privileged_obs = PRIVILEGED_DIM
        self.step_dt = float(env.dt)
        self.max_episode_length = math.ceil(env.cfg.termination.episode_length / env.dt)
        self.device = env.device
        self.reward_scale = self.step_dt if env.cfg.rewards.scale_by_dt else 1.0

    @classmethod
    def build(cls, cfg: EnvConfig, weights: RewardGroupWeights, device: str = "cpu") -> KuavoVecEnv:
        """Builds the environment with the group weights applied to its reward table.

        Args:
            cfg: Environment configuration.
            weights: Reward-group weights.
            device: Torch device of the returned tensors.

        Returns:
            The adapted environment.
        """
        return cls(KuavoEnv(group_weighted_config(cfg, weights), device=device))

    @staticmethod
    def _obs(obs: EnvObs) -> Observations:
        return Observations(
            proprio=obs.proprio,
            height_scan=obs.height_scan,
            privileged=obs.privileged,
            expert_state=obs.expert_state,
        )

    def reset(self) -> Observations:
        """See :meth:`VecEnv.reset`."""
        return self._obs(self.env.reset())

    def step(self, actions: torch.Tensor) -> StepResult:
        """See :meth:`VecEnv.step`."""
        obs, reward, terminated, truncated, info = self.env.step(actions)
        return StepResult(
            obs=self._obs(obs),
            reward=reward,
            dones=terminated | truncated,
            time_outs=truncated,
            next_expert_state=info["expert_state_next"],
            log=info["log"],
            episode_sums={name: sums.cpu().numpy() for name, sums in info.get("episode", {}).items()},
        )

    def policy_contract(self) -> dict:
        """See :meth:`VecEnv.policy_contract`.

        Raises:
            tgmp.ContractError: The configuration gives an invalid contract (naming the field).
        """
        env, robot = self.env, self.env.cfg.robot
        contract = tgmp.PolicyContract(
            **env.observation.builder.config,
            kp=[float(v) for v in robot.kp],
            kd=[float(v) for v in robot.kd],
            action_scale=float(robot.action_scale),
            policy_dt=self.step_dt,
            head_pitch=float(robot.head_pitch),
            height_scan_resolution=float(env.scanner.resolution),
            height_scan_offset=tuple(float(v) for v in env.scanner.offset),
        )
        contract.validate()
        return json.loads(contract.to_json())

    def state_dict(self) -> dict:
        """The environment's curriculum and random streams (:meth:`KuavoEnv.state_dict`)."""
        return self.env.state_dict()

    def load_state_dict(self, state: dict) -> None:
        """Restores :meth:`state_dict`."""
        self.env.load_state_dict(state)

    def terrain_of(self, index: int) -> tuple[str, dict, int]:
        """The terrain robot ``index`` is on now (training grid).

        Args:
            index: Robot index.

        Returns:
            Kind, generator parameters and generator seed of its tile.
        """
        env, terrain = self.env, self.env.cfg.terrain
        row, col = int(env.row[index]), int(env.col[index])
        kind = env.grid.col_kinds[col]
        levels = terrain.levels[kind]
        params = dict(levels[min(row, len(levels) - 1)])
        return kind, params, terrain.seed + row * env.grid.num_cols + col

    def close(self) -> None:
        """Releases the physics thread pool."""
        self.env.close()
