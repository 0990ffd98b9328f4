"""Wiring of the named configurations into runners: environment, discriminator, expert source.

Every builder takes an optional ``make_env(weights) -> VecEnv``; by default it builds the MuJoCo
Kuavo environment with the reward-group weights applied to its term table
(:meth:`~tgmp_train.runners.kuavo.KuavoVecEnv.build`).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable
from pathlib import Path

import torch

from tgmp_train.algorithms.amp import AMP, ExpertSource
from tgmp_train.algorithms.symmetry import kuavo_mirrors
from tgmp_train.configs import CollectConfig, TrainExpertConfig, TrainPolicyConfig
from tgmp_train.envs.config import EnvConfig
from tgmp_train.modules.actor_critic import ActorCritic
from tgmp_train.modules.discriminator import Discriminator
from tgmp_train.runners.on_policy import OnPolicyRunner, RewardGroupWeights, StateReward, load_checkpoint
from tgmp_train.runners.protocol import EXPERT_STATE_DIM, VecEnv

EnvFactory = Callable[[RewardGroupWeights], VecEnv]


def _kuavo_factory(cfg: EnvConfig, device: str) -> EnvFactory:
    def make(weights: RewardGroupWeights) -> VecEnv:
        from tgmp_train.runners.kuavo import KuavoVecEnv

        return KuavoVecEnv.build(cfg, weights, device)

    return make


def single_terrain(cfg: EnvConfig, kind: str) -> EnvConfig:
    """A copy of an environment config whose grid has only one terrain kind.

    Args:
        cfg: Environment configuration.
        kind: Terrain kind (must have levels in ``cfg.terrain.levels``).

    Returns:
        The copy.

    Raises:
        ValueError: ``kind`` has no configured levels.
    """
    if kind not in cfg.terrain.levels:
        raise ValueError(f"terrain kind {kind!r} has no levels; known kinds: {sorted(cfg.terrain.levels)}")
    cfg = copy.deepcopy(cfg)
    cfg.terrain.kinds = (kind,)
    return cfg


def build_policy_runner(cfg: TrainPolicyConfig, make_env: EnvFactory | None = None) -> OnPolicyRunner:
    """The runner of a named method (``cfg.method``).

    Args:
        cfg: The configuration.
        make_env: Environment factory; the Kuavo environment of ``cfg.env`` when None.

    Returns:
        The runner, ready to :meth:`~OnPolicyRunner.learn`.

    Raises:
        ValueError: The method needs a prior or datasets that ``cfg`` does not give.
    """
    from tgmp_train.runners import experts

    spec = cfg.spec
    weights = cfg.rewards if spec.foothold else dataclasses.replace(cfg.rewards, foothold=0.0)
    device, seed = cfg.runner.device, cfg.runner.seed
    amp = None
    if spec.style:
        source: ExpertSource
        if spec.experts == "decoder":
            if cfg.prior is None:
                raise ValueError(
                    f"method {cfg.method!r} generates expert transitions with T-GMP: give --prior"
                )
            source = experts.decoder_source(cfg.prior, device, seed)
        else:
            if not cfg.datasets:
                raise ValueError(
                    f"method {cfg.method!r} draws expert transitions from datasets: give --datasets"
                )
            source = experts.dataset_source(cfg.datasets, device=device, seed=seed)
        disc = Discriminator(
            EXPERT_STATE_DIM,
            hidden_dims=cfg.amp.hidden_dims,
            conditioned=spec.conditioned,
            scan_embed_dim=cfg.amp.scan_embed_dim,
        )
        amp = AMP(disc, source, cfg.amp)
    env = (make_env or _kuavo_factory(cfg.env, device))(weights)
    mirrors = kuavo_mirrors(cfg.env.robot.urdf) if cfg.ppo.symmetry else None
    runner = OnPolicyRunner(env, cfg.policy, cfg.ppo, weights, cfg.runner, amp, mirrors=mirrors)
    runner.manifest_config = dataclasses.asdict(cfg)
    return runner


def expert_state_rewards(cfg: TrainExpertConfig) -> dict[str, StateReward]:
    """The optional constraint terms of a privileged expert, by name (``com``, ``arm_balance``)."""
    terms: dict[str, StateReward] = {}
    if cfg.com_constraint:
        terms["com"] = cfg.com.reward
    if cfg.arm_balance_constraint:
        terms["arm_balance"] = cfg.arm_balance.reward
    return terms


def build_expert_runner(
    cfg: TrainExpertConfig, make_env: EnvFactory | None = None, source: ExpertSource | None = None
) -> OnPolicyRunner:
    """The runner of a privileged expert: one terrain, its motions as the prior, standard AMP.

    Args:
        cfg: The configuration.
        make_env: Environment factory; the Kuavo environment on ``cfg.terrain`` when None.
        source: Expert source; the motions of ``cfg.motions`` resampled to the policy rate when None.

    Returns:
        The runner.

    Raises:
        ValueError: No motion file and no source given.
    """
    env = (make_env or _kuavo_factory(single_terrain(cfg.env, cfg.terrain), cfg.runner.device))(cfg.rewards)
    if source is None:
        from tgmp_train.runners import experts

        source = experts.motion_source(cfg.motions, env.step_dt, cfg.runner.device, cfg.runner.seed)
    disc = Discriminator(EXPERT_STATE_DIM, hidden_dims=cfg.amp.hidden_dims, conditioned=False)
    amp = AMP(disc, source, cfg.amp)
    mirrors = kuavo_mirrors(cfg.env.robot.urdf) if cfg.ppo.symmetry else None
    runner = OnPolicyRunner(
        env, cfg.policy, cfg.ppo, cfg.rewards, cfg.runner, amp, expert_state_rewards(cfg), mirrors=mirrors
    )
    runner.manifest_config = dataclasses.asdict(cfg)
    return runner


def load_actor_critic(path: Path, device: str = "cpu") -> tuple[ActorCritic, dict]:
    """Rebuilds the actor-critic of a runner checkpoint.

    Args:
        path: ``model_<iteration>.pt`` written by :meth:`OnPolicyRunner.save`.
        device: Torch device.

    Returns:
        The networks (eval mode) and the whole checkpoint dict.
    """
    state = load_checkpoint(path, device)
    weights = state["actor_critic"]
    ac = ActorCritic.from_weights(weights, int(state["num_privileged_obs"]), bool(state["actor_privileged"]))
    return ac.to(device).eval(), state


def collect(cfg: CollectConfig) -> int:
    """Rolls out a privileged expert and writes the state-terrain dataset (expert states as
    docs/specification.md section 2 defines them).

    Each robot is one stream of the :class:`~tgmp_train.data.dataset.DatasetWriter`; an episode is
    written when it ends (with the terrain of its tile), those still running at the end too. The
    height-scan noise is switched off so that the dataset holds the clean maps.

    Args:
        cfg: The configuration.

    Returns:
        Number of steps written.
    """
    from tgmp_train.data.dataset import DatasetWriter, TerrainInfo
    from tgmp_train.runners.kuavo import KuavoVecEnv

    env_cfg = single_terrain(cfg.env, cfg.terrain)
    env_cfg.seed = cfg.seed
    env_cfg.domain_rand.noise_height = 0.0
    actor_critic, _ = load_actor_critic(cfg.checkpoint, cfg.device)
    env = KuavoVecEnv.build(env_cfg, RewardGroupWeights(), cfg.device)
    torch.manual_seed(cfg.seed)
    cfg.output.parent.mkdir(parents=True, exist_ok=True)

    def terrain(i: int) -> TerrainInfo:
        kind, params, seed = env.terrain_of(i)
        return TerrainInfo(kind, params, seed)

    streams = torch.arange(env.num_envs).numpy()
    with DatasetWriter(
        cfg.output, env.step_dt, f"privileged expert {cfg.checkpoint} on {cfg.terrain}"
    ) as writer:
        obs = env.reset()
        for i in range(env.num_envs):
            writer.begin_episode(terrain(i), i)
        for _ in range(cfg.steps):
            writer.add_steps(obs.expert_state.cpu().numpy(), obs.height_scan.cpu().numpy(), streams)
            with torch.no_grad():
                if cfg.stochastic:
                    actions = actor_critic.distribution(obs.proprio, obs.height_scan, obs.privileged).sample()
                else:
                    actions = actor_critic.act_inference(obs.proprio, obs.height_scan, obs.privileged)
            result = env.step(actions)
            for i in result.dones.nonzero().squeeze(-1).tolist():
                writer.end_episode(i)
                writer.begin_episode(terrain(i), i)
            obs = result.obs
    env.close()
    return writer.num_steps
