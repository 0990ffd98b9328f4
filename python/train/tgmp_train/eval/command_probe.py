"""How a walking policy answers its velocity command: a diagnostic for the walking campaign.

Three probes on the robots of `tgmp_train.eval.walking` (the run's environment, flat, pushes off,
every robot at rest at q0 facing +x):

- **sweep**: the mean forward velocity (after the settling time) on each of a list of held forward
  commands: the policy's command-to-speed response, with the share of the policy steps (after the
  settling time) that end with a leg joint at its torque limit (whether the gains and limits, not
  the policy, bound the answer) and where the feet land, ahead of their q0 place in the heading
  frame (Raibert's placement puts them half a stance duration times the speed ahead: behind on a
  backward command);
- **counterfactual**: half the robots are commanded `command`, the other half are commanded the
  same but their policy input shows `seen` instead; every reward term is summed over the trial for
  both halves. A half that shows `seen` and collects more reward than the honest half means the
  reward prefers what `seen` makes the policy do (a policy stuck below its command is then an
  optimisation problem, not a reward problem).

- **reference starts** (`--starts MOTION...`): every robot starts in a walking frame of the motions,
  as it is or played backwards (`ReferenceInitConfig.time_reversed`), and is commanded to walk on
  at the frame's speed; per direction, the share that stays up and the mean forward velocity over
  the windows 0-1 s, 1-3 s and 3 s to the end: whether the policy walks on from a gait it is put
  in, or brakes out of it.

`--noise` adds the checkpoint's own Gaussian action noise (its ``log_std``), so the probe sees the
stochastic policy that trains instead of the mean action that is deployed. Run:

    python -m tgmp_train.eval.command_probe --policy runs/walk/model_500.pt --seen 1.0 --noise
    python -m tgmp_train.eval.command_probe --policy runs/walk/model_500.pt --sweep --starts walk.pkl
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tgmp
import torch
import tyro

from tgmp_train.envs import EnvConfig, EnvObs, KuavoEnv
from tgmp_train.envs.config import ReferenceInitConfig
from tgmp_train.eval import walking
from tgmp_train.eval.policies import PolicyFn, load_policy
from tgmp_train.runners.on_policy import load_checkpoint


@dataclass
class ProbeConfig:
    """Which policy, which commands."""

    policy: Path
    """A training checkpoint (``model_<iteration>.pt``, or a milestone's ``.pt.xz``)."""
    sweep: tuple[float, ...] = (-0.5, -0.3, 0.0, 0.3, 0.5, 0.8, 1.0)
    """Forward commands of the sweep, m/s (empty: no sweep)."""
    command: float = 0.5
    """Forward command of the counterfactual, m/s."""
    seen: float | None = None
    """Forward command the counterfactual's second half is shown, m/s (None: no counterfactual)."""
    trials: int = 16
    """Robots per command (per half in the counterfactual)."""
    duration: float = 10.0
    """Seconds per trial."""
    noise: bool = False
    """Add the checkpoint's action noise (the training policy) instead of the mean action."""
    starts: tuple[Path, ...] = ()
    """Robot motion files of the reference-start probe (GMR ``.pkl`` or Leju ``.csv``; none: no
    probe); it runs 2 x `trials` robots."""
    starts_max_speed: float = 0.6
    """Fastest frame the reference-start probe starts a robot in, m/s (`ReferenceInitConfig.max_speed`)."""
    seed: int = 1
    """Seed of the environment and of the action noise."""
    threads: int = 2
    """Physics threads."""


#: A joint counts as at its torque limit from this share of the limit on (the PD law's clip holds
#: it exactly there).
LIMIT_SHARE = 0.999


def probe_env(
    cfg: ProbeConfig, num_envs: int, env: EnvConfig | None, reference: ReferenceInitConfig | None = None
) -> KuavoEnv:
    """The walking evaluation's environment (`walking.env_config`) with `num_envs` robots; `env`
    replaces the run's environment when given, `reference` its (switched off) reference starts."""
    eval_cfg = walking.WalkingEvalConfig(
        policy=cfg.policy, trials=1, duration=cfg.duration, seed=cfg.seed, threads=cfg.threads
    )
    if env is not None:
        eval_cfg = dataclasses.replace(eval_cfg, env=env, env_from_run=False)
    env_cfg = walking.env_config(eval_cfg)
    env_cfg.num_envs = num_envs
    if reference is not None:
        env_cfg.reference_init = reference
    return KuavoEnv(env_cfg)


def checkpoint_noise(path: Path) -> torch.Tensor:
    """(26,) the action standard deviation a checkpoint trains with."""
    return torch.exp(load_checkpoint(path)["actor_critic"]["log_std"]).float()


def _steps(
    env: KuavoEnv,
    policy: PolicyFn,
    obs: EnvObs,
    cfg: ProbeConfig,
    noise_std: torch.Tensor | None,
    shown_input: torch.Tensor | None = None,
) -> Iterator[tuple[int, np.ndarray]]:
    """Steps `env` from `obs` for `cfg.duration` under `policy` (Gaussian action noise of
    `noise_std` when given, seeded by `cfg.seed`; the command input replaced by `shown_input` when
    given), holding the commands it starts with; yields each step's index and which robots have
    stayed up so far."""
    gen = torch.Generator().manual_seed(cfg.seed)
    cmd = env.commands.clone()
    alive = np.ones(env.num_envs, dtype=bool)
    for k in range(int(round(cfg.duration / env.dt))):
        proprio = obs.proprio
        if shown_input is not None:
            proprio = proprio.clone()
            proprio[:, tgmp.HISTORY_DIM] = shown_input.to(proprio.dtype)
        with torch.no_grad():
            actions = policy(proprio, obs.height_scan)
        if noise_std is not None:
            actions = actions + noise_std * torch.randn(actions.shape, generator=gen)
        obs, _, terminated, _, _ = env.step(actions)
        env.commands[:] = cmd
        alive &= ~terminated.cpu().numpy()
        yield k, alive


def _run(
    cfg: ProbeConfig,
    policy: PolicyFn,
    commanded: np.ndarray,
    shown: np.ndarray,
    env_cfg: EnvConfig | None,
    noise_std: torch.Tensor | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Runs robots commanded `commanded` whose policy input shows `shown` (forward, m/s), with
    Gaussian action noise of `noise_std` when given.

    Returns:
        Whether each robot stayed up, its mean forward velocity after the settling time, the share
        of its policy steps after the settling time whose last physics step had a leg joint's
        torque at the joint's limit, the mean forward place of its landings after the settling
        time (`landings`; NaN without one), and each reward term summed over the trial per robot.
    """
    n = commanded.size
    env = probe_env(cfg, n, env_cfg)
    env.commands[:] = 0.0
    env.commands[:, 0] = torch.as_tensor(commanded, device=env.sim_device)
    obs = env.place(np.arange(n), *walking.start_poses(env))
    # The policy input holds the command times the observation builder's scale (tgmp-core's).
    shown_input = torch.as_tensor(shown * env.observation.builder.config["command_scale"][0])
    steps = int(round(cfg.duration / env.dt))
    settle = int(round(walking.WalkingEvalConfig.settle / env.dt))
    alive = np.ones(n, dtype=bool)
    vx = np.zeros(n)
    limited = np.zeros(n)
    landed_x, landed = np.zeros(n), np.zeros(n)
    leg_limits = torch.as_tensor(env.layout.effort_limits[:12], device=env.sim_device)
    for k, up in _steps(env, policy, obs, cfg, noise_std, shown_input):
        alive = up
        if k >= settle:
            vx += env.base_lin_vel[:, 0].cpu().numpy() / (steps - settle)
            at_limit = torch.any(env.tau[:, :12].abs() >= LIMIT_SHARE * leg_limits, dim=1)
            limited += at_limit.cpu().numpy() / (steps - settle)
            x, step = landings(env)
            landed_x += np.where(step, x, 0.0).sum(axis=1)
            landed += step.sum(axis=1)
    sums = {name: v.cpu().numpy().copy() for name, v in env.episode_sums.items()}
    env.close()
    with np.errstate(invalid="ignore"):
        return alive, vx, limited, landed_x / landed, sums


def landings(env: KuavoEnv) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) each foot's forward place relative to its q0 place (`KuavoEnv.feet_neutral_xy`),
    heading frame, m, and (N, 2) whether it landed in the last step (`KuavoEnv.landed`)."""
    x = (env.feet_xy()[..., 0] - env.feet_neutral_xy[None, :, 0]).cpu().numpy()
    return x, env.landed().cpu().numpy()


def sweep(
    cfg: ProbeConfig,
    policy: PolicyFn,
    env: EnvConfig | None = None,
    noise_std: torch.Tensor | None = None,
) -> dict[float, tuple]:
    """Per held forward command of `cfg.sweep` (with action noise of `noise_std` when given): the
    mean forward velocity and the share of policy steps with a leg joint at its torque limit, both
    over the robots that stayed up (NaN when none did), the share that stayed up, and the mean
    forward place of the landings of the robots that stayed up and stepped, relative to the q0
    place (`landings`, m; NaN when none did)."""
    commands = np.repeat(np.asarray(cfg.sweep, dtype=np.float64), cfg.trials)
    alive, vx, limited, landing, _ = _run(cfg, policy, commands, commands, env, noise_std)
    out = {}
    for i, c in enumerate(cfg.sweep):
        ids = slice(i * cfg.trials, (i + 1) * cfg.trials)
        up = alive[ids]
        vx_up, limited_up = (float(x[ids][up].mean()) if up.any() else float("nan") for x in (vx, limited))
        stepped = up & np.isfinite(landing[ids])
        landing_up = float(landing[ids][stepped].mean()) if stepped.any() else float("nan")
        out[c] = (vx_up, float(up.mean()), limited_up, landing_up)
    return out


def counterfactual(
    cfg: ProbeConfig,
    policy: PolicyFn,
    env: EnvConfig | None = None,
    noise_std: torch.Tensor | None = None,
) -> dict[str, tuple[float, float]]:
    """Per reward term (and ``total``, ``vx``, ``up``), the mean over the robots that stayed up of
    the honest half and of the half shown `cfg.seen`."""
    if cfg.seen is None:
        raise ValueError("counterfactual: set --seen, the command the second half is shown")
    commanded = np.full(2 * cfg.trials, cfg.command)
    shown = commanded.copy()
    shown[cfg.trials :] = cfg.seen
    alive, vx, _, _, sums = _run(cfg, policy, commanded, shown, env, noise_std)
    halves = (slice(0, cfg.trials), slice(cfg.trials, None))
    out: dict[str, tuple[float, float]] = {}

    def mean(values: np.ndarray) -> tuple[float, float]:
        return tuple(float(values[h][alive[h]].mean()) if alive[h].any() else float("nan") for h in halves)

    for name, v in sums.items():
        out[name] = mean(v)
    out["total"] = mean(sum(sums.values()))
    out["vx"] = mean(vx)
    out["up"] = tuple(float(alive[h].mean()) for h in halves)
    return out


#: Windows of the reference-start probe, s from the start (None: to the end of the trial).
START_WINDOWS: tuple[tuple[float, float | None], ...] = ((0.0, 1.0), (1.0, 3.0), (3.0, None))


def reference_starts(
    cfg: ProbeConfig,
    policy: PolicyFn,
    env: EnvConfig | None = None,
    noise_std: torch.Tensor | None = None,
) -> dict[str, dict[str, float]]:
    """Robots started in the walking frames of `cfg.starts`, forward or played backwards, commanded
    at the frame's speed (`ReferenceInitConfig.match_command`), run for `cfg.duration`.

    Returns:
        For ``forward`` and ``backward`` (the sign of the frame's speed): ``robots``, the mean
        ``command`` (m/s), ``up`` (share up at the end), and per window of `START_WINDOWS` the mean
        forward velocity of the robots up to the window's end (``"0-1 s"`` and so on; NaN when
        none was).

    Raises:
        ValueError: `cfg.starts` is empty or the trial is shorter than the last window's start.
    """
    if not cfg.starts:
        raise ValueError("reference starts: set --starts, the motion files to start the robots in")
    if cfg.duration <= START_WINDOWS[-1][0]:
        raise ValueError(
            f"reference starts: --duration must exceed {START_WINDOWS[-1][0]} s, got {cfg.duration}"
        )
    reference = ReferenceInitConfig(
        motions=cfg.starts,
        fraction=1.0,
        max_speed=cfg.starts_max_speed,
        time_reversed=True,
        match_command=True,
    )
    sim = probe_env(cfg, 2 * cfg.trials, env, reference)
    obs = sim.reset()
    forward = sim.commands[:, 0].cpu().numpy().copy()
    steps = int(round(cfg.duration / sim.dt))
    # Per step: every robot's forward velocity and whether it has stayed up so far.
    vx, up = np.zeros((steps, sim.num_envs)), np.zeros((steps, sim.num_envs), dtype=bool)
    for k, alive in _steps(sim, policy, obs, cfg, noise_std):
        vx[k], up[k] = sim.base_lin_vel[:, 0].cpu().numpy(), alive
    sim.close()
    out = {}
    for name, rows in (("forward", forward > 0.0), ("backward", forward < 0.0)):
        result = {
            "robots": float(rows.sum()),
            "command": float(forward[rows].mean()) if rows.any() else float("nan"),
            "up": float(up[-1][rows].mean()) if rows.any() else float("nan"),
        }
        for a, b in START_WINDOWS:
            lo, hi = int(round(a / sim.dt)), steps if b is None else int(round(b / sim.dt))
            kept = rows & up[hi - 1]
            label = f"{a:g}-{'end' if b is None else f'{b:g}'} s"
            result[label] = float(vx[lo:hi, kept].mean()) if kept.any() else float("nan")
        out[name] = result
    return out


def main() -> None:
    """Command-line entry point: prints the sweep and the counterfactual."""
    cfg = tyro.cli(ProbeConfig)
    policy = load_policy(cfg.policy)
    noise_std = checkpoint_noise(cfg.policy) if cfg.noise else None
    what = "training policy (with its action noise)" if cfg.noise else "mean action"
    if cfg.sweep:
        print(
            f"sweep, {what}: forward command -> mean v_x, up, steps with a leg joint at its torque limit, "
            "landing place ahead of q0's (heading frame)"
        )
        for c, (vx, up, limited, landing) in sweep(cfg, policy, noise_std=noise_std).items():
            print(
                f"  {c:+.2f} m/s -> {vx:+.3f} m/s, up {up:.0%}, torque-limited {limited:.1%}, "
                f"landing {landing:+.3f} m"
            )
    if cfg.seen is not None:
        print(
            f"counterfactual, {what}: commanded {cfg.command:+.2f}, "
            f"shown {cfg.command:+.2f} | {cfg.seen:+.2f}"
        )
        for name, (a, b) in counterfactual(cfg, policy, noise_std=noise_std).items():
            print(f"  {name:22s} {a:+10.4f} {b:+10.4f}  diff {b - a:+.4f}")
    if cfg.starts:
        print(f"reference starts, {what}: robots started mid-walk, commanded at the frame's speed")
        for name, result in reference_starts(cfg, policy, noise_std=noise_std).items():
            windows = ", ".join(f"{k} v_x {v:+.3f}" for k, v in result.items() if k.endswith(" s"))
            print(
                f"  {name}: {result['robots']:.0f} robots, command {result['command']:+.2f} m/s, "
                f"up {result['up']:.0%}, {windows}"
            )


if __name__ == "__main__":
    main()
