"""Runs evaluation trials of a policy in an environment's evaluation mode and records them.

The environment is seen through :class:`EvaluationEnv`: N robots, each on a fixed evaluation terrain,
each starting a new trial whenever its previous one ends, with the outcome name of a trial reported on
the step it ends. :class:`KuavoEvaluationEnv` adapts the MuJoCo ``KuavoEnv`` (built with
``evaluation=True``: one row of the evaluation tiles, the paper's seven and flat ground) to it.
:func:`run_trials` steps all robots together until every terrain has the requested number of trials,
counts each robot's trials for its terrain in start order, keeps the first ``record_trials`` trials per
terrain step by step (joint positions, torques, accelerations) and the outcome of every trial.

Steps are recorded from the state at the end of each step, before any reset: the environment reports
the last state of a trial on the step that ends it (``KuavoEnv``'s ``info["final_joint_*"]``), so a
recorded trial holds every one of its steps, the ending one included.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
import torch
from tqdm.auto import tqdm

from tgmp_train.eval.errors import EvalError, EvalInputError
from tgmp_train.eval.policies import PolicyFn
from tgmp_train.eval.rollouts import TerrainRollouts
from tgmp_train.eval.success import RUNNING

FloatArray = npt.NDArray[np.float64]


class EvalObservations(Protocol):
    """The observations a policy needs (``KuavoEnv``'s ``EnvObs``)."""

    @property
    def proprio(self) -> torch.Tensor:
        """``[O_t, c_t, g_t]``, shape (N, 425)."""
        ...

    height_scan: torch.Tensor
    """Flattened 9 x 7 scan, shape (N, 63)."""


@dataclass
class EvalStep:
    """What one step of the evaluation environment reports.

    Attributes:
        obs: Observations for the next action (of the new trial for robots that were reset).
        outcome: Per robot, ``"running"`` or the outcome name of the trial that ended in this step,
            shape (N,), str.
        joint_pos: Joint positions at the end of the step, before any reset, shape (N, 26), rad: for a
            robot whose trial ended in this step, the last state of that trial.
        joint_torque: Joint torques applied during the step, shape (N, 26), N m (same: before any reset).
        joint_acc: Joint accelerations over the step, shape (N, 26), rad/s^2 (same: before any reset).
    """

    obs: EvalObservations
    outcome: npt.NDArray[np.str_]
    joint_pos: FloatArray
    joint_torque: FloatArray
    joint_acc: FloatArray


class EvaluationEnv(Protocol):
    """What the evaluation needs from an environment in evaluation mode.

    Attributes:
        num_envs: N robots.
        dt: Policy step, seconds.
        time_limit: Seconds a trial may last.
        robot_terrains: Terrain kind of each robot, shape (N,), str; fixed for the whole run.
    """

    num_envs: int
    dt: float
    time_limit: float
    robot_terrains: npt.NDArray[np.str_]

    def reset(self) -> EvalObservations:
        """Starts a trial on every robot."""
        ...

    def step(self, actions: torch.Tensor) -> EvalStep:
        """One policy step; robots whose trial ends start a new one."""
        ...


class KuavoEvaluationEnv:
    """Adapts ``tgmp_train.envs.kuavo_env.KuavoEnv`` in evaluation mode to :class:`EvaluationEnv`.

    Robot ``i`` stays on tile ``env.tile[i]``; the environment reports the ``Outcome`` code of a trial in
    ``info["outcome"]`` on the step it ends (``RUNNING`` otherwise) and resets the robot in that step, to
    a randomised start (``EvalConfig``); the joint state of the step before that reset comes from
    ``info["final_joint_pos"]``, ``info["final_joint_torque"]`` and ``info["final_joint_acc"]``.

    Args:
        env: A ``KuavoEnv`` built with ``evaluation=True``.

    Raises:
        EvalInputError: The environment is not in evaluation mode.
    """

    def __init__(self, env: Any) -> None:
        from tgmp_train.envs.terminations import Outcome  # the environment package needs tgmp

        if not getattr(env, "evaluation", False):
            raise EvalInputError("the environment must be built with evaluation=True")
        self.env = env
        self._names = np.array([o.name.lower() for o in sorted(Outcome, key=int)])
        if [int(o) for o in sorted(Outcome, key=int)] != list(range(len(self._names))):
            raise EvalError("the environment's Outcome codes are not 0 .. n-1")
        self.num_envs = int(env.num_envs)
        self.dt = float(env.dt)
        self.time_limit = float(env.cfg.evaluation.time_limit)
        self.robot_terrains = np.asarray(env.grid.tiles.kinds)[env.tile.cpu().numpy()]

    def reset(self) -> EvalObservations:
        """Starts a trial on every robot."""
        return self.env.reset()

    def close(self) -> None:
        """Releases the environment's physics threads."""
        self.env.close()

    def step(self, actions: torch.Tensor) -> EvalStep:
        """One policy step of every robot."""
        obs, _, _, _, info = self.env.step(actions)
        codes = info["outcome"].cpu().numpy()
        return EvalStep(
            obs,
            self._names[codes],
            info["final_joint_pos"].cpu().numpy(),
            info["final_joint_torque"].cpu().numpy(),
            info["final_joint_acc"].cpu().numpy(),
        )


#: Steps a trial may run past the time limit before the environment is considered broken.
_STEP_SLACK: int = 2


def run_trials(
    env: EvaluationEnv,
    policy: PolicyFn,
    trials_per_terrain: int,
    record_trials: int,
    kinds: tuple[str, ...] | None = None,
    progress: bool = True,
    description: str = "trials",
) -> dict[str, TerrainRollouts]:
    """Runs ``trials_per_terrain`` trials on every evaluation terrain and records them.

    Args:
        env: The environment in evaluation mode (already reset or not: it is reset here).
        policy: The policy.
        trials_per_terrain: Trials per terrain (> 0).
        record_trials: Trials per terrain whose steps are kept (1 to ``trials_per_terrain``).
        kinds: Terrains to evaluate; every kind with a robot on it when None.
        progress: Show a tqdm bar over finished trials.
        description: Label of the progress bar.

    Returns:
        Terrain kind -> its trials.

    Raises:
        EvalInputError: Bad counts, or a requested kind with no robot on it.
        EvalError: A trial runs past the time limit without an outcome (the environment is broken).
    """
    if trials_per_terrain <= 0 or not 1 <= record_trials <= trials_per_terrain:
        raise EvalInputError(
            f"need trials_per_terrain > 0 and 1 <= record_trials <= trials_per_terrain, got "
            f"{trials_per_terrain} and {record_trials}"
        )
    obs = env.reset()
    n = env.num_envs
    robot_kind = np.asarray(env.robot_terrains)
    wanted = tuple(dict.fromkeys(robot_kind.tolist())) if kinds is None else tuple(kinds)
    missing = [k for k in wanted if not np.any(robot_kind == k)]
    if missing:
        raise EvalInputError(f"no robot stands on the evaluation terrains {missing}")
    horizon = int(np.ceil(env.time_limit / env.dt)) + _STEP_SLACK
    started = dict.fromkeys(wanted, 0)
    outcomes: dict[str, list[str]] = {k: [] for k in wanted}
    recorded: dict[str, list[tuple[int, FloatArray, FloatArray, FloatArray]]] = {k: [] for k in wanted}
    # Per robot: index of its current trial within its terrain (-1: not counted), steps so far.
    trial_index = np.full(n, -1, dtype=np.int64)
    steps = np.zeros(n, dtype=np.int64)
    buffers = {name: np.zeros((n, horizon, 26), dtype=np.float32) for name in ("q", "tau", "qdd")}

    def start(ids: npt.NDArray[np.int64]) -> None:
        for i in ids:
            kind = robot_kind[i]
            if kind in started and started[kind] < trials_per_terrain:
                trial_index[i] = started[kind]
                started[kind] += 1
            else:
                trial_index[i] = -1
        steps[ids] = 0

    start(np.arange(n))
    total = trials_per_terrain * len(wanted)
    bar = tqdm(total=total, desc=description, disable=not progress, leave=False)
    try:
        while np.any(trial_index >= 0):
            with torch.no_grad():
                actions = policy(obs.proprio, obs.height_scan)
            result = env.step(actions)
            obs = result.obs
            outcome = np.asarray(result.outcome)
            ended = outcome != RUNNING
            ids = np.flatnonzero(trial_index >= 0)
            if ids.size:
                if np.any(steps[ids] >= horizon):
                    raise EvalError(
                        f"a trial ran {horizon} steps without an outcome (time limit {env.time_limit} s)"
                    )
                for name, source in (
                    ("q", result.joint_pos),
                    ("tau", result.joint_torque),
                    ("qdd", result.joint_acc),
                ):
                    buffers[name][ids, steps[ids]] = np.asarray(source)[ids]
                steps[ids] += 1
            done = np.flatnonzero(ended & (trial_index >= 0))
            for i in done:
                kind = robot_kind[i]
                outcomes[kind].append(str(outcome[i]))
                if trial_index[i] < record_trials:
                    t = int(steps[i])
                    recorded[kind].append(
                        (
                            int(trial_index[i]),
                            buffers["q"][i, :t].copy(),
                            buffers["tau"][i, :t].copy(),
                            buffers["qdd"][i, :t].copy(),
                        )
                    )
            bar.update(done.size)
            start(np.flatnonzero(ended))
    finally:
        bar.close()
    return {kind: _pack(env.dt, outcomes[kind], recorded[kind]) for kind in wanted}


def _pack(
    dt: float, outcomes: list[str], recorded: list[tuple[int, FloatArray, FloatArray, FloatArray]]
) -> TerrainRollouts:
    recorded = sorted(recorded, key=lambda r: r[0])
    lengths = np.array([r[1].shape[0] for r in recorded], dtype=np.int64)
    width = max(1, int(lengths.max()))
    fields = []
    for column in (1, 2, 3):
        padded = np.zeros((len(recorded), width, 26))
        for row, entry in enumerate(recorded):
            padded[row, : lengths[row]] = entry[column]
        fields.append(padded)
    return TerrainRollouts(dt, np.array(outcomes, dtype=np.str_), lengths, *fields)
