"""PPO update, GAE and the rollout buffer (tgmp_train.algorithms.ppo, tgmp_train.storage.rollout)."""

from __future__ import annotations

import numpy as np
import pytest
import tgmp
import torch
from policy_steps import add_policy_step
from tgmp_train.algorithms.amp import AMPConfig
from tgmp_train.algorithms.checks import NonFiniteError, check_finite
from tgmp_train.algorithms.ppo import PPO, PPOConfig, gaussian_kl, mirror_augment
from tgmp_train.algorithms.symmetry import kuavo_mirrors
from tgmp_train.modules.actor_critic import ActorCritic
from tgmp_train.runners.protocol import NUM_ACTIONS, PROPRIO_DIM, SCAN_DIM, SCAN_SHAPE
from tgmp_train.storage.rollout import RolloutStorage
from torch.distributions import Normal, kl_divergence

pytestmark = pytest.mark.usefixtures("single_thread")


def test_gae_matches_the_discounted_sum_of_td_errors() -> None:
    gen = torch.Generator().manual_seed(0)
    steps, envs, gamma, lam = 7, 3, 0.9, 0.8
    storage = RolloutStorage(steps, envs, 2, 1, 1, 1, 1)
    rewards = torch.randn(steps, envs, generator=gen)
    values = torch.randn(steps, envs, generator=gen)
    dones = torch.rand(steps, envs, generator=gen) < 0.3
    last = torch.randn(envs, generator=gen)
    z = torch.zeros(envs, 1)
    for t in range(steps):
        storage.add(
            proprio=torch.zeros(envs, 2),
            height_scan=z,
            privileged=z,
            expert_state=z,
            next_expert_state=z,
            actions=z,
            mean=z,
            std=z,
            log_probs=torch.zeros(envs),
            values=values[t],
            rewards=rewards[t],
            dones=dones[t],
        )
    storage.compute_returns(last, gamma, lam)

    r, v, d = rewards.numpy(), values.numpy(), dones.numpy().astype(float)
    next_v = np.concatenate([v[1:], last.numpy()[None]])
    delta = r + gamma * (1 - d) * next_v - v
    adv = np.zeros_like(r)
    for t in range(steps):  # A_t = sum_l (gamma lam)^l delta_{t+l}, cut after the first done
        factor = 1.0
        for k in range(t, steps):
            adv[t] += factor * delta[k]
            factor *= gamma * lam * (1 - d[k])
    np.testing.assert_allclose(storage.returns.numpy(), adv + v, rtol=1e-5, atol=1e-5)
    normalised = (adv - adv.mean()) / (adv.std(ddof=1) + 1e-8)
    np.testing.assert_allclose(storage.advantages.numpy(), normalised, rtol=1e-4, atol=1e-5)


def test_mini_batches_cover_the_buffer_once_per_epoch() -> None:
    storage = RolloutStorage(4, 6, 1, 1, 1, 1, 1)
    storage.proprio.copy_(torch.arange(24.0).reshape(4, 6, 1))
    batches = list(storage.mini_batches(3, 2, torch.Generator().manual_seed(0)))
    assert len(batches) == 6 and all(b.proprio.shape == (8, 1) for b in batches)
    for epoch in (batches[:3], batches[3:]):
        seen = torch.cat([b.proprio[:, 0] for b in epoch]).sort().values
        assert torch.equal(seen, torch.arange(24.0))
    with pytest.raises(ValueError, match="5 equal"):
        next(storage.mini_batches(5, 1))


def test_gaussian_kl_matches_torch_distributions() -> None:
    gen = torch.Generator().manual_seed(1)
    m0, m1 = torch.randn(5, 4, generator=gen), torch.randn(5, 4, generator=gen)
    s0, s1 = torch.rand(5, 4, generator=gen) + 0.1, torch.rand(5, 4, generator=gen) + 0.1
    expected = kl_divergence(Normal(m0, s0), Normal(m1, s1)).sum(-1)
    assert torch.allclose(gaussian_kl(m0, s0, m1, s1), expected, atol=1e-6)


def test_adaptive_learning_rate_follows_the_kl() -> None:
    ac = ActorCritic(PROPRIO_DIM, SCAN_SHAPE, 2, NUM_ACTIONS, actor_hidden_dims=(8,), critic_hidden_dims=(8,))
    ppo = PPO(ac, PPOConfig())
    ppo._adapt_learning_rate(0.05)  # > 2 x 0.01
    assert ppo.learning_rate == pytest.approx(1e-3 / 1.5)
    ppo._adapt_learning_rate(0.001)  # < 0.01 / 2
    ppo._adapt_learning_rate(0.001)
    assert ppo.learning_rate == pytest.approx(1e-3 * 1.5)
    ppo._adapt_learning_rate(0.01)
    assert ppo.optimizer.param_groups[0]["lr"] == pytest.approx(1e-3 * 1.5)


def test_a_symmetric_update_measures_the_kl_on_the_rollout_rows() -> None:
    """One mini-batch, one epoch: the KL is taken before the only step, so on the rollout's rows it
    is 0; the mirrored rows of an asymmetric policy carry its symmetry gap, which the adaptive
    schedule must not read as a step."""
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    priv = tgmp.PRIVILEGED_DIM
    dims = (PROPRIO_DIM, SCAN_SHAPE, priv, NUM_ACTIONS)
    ac = ActorCritic(*dims, actor_hidden_dims=(32,), critic_hidden_dims=(32,))
    with torch.no_grad():  # an asymmetric policy: random weights everywhere, the output layer too
        for p in ac.actor.parameters():
            p.add_(0.3 * torch.randn(p.shape, generator=gen))
    ppo = PPO(ac, PPOConfig(num_mini_batches=1, num_learning_epochs=1, symmetry=True), gen, kuavo_mirrors())
    steps, n = 2, 16
    storage = RolloutStorage(steps, n, PROPRIO_DIM, SCAN_DIM, priv, 64, NUM_ACTIONS)
    for _ in range(steps):
        proprio, scan = torch.randn(n, PROPRIO_DIM, generator=gen), torch.randn(n, SCAN_DIM, generator=gen)
        privileged = torch.randn(n, priv, generator=gen)
        add_policy_step(
            storage, ac, proprio, scan, privileged, lambda a: torch.randn(n, generator=gen), False
        )
    storage.compute_returns(torch.zeros(n), 0.99, 0.95)
    batch = next(storage.mini_batches(1, 1, torch.Generator().manual_seed(1)))
    mirrored = mirror_augment(batch, ppo._torch_mirrors)
    with torch.no_grad():
        _, kl = ppo.losses(mirrored)
    gap = kl[batch.actions.shape[0] :].mean().item()
    assert gap > 1e-3, "the constructed policy should be visibly asymmetric"
    stats = ppo.update(storage)
    assert stats["policy/kl"] == pytest.approx(0.0, abs=1e-6)


def _best(proprio: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return target[0] + 0.3 * torch.tanh(proprio[:, :NUM_ACTIONS] @ target[1:])


def _bandit_rollout(
    ac: ActorCritic, storage: RolloutStorage, target: torch.Tensor, gen: torch.Generator
) -> float:
    """One-step episodes: reward = -|a - a*(o)|^2 / 26, a*(o) = c + 0.3 tanh(W o) for random o."""
    n = storage.num_envs
    storage.clear()
    for _ in range(storage.num_steps):
        proprio = torch.randn(n, PROPRIO_DIM, generator=gen)
        scan = 0.1 * torch.randn(n, SCAN_DIM, generator=gen)
        priv = torch.zeros(n, 2)
        best = _best(proprio, target)
        add_policy_step(storage, ac, proprio, scan, priv, lambda a, b=best: -(a - b).square().mean(-1), True)
    storage.compute_returns(torch.zeros(n), 0.99, 0.95)
    with torch.no_grad():  # how good the deterministic policy is on fresh observations
        proprio = torch.randn(512, PROPRIO_DIM, generator=gen)
        mean = ac.act_inference(proprio, torch.zeros(512, SCAN_DIM), torch.zeros(512, 2))
        return -(mean - _best(proprio, target)).square().mean().item()


def test_ppo_improves_a_constructed_bandit() -> None:
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    target = 0.6 * torch.randn(1 + NUM_ACTIONS, NUM_ACTIONS, generator=gen) / NUM_ACTIONS**0.5
    target[0] = 0.6 * torch.sign(torch.randn(NUM_ACTIONS, generator=gen))
    ac = ActorCritic(
        PROPRIO_DIM,
        SCAN_SHAPE,
        2,
        NUM_ACTIONS,
        actor_hidden_dims=(64,),
        critic_hidden_dims=(64,),
        init_noise_std=0.5,
    )
    ppo = PPO(ac, PPOConfig(num_steps_per_env=4), torch.Generator().manual_seed(0))
    storage = RolloutStorage(4, 128, PROPRIO_DIM, SCAN_DIM, 2, 64, NUM_ACTIONS)
    scores = []
    for _ in range(25):
        scores.append(_bandit_rollout(ac, storage, target, gen))
        stats = ppo.update(storage)
        assert np.isfinite(list(stats.values())).all()
    # The deterministic policy's error falls to well under half of its initial value.
    assert -scores[-1] < 0.5 * -scores[0], scores
    assert stats["policy/kl"] >= 0.0


def test_the_noise_cap_holds_the_std_against_the_entropy_bonus() -> None:
    """A heavy entropy bonus (against a reward of -|a - a*|^2 / 26) raises the noise: past the cap
    without one, held at it with one; loaded weights with more noise come in capped."""
    gen = torch.Generator().manual_seed(0)
    target = torch.zeros(1 + NUM_ACTIONS, NUM_ACTIONS)
    stds = {}
    for cap in (None, 0.4):
        torch.manual_seed(0)
        dims = (PROPRIO_DIM, SCAN_SHAPE, 2, NUM_ACTIONS, (16,), (16,))
        ac = ActorCritic(*dims, init_noise_std=0.5, max_noise_std=cap)
        assert float(ac.std.detach().max()) == pytest.approx(0.4 if cap else 0.5)
        ppo = PPO(ac, PPOConfig(num_steps_per_env=4, entropy_coef=1.0), torch.Generator().manual_seed(0))
        storage = RolloutStorage(4, 32, PROPRIO_DIM, SCAN_DIM, 2, 64, NUM_ACTIONS)
        for _ in range(3):
            _bandit_rollout(ac, storage, target, gen)
            ppo.update(storage)
        stds[cap] = ac.std.detach().clone()
    assert float(stds[None].min()) > 0.5
    np.testing.assert_allclose(stds[0.4], 0.4, rtol=1e-6)
    capped = ActorCritic(PROPRIO_DIM, SCAN_SHAPE, 2, NUM_ACTIONS, (16,), (16,), max_noise_std=0.3)
    capped.load_state_dict({**capped.state_dict(), "log_std": torch.zeros(NUM_ACTIONS)})
    np.testing.assert_allclose(capped.std.detach(), 0.3, rtol=1e-6)
    warmed = ActorCritic(PROPRIO_DIM, SCAN_SHAPE, 2, NUM_ACTIONS, (16,), (16,), max_noise_std=0.3)
    warmed.warm_start({**capped.state_dict(), "log_std": torch.zeros(NUM_ACTIONS)})
    np.testing.assert_allclose(warmed.std.detach(), 0.3, rtol=1e-6)
    with pytest.raises(ValueError, match="max_noise_std"):
        ActorCritic(PROPRIO_DIM, SCAN_SHAPE, 2, NUM_ACTIONS, max_noise_std=0.0)


class _RecordingAMP:
    """Stands in for `AMP`: records the transitions of every discriminator step."""

    def __init__(self, step_batch: int) -> None:
        self.config = AMPConfig(step_batch=step_batch)
        self.calls: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []

    def update(self, state: torch.Tensor, next_state: torch.Tensor, scan: torch.Tensor) -> dict[str, float]:
        self.calls.append((state.clone(), next_state.clone(), scan.clone()))
        return {"loss": 0.0}


@pytest.mark.parametrize(("step_batch", "rows"), [(0, 32), (8, 8), (100, 32)])
def test_each_discriminator_step_takes_step_batch_transitions_of_its_mini_batch(
    step_batch: int, rows: int
) -> None:
    ac = ActorCritic(PROPRIO_DIM, SCAN_SHAPE, 2, NUM_ACTIONS, actor_hidden_dims=(8,), critic_hidden_dims=(8,))
    storage = RolloutStorage(4, 16, PROPRIO_DIM, SCAN_DIM, 2, 64, NUM_ACTIONS)
    gen = torch.Generator().manual_seed(0)
    for step in range(4):
        ids = (16 * step + torch.arange(16, dtype=torch.float32))[:, None]
        with torch.no_grad():
            proprio, scan, priv = (
                torch.randn(16, PROPRIO_DIM, generator=gen),
                ids.expand(16, SCAN_DIM),
                torch.zeros(16, 2),
            )
            dist = ac.distribution(proprio, scan, priv)
            actions = dist.sample()
            storage.add(
                proprio=proprio,
                height_scan=scan,
                privileged=priv,
                expert_state=ids.expand(16, 64),
                next_expert_state=1000.0 + ids.expand(16, 64),
                actions=actions,
                mean=dist.mean,
                std=dist.stddev,
                log_probs=dist.log_prob(actions).sum(-1),
                values=ac.evaluate(proprio, scan, priv),
                rewards=torch.zeros(16),
                dones=torch.zeros(16, dtype=torch.bool),
            )
    storage.compute_returns(torch.zeros(16), 0.99, 0.95)
    amp = _RecordingAMP(step_batch)
    PPO(ac, PPOConfig(num_mini_batches=2, num_learning_epochs=2), torch.Generator().manual_seed(1)).update(
        storage, amp
    )
    assert len(amp.calls) == 4
    seen = torch.cat([state[:, 0] for state, _, _ in amp.calls])
    for state, next_state, scan in amp.calls:
        assert state.shape == (rows, 64)
        torch.testing.assert_close(next_state, state + 1000.0)  # rows stay whole transitions
        torch.testing.assert_close(scan[:, 0], state[:, 0])
        assert state[:, 0].unique().numel() == rows  # drawn without replacement
    assert seen.unique().numel() > rows  # different mini-batches, different transitions


def test_nan_in_a_loss_is_named() -> None:
    ac = ActorCritic(PROPRIO_DIM, SCAN_SHAPE, 2, NUM_ACTIONS, actor_hidden_dims=(8,), critic_hidden_dims=(8,))
    storage = RolloutStorage(2, 4, PROPRIO_DIM, SCAN_DIM, 2, 64, NUM_ACTIONS)
    storage.step = 2
    storage.std.fill_(1.0)
    storage.returns[1, 2] = float("nan")
    with pytest.raises(NonFiniteError, match="PPO loss term 'value'"):
        PPO(ac, PPOConfig(num_mini_batches=1, num_learning_epochs=1)).update(storage)


def test_check_finite_reports_the_first_bad_entry() -> None:
    x = torch.zeros(3, 4)
    x[1, 2] = float("inf")
    x[2, 0] = float("nan")
    with pytest.raises(
        NonFiniteError, match=r"reward term 'x' is not finite in 2 of 12 entries \(first at index \(1, 2\)"
    ):
        check_finite("reward term 'x'", x)
