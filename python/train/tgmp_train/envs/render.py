"""Off-screen rendering of an environment rollout to an MP4 video or PNG frames.

Run ``MUJOCO_GL=egl python -m tgmp_train.envs.render --out rollout.mp4`` (Mesa's EGL works on a
headless CPU machine; OSMesa is not installed here). A path ending in ``.mp4`` is encoded with the
ffmpeg binary of the optional `imageio-ffmpeg` package (extra ``tgmp-train[render]``); any other
path is a folder that receives ``frame_00000.png`` ... (Pillow). The camera tracks robot 0.
Actions are zero (the robot holds q0) unless a policy is given: a training checkpoint (``.pt``,
``.pt.xz``) or an exported ``.onnx`` file, run on the environment of the run that wrote it (the
``manifest.json`` beside a checkpoint: gains, gait clock, action scale), optionally with every
robot's velocity command held. The training assistant is off unless ``--assist-level`` says.

    tgmp-train render --policy models/walk_flat_s2/model_325.pt.xz --command 0.5 0 0 \
        --seconds 8 --env.terrain.kinds flat --out docs/walk.mp4
"""

from __future__ import annotations

import copy
import os
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
import tyro  # noqa: E402
from PIL import Image  # noqa: E402

from tgmp_train.envs.config import EnvConfig  # noqa: E402
from tgmp_train.envs.kuavo_env import KuavoEnv  # noqa: E402


@dataclass
class RenderArgs:
    """Command-line arguments of the renderer."""

    out: Path = Path("rollout.mp4")
    """Output: an `.mp4` file, or a folder for PNG frames."""
    seconds: float = 4.0
    """Length of the rollout, s."""
    width: int = 640
    """Frame width, pixels."""
    height: int = 360
    """Frame height, pixels."""
    policy: Path | None = None
    """A training checkpoint (`.pt`, `.pt.xz`) or an exported `.onnx` policy; zero actions when absent."""
    env_from_run: bool = True
    """Take the environment of the run that wrote `policy` (its `manifest.json`) except for the
    number of robots and the terrain, which come from `env`."""
    command: tuple[float, float, float] | None = None
    """Hold every robot's command at (v_x m/s, v_y m/s, w_z rad/s); the environment's own
    commands when absent."""
    assist_level: float = 0.0
    """Level of the training assistant held through the rollout (0: the policy on its own)."""
    evaluation: bool = False
    """Render the evaluation tiles instead of the training grid."""
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=1))
    """Environment configuration."""


def render_env_config(args: RenderArgs) -> EnvConfig:
    """The environment of a rendering: the one the policy meets outside training
    (`eval.walking.policy_env_config`; `args.env` without a policy or a run) with `args.env`'s
    number of robots, terrain and seed."""
    from tgmp_train.eval.walking import policy_env_config

    env = policy_env_config(args.policy, args.env, args.env_from_run, args.assist_level)
    env.num_envs, env.seed = args.env.num_envs, args.env.seed
    env.terrain = copy.deepcopy(args.env.terrain)
    if args.command is not None:
        env.commands.resample_time = 1e9  # the held command is never resampled away
    return env


def render_rollout(
    env: KuavoEnv, seconds: float, width: int, height: int, policy=None, command: np.ndarray | None = None
) -> list[np.ndarray]:
    """Roll `env` out and render robot 0 after every policy step.

    Args:
        env: The environment (its state 0 is drawn).
        seconds: Rollout length, s.
        width: Frame width, pixels.
        height: Frame height, pixels.
        policy: Optional callable (proprio (N, 425), height_scan (N, 63)) -> (N, 26) tensor.
        command: Optional (3,) velocity command held for every robot.

    Returns:
        Frames, each (height, width, 3) uint8.
    """
    model = env.variants.models[0]
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, height, width)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = env.layout.base_body
    camera.distance, camera.azimuth, camera.elevation = 3.5, 135.0, -20.0
    obs = env.reset()
    if command is not None:
        command = torch.as_tensor(command, dtype=torch.float64, device=env.sim_device)
        env.commands[:] = command
        obs = env.place(np.arange(env.num_envs), env.base_pos, env.base_quat, env.q)
    frames = []
    with torch.no_grad():
        for _ in range(int(round(seconds / env.dt))):
            if policy is None:
                actions = torch.zeros(env.num_envs, 26)
            else:
                actions = policy(obs.proprio, obs.height_scan)
            obs, *_ = env.step(actions)
            if command is not None:
                env.commands[:] = command
            data.qpos[:] = env.backend.qpos[0].cpu().numpy()
            data.qvel[:] = env.backend.qvel[0].cpu().numpy()
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera)
            frames.append(renderer.render().copy())
    renderer.close()
    return frames


def write_frames(frames: list[np.ndarray], out: Path, fps: float) -> None:
    """Write frames as an MP4 (path ending in `.mp4`) or as PNGs into folder `out`.

    Raises:
        RuntimeError: MP4 requested but `imageio-ffmpeg` is not installed, or ffmpeg failed.
    """
    if out.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg
        except ImportError as err:
            raise RuntimeError("MP4 output needs the `imageio-ffmpeg` package (tgmp-train[render])") from err
        h, w, _ = frames[0].shape
        command = [
            imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error",
            "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-r", f"{fps}", "-i", "-",
            "-c:v", "libx264", "-pix_fmt", "yuv420p", str(out),
        ]  # fmt: skip
        result = subprocess.run(command, input=np.stack(frames).tobytes(), capture_output=True, check=False)
        if result.returncode != 0:
            raise RuntimeError(f"ffmpeg failed: {result.stderr.decode(errors='replace')}")
        return
    out.mkdir(parents=True, exist_ok=True)
    for k, frame in enumerate(frames):
        Image.fromarray(frame).save(out / f"frame_{k:05d}.png")


def execute(args: RenderArgs) -> None:
    """``tgmp-train render``: roll out, write the video or frames."""
    from tgmp_train.eval.policies import load_policy

    policy = load_policy(args.policy) if args.policy is not None else None
    env = KuavoEnv(render_env_config(args), evaluation=args.evaluation)
    command = np.asarray(args.command, dtype=np.float64) if args.command is not None else None
    frames = render_rollout(env, args.seconds, args.width, args.height, policy, command)
    write_frames(frames, args.out, 1.0 / env.dt)
    env.close()
    print(f"wrote {len(frames)} frames to {args.out}")


def main() -> None:
    """Entry point: parse `RenderArgs` and run `execute`."""
    execute(tyro.cli(RenderArgs))


if __name__ == "__main__":
    main()
