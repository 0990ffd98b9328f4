"""Left/right mirror symmetry: the joint map from the URDF against forward kinematics, and every
mirrored network input against the environment's own observation of the mirrored robot."""

from __future__ import annotations

import re

import numpy as np
import pytest
import tgmp
import torch
from tgmp_train.algorithms.ppo import mirror_augment
from tgmp_train.algorithms.symmetry import SignedPermutation, joint_mirror, kuavo_mirrors
from tgmp_train.envs import EnvConfig, KuavoEnv
from tgmp_train.envs.config import POLICY_JOINTS, DomainRandConfig, RobotConfig, TerrainConfig
from tgmp_train.storage.rollout import MiniBatch

REFLECT = np.array([1.0, -1.0, 1.0])


@pytest.fixture(scope="module")
def mirrors():
    return kuavo_mirrors()


def _partner_link(name: str) -> str | None:
    match = re.match(r"^(.*_)([lr])(\d+_link)$", name)
    if match is None:
        return None
    return f"{match.group(1)}{'r' if match.group(2) == 'l' else 'l'}{match.group(3)}"


def test_mirrored_joint_angles_mirror_every_link_in_forward_kinematics() -> None:
    """FK (tgmp, Rust) of the mirrored pose puts each link where its partner's reflection is."""
    mirror = joint_mirror()
    robot = tgmp.RobotModel.from_urdf(str(RobotConfig().urdf))
    order = [robot.joint_names.index(j) for j in POLICY_JOINTS]
    limits = robot.joint_limits[order]
    rng = np.random.default_rng(0)
    q = rng.uniform(0.3 * limits[:, 0], 0.3 * limits[:, 1], size=(16, 26))
    full = np.zeros((16, robot.dof))
    full_mirrored = np.zeros((16, robot.dof))
    full[:, order] = q
    full_mirrored[:, order] = mirror.apply_numpy(q)
    poses, poses_mirrored = robot.forward_kinematics(full), robot.forward_kinematics(full_mirrored)
    links = list(robot.link_names)
    pairs = [(i, links.index(p)) for i, name in enumerate(links) if (p := _partner_link(name)) in links]
    assert len(pairs) >= 26, "every leg and arm link has a partner"
    for i, j in pairs:
        # The model is symmetric to about a millimetre (measured: 1.1 mm at most over these poses,
        # the legs' mounting differs slightly); a wrong partner or sign moves links by centimetres.
        np.testing.assert_allclose(poses_mirrored[:, j, :3], poses[:, i, :3] * REFLECT, atol=2e-3)


def test_the_joint_mirror_pairs_sides_and_flips_roll_and_yaw() -> None:
    mirror = joint_mirror()
    names = list(POLICY_JOINTS)
    assert names[mirror.index[0]] == "leg_r1_joint" and names[mirror.index[19]] == "zarm_l1_joint"
    legs = mirror.sign[:6]
    # Hip roll and yaw, ankle roll flip; hip pitch, knee and ankle pitch keep their sign.
    assert legs[[0, 1, 5]].tolist() == [-1.0, -1.0, -1.0] and legs[[2, 3, 4]].tolist() == [1.0, 1.0, 1.0]


def test_the_default_pose_is_its_own_mirror_image() -> None:
    q0 = np.asarray(tgmp.DEFAULT_Q0)
    np.testing.assert_array_equal(joint_mirror().apply_numpy(q0), q0)


def test_a_signed_permutation_must_be_an_involution() -> None:
    with pytest.raises(ValueError, match="involution"):
        SignedPermutation(np.array([1, 2, 0]), np.ones(3))
    with pytest.raises(ValueError, match="permutation"):
        SignedPermutation(np.array([0, 0]), np.ones(2))


def test_every_mirror_applied_twice_is_the_identity(mirrors) -> None:
    rng = np.random.default_rng(1)
    for name in ("actions", "proprio", "height_scan", "privileged", "expert_state"):
        mirror = getattr(mirrors, name)
        x = rng.normal(size=(3, mirror.index.shape[0]))
        np.testing.assert_array_equal(mirror.apply_numpy(mirror.apply_numpy(x)), x)


def test_the_mirrored_gait_clock_is_the_clock_half_a_cycle_on(mirrors) -> None:
    """Mirroring swaps the legs, and the right leg runs half a cycle after the left: the mirror of
    the builder's clock at phase p is its clock at p + 0.5."""
    period = 40
    rest = {
        "base_ang_vel": np.zeros((1, 3)),
        "projected_gravity": np.array([[0.0, 0.0, -1.0]]),
        "q": np.zeros((1, 26)),
        "qdot": np.zeros((1, 26)),
        "last_action": np.zeros((1, 26)),
    }
    clocks = []
    for ticks in (7, 7 + period // 2):
        builder = tgmp.ObservationBuilder(1, gait_period_steps=period)
        builder.reset([0], **rest)
        for _ in range(ticks):
            builder.push(**rest)
        clocks.append(builder.proprio(np.zeros((1, 3)))[0])
    mirrored = mirrors.proprio.apply_numpy(clocks[0])
    np.testing.assert_allclose(mirrored[-2:], clocks[1][-2:], atol=1e-12)
    assert np.abs(clocks[0][-2:]).max() > 0.5


def test_the_environment_observes_the_mirrored_robot_as_the_mirrored_observation(mirrors) -> None:
    """Two robots at rest, the second in the mirror image of the first's pose: the environment's
    own observations of the second equal the mirrors of the first's."""
    cfg = EnvConfig(
        num_envs=2, terrain=TerrainConfig(kinds=("flat",)), domain_rand=DomainRandConfig(enabled=False)
    )
    cfg.sim.nthread = 1
    env = KuavoEnv(cfg)
    rng = np.random.default_rng(2)
    limits = env.layout.joint_limits
    q = np.clip(env.q0.numpy() + rng.uniform(-0.2, 0.2, size=26), limits[:, 0], limits[:, 1])
    roll = 0.05
    quat = np.array(
        [[np.cos(roll / 2), np.sin(roll / 2), 0.0, 0.0], [np.cos(roll / 2), -np.sin(roll / 2), 0.0, 0.0]]
    )
    base = np.array([[0.0, 0.0, 1.2], [0.0, 0.0, 1.2]])
    base[:, :2] = env.spawn_xy.numpy()
    env.commands[1] = env.commands[0] * torch.tensor([1.0, -1.0, -1.0], dtype=torch.float64)
    obs = env.place(np.array([0, 1]), base, quat, np.stack([q, mirrors.actions.apply_numpy(q)]))
    proprio = obs.proprio.numpy().astype(np.float64)
    np.testing.assert_allclose(proprio[1], mirrors.proprio.apply_numpy(proprio[0]), atol=1e-5)
    expert = obs.expert_state.numpy().astype(np.float64)
    np.testing.assert_allclose(
        expert[1], mirrors.expert_state.apply_numpy(expert[0]), atol=2e-3
    )  # the model, above
    privileged = obs.critic[:, -tgmp.PRIVILEGED_DIM :].numpy().astype(np.float64)
    np.testing.assert_allclose(privileged[1], mirrors.privileged.apply_numpy(privileged[0]), atol=1e-3)
    scan = obs.height_scan.numpy().astype(np.float64)
    np.testing.assert_allclose(scan[1], mirrors.height_scan.apply_numpy(scan[0]), atol=1e-5)
    env.close()


def test_an_augmented_mini_batch_is_the_batch_then_its_mirror(mirrors) -> None:
    torch_mirrors = {name: getattr(mirrors, name).torch() for name in mirrors.__dataclass_fields__}
    g = torch.Generator().manual_seed(0)
    b = 4

    def r(*shape: int) -> torch.Tensor:
        return torch.randn(*shape, generator=g)

    batch = MiniBatch(
        proprio=r(b, 425), height_scan=r(b, 63), privileged=r(b, tgmp.PRIVILEGED_DIM), actions=r(b, 26),
        old_log_probs=r(b), old_mean=r(b, 26), old_std=r(b, 26).abs(), old_values=r(b), returns=r(b),
        advantages=r(b), expert_state=r(b, 64), next_expert_state=r(b, 64),
    )  # fmt: skip
    out = mirror_augment(batch, torch_mirrors)
    assert out.proprio.shape == (2 * b, 425)
    assert torch.equal(out.proprio[:b], batch.proprio)
    assert torch.equal(out.actions[b:], torch_mirrors["actions"](batch.actions))
    assert bool((out.old_std > 0).all()), "standard deviations are permuted, never negated"
    assert torch.equal(out.advantages[b:], batch.advantages)
