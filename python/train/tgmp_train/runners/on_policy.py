"""The on-policy training loop: rollouts, style rewards, PPO + discriminator updates, logging, checkpoints.

One iteration collects ``num_steps_per_env`` steps of every robot. At each step the runner

1. samples actions from the Gaussian policy,
2. steps the environment, checks every returned tensor for NaN/inf (naming the tensor or term),
3. scores the transition ``(s_t, s_t+1 | h_t)`` with the discriminator (when style is on) and adds
   the style reward and the runner-side constraint terms to the environment's reward:
   ``r = [w1 r_task + w2 r_reg + w4 r_foothold]_env + w3 r_amp (+ w_c r_constraint)``,
4. bootstraps time-outs with the stored value (``r += gamma V(s_t)`` where the episode was truncated).

Then GAE, the PPO epochs (each mini-batch also trains the discriminator) and the logs. TensorBoard
gets every reward term as ``reward/<name>`` (mean per step, as the environment weighted it), the
style reward ``reward/amp`` (before w3), ``reward/total``, the discriminator's scores
on expert and policy data, the losses, KL, learning rate, std, episode statistics and steps per
second.
"""

from __future__ import annotations

import io
import json
import logging
import lzma
import math
import os
import random
import subprocess
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tgmp
import torch
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from tgmp_train import distributed
from tgmp_train.algorithms.amp import AMP
from tgmp_train.algorithms.checks import check_finite
from tgmp_train.algorithms.ppo import PPO, PPOConfig
from tgmp_train.algorithms.symmetry import Mirrors
from tgmp_train.modules.actor_critic import ActorCritic
from tgmp_train.runners.protocol import (
    EXPERT_STATE_DIM,
    GAIT_CLOCK_DIM,
    NUM_ACTIONS,
    PROPRIO_DIM,
    SCAN_DIM,
    SCAN_SHAPE,
    Observations,
    VecEnv,
)
from tgmp_train.storage.rollout import RolloutStorage

logger = logging.getLogger("tgmp_train")

#: A reward term the runner computes itself from the reached expert state s_t+1, shape (N, 64) -> (N,).
StateReward = Callable[[torch.Tensor], torch.Tensor]


@dataclass
class RewardGroupWeights:
    """Weights of the reward groups in the total reward. ``task``, ``reg`` and ``foothold`` are
    applied by the environment (its factory scales the environment's term table by group),
    ``amp`` and ``constraint`` by the runner."""

    task: float = 1.0
    """w1, on the environment's ``task`` terms (velocity tracking)."""
    reg: float = 1.0
    """w2, on the environment's ``reg`` terms (regularisation and termination)."""
    amp: float = 4.0
    """w3, on the style reward (in [0, 1]); the paper does not publish its w_i: 4 puts the style
    maximum at half the tracking maximum (5 + 3)."""
    foothold: float = 1.0
    """w4, on the environment's ``foothold`` terms (r_toe + r_sole); 0 removes the foothold penalty."""
    constraint: float = 1.0
    """Weight of the runner-side constraint terms (privileged experts' CoM / arm balance)."""


def runs_root() -> Path:
    """Where training runs live: ``$TGMP_RUNS``, else ``~/.cache/tgmp/runs`` (outside any checkout)."""
    root = os.environ.get("TGMP_RUNS")
    return Path(root) if root else Path.home() / ".cache" / "tgmp" / "runs"


def _checkpoint_iteration(path: Path) -> int | None:
    """The iteration of ``model_<iteration>.pt`` or ``model_<iteration>.pt.xz``, else None."""
    name = path.name.removesuffix(".xz")
    if not (name.startswith("model_") and name.endswith(".pt")):
        return None
    digits = name.removeprefix("model_").removesuffix(".pt")
    return int(digits) if digits.isdigit() else None


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The checkpoint with the highest iteration in ``run_dir`` (``model_<iteration>.pt``, or the
    xz-compressed ``model_<iteration>.pt.xz`` of a committed milestone), or None."""
    found = [(it, p) for p in run_dir.glob("model_*.pt*") if (it := _checkpoint_iteration(p)) is not None]
    return max(found)[1] if found else None


#: The ``proprio`` width a checkpoint records (``layout``); checkpoints without the entry predate
#: the gait clock and had ``[O_t, c_t]`` only.
CHECKPOINT_LAYOUT = {"proprio_dim": PROPRIO_DIM}

#: The first layers that read ``proprio`` (its columns first) in an ``ActorCritic``.
_PROPRIO_LAYERS = ("actor.net.0.weight", "critic.0.weight")


def _upgrade_pre_clock(state: dict) -> None:
    """Widens the networks of a checkpoint from before the gait clock to today's ``proprio``: the
    clock's columns start at zero, so the networks compute what they did, and its stored policy
    contract (version 1 or 2) becomes the current version without a clock. Marks it ``pre_clock``."""
    weights = state.get("actor_critic")
    if "layout" in state or not isinstance(weights, dict):
        return
    old = PROPRIO_DIM - GAIT_CLOCK_DIM
    critic = weights.get("critic.0.weight")
    privileged = state.get("num_privileged_obs")
    if not isinstance(critic, torch.Tensor) or not isinstance(privileged, int):
        return
    if critic.dim() != 2 or critic.shape[1] != old + SCAN_DIM + privileged:
        return
    for name in _PROPRIO_LAYERS:
        w = weights.get(name)
        if isinstance(w, torch.Tensor) and w.dim() == 2 and w.shape[1] > old:
            clock = w.new_zeros(w.shape[0], GAIT_CLOCK_DIM)
            weights[name] = torch.cat([w[:, :old], clock, w[:, old:]], dim=1)
    contract = state.get("policy_contract")
    if isinstance(contract, dict) and contract.get("version") in (1, 2):
        # Version 1 training held the simulated head at 0; neither version had a clock.
        contract.setdefault("head_pitch", 0.0)
        if isinstance(contract.get("observation"), dict):
            contract["observation"]["gait_period_steps"] = 0
        contract["version"] = tgmp.CONTRACT_VERSION
    state["pre_clock"] = True


def load_checkpoint(path: Path, device: torch.device | str = "cpu") -> dict:
    """Reads a checkpoint, plain or xz-compressed, as tensors and plain containers only
    (``weights_only``: a checkpoint that would run code is refused). A checkpoint from before the
    gait clock joined ``proprio`` comes back with zero clock columns in its networks' first
    layers and ``pre_clock`` set (it can warm-start a run or be evaluated, not resumed).

    Args:
        path: ``model_<iteration>.pt`` or ``model_<iteration>.pt.xz``.
        device: Where the tensors go.

    Returns:
        The checkpoint dict.

    Raises:
        FileNotFoundError: No such file.
        pickle.UnpicklingError: The file holds objects other than tensors and containers.
    """
    if path.suffix == ".xz":
        with lzma.open(path, "rb") as f:
            state = torch.load(io.BytesIO(f.read()), map_location=device, weights_only=True)
    else:
        state = torch.load(path, map_location=device, weights_only=True)
    if isinstance(state, dict):
        _upgrade_pre_clock(state)
    return state


def git_commit(path: Path | None = None) -> str:
    """The commit of the checkout at `path` (default: the one this package runs from), with
    ``-dirty`` appended when tracked files differ from it, so a run started from uncommitted code
    says so; ``unknown`` outside a git checkout."""
    cwd = path if path is not None else Path(__file__).resolve().parent

    def git(*args: str) -> str:
        out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=True)
        return out.stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no") != ""
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + "-dirty" if dirty else commit


@dataclass
class RunnerConfig:
    """The training loop around the update rules."""

    max_iterations: int = 1500
    """PPO iterations to run (each collects num_steps_per_env x num_envs transitions); a resumed
    run counts the iterations already done, so it stops at the same total."""
    save_interval: int = 50
    """Iterations between checkpoints (the last iteration is always saved): a run killed at any
    moment loses at most this many iterations."""
    keep_checkpoints: int = 3
    """Newest checkpoints kept in the run directory (older ones are deleted; 0 keeps all)."""
    log_dir: Path = field(default_factory=lambda: runs_root() / "policy")
    """Directory of the TensorBoard events, the checkpoints ``model_<iteration>.pt`` and
    ``manifest.json`` (default ``$TGMP_RUNS/policy``, see :func:`runs_root`)."""
    seed: int = 0
    """Seed of Python's and torch's generators (the environment takes its own seed)."""
    device: str = "cpu"
    """Torch device of the networks (``cpu``, ``cuda``)."""
    resume: Path | None = None
    """Checkpoint to resume from, or a run directory to resume from its newest checkpoint
    (networks, normalisers, optimisers, discriminator, learning rate, iteration, environment
    curriculum and random streams, env steps and wall time)."""
    init_from: Path | None = None
    """A checkpoint (or run directory: its newest) whose networks this run starts from: a warm start,
    not a resume (iteration, optimisers, discriminator and environment start fresh; see
    ``ActorCritic.warm_start``: a deployable policy warms a privileged expert). Ignored when the
    run resumes."""
    progress: bool = True
    """Show a tqdm progress bar."""
    torch_threads: int = 0
    """Intra-op threads of torch on the CPU; 0 keeps torch's default."""
    tensorboard: bool = True
    """Write TensorBoard events to log_dir."""


@dataclass
class PolicyConfig:
    """Actor-critic architecture."""

    actor_hidden_dims: tuple[int, ...] = (512, 256, 128)
    """Actor MLP hidden layers (paper: [512, 256, 128])."""
    critic_hidden_dims: tuple[int, ...] = (512, 256, 128)
    """Critic MLP hidden layers (paper: [512, 256, 128])."""
    init_noise_std: float = 1.0
    """Initial action standard deviation."""
    max_noise_std: float | None = None
    """Opt-in cap on each action dimension's standard deviation, held after every update and on
    loading a checkpoint (so it also lowers a resumed run's noise); None: no cap. Against the
    entropy bonus inflating the noise of joints the reward hardly sees (the arms), and the gap
    between the noisy policy that trains and the mean action that is deployed."""
    actor_privileged: bool = False
    """Feed the privileged observations to the actor too (privileged experts only: not deployable)."""
    velocity_estimator: tuple[int, ...] = ()
    """Opt-in, not in the paper: hidden layers of a velocity estimator in the actor (an MLP from
    ``proprio`` to the base's linear velocity, trained by regression on the privileged one with
    `PPOConfig.estimation_coef`; its estimate is an input of the actor MLP and part of the exported
    policy; `tgmp_train.modules.actor_critic`). Empty: none, the paper's actor."""


#: Finished episodes over which episode length and return are averaged (as rsl_rl).
EPISODE_WINDOW: int = 100


class _EpisodeTracker:
    """Running return and length of every robot's episode; means over the last finished ones.

    Per reward term it also averages the finished episodes' sums divided by the maximum episode
    duration, logged as ``episode/reward_<name>`` (legged_gym's ``Episode/rew_<name>``): a
    term's weight times its mean value when a robot tracks for a whole episode, less when it
    falls early, so it rises both with survival and with the quality of the term.
    """

    def __init__(self, num_envs: int, device: torch.device, max_episode_seconds: float) -> None:
        self.returns = torch.zeros(num_envs, device=device)
        self.lengths = torch.zeros(num_envs, device=device)
        self.finished_returns: deque[float] = deque(maxlen=EPISODE_WINDOW)
        self.finished_lengths: deque[float] = deque(maxlen=EPISODE_WINDOW)
        self.finished_terms: dict[str, deque[float]] = {}
        self.max_episode_seconds = max_episode_seconds
        self.count = 0

    def add(self, rewards: torch.Tensor, dones: torch.Tensor, episode_sums: Mapping[str, np.ndarray]) -> None:
        self.returns += rewards
        self.lengths += 1
        ended = dones.nonzero().squeeze(-1)
        if ended.numel():
            self.finished_returns.extend(self.returns[ended].tolist())
            self.finished_lengths.extend(self.lengths[ended].tolist())
            self.count += int(ended.numel())
            self.returns[ended] = 0.0
            self.lengths[ended] = 0.0
        for name, sums in episode_sums.items():
            window = self.finished_terms.setdefault(name, deque(maxlen=EPISODE_WINDOW))
            window.extend((np.asarray(sums, dtype=np.float64) / self.max_episode_seconds).tolist())

    def stats(self) -> dict[str, float]:
        if not self.finished_lengths:
            return {}
        out = {
            "episode/length": float(np.mean(self.finished_lengths)),
            "episode/return": float(np.mean(self.finished_returns)),
            "episode/count": float(self.count),
        }
        for name, window in self.finished_terms.items():
            if window:
                out[f"episode/reward_{name}"] = float(np.mean(window))
        return out


def seed_everything(seed: int) -> torch.Generator:
    """Seeds Python's and torch's global generators (NumPy code takes explicit ``Generator`` seeds).

    Args:
        seed: The seed.

    Returns:
        A CPU torch generator seeded from it (mini-batch shuffles, expert draws).
    """
    random.seed(seed)
    torch.manual_seed(seed)
    return torch.Generator().manual_seed(seed)


def check_observations(where: str, obs: Observations, num_envs: int, num_privileged: int) -> None:
    """Checks shapes and finiteness of a batch of observations.

    Args:
        where: Which call produced it (for the message).
        obs: The observations.
        num_envs: Expected N.
        num_privileged: Expected P.

    Raises:
        ValueError: A tensor has the wrong shape (names it and the expected shape).
        NonFiniteError: A tensor holds NaN or inf (names it).
    """
    expected = {
        "proprio": (num_envs, PROPRIO_DIM),
        "height_scan": (num_envs, SCAN_DIM),
        "privileged": (num_envs, num_privileged),
        "expert_state": (num_envs, EXPERT_STATE_DIM),
    }
    for name, shape in expected.items():
        tensor = getattr(obs, name)
        if tuple(tensor.shape) != shape:
            raise ValueError(
                f"observation '{name}' from {where} has shape {tuple(tensor.shape)}, expected {shape}"
            )
        check_finite(f"observation '{name}' from {where}", tensor)


class OnPolicyRunner:
    """PPO (+ AMP) training of an :class:`ActorCritic` on a :class:`VecEnv`.

    Args:
        env: The environment.
        policy: Architecture.
        ppo: PPO hyperparameters.
        weights: Reward-group weights.
        runner: Loop settings.
        amp: The discriminator and its expert source, or None for no style reward (Baseline RL).
        state_rewards: Runner-side reward terms on s_t+1 (group ``constraint``), by name.
        mirrors: The robot's left/right mirrors, needed when ``ppo.symmetry`` is on.
    """

    def __init__(
        self,
        env: VecEnv,
        policy: PolicyConfig,
        ppo: PPOConfig,
        weights: RewardGroupWeights,
        runner: RunnerConfig,
        amp: AMP | None = None,
        state_rewards: Mapping[str, StateReward] | None = None,
        mirrors: Mirrors | None = None,
    ) -> None:
        self.env = env
        self.cfg = runner
        self.weights = weights
        self.device = torch.device(runner.device)
        self.generator = seed_everything(runner.seed)
        if runner.torch_threads > 0:
            torch.set_num_threads(runner.torch_threads)
        if policy.velocity_estimator and env.num_privileged_obs != tgmp.PRIVILEGED_DIM:
            raise ValueError(
                "--policy.velocity-estimator regresses the privileged base velocity: it needs the "
                f"Kuavo environment's {tgmp.PRIVILEGED_DIM} privileged observations, this environment "
                f"has {env.num_privileged_obs}"
            )
        self.actor_critic = ActorCritic(
            PROPRIO_DIM,
            SCAN_SHAPE,
            env.num_privileged_obs,
            NUM_ACTIONS,
            actor_privileged=policy.actor_privileged,
            actor_hidden_dims=policy.actor_hidden_dims,
            critic_hidden_dims=policy.critic_hidden_dims,
            init_noise_std=policy.init_noise_std,
            max_noise_std=policy.max_noise_std,
            estimator_dims=policy.velocity_estimator,
        ).to(self.device)
        self.ppo = PPO(self.actor_critic, ppo, self.generator, mirrors)
        self.amp = amp
        if amp is not None:
            amp.disc.to(self.device)
        self.state_rewards = dict(state_rewards or {})
        self.storage = RolloutStorage(
            ppo.num_steps_per_env,
            env.num_envs,
            PROPRIO_DIM,
            SCAN_DIM,
            env.num_privileged_obs,
            EXPERT_STATE_DIM,
            NUM_ACTIONS,
            self.device,
        )
        self.iteration = 0
        self.env_steps = 0
        self.wall_time = 0.0
        self.history: list[dict[str, float]] = []
        self.manifest_config: dict[str, Any] = {}
        """The run's whole configuration, written into ``manifest.json`` (set by the builder)."""
        self.git_commit = git_commit()
        """The commit of the code this process runs, read when it starts (the checkout may move on
        under a long run: its manifest names the code that trained, not the checkout at save time)."""
        self._writer: SummaryWriter | None = None
        if runner.resume is not None:
            resume = runner.resume
            if resume.is_dir():
                found = latest_checkpoint(resume)
                if found is None:
                    raise FileNotFoundError(f"--resume {resume}: the directory holds no model_<iteration>.pt")
                resume = found
            self.load(resume)
        elif runner.init_from is not None:
            self.warm_start(runner.init_from)
        # A data-parallel run starts every rank from rank 0's networks (and normalisers).
        distributed.broadcast_parameters(self.actor_critic)
        if amp is not None:
            distributed.broadcast_parameters(amp.disc)

    def _to_device(self, obs: Observations) -> Observations:
        return Observations(
            obs.proprio.to(self.device),
            obs.height_scan.to(self.device),
            obs.privileged.to(self.device),
            obs.expert_state.to(self.device),
        )

    @torch.no_grad()
    def _collect(self, obs: Observations, episodes: _EpisodeTracker) -> tuple[Observations, dict[str, float]]:
        env, ac, storage = self.env, self.actor_critic, self.storage
        gamma = self.ppo.config.gamma
        sums: dict[str, float] = {}
        policy_scores: list[float] = []
        storage.clear()
        for _ in range(storage.num_steps):
            ac.update_normalization(obs.privileged)
            dist = ac.distribution(obs.proprio, obs.height_scan, obs.privileged)
            actions = dist.sample()
            log_probs = dist.log_prob(actions).sum(dim=-1)
            values = ac.evaluate(obs.proprio, obs.height_scan, obs.privileged)
            result = env.step(actions.to(env.device))
            next_obs = self._to_device(result.obs)
            check_observations("env.step", next_obs, env.num_envs, env.num_privileged_obs)
            next_state = result.next_expert_state.to(self.device)
            check_finite("next_expert_state from env.step", next_state)
            dones = result.dones.to(self.device)
            time_outs = result.time_outs.to(self.device)

            rewards = result.reward.to(self.device)
            if not bool(torch.isfinite(rewards).all()):
                bad = sorted(k for k, v in result.log.items() if not math.isfinite(v))
                check_finite(f"reward from env.step (non-finite logged terms: {bad})", rewards)
            if self.amp is not None:
                style, scores = self.amp.reward(obs.expert_state, next_state, obs.height_scan)
                check_finite("style reward r_amp", style)
                rewards = rewards + self.weights.amp * env.reward_scale * style
                sums["reward/amp"] = sums.get("reward/amp", 0.0) + style.mean().item()
                policy_scores.append(scores.mean().item())
            for name, fn in self.state_rewards.items():
                term = self.weights.constraint * env.reward_scale * fn(next_state)
                check_finite(f"constraint reward term '{name}'", term)
                rewards = rewards + term
                sums[f"reward/{name}"] = sums.get(f"reward/{name}", 0.0) + term.mean().item()
            sums["reward/total"] = sums.get("reward/total", 0.0) + rewards.mean().item()
            for key, value in result.log.items():
                sums[key] = sums.get(key, 0.0) + float(value)
            episodes.add(rewards, dones, result.episode_sums)
            rewards = rewards + gamma * values * time_outs.float()
            storage.add(
                proprio=obs.proprio,
                height_scan=obs.height_scan,
                privileged=obs.privileged,
                expert_state=obs.expert_state,
                next_expert_state=next_state,
                actions=actions,
                mean=dist.mean,
                std=dist.stddev,
                log_probs=log_probs,
                values=values,
                rewards=rewards,
                dones=dones,
            )
            obs = next_obs
        last_values = ac.evaluate(obs.proprio, obs.height_scan, obs.privileged)
        storage.compute_returns(last_values, gamma, self.ppo.config.lam)
        steps = storage.num_steps
        stats = {key: value / steps for key, value in sums.items()}
        if policy_scores:
            stats["disc/rollout_policy_score"] = float(np.mean(policy_scores))
        return obs, stats

    def learn(self, num_iterations: int | None = None) -> list[dict[str, float]]:
        """Runs training iterations, logging each and saving checkpoints.

        Args:
            num_iterations: Iterations to run from the current one; when None, up to
                ``RunnerConfig.max_iterations`` in all (a resumed run continues to the same total).

        Returns:
            The logged statistics of every iteration run by this call, in order.

        Raises:
            NonFiniteError: An observation, reward term, loss or gradient went NaN/inf.
        """
        total = max(0, self.cfg.max_iterations - self.iteration) if num_iterations is None else num_iterations
        main = distributed.is_main()
        if self.cfg.tensorboard and self._writer is None and main:
            self._writer = SummaryWriter(log_dir=str(self.cfg.log_dir))
        obs = self._to_device(self.env.reset())
        check_observations("env.reset", obs, self.env.num_envs, self.env.num_privileged_obs)
        episodes = _EpisodeTracker(
            self.env.num_envs, self.device, self.env.max_episode_length * self.env.step_dt
        )
        start = self.iteration
        run: list[dict[str, float]] = []
        shown = self.cfg.progress and main
        bar = tqdm(range(start, start + total), disable=not shown, desc="train", unit="it")
        for it in bar:
            t0 = time.perf_counter()
            self.actor_critic.train()
            obs, stats = self._collect(obs, episodes)
            t1 = time.perf_counter()
            stats.update(self.ppo.update(self.storage, self.amp))
            t2 = time.perf_counter()
            stats.update(episodes.stats())
            steps = self.storage.num_steps * self.env.num_envs * distributed.world_size()
            stats["perf/steps_per_second"] = steps / (t2 - t0)
            stats["perf/collection_time"] = t1 - t0
            stats["perf/learn_time"] = t2 - t1
            self.iteration = it + 1
            self.env_steps += steps
            self.wall_time += t2 - t0
            stats["iteration"] = float(self.iteration)
            stats["perf/env_steps"] = float(self.env_steps)
            stats["perf/wall_time"] = self.wall_time
            run.append(stats)
            self.history.append(stats)
            if self._writer is not None:
                for key, value in stats.items():
                    if key != "iteration":
                        self._writer.add_scalar(key, value, self.env_steps)
            postfix = {"sps": f"{stats['perf/steps_per_second']:.0f}"}
            if "episode/length" in stats:
                postfix["ep_len"] = f"{stats['episode/length']:.0f}"
            bar.set_postfix(postfix)
            if not self.cfg.progress and main:
                # A background run's log gets one line per iteration instead of a progress bar.
                logger.info(
                    "iteration %d, %d env steps, %.0f samples/s, %s",
                    self.iteration,
                    self.env_steps,
                    stats["perf/steps_per_second"],
                    ", ".join(f"{k} {v}" for k, v in postfix.items() if k != "sps") or "no episode ended yet",
                )
            if self.iteration % self.cfg.save_interval == 0 or it == start + total - 1:
                self.save(self.cfg.log_dir / f"model_{self.iteration}.pt")
        if self._writer is not None:
            self._writer.flush()
        return run

    def close(self) -> None:
        """Closes the TensorBoard writer."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def save(self, path: Path) -> None:
        """Writes a checkpoint, then ``manifest.json`` beside it, and prunes old checkpoints.

        The checkpoint is written to a temporary name and renamed, so a kill during the write
        leaves the previous checkpoints intact. In a data-parallel run every rank calls this
        (their environment and random streams are gathered into the checkpoint, each rank's
        under ``rank_streams``) and rank 0 writes.

        Args:
            path: Destination ``.pt`` file (parent directories are created).
        """
        env_state = getattr(self.env, "state_dict", None)
        streams = {
            "env": env_state() if env_state is not None else {},
            "torch_rng": torch.get_rng_state(),
            "generator": self.generator.get_state(),
        }
        rank_streams = distributed.gather_objects(streams)
        if not distributed.is_main():
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        state = {
            "layout": CHECKPOINT_LAYOUT,
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "wall_time": self.wall_time,
            **streams,
            "actor_critic": self.actor_critic.state_dict(),
            "optimizer": self.ppo.optimizer.state_dict(),
            "learning_rate": self.ppo.learning_rate,
            "actor_privileged": self.actor_critic.actor_privileged,
            "num_privileged_obs": self.env.num_privileged_obs,
            "policy_contract": self.env.policy_contract(),
        }
        if distributed.active():
            state["rank_streams"] = rank_streams
        if self.amp is not None:
            state["discriminator"] = self.amp.disc.state_dict()
            state["disc_optimizer"] = self.amp.optimizer.state_dict()
        partial = path.with_name(path.name + ".partial")
        torch.save(state, partial)
        partial.replace(path)
        self._write_manifest(path)
        self._prune(path.parent)

    def _write_manifest(self, checkpoint: Path) -> None:
        last = self.history[-1] if self.history else {}
        manifest = {
            "checkpoint": checkpoint.name,
            "layout": CHECKPOINT_LAYOUT,
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "wall_time_s": self.wall_time,
            "git_commit": self.git_commit,
            "num_envs": self.env.num_envs,
            "world_size": distributed.world_size(),
            "metrics": {k: v for k, v in last.items() if math.isfinite(v)},
            "config": self.manifest_config,
        }
        target = checkpoint.parent / "manifest.json"
        partial = target.with_name(target.name + ".partial")
        partial.write_text(json.dumps(manifest, indent=2, default=str) + "\n")
        partial.replace(target)

    def _prune(self, run_dir: Path) -> None:
        keep = self.cfg.keep_checkpoints
        if keep <= 0:
            return
        found = sorted(
            (int(p.stem.removeprefix("model_")), p)
            for p in run_dir.glob("model_*.pt")
            if p.stem.removeprefix("model_").isdigit()
        )
        for _, old in found[:-keep]:
            old.unlink()

    def warm_start(self, path: Path) -> None:
        """Starts the networks from another run's checkpoint (``RunnerConfig.init_from``).

        Args:
            path: A checkpoint, or a run directory (its newest checkpoint).

        Raises:
            FileNotFoundError: No such checkpoint, or a directory without one.
            ValueError: The checkpoint's actor does not fit this runner's (names the parameter).
        """
        if path.is_dir():
            found = latest_checkpoint(path)
            if found is None:
                raise FileNotFoundError(f"--init-from {path}: the directory holds no model_<iteration>.pt")
            path = found
        state = load_checkpoint(path, self.device)
        fresh = self.actor_critic.warm_start(state["actor_critic"])
        logger.info("warm start from %s (started fresh: %s)", path, ", ".join(fresh) or "nothing")

    def load(self, path: Path) -> None:
        """Restores a checkpoint written by :meth:`save` (networks, optimisers, iteration, steps,
        wall time, and the environment's curriculum and random streams).

        Only tensors and plain containers are read (``weights_only``): a checkpoint that would
        run code is refused.

        Args:
            path: The ``.pt`` file.

        Raises:
            FileNotFoundError: No such file.
            KeyError: The checkpoint lacks the discriminator this runner trains.
            ValueError: The checkpoint predates the gait clock (its optimiser state has the old
                shapes): continue it with ``--runner.init-from`` instead.
        """
        state = load_checkpoint(path, self.device)
        if state.get("pre_clock"):
            raise ValueError(
                f"{path} predates the gait clock in proprio ({PROPRIO_DIM - GAIT_CLOCK_DIM} wide): "
                "it cannot be resumed, start a run from it with --runner.init-from"
            )
        self.actor_critic.load_state_dict(state["actor_critic"])
        # The adaptive schedule's rate is state and continues; a fixed schedule's is the config's
        # (a run switched to `--ppo.schedule fixed --ppo.learning-rate X` trains at X).
        adaptive = self.ppo.config.schedule == "adaptive"
        rate = float(state["learning_rate"]) if adaptive else self.ppo.learning_rate
        self.ppo.load_optimizer(state["optimizer"], rate)
        self.iteration = int(state["iteration"])
        self.env_steps = int(state.get("env_steps", 0))
        self.wall_time = float(state.get("wall_time", 0.0))
        streams: dict | None = state
        if distributed.active():
            ranks = state.get("rank_streams")
            if ranks is not None and len(ranks) == distributed.world_size():
                streams = ranks[distributed.rank()]
            elif distributed.rank() != 0:
                logger.warning(
                    "%s holds no environment streams for rank %d of %d: it keeps its own fresh ones",
                    path,
                    distributed.rank(),
                    distributed.world_size(),
                )
                streams = None
        if streams is not None:
            load_env = getattr(self.env, "load_state_dict", None)
            if load_env is not None and streams.get("env"):
                load_env(streams["env"])
            torch.set_rng_state(streams["torch_rng"].cpu())
            self.generator.set_state(streams["generator"])
        if self.amp is not None:
            if "discriminator" not in state:
                raise KeyError(f"checkpoint {path} holds no discriminator, but this run trains one")
            self.amp.disc.load_state_dict(state["discriminator"])
            self.amp.optimizer.load_state_dict(state["disc_optimizer"])
