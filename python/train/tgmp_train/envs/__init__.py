"""Environments: the batched MuJoCo Kuavo environment on the paper's terrains (see README.md)."""

from tgmp_train.envs.config import EnvConfig
from tgmp_train.envs.kuavo_env import PRIVILEGED_DIM, EnvObs, KuavoEnv
from tgmp_train.envs.terminations import Outcome

__all__ = ["PRIVILEGED_DIM", "EnvConfig", "EnvObs", "KuavoEnv", "Outcome"]
