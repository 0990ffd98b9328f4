"""tgmp_train: training, data and evaluation for tgmp.

Subpackages follow the rsl_rl split: ``envs`` (MuJoCo environment and terrains), ``modules``
(networks: actor-critic, discriminator, T-GMP CVAE), ``algorithms`` (PPO, AMP), ``storage``
(rollout buffers), ``runners`` (training loops with logging and checkpoints), ``data`` (motion
loaders, retargeting, the state-terrain dataset) and ``eval`` (metrics and reports).
"""
