"""The actor's opt-in velocity estimator (tgmp_train.modules.actor_critic): trained by regression on
the privileged base velocity only, an input of the actor, warm-started from actors without one,
exported with the actor (checked with onnxruntime) and loaded back for evaluation."""

from __future__ import annotations

from pathlib import Path

import pytest
import tgmp
import torch
from policy_steps import add_policy_step
from tgmp_train.algorithms.ppo import PPO, PPOConfig
from tgmp_train.envs.observations import PRIVILEGED_DIM, privileged_term, scale_privileged
from tgmp_train.modules.actor_critic import ActorCritic
from tgmp_train.runners.protocol import NUM_ACTIONS, PROPRIO_DIM, SCAN_DIM, SCAN_SHAPE
from tgmp_train.storage.rollout import RolloutStorage

DIMS = (PROPRIO_DIM, SCAN_SHAPE, PRIVILEGED_DIM, NUM_ACTIONS)


pytestmark = pytest.mark.usefixtures("single_thread")


def _estimating(**kwargs) -> ActorCritic:
    return ActorCritic(
        *DIMS, actor_hidden_dims=(32,), critic_hidden_dims=(16,), estimator_dims=(32,), **kwargs
    )


def _velocity(proprio: torch.Tensor, mixing: torch.Tensor) -> torch.Tensor:
    """The constructed base velocity (m/s) of an observation: a fixed function of its first entries."""
    return torch.tanh(proprio[:, : mixing.shape[0]] @ mixing)


def _fill(ac: ActorCritic, storage: RolloutStorage, mixing: torch.Tensor, gen: torch.Generator) -> None:
    """Random observations whose privileged base velocity is `_velocity` of them, random rewards."""
    n = storage.num_envs
    storage.clear()
    for _ in range(storage.num_steps):
        proprio = torch.randn(n, PROPRIO_DIM, generator=gen)
        scan = torch.randn(n, SCAN_DIM, generator=gen)
        extras = torch.randn(n, PRIVILEGED_DIM, generator=gen)
        extras[:, :3] = _velocity(proprio, mixing)
        privileged = scale_privileged(extras).float()
        add_policy_step(
            storage, ac, proprio, scan, privileged, lambda a: torch.randn(n, generator=gen), False
        )
    storage.compute_returns(torch.zeros(n), 0.99, 0.95)


def test_privileged_terms_read_back_in_si_units() -> None:
    gen = torch.Generator().manual_seed(0)
    extras = torch.randn(5, PRIVILEGED_DIM, generator=gen, dtype=torch.float64)
    scaled = scale_privileged(extras)
    start = 0
    for name, size, _, _ in tgmp.PRIVILEGED_TERMS:
        torch.testing.assert_close(privileged_term(scaled, name), extras[:, start : start + size])
        start += size
    with pytest.raises(KeyError, match="no privileged term 'speed'"):
        privileged_term(scaled, "speed")
    with pytest.raises(ValueError, match=f"{PRIVILEGED_DIM} wide"):
        privileged_term(scaled[:, :10], "base_lin_vel")


def test_the_estimator_learns_the_velocity_and_only_its_regression_trains_it() -> None:
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    mixing = 0.3 * torch.randn(8, 3, generator=gen)
    storage = RolloutStorage(4, 64, PROPRIO_DIM, SCAN_DIM, PRIVILEGED_DIM, 64, NUM_ACTIONS)

    frozen = _estimating()
    before = {k: v.clone() for k, v in frozen.actor.state_dict().items()}
    ppo = PPO(frozen, PPOConfig(num_steps_per_env=4, estimation_coef=0.0), torch.Generator().manual_seed(0))
    for _ in range(3):
        _fill(frozen, storage, mixing, gen)
        ppo.update(storage)
    for name, value in frozen.actor.state_dict().items():
        if name.startswith("estimator."):
            torch.testing.assert_close(value, before[name], msg=f"the policy loss reached {name}")
    assert not torch.equal(frozen.actor.net[0].weight, before["net.0.weight"]), "the actor itself trains"

    # The estimator has its own rate: it learns while the policy's is tiny.
    ac = _estimating()
    ppo = PPO(
        ac,
        PPOConfig(num_steps_per_env=4, learning_rate=1e-6, schedule="fixed", estimation_learning_rate=3e-3),
        torch.Generator().manual_seed(0),
    )
    losses = []
    for _ in range(30):
        _fill(ac, storage, mixing, gen)
        stats = ppo.update(storage)
        losses.append(stats["loss/estimation"])
    assert losses[-1] < 0.2 * losses[0], losses
    # The estimate is an input of the actor: another estimator gives other actions.
    proprio, scan = torch.randn(4, PROPRIO_DIM, generator=gen), torch.randn(4, SCAN_DIM, generator=gen)
    with torch.no_grad():
        action = ac.act_inference(proprio, scan)
        ac.actor.net[0].weight[:, -3:].fill_(0.5)
        assert not torch.allclose(ac.act_inference(proprio, scan), action)


def test_a_warm_start_from_an_actor_without_estimator_acts_as_the_source() -> None:
    torch.manual_seed(1)
    source = ActorCritic(*DIMS, actor_hidden_dims=(32,), critic_hidden_dims=(16,))
    with torch.no_grad():
        for p in source.parameters():
            p.add_(0.1 * torch.randn_like(p))
    warmed = _estimating()
    fresh = warmed.warm_start(source.state_dict())
    assert sorted(fresh) == sorted(f"actor.estimator.{k}" for k in warmed.actor.estimator.state_dict())
    proprio, scan = torch.randn(8, PROPRIO_DIM), torch.randn(8, SCAN_DIM)
    with torch.no_grad():
        torch.testing.assert_close(warmed.act_inference(proprio, scan), source.act_inference(proprio, scan))
        assert warmed.actor.estimator(proprio).abs().sum() > 0, "the estimator starts at its initialisation"


def test_an_actor_with_an_estimator_exports_and_loads_for_evaluation(tmp_path: Path) -> None:
    from tgmp_train.eval.policies import load_policy
    from tgmp_train.export import export_onnx, verify_export
    from tgmp_train.runners.on_policy import CHECKPOINT_LAYOUT

    torch.manual_seed(2)
    ac = _estimating()
    with torch.no_grad():
        for p in ac.parameters():
            p.add_(0.05 * torch.randn_like(p))
    path = export_onnx(
        ac, dict(tgmp.Policy.contract_template(100.0, 2.0, 0.25)), tmp_path / "estimating.onnx"
    )
    report = verify_export(ac, path, batches=(1, 5))
    assert report.onnxruntime <= 1e-5
    checkpoint = tmp_path / "model_3.pt"
    state = {"actor_critic": ac.state_dict(), "num_privileged_obs": PRIVILEGED_DIM, "actor_privileged": False}
    torch.save(state | {"layout": CHECKPOINT_LAYOUT}, checkpoint)
    policy = load_policy(checkpoint)
    proprio, scan = torch.randn(6, PROPRIO_DIM), torch.randn(6, SCAN_DIM)
    with torch.no_grad():
        torch.testing.assert_close(policy(proprio, scan), ac.act_inference(proprio, scan))


def test_a_restored_optimizer_keeps_the_schedule_s_rate_and_the_configured_estimator_rate() -> None:
    torch.manual_seed(3)
    gen = torch.Generator().manual_seed(3)
    ac = _estimating()
    ppo = PPO(ac, PPOConfig(num_steps_per_env=4), torch.Generator().manual_seed(0))
    storage = RolloutStorage(4, 16, PROPRIO_DIM, SCAN_DIM, PRIVILEGED_DIM, 64, NUM_ACTIONS)
    _fill(ac, storage, torch.zeros(8, 3), gen)
    ppo.update(storage)
    assert [g["lr"] for g in ppo.optimizer.param_groups][1] == 1e-3
    state = ppo.optimizer.state_dict()
    again = PPO(ac, PPOConfig(num_steps_per_env=4, estimation_learning_rate=2e-4), torch.Generator())
    again.load_optimizer(state, 5e-5)
    assert [g["lr"] for g in again.optimizer.param_groups] == [5e-5, 2e-4]
    assert again.learning_rate == 5e-5
    estimator = next(ac.actor.estimator.parameters())
    torch.testing.assert_close(
        again.optimizer.state[estimator]["exp_avg"], ppo.optimizer.state[estimator]["exp_avg"]
    )


def test_a_runner_refuses_an_estimator_without_the_kuavo_privileged_observations(tmp_path: Path) -> None:
    from tgmp_train.runners.on_policy import OnPolicyRunner, PolicyConfig, RewardGroupWeights, RunnerConfig
    from tgmp_train.runners.testing import LinearTrackingEnv

    env = LinearTrackingEnv(num_envs=4, max_episode_length=10)
    policy = PolicyConfig(actor_hidden_dims=(8,), critic_hidden_dims=(8,), velocity_estimator=(8,))
    with pytest.raises(ValueError, match=f"{PRIVILEGED_DIM} privileged observations, this environment has"):
        OnPolicyRunner(
            env, policy, PPOConfig(), RewardGroupWeights(), RunnerConfig(log_dir=tmp_path, progress=False)
        )
