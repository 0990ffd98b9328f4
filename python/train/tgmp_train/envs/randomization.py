"""Domain randomisation of model parameters: a few MjModel variants shared by the robots.

Mass, centre of mass and friction are model fields, so each distinct draw is a copy of the scene
model (`mujoco.rollout` takes one model per robot). `make_variants` draws `K` variants once; a robot
is given a random variant at every reset, so over an episode stream each robot sees all `K`.
Variant 0 is always the nominal robot.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from tgmp_train.envs.config import DomainRandConfig
from tgmp_train.envs.scene import SceneLayout

VARIANT_FIELDS = ("body_mass", "body_ipos", "geom_friction", "actuator_gainprm", "actuator_biasprm")
"""The `MjModel` fields in which the variants of `make_variants` differ (`set_policy_gains` writes
the last two); a backend that batches variants per world batches these."""


@dataclass(frozen=True)
class Variants:
    """The model variants and what was drawn for each.

    Attributes:
        models: K models (index = variant id).
        mass: (K,) total robot mass, kg.
        added_mass: (K,) mass added to the base link, kg (0 for the nominal variant).
        friction: (K,) ground friction coefficient.
        com_offset: (K, 3) offset added to the base link's centre of mass, base frame, m.
        kp_scale: (K,) factor on the policy joints' PD stiffness.
        kd_scale: (K,) factor on the policy joints' PD damping.
    """

    models: list[mujoco.MjModel]
    mass: np.ndarray
    added_mass: np.ndarray
    friction: np.ndarray
    com_offset: np.ndarray
    kp_scale: np.ndarray
    kd_scale: np.ndarray


def make_variants(
    model: mujoco.MjModel,
    layout: SceneLayout,
    cfg: DomainRandConfig,
    count: int,
    nominal_friction: float,
    rng: np.random.Generator,
) -> Variants:
    """Draw `count` variants of `model` (one, the nominal model, when randomisation is off).

    Args:
        model: The compiled scene.
        layout: Where the base body and the geoms are.
        cfg: Ranges of added base mass, friction, CoM offset and PD gain factors.
        count: K, the number of variants wanted.
        nominal_friction: Friction of the nominal variant.
        rng: Source of the draws.

    Returns:
        The variants.
    """
    count = count if cfg.enabled else 1
    added = rng.uniform(*cfg.added_mass, size=count)
    friction = rng.uniform(*cfg.friction, size=count)
    com = rng.uniform(*cfg.com_offset, size=(count, 3))
    kp_scale = rng.uniform(*cfg.kp_scale, size=count)
    kd_scale = rng.uniform(*cfg.kd_scale, size=count)
    added[0], friction[0], com[0], kp_scale[0], kd_scale[0] = 0.0, nominal_friction, 0.0, 1.0, 1.0
    base = layout.base_body
    robot_mass = float(model.body_subtreemass[base])
    models = []
    for k in range(count):
        variant = copy.copy(model)
        variant.body_mass[base] += added[k]
        variant.body_ipos[base] += com[k]
        variant.geom_friction[layout.terrain_geoms, 0] = friction[k]
        variant.geom_friction[layout.robot_geoms, 0] = friction[k]
        models.append(variant)
    variants = Variants(
        models=models,
        mass=robot_mass + added,
        added_mass=added,
        friction=friction,
        com_offset=com,
        kp_scale=kp_scale,
        kd_scale=kd_scale,
    )
    policy = layout.policy_actuators
    set_policy_gains(
        variants, policy, model.actuator_gainprm[policy, 0].copy(), -model.actuator_biasprm[policy, 2]
    )
    return variants


def set_policy_gains(variants: Variants, actuators: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> None:
    """Sets the policy joints' PD gains of every variant to ``kp``, ``kd`` ((26,) each) times the
    variant's randomised factors.

    Args:
        variants: The model variants (edited in place).
        actuators: (26,) actuator ids of the policy joints' position actuators.
        kp: Stiffness, Nm/rad.
        kd: Damping, Nm s/rad.
    """
    for model, kp_scale, kd_scale in zip(variants.models, variants.kp_scale, variants.kd_scale, strict=True):
        # Position actuators: force = kp ctrl - kp q - kd qdot (gainprm[0], biasprm[1], biasprm[2]).
        model.actuator_gainprm[actuators, 0] = kp * kp_scale
        model.actuator_biasprm[actuators, 1] = -kp * kp_scale
        model.actuator_biasprm[actuators, 2] = -kd * kd_scale
