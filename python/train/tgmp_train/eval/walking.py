"""The flat-ground walking milestone: does a policy stay up and track the commands a walker must?

Five fixed commands, each run on its own batch of randomised robots of one environment (domain
randomisation on, pushes off, observation noise on, as the policy was trained) for the whole trial:

| command | [v_x, v_y, w_z] | pass when |
|---|---|---|
| forward | [0.5, 0, 0] | mean abs(v_x - 0.5) <= 0.1 m/s and mean abs(v_y) <= 0.1 m/s |
| backward | [-0.3, 0, 0] | mean abs(v_x + 0.3) <= 0.1 m/s and mean abs(v_y) <= 0.1 m/s |
| turn left / right | [0, 0, +-0.5] | mean abs(w_z -+ 0.5) <= 0.15 rad/s |
| stand | [0, 0, 0] | base drifts at most 0.2 m in the first 10 s |

and for every command at least 95 % of the trials stay up for the whole trial (20 s). Velocities
are base-frame, averaged over each surviving trial after a settling time (2 s). Run:

    python -m tgmp_train.eval.walking --policy runs/walk/model_500.pt --trials 64
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import tyro

from tgmp_train.envs import EnvConfig, KuavoEnv
from tgmp_train.eval.policies import PolicyFn, PrivilegedPolicy, load_policy

#: The milestone's commands, by name.
COMMANDS: dict[str, tuple[float, float, float]] = {
    "forward": (0.5, 0.0, 0.0),
    "backward": (-0.3, 0.0, 0.0),
    "turn_left": (0.0, 0.0, 0.5),
    "turn_right": (0.0, 0.0, -0.5),
    "stand": (0.0, 0.0, 0.0),
}


@dataclass
class WalkingEvalConfig:
    """Which policy, how many trials, and the milestone's thresholds."""

    policy: Path
    """A training checkpoint (``model_<iteration>.pt``) or an exported ONNX policy."""
    trials: int = 64
    """Robots per command."""
    duration: float = 20.0
    """Seconds each trial must stay up."""
    settle: float = 2.0
    """Seconds from the start that the tracking averages skip."""
    stand_window: float = 10.0
    """Seconds over which the standing drift is measured."""
    min_survival: float = 0.95
    """Fraction of trials per command that must stay up."""
    lin_vel_tolerance: float = 0.1
    """Largest mean abs(v_x - v_x^cmd) and mean abs(v_y), m/s."""
    yaw_rate_tolerance: float = 0.15
    """Largest mean abs(w_z - w_z^cmd), rad/s."""
    max_stand_drift: float = 0.2
    """Largest base displacement on a zero command, m."""
    seed: int = 1
    """Seed of the environment (randomisation and noise)."""
    threads: int = 2
    """Physics threads."""
    output: Path | None = None
    """Optional JSON file for the result."""
    assist_level: float = 0.0
    """Level of the training assistant (`EnvConfig.assist`, the run's gains) held through the
    trials; 0, the default, is the milestone's protocol: the policy on its own. Above 0 it measures
    a policy of an assisted run at its curriculum's level (a training diagnostic, not a milestone
    figure)."""
    privileged: bool = False
    """Accept a privileged expert's checkpoint: its actor reads the environment's privileged
    observations (base velocity, contact forces, ...) that a robot does not have, so the figures
    measure the expert (or what the privileged information is worth, a training diagnostic) and
    give no milestone verdict."""
    env_from_run: bool = True
    """Start from the environment of the run that wrote ``policy`` (the ``manifest.json`` beside a
    checkpoint: its gains, action scale, terminations and randomisation), so the policy meets the
    robot it was trained on (a checkpoint without one is refused); ``env`` below applies with
    ``--no-env-from-run`` and for an ONNX policy."""
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=64))
    """Environment (its terrain becomes flat, its pushes off, its episode the trial duration)."""


@dataclass
class CommandResult:
    """One command's figures: the fraction of trials up for the whole duration, the mean time up
    (the duration for a trial that stayed up), velocities averaged over surviving trials, and the
    share of the policy steps after the settling time, while up, with exactly one foot on the
    ground (0 for a robot that never steps; walking gaits spend most of their time there), and the
    signed mean forward velocity (which way a tracking error lies: too slow, too fast, backwards)."""

    survival: float
    mean_time_up: float
    lin_vel_x_error: float
    lin_vel_y: float
    yaw_rate_error: float
    drift: float
    passed: bool
    single_support: float
    lin_vel_x: float


class RunManifestError(ValueError):
    """A checkpoint's training environment cannot be read: no ``manifest.json`` beside it, or one
    whose environment this version cannot build."""


def run_env_config(policy: Path) -> EnvConfig | None:
    """The environment config of the run that wrote a checkpoint, from the ``manifest.json`` beside
    it; None for an ONNX file (its contract carries what the runtime needs).

    Raises:
        RunManifestError: A checkpoint has no manifest beside it (copied alone: its gains, action
            scale and terminations are unknown, and the default environment would give figures
            of another robot), or the manifest is not JSON, or its environment has keys this
            version lacks (an older run). Either way: evaluate it with ``--no-env-from-run`` and
            the run's settings as explicit ``--env.*`` flags.
    """
    if policy.suffix == ".onnx":
        return None
    manifest = policy.parent / "manifest.json"
    if not manifest.is_file():
        raise RunManifestError(
            f"{policy}: no manifest.json beside it, so the environment it was trained in is unknown; "
            "evaluate with --no-env-from-run and the run's settings as --env.* flags"
        )
    try:
        env = json.loads(manifest.read_text())["config"]["env"]
        return EnvConfig.from_dict(env)
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise RunManifestError(f"{manifest}: no readable environment config ({err!r})") from err
    except ValueError as err:
        raise RunManifestError(
            f"{manifest}: {err}; evaluate with --no-env-from-run and the run's settings as --env.* flags"
        ) from err


def policy_env_config(policy: Path | None, env: EnvConfig, from_run: bool, assist_level: float) -> EnvConfig:
    """The environment a policy meets outside training: the one of the run that wrote it (when
    `from_run` and a manifest is beside it) or a copy of `env`, with no reference starts, the
    training assistant held at `assist_level` (0: off) and an ONNX policy's gait clock. Without a
    policy: a copy of `env` with those settings.

    Raises:
        RunManifestError: See `run_env_config`.
    """
    run = run_env_config(policy) if policy is not None and from_run else None
    out = copy.deepcopy(env) if run is None else run
    out.reference_init.fraction = 0.0
    out.assist = dataclasses.replace(out.assist, level=assist_level, level_step=0.0)
    if policy is not None and policy.suffix == ".onnx":
        # An exported policy carries its gait clock's period in its contract.
        from tgmp_train.export import read_contract

        out.gait_period_steps = read_contract(policy).gait_period_steps
    return out


def env_config(cfg: WalkingEvalConfig) -> EnvConfig:
    """The environment of the trials: the policy's (`policy_env_config`) on flat ground, pushes
    off, commands held, one robot per trial and command, and enough flat rows that a robot
    starting in the middle (`start_poses`) and walking any command's speed for the whole trial
    stays `TerminationConfig.terrain_margin` inside the grid."""
    env = policy_env_config(cfg.policy, cfg.env, cfg.env_from_run, cfg.assist_level)
    env.num_envs = cfg.trials * len(COMMANDS)
    env.seed = cfg.seed
    env.sim.nthread = cfg.threads
    env.terrain.kinds = ("flat",)
    env.terrain.curriculum = False
    speed = max(abs(v) for v, _, _ in COMMANDS.values())
    reach = 2.0 * (speed * (cfg.duration + 1.0) + env.termination.terrain_margin + 1.0)
    env.terrain.num_rows = max(env.terrain.num_rows, math.ceil(reach / env.terrain.tile_size))
    env.domain_rand.push_interval = 0.0
    env.commands.resample_time = 1e9
    env.termination.episode_length = cfg.duration + 1.0
    return env


def start_poses(env: KuavoEnv) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every robot at rest at q0 in the middle of the flat grid, facing +x (as much room behind
    it as in front: the backward command walks as far as it can).

    Raises:
        ValueError: The grid holds a tile that is not flat (`env_config` builds a flat one).
    """
    kinds = sorted(set(env.grid.tiles.kinds.tolist()) - {"flat"})
    if kinds:
        raise ValueError(f"the walking trials start on a flat grid; this one also holds {kinds}")
    n = env.num_envs
    (x0, y0, _), (x1, y1, _) = env.grid.terrain.bounds
    base = np.zeros((n, 3))
    base[:, :2] = [0.5 * (x0 + x1), 0.5 * (y0 + y1)]
    base[:, 2] = env.base_pos[:, 2].cpu().numpy()
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return base, quat, np.tile(env.q0.cpu().numpy(), (n, 1))


def evaluate(
    cfg: WalkingEvalConfig, policy: PolicyFn | PrivilegedPolicy | None = None
) -> dict[str, CommandResult]:
    """Runs every command of the milestone, each on its own `cfg.trials` robots of one environment.

    Args:
        cfg: The evaluation settings.
        policy: The policy to run (a :class:`PrivilegedPolicy` gets the privileged observations
            too); ``cfg.policy`` loaded when None (a privileged expert only with ``cfg.privileged``).

    Returns:
        The figures per command name.
    """
    policy = policy or load_policy(cfg.policy, privileged=cfg.privileged)
    env = KuavoEnv(env_config(cfg))
    group = np.repeat(np.arange(len(COMMANDS)), cfg.trials)
    cmd = torch.as_tensor(np.asarray(list(COMMANDS.values()), dtype=np.float64)[group], device=env.sim_device)
    env.commands[:] = cmd
    obs = env.place(np.arange(env.num_envs), *start_poses(env))
    steps = int(round(cfg.duration / env.dt))
    settle = int(round(cfg.settle / env.dt))
    alive = np.ones(env.num_envs, dtype=bool)
    time_up = np.full(env.num_envs, cfg.duration)
    start_xy = env.base_pos[:, :2].cpu().numpy()
    drift = np.zeros(env.num_envs)
    sums = np.zeros((env.num_envs, 3))
    single = np.zeros(env.num_envs)
    counted = np.zeros(env.num_envs)
    for k in range(steps):
        with torch.no_grad():
            if isinstance(policy, PrivilegedPolicy):
                actions = policy(obs.proprio, obs.height_scan, obs.privileged)
            else:
                actions = policy(obs.proprio, obs.height_scan)
        obs, _, terminated, _, _ = env.step(actions)
        fell = alive & terminated.cpu().numpy()
        time_up[fell] = (k + 1) * env.dt
        alive &= ~fell
        env.commands[:] = cmd
        if k * env.dt < cfg.stand_window:
            base_xy = env.base_pos[:, :2].cpu().numpy()
            drift = np.where(alive, np.linalg.norm(base_xy - start_xy, axis=1), drift)
        if k >= settle:
            lin, ang = env.base_lin_vel.cpu().numpy(), env.base_ang_vel.cpu().numpy()
            sums += np.stack([lin[:, 0], lin[:, 1], ang[:, 2]], axis=1)
            single += alive & (env.foot_contact.sum(dim=1) == 1).cpu().numpy()
            counted += alive
    env.close()
    mean = sums / max(steps - settle, 1)
    results = {}
    for g, (name, command) in enumerate(COMMANDS.items()):
        ids = np.flatnonzero((group == g) & alive)
        survival = ids.size / cfg.trials
        in_group = group == g
        up_steps = counted[in_group].sum()
        single_support = float(single[in_group].sum() / up_steps) if up_steps else float("nan")
        mean_up = float(time_up[group == g].mean())
        if ids.size:
            x_mean = float(np.mean(mean[ids, 0]))
            x_err = float(np.mean(np.abs(mean[ids, 0] - command[0])))
            y_abs = float(np.mean(np.abs(mean[ids, 1])))
            yaw_err = float(np.mean(np.abs(mean[ids, 2] - command[2])))
            stand_drift = float(np.max(drift[ids]))
        else:
            x_mean = x_err = y_abs = yaw_err = stand_drift = float("nan")
        passed = survival >= cfg.min_survival
        if name == "stand":
            passed = passed and stand_drift <= cfg.max_stand_drift
        elif command[2] != 0.0:
            passed = passed and yaw_err <= cfg.yaw_rate_tolerance
        else:
            passed = passed and x_err <= cfg.lin_vel_tolerance and y_abs <= cfg.lin_vel_tolerance
        results[name] = CommandResult(
            survival, mean_up, x_err, y_abs, yaw_err, stand_drift, bool(passed), single_support, x_mean
        )
    return results


def execute(cfg: WalkingEvalConfig) -> None:
    """``tgmp-train eval-walking``: prints one line per command and the verdict."""
    results = evaluate(cfg)
    for name, r in results.items():
        print(
            f"{name:10s} up {r.survival:6.1%} (mean {r.mean_time_up:5.2f} s)  "
            f"vx {r.lin_vel_x:+.3f}  |vx-cmd| {r.lin_vel_x_error:.3f}  |vy| {r.lin_vel_y:.3f}  "
            f"|wz-cmd| {r.yaw_rate_error:.3f}  "
            f"drift {r.drift:.3f} m  single support {r.single_support:.1%}  "
            f"{'pass' if r.passed else 'FAIL'}"
        )
    # With the assistant on the robot is helped, and a privileged actor reads what a robot cannot:
    # no milestone verdict.
    judged = cfg.assist_level == 0.0 and not cfg.privileged
    verdict = judged and all(r.passed for r in results.values())
    if cfg.assist_level > 0.0:
        print(f"milestone: not judged (assistant at level {cfg.assist_level})")
    elif cfg.privileged:
        print("milestone: not judged (--privileged: the actor reads privileged observations)")
    else:
        print("milestone:", "passed" if verdict else "not passed")
    if cfg.output is not None:
        cfg.output.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "policy": str(cfg.policy),
            "assist_level": cfg.assist_level,
            "privileged": cfg.privileged,
            "trials": cfg.trials,
            "duration": cfg.duration,
            "seed": cfg.seed,
            "passed": verdict,
            "commands": {
                k: {
                    f: (None if isinstance(x, float) and not np.isfinite(x) else x)
                    for f, x in asdict(v).items()
                }
                for k, v in results.items()
            },
        }
        cfg.output.write_text(json.dumps(payload, indent=2, allow_nan=False) + "\n")


def main() -> None:
    """Command-line entry point."""
    execute(tyro.cli(WalkingEvalConfig))


if __name__ == "__main__":
    main()
