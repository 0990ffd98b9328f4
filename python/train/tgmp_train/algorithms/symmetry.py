"""Left/right mirror symmetry of the Kuavo: the joint map from the URDF and the mirror of every
policy, critic and discriminator input.

Mirroring is the reflection through the robot's sagittal (x-z) plane, y -> -y. A position or a
linear velocity (a polar vector) becomes ``(x, -y, z)``; an angular velocity or a torque (an axial
vector) becomes ``(-x, y, -z)``; a joint takes the value of its mirror partner (``leg_l3`` <->
``leg_r3``) times a sign that says whether the two joints' axes are mirror images (+1) or mirror
images reversed (-1). Both the partner and the sign come from the URDF (:func:`joint_mirror`, the
axes at the zero pose in the base frame), not from a table; ``test_symmetry.py`` checks them against
forward kinematics. Every input of the networks is a signed permutation of itself under the
mirror (:class:`SignedPermutation`), so mirroring a batch is one gather and one multiply.

Uses: PPO batch augmentation (each mini-batch also trains on its mirror image, as in rsl_rl's
symmetry augmentation) and the discriminator (expert and policy transitions mirrored), so that a
gait learnt on one side is learnt on both.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import tgmp
import torch

from tgmp_train.envs.config import POLICY_JOINTS, RobotConfig
from tgmp_train.envs.scene import load_robot_spec

#: Smallest |cos| between a joint's mirrored axis and its partner's axis.
_AXIS_TOLERANCE = 0.999

#: How each privileged term (tgmp ``PRIVILEGED_TERMS``) mirrors.
_PRIVILEGED_RULES: dict[str, str] = {
    "base_lin_vel": "polar",
    "joint_torque": "joints",
    "joint_acc": "joints",
    "feet_vel": "feet_polar",
    "contact_force": "feet_polar",
    "added_mass": "scalar",
    "friction": "scalar",
    "com_offset": "polar",
    "action_delay": "scalar",
    "push_force": "polar",
    "push_torque": "axial",
    "feet_height": "feet_scalar",
    "feet_air_time": "feet_scalar",
}

#: How each actor-frame term (tgmp ``FRAME_TERMS``) mirrors.
_FRAME_RULES: dict[str, str] = {
    "base_ang_vel": "axial",
    "projected_gravity": "polar",
    "joint_pos": "joints",
    "joint_vel": "joints",
    "last_action": "joints",
}


def _partner(name: str) -> str:
    """The mirror partner of a joint name (``leg_l3_joint`` <-> ``leg_r3_joint``)."""
    match = re.match(r"^(.*_)([lr])(\d+_joint)$", name)
    if match is None:
        raise ValueError(f"joint {name!r} has no left/right marker (expected '<prefix>_l<N>_joint')")
    side = "r" if match.group(2) == "l" else "l"
    return f"{match.group(1)}{side}{match.group(3)}"


@dataclass(frozen=True)
class SignedPermutation:
    """``mirror(x)[..., i] = sign[i] * x[..., index[i]]``, an involution.

    Attributes:
        index: (D,) source index of every output entry.
        sign: (D,) +1 or -1.
    """

    index: np.ndarray
    sign: np.ndarray

    def __post_init__(self) -> None:
        n = self.index.shape[0]
        if sorted(self.index.tolist()) != list(range(n)):
            raise ValueError("mirror index is not a permutation")
        if not np.all(np.abs(self.sign) == 1.0):
            raise ValueError("mirror signs must be +1 or -1")
        if not (
            np.array_equal(self.index[self.index], np.arange(n))
            and np.all(self.sign * self.sign[self.index] == 1)
        ):
            raise ValueError("mirror is not an involution (mirroring twice must give the input back)")

    @staticmethod
    def concat(parts: list[SignedPermutation]) -> SignedPermutation:
        """The block-diagonal mirror of consecutive parts."""
        index, sign, offset = [], [], 0
        for part in parts:
            index.append(part.index + offset)
            sign.append(part.sign)
            offset += part.index.shape[0]
        return SignedPermutation(np.concatenate(index), np.concatenate(sign))

    def apply_numpy(self, x: np.ndarray) -> np.ndarray:
        """Mirror of ``x`` (..., D)."""
        return x[..., self.index] * self.sign

    def torch(self, device: torch.device | str = "cpu") -> TorchMirror:
        """The same mirror on torch tensors."""
        return TorchMirror(
            torch.as_tensor(self.index, dtype=torch.long, device=device),
            torch.as_tensor(self.sign, dtype=torch.float32, device=device),
        )


@dataclass(frozen=True)
class TorchMirror:
    """:class:`SignedPermutation` on torch tensors."""

    index: torch.Tensor
    sign: torch.Tensor

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """Mirror of ``x`` (..., D)."""
        return x.index_select(-1, self.index) * self.sign


def _identity(n: int) -> SignedPermutation:
    return SignedPermutation(np.arange(n), np.ones(n))


def _polar() -> SignedPermutation:
    return SignedPermutation(np.arange(3), np.array([1.0, -1.0, 1.0]))


def _axial() -> SignedPermutation:
    return SignedPermutation(np.arange(3), np.array([-1.0, 1.0, -1.0]))


def _swap_feet(per_foot: SignedPermutation) -> SignedPermutation:
    """Two feet (left block, right block) swapped, each block mirrored by ``per_foot``."""
    k = per_foot.index.shape[0]
    index = np.concatenate([per_foot.index + k, per_foot.index])
    return SignedPermutation(index, np.concatenate([per_foot.sign, per_foot.sign]))


def joint_mirror(urdf: Path | None = None) -> SignedPermutation:
    """The mirror of the 26 policy joints, derived from the robot's URDF.

    The partner of each joint is found by name; the sign is the cosine between the joint's axis
    mirrored as an axial vector and its partner's axis, both in the base frame at the zero pose.

    Args:
        urdf: The robot description (the project's Kuavo when None).

    Returns:
        The signed permutation over the policy joints.

    Raises:
        ValueError: A joint has no partner, or a joint's mirrored axis is not parallel to its
            partner's (the model is not left/right symmetric).
    """
    cfg = RobotConfig() if urdf is None else RobotConfig(urdf=urdf)
    model = load_robot_spec(cfg).compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    names = list(POLICY_JOINTS)
    axes = np.array([data.xaxis[model.joint(name).id] for name in names])
    index = np.empty(len(names), dtype=np.int64)
    sign = np.empty(len(names))
    for i, name in enumerate(names):
        partner = _partner(name)
        if partner not in names:
            raise ValueError(f"joint {name!r}: its mirror partner {partner!r} is not a policy joint")
        j = names.index(partner)
        mirrored = axes[i] * np.array([-1.0, 1.0, -1.0])
        cos = float(mirrored @ axes[j])
        if abs(cos) < _AXIS_TOLERANCE:
            raise ValueError(
                f"joint {name!r}: its mirrored axis {mirrored.round(4).tolist()} is not parallel to the "
                f"axis {axes[j].round(4).tolist()} of {partner!r}"
            )
        index[i] = j
        sign[i] = np.sign(cos)
    return SignedPermutation(index, sign)


def _rule_part(rule: str, size: int, joints: SignedPermutation) -> SignedPermutation:
    """The mirror of one term of ``size`` values under ``rule``."""
    if rule == "joints":
        return joints
    if rule == "polar":
        return _polar()
    if rule == "axial":
        return _axial()
    if rule == "scalar":
        return _identity(size)
    if rule == "feet_polar":
        return _swap_feet(_polar())
    if rule == "feet_scalar":
        return _swap_feet(_identity(1))
    raise ValueError(f"unknown mirror rule {rule!r}")


def _by_rules(
    terms: list[tuple[str, int]], rules: dict[str, str], joints: SignedPermutation
) -> SignedPermutation:
    parts = []
    for name, size in terms:
        if name not in rules:
            raise KeyError(f"no mirror rule for the term {name!r}: add one to tgmp_train.algorithms.symmetry")
        part = _rule_part(rules[name], size, joints)
        covered = part.index.shape[0]
        if covered != size:
            rule = rules[name]
            raise ValueError(f"term {name!r} has {size} values, its mirror rule {rule!r} covers {covered}")
        parts.append(part)
    return SignedPermutation.concat(parts)


@dataclass(frozen=True)
class Mirrors:
    """The mirror of every network input and output.

    Attributes:
        actions: (26,) the action a (= joint targets around q0).
        proprio: (425,) ``[O_t, c_t, g_t]``: each of the 5 frames by its terms, the command as
            ``(v_x, -v_y, -w_z)``, the gait clock negated (the mirrored gait is half a period on:
            the right leg does what the left did).
        height_scan: (63,) the 9 x 7 scan reflected along y (the pattern is centred on the base).
        privileged: (P,) the critic's privileged terms by their rules (world-frame vectors are
            reflected in the world's x-z plane, exact for a robot heading along x).
        expert_state: (64,) ``[q, qdot, p_ee]`` with the end effectors (left sole, right sole,
            left hand, right hand) swapped in pairs and reflected.
    """

    actions: SignedPermutation
    proprio: SignedPermutation
    height_scan: SignedPermutation
    privileged: SignedPermutation
    expert_state: SignedPermutation


def kuavo_mirrors(urdf: Path | None = None) -> Mirrors:
    """The mirrors of the Kuavo's inputs from its URDF and the tgmp layout.

    Args:
        urdf: The robot description (the project's Kuavo when None).

    Returns:
        The mirrors.

    Raises:
        KeyError: A layout term has no mirror rule.
    """
    joints = joint_mirror(urdf)
    frame = _by_rules(list(tgmp.FRAME_TERMS), _FRAME_RULES, joints)
    command = SignedPermutation(np.arange(3), np.array([1.0, -1.0, -1.0]))
    clock = SignedPermutation(np.arange(tgmp.GAIT_CLOCK_DIM), -np.ones(tgmp.GAIT_CLOCK_DIM))
    proprio = SignedPermutation.concat([frame] * tgmp.HISTORY_LEN + [command, clock])
    nx, ny = tgmp.SCAN_SHAPE
    grid = np.arange(nx * ny).reshape(nx, ny)[:, ::-1].reshape(-1)
    scan = SignedPermutation(grid.copy(), np.ones(nx * ny))
    privileged = _by_rules([(n, s) for n, s, _, _ in tgmp.PRIVILEGED_TERMS], _PRIVILEGED_RULES, joints)
    hands = _swap_feet(_polar())
    expert = SignedPermutation.concat([joints, joints, _swap_feet(_polar()), hands])
    return Mirrors(
        actions=joints, proprio=proprio, height_scan=scan, privileged=privileged, expert_state=expert
    )


__all__ = ["Mirrors", "SignedPermutation", "TorchMirror", "joint_mirror", "kuavo_mirrors"]
