"""AMP discriminator, objective, style reward and expert sources (tgmp_train.algorithms.amp)."""

from __future__ import annotations

import pytest
import torch
from tgmp_train.algorithms.amp import (
    AMP,
    AMPConfig,
    DatasetExpertSource,
    DecoderExpertSource,
    gradient_penalty,
    lsgan_loss,
    style_reward,
    total_reward,
)
from tgmp_train.algorithms.checks import NonFiniteError
from tgmp_train.modules.discriminator import Discriminator, EmpiricalNormalization, HeightMapCNN

STATE = 64
SCAN = 63


pytestmark = pytest.mark.usefixtures("single_thread")


def _terrain_states(height_scan: torch.Tensor, sign: float, generator: torch.Generator) -> torch.Tensor:
    """States whose mean is +-1 depending on the terrain: the expert's pairing (sign=1) or the swap."""
    mean = sign * torch.sign(height_scan[:, :1]).expand(-1, STATE)
    return mean + 0.2 * torch.randn(height_scan.shape[0], STATE, generator=generator)


class _TerrainPairedExperts:
    """An expert source whose transitions depend on the height map (a perfect terrain prior)."""

    def __init__(self, generator: torch.Generator) -> None:
        self.generator = generator

    def sample(self, height_scan: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        s = _terrain_states(height_scan, 1.0, self.generator)
        return s, s + 0.05 * torch.randn(s.shape, generator=self.generator)


#: Small widths keep the test fast; the paper's sizes are checked separately below.
SMALL = {"hidden_dims": (64, 64), "scan_embed_dim": 8, "cnn_channels": (4, 4, 4, 4, 4)}


def _train(conditioned: bool, steps: int = 150) -> tuple[AMP, torch.Generator]:
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    disc = Discriminator(STATE, conditioned=conditioned, **SMALL)
    amp = AMP(disc, _TerrainPairedExperts(gen), AMPConfig(learning_rate=1e-3, grad_penalty_weight=1.0))
    for _ in range(steps):
        scan = torch.where(torch.rand(64, 1, generator=gen) < 0.5, -0.1, 0.1).expand(-1, SCAN)
        policy = _terrain_states(scan, -1.0, gen)
        amp.update(policy, policy + 0.05 * torch.randn(policy.shape, generator=gen), scan)
    return amp, gen


def _scores(amp: AMP, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    scan = torch.where(torch.rand(512, 1, generator=gen) < 0.5, -0.1, 0.1).expand(-1, SCAN)
    expert = amp.expert_source.sample(scan)
    policy = _terrain_states(scan, -1.0, gen)
    with torch.no_grad():
        return amp.disc(*expert, scan), amp.disc(policy, policy, scan)


def test_conditioned_discriminator_separates_terrain_mismatched_transitions() -> None:
    # Expert and policy states have the same marginal distribution; only their pairing with the
    # terrain differs. The conditioned discriminator must tell them apart.
    amp, gen = _train(conditioned=True)
    expert, policy = _scores(amp, gen)
    accuracy = 0.5 * ((expert > 0).float().mean() + (policy < 0).float().mean())
    assert accuracy > 0.95, accuracy
    assert expert.mean() > 0.5 and policy.mean() < -0.5, (expert.mean(), policy.mean())
    reward_expert, reward_policy = style_reward(expert), style_reward(policy)
    assert reward_expert.mean() > 0.8 and reward_policy.mean() < 0.3


def test_standard_discriminator_cannot_use_the_terrain() -> None:
    amp, gen = _train(conditioned=False)
    expert, policy = _scores(amp, gen)
    accuracy = 0.5 * ((expert > 0).float().mean() + (policy < 0).float().mean())
    assert accuracy < 0.65, accuracy


def test_gradient_penalty_matches_finite_differences() -> None:
    torch.manual_seed(3)
    disc = Discriminator(STATE, conditioned=True, **SMALL).double()
    disc.normalizer.update(torch.randn(50, STATE, dtype=torch.float64) * 2.0 + 0.5)
    s, s_next = torch.randn(4, STATE, dtype=torch.float64), torch.randn(4, STATE, dtype=torch.float64)
    scan = 0.2 * torch.randn(4, SCAN, dtype=torch.float64)
    penalty, _ = gradient_penalty(disc, s, s_next, scan)

    with torch.no_grad():
        phi = disc.features(s, s_next, scan)
        eps = 1e-6
        eye = torch.eye(phi.shape[1], dtype=torch.float64) * eps
        norms = []
        for row in phi:
            plus = disc.score(row + eye)
            minus = disc.score(row - eye)
            norms.append(((plus - minus) / (2 * eps)).square().sum())
        expected = torch.stack(norms).mean()
    assert penalty.item() == pytest.approx(expected.item(), rel=1e-6)


def test_one_shared_terrain_embedding_gives_the_gradients_of_two_separate_ones() -> None:
    torch.manual_seed(4)
    disc = Discriminator(STATE, conditioned=True, **SMALL).double()
    disc.normalizer.update(torch.randn(50, STATE, dtype=torch.float64))
    s, s_next, e, e_next = (torch.randn(6, STATE, dtype=torch.float64) for _ in range(4))
    scan = 0.2 * torch.randn(6, SCAN, dtype=torch.float64)

    def gradients(shared: bool) -> dict[str, torch.Tensor]:
        disc.zero_grad(set_to_none=True)
        embedding = disc.embed(scan) if shared else None
        penalty, expert_scores = gradient_penalty(disc, e, e_next, scan, embedding)
        policy_scores = disc.score(disc.features(s, s_next, scan, embedding))
        (lsgan_loss(expert_scores, policy_scores) + 5.0 * penalty).backward()
        return {name: p.grad.clone() for name, p in disc.named_parameters()}

    shared, separate = gradients(True), gradients(False)
    assert shared.keys() == separate.keys()
    for name, grad in shared.items():
        torch.testing.assert_close(grad, separate[name], rtol=1e-10, atol=1e-12)
    assert any(name.startswith("terrain_encoder") and grad.abs().sum() > 0 for name, grad in shared.items())


def test_objective_terms() -> None:
    e, p = torch.tensor([1.0, 0.0, 3.0]), torch.tensor([-1.0, 1.0])
    assert lsgan_loss(e, p).item() == pytest.approx((0 + 1 + 4) / 3 + (0 + 4) / 2)
    d = torch.tensor([1.0, -1.0, 3.0, 0.0, -2.0])
    assert torch.allclose(style_reward(d), torch.tensor([1.0, 0.0, 0.0, 0.75, 0.0]))
    groups = {"task": torch.ones(2), "reg": torch.full((2,), -0.5), "amp": torch.tensor([0.0, 1.0])}
    total = total_reward(groups, {"task": 2.0, "reg": 1.0, "amp": 4.0, "foothold": 1.0})
    assert torch.allclose(total, torch.tensor([1.5, 5.5]))
    with pytest.raises(KeyError, match="amp"):
        total_reward(groups, {"task": 1.0, "reg": 1.0})


class _CountingPrior:
    """A prior whose window k holds the value 100 * b + k everywhere (to check the pairs)."""

    horizon = 17

    def __init__(self) -> None:
        self.seen: torch.Tensor | None = None

    def generate(self, height_scan: torch.Tensor) -> torch.Tensor:
        self.seen = height_scan
        b = height_scan.shape[0]
        base = 100.0 * torch.arange(b)[:, None] + torch.arange(self.horizon)[None, :]
        return base[:, :, None].expand(b, self.horizon, STATE).clone()


def test_decoder_source_samples_consecutive_states_inside_each_window() -> None:
    prior = _CountingPrior()
    source = DecoderExpertSource(prior, torch.Generator().manual_seed(0))
    scan = torch.randn(400, SCAN)
    s, s_next = source.sample(scan)
    assert prior.seen is scan
    assert torch.equal(s_next - s, torch.ones_like(s))
    k = s[:, 0] - 100.0 * torch.arange(400)
    assert k.min() >= 0 and k.max() <= prior.horizon - 2
    assert len(torch.unique(k)) == prior.horizon - 1  # every start index gets drawn


def test_dataset_source_never_crosses_sequences() -> None:
    sequences = [torch.full((5, STATE), 10.0 * i) + torch.arange(5.0)[:, None] for i in range(3)]
    source = DatasetExpertSource(
        sequences + [torch.zeros(1, STATE)], generator=torch.Generator().manual_seed(1)
    )
    assert len(source) == 3 * 4
    s, s_next = source.sample(torch.zeros(500, SCAN))
    assert torch.equal(s_next - s, torch.ones_like(s))
    with pytest.raises(ValueError, match="two states"):
        DatasetExpertSource([torch.zeros(1, STATE)])


def test_nan_from_the_expert_source_is_named() -> None:
    class Broken:
        def sample(self, height_scan: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            s = torch.zeros(height_scan.shape[0], STATE)
            s[2, 5] = float("nan")
            return s, s

    amp = AMP(Discriminator(STATE, hidden_dims=(8,), conditioned=False), Broken(), AMPConfig())
    with pytest.raises(NonFiniteError, match=r"expert state s_k .* index \(2, 5\)"):
        amp.update(torch.zeros(4, STATE), torch.zeros(4, STATE), torch.zeros(4, SCAN))


def test_normalizer_matches_batch_statistics() -> None:
    norm = EmpiricalNormalization(3)
    data = torch.randn(1000, 3, dtype=torch.float64) * torch.tensor([1.0, 2.0, 3.0]) + 5.0
    for chunk in data.split(137):
        norm.update(chunk.float())
    assert torch.allclose(norm.mean.double(), data.mean(0), atol=1e-4)
    assert torch.allclose(norm.var.double(), data.var(0, unbiased=False), rtol=1e-4)


def test_discriminator_cnn_has_five_convolutions_and_paper_widths() -> None:
    cnn = HeightMapCNN()
    assert sum(isinstance(m, torch.nn.Conv2d) for m in cnn.modules()) == 5
    disc = Discriminator()
    widths = [m.out_features for m in disc.trunk if isinstance(m, torch.nn.Linear)]
    assert widths == [1024, 512, 256] and disc.head.out_features == 1
    assert disc.feature_dim == 2 * 64 + 64
    assert Discriminator(conditioned=False).feature_dim == 128
