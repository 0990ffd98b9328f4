"""Named training configurations: the paper's method, its baselines and ablations, the privileged
experts, data collection and export; one tyro-parsable dataclass per entry point.

| method | style reward | discriminator | expert transitions | foothold penalty |
|---|---|---|---|---|
| ``baseline-rl`` | no | - | - | no |
| ``amp`` | yes | standard | dataset, at random | no |
| ``ours`` | yes | terrain-conditioned | T-GMP decoder on each robot's map | yes |
| ``ours-no-cvae`` | yes | terrain-conditioned | dataset, at random | yes |
| ``ours-no-condition`` | yes | standard | T-GMP decoder on each robot's map | yes |
| ``ours-no-foothold`` | yes | terrain-conditioned | T-GMP decoder on each robot's map | no |

The two prior methods (Baseline RL, AMP) are run with the unified reward table of the paper
(task + regularisation), without the foothold penalty that the paper introduces; the ablations
remove one component each from ``ours``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from tgmp_train.algorithms.amp import AMPConfig
from tgmp_train.algorithms.constraints import ArmBalanceConstraint, CoMConstraint
from tgmp_train.algorithms.ppo import PPOConfig
from tgmp_train.envs.config import EnvConfig
from tgmp_train.runners.on_policy import PolicyConfig, RewardGroupWeights, RunnerConfig, runs_root

Method = Literal["baseline-rl", "amp", "ours", "ours-no-cvae", "ours-no-condition", "ours-no-foothold"]
ExpertKind = Literal["none", "decoder", "dataset"]


@dataclass(frozen=True)
class MethodSpec:
    """What a named method switches on.

    Attributes:
        style: Whether a discriminator gives a style reward.
        conditioned: Whether the discriminator is terrain-conditioned.
        experts: Source of the expert transitions (``none`` without style).
        foothold: Whether the foothold penalty is in the reward.
    """

    style: bool
    conditioned: bool
    experts: ExpertKind
    foothold: bool


#: The named configurations of the paper's experiments.
METHODS: dict[str, MethodSpec] = {
    "baseline-rl": MethodSpec(style=False, conditioned=False, experts="none", foothold=False),
    "amp": MethodSpec(style=True, conditioned=False, experts="dataset", foothold=False),
    "ours": MethodSpec(style=True, conditioned=True, experts="decoder", foothold=True),
    "ours-no-cvae": MethodSpec(style=True, conditioned=True, experts="dataset", foothold=True),
    "ours-no-condition": MethodSpec(style=True, conditioned=False, experts="decoder", foothold=True),
    "ours-no-foothold": MethodSpec(style=True, conditioned=True, experts="decoder", foothold=False),
}


@dataclass
class TrainPolicyConfig:
    """``tgmp-train train-policy``: the unified terrain-conditioned policy (or a baseline/ablation)."""

    method: Method = "ours"
    """Named configuration (see the table in tgmp_train.configs)."""
    prior: Path | None = None
    """T-GMP CVAE checkpoint (``train-prior`` output); needed by ours, ours-no-condition, ours-no-foothold."""
    datasets: tuple[Path, ...] = ()
    """State-terrain datasets (``collect`` output); needed by amp and ours-no-cvae."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """Training environment."""
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    """Actor-critic architecture."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyperparameters (the paper's table)."""
    amp: AMPConfig = field(default_factory=AMPConfig)
    """Discriminator training."""
    rewards: RewardGroupWeights = field(default_factory=RewardGroupWeights)
    """Reward-group weights w1..w4 (the method may zero the foothold weight)."""
    runner: RunnerConfig = field(default_factory=lambda: RunnerConfig(log_dir=runs_root() / "policy"))
    """Loop, logging and checkpoints."""

    @property
    def spec(self) -> MethodSpec:
        """The switches of :attr:`method`."""
        return METHODS[self.method]


@dataclass
class TrainExpertConfig:
    """``tgmp-train train-expert``: a privileged expert on one terrain, its motions as the AMP prior."""

    terrain: str = "flat"
    """Terrain kind the expert trains on (docs/specification.md section 4)."""
    motions: tuple[Path, ...] = ()
    """Robot motion files of this terrain (GMR ``.pkl`` / Leju ``.csv``): the AMP prior."""
    com_constraint: bool = False
    """Add the CoM-regulation term (the paper uses it on stairs and slopes)."""
    com: CoMConstraint = field(default_factory=CoMConstraint)
    """CoM-regulation parameters."""
    arm_balance_constraint: bool = False
    """Add the arm-balance term (the paper uses it on gaps and beams)."""
    arm_balance: ArmBalanceConstraint = field(default_factory=ArmBalanceConstraint)
    """Arm-balance parameters."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """Environment (its terrain kinds are replaced by ``terrain``)."""
    policy: PolicyConfig = field(default_factory=lambda: PolicyConfig(actor_privileged=True))
    """Actor-critic architecture (the actor sees the privileged observations)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyperparameters."""
    amp: AMPConfig = field(default_factory=AMPConfig)
    """Discriminator training (standard discriminator: one terrain)."""
    rewards: RewardGroupWeights = field(default_factory=RewardGroupWeights)
    """Reward-group weights."""
    runner: RunnerConfig = field(default_factory=lambda: RunnerConfig(log_dir=runs_root() / "expert"))
    """Loop, logging and checkpoints."""


@dataclass
class CollectConfig:
    """``tgmp-train collect``: roll out a privileged expert and write the state-terrain dataset."""

    checkpoint: Path
    """Expert checkpoint (``train-expert`` output)."""
    output: Path
    """Destination ``.mcap`` dataset."""
    terrain: str = "flat"
    """Terrain kind to roll out on (the expert's)."""
    steps: int = 1500
    """Policy steps per robot (episodes that end are written whole; unfinished ones at the end too)."""
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=16))
    """Environment (its terrain kinds are replaced by ``terrain``; domain randomisation is kept)."""
    device: str = "cpu"
    """Torch device of the policy."""
    seed: int = 0
    """Seed of the environment and of the action noise."""
    stochastic: bool = False
    """Sample actions from the Gaussian policy instead of taking its mean."""


@dataclass
class ExportConfig:
    """``tgmp-train export``: write a trained policy to ONNX with its ``tgmp.contract``."""

    checkpoint: Path
    """Policy checkpoint (``train-policy`` output)."""
    output: Path
    """Destination ``.onnx`` file."""
    verify: bool = True
    """Compare the file with torch through onnxruntime and, when installed, ``tgmp.Policy``."""
