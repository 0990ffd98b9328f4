"""Training wheels: a virtual assistant that holds the base upright and pushes it along the
command, with a curriculum that takes it away (opt-in, not in the paper's method).

Yu, Turk and Liu (SIGGRAPH 2018, "Learning Symmetric and Low-energy Locomotion") learn biped
walking with a virtual assistant on the pelvis: a PD on its orientation (balance) and on its
velocity (propulsion), scaled by a level that a curriculum lowers as the policy learns. Here that
answers the failure of every walking arm so far: on the deployed gains a step the policy cannot yet
balance ends in a fall within a second, so PPO learns to keep both feet down. With the assistant a
step costs no fall; the gait and tracking terms pay for it, and the level falls only while the
robots track their commands without falling, so the legs take over the assistant's work.

The wrench (world frame, on the base's centre of mass, held over the policy step's physics steps)
at level ``k``:

* tilt: ``k (kp_tilt (z_base x z_world) - kd_tilt w_xy)``, with ``w_xy`` the horizontal part of
  the base's angular velocity, about the world x and y axes;
* yaw: ``k kv_yaw (w_z^cmd - w_z)`` about the world z axis;
* propulsion: ``k kv_propel (v_xy^cmd - v_xy)`` along the ground, the command turned by the
  base's yaw, its magnitude capped at ``k max_propel``; no vertical force, so the legs carry
  the weight.

With `AssistConfig.modes` the wrench helps only the robots whose flat-tile command is of those
modes (say backward, for a policy that walks forward on its own), and the curriculum below counts
those robots only.

Optionally (`AssistConfig.joint_reference`) the legs are made to step: their PD targets get
``k joint_reference (q_ref - q0)`` added, the gait clock's joint reference (the swing's lift
and the stride with the command), so the schedule is enforced rather than only rewarded.

Optionally (`AssistConfig.kp`, `AssistConfig.kd`) the joints' PD gains are helped too: at level
``k`` they are the deployed gains plus ``k`` times the way to stiffer ones, with which the robot
stands on PD alone; the curriculum then hands it over to the gains the robot runs.

The level starts at `AssistConfig.level` and moves by `AssistConfig.level_step` every
`AssistConfig.window_steps` policy steps: down when over that window the mean planar velocity
error was at most `AssistConfig.lower_error` and the share of robot steps ending in a
termination at most `AssistConfig.lower_terminations`, up (never above the start) when that
share exceeded `AssistConfig.raise_terminations`.
"""

from __future__ import annotations

import numpy as np
import torch

from tgmp_train.envs.config import AssistConfig


class Assist:
    """The assistant of N robots and its curriculum level.

    Args:
        cfg: Gains, cap and curriculum.
        active: False makes every wrench zero and freezes the level at 0 (evaluation).
    """

    def __init__(self, cfg: AssistConfig, active: bool = True) -> None:
        self.cfg = cfg
        self.level = cfg.level if active else 0.0
        """The current level in [0, `AssistConfig.level`]."""
        self._steps = 0
        self._error_sum = 0.0
        self._terminations = 0
        self._samples = 0
        self._window: dict[str, float] = {}

    @property
    def enabled(self) -> bool:
        """Whether the assistant acts now."""
        return self.level > 0.0

    def wrench(
        self,
        quat: torch.Tensor,
        ang_vel_body: torch.Tensor,
        lin_vel_world: torch.Tensor,
        command: torch.Tensor,
        yaw: torch.Tensor,
        helped: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The force and torque on each base at the current level (torch, on the inputs' device).

        Args:
            quat: (N, 4) base orientation (w, x, y, z).
            ang_vel_body: (N, 3) base angular velocity, base frame, rad/s.
            lin_vel_world: (N, 3) base linear velocity, world frame, m/s.
            command: (N, 3) [v_x, v_y, w_z] in the base's heading frame.
            yaw: (N,) base yaw, rad.
            helped: (N,) bool, the robots the wrench acts on (`AssistConfig.modes`); None: all.

        Returns:
            force (N, 3) in N and torque (N, 3) in N m, world frame.
        """
        zeros = torch.zeros_like(ang_vel_body)
        if not self.enabled:
            return zeros, zeros.clone()
        cfg, k = self.cfg, self.level
        rot = _rotation_matrix(quat)
        omega = (rot @ ang_vel_body[:, :, None])[:, :, 0]
        # z_base x z_world = (z_base_y, -z_base_x, 0), z_base the matrix's last column.
        torque = zeros.clone()
        torque[:, 0] = cfg.kp_tilt * rot[:, 1, 2] - cfg.kd_tilt * omega[:, 0]
        torque[:, 1] = cfg.kp_tilt * -rot[:, 0, 2] - cfg.kd_tilt * omega[:, 1]
        torque[:, 2] = cfg.kv_yaw * (command[:, 2] - omega[:, 2])
        c, s = torch.cos(yaw), torch.sin(yaw)
        vx, vy = command[:, 0], command[:, 1]
        v_cmd = torch.stack([c * vx - s * vy, s * vx + c * vy], dim=1)
        push = cfg.kv_propel * (v_cmd - lin_vel_world[:, :2])
        norm = torch.linalg.vector_norm(push, dim=1, keepdim=True)
        push = push * torch.clamp(cfg.max_propel / torch.clamp(norm, min=1e-12), max=1.0)
        force = zeros.clone()
        force[:, :2] = push
        scale = k if helped is None else k * helped.to(force.dtype)[:, None]
        return scale * force, scale * torque

    def joint_targets(
        self, reference_offset: torch.Tensor, helped: torch.Tensor | None = None
    ) -> torch.Tensor:
        """What the stepping help adds to the leg joints' PD targets at the current level:
        ``k joint_reference (q_ref - q0)`` (`AssistConfig.joint_reference`; zeros when it is 0).

        Args:
            reference_offset: (N, 12) q_ref - q0 of the leg joints (`rewards.scheduled_joint_reference`).
            helped: (N,) bool, the robots helped (`AssistConfig.modes`); None: all.

        Returns:
            (N, 12) target offsets, rad.
        """
        scale = self.level * self.cfg.joint_reference
        if helped is None:
            return scale * reference_offset
        return scale * helped.to(reference_offset.dtype)[:, None] * reference_offset

    def gains(self, kp: np.ndarray, kd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The policy joints' PD gains at the current level, from the deployed ``kp``, ``kd``
        ((26,) each): `AssistConfig.kp`/`kd` at level 1, the deployed ones at level 0."""
        kp, kd = np.asarray(kp, dtype=np.float64), np.asarray(kd, dtype=np.float64)
        if self.cfg.kp:
            kp = kp + self.level * (np.asarray(self.cfg.kp) - kp)
        if self.cfg.kd:
            kd = kd + self.level * (np.asarray(self.cfg.kd) - kd)
        return kp, kd

    def record(
        self, velocity_error: torch.Tensor, terminated: torch.Tensor, helped: torch.Tensor | None = None
    ) -> dict[str, float]:
        """Counts one policy step of N robots and moves the level at the end of a window.

        Args:
            velocity_error: (N,) |v_xy - v_xy^cmd| of each robot, m/s.
            terminated: (N,) whether each robot's episode ended in a termination this step.
            helped: (N,) bool, the robots the wrench acts on (`AssistConfig.modes`): the window
                counts these only; None: all.

        Returns:
            For the log (every step, so that per-iteration means are the figures): the level and
            the last finished window's mean velocity error and termination share.
        """
        if self.cfg.level == 0.0:
            return {"assist/level": self.level}
        if helped is not None:
            velocity_error, terminated = velocity_error[helped], terminated[helped]
        self._error_sum += float(torch.sum(velocity_error))
        self._terminations += int(torch.sum(terminated))
        self._samples += velocity_error.numel()
        self._steps += 1
        if self._steps >= self.cfg.window_steps and self._samples:
            error = self._error_sum / self._samples
            rate = self._terminations / self._samples
            cfg = self.cfg
            if error <= cfg.lower_error and rate <= cfg.lower_terminations:
                self.level = max(0.0, self.level - cfg.level_step)
            elif rate > cfg.raise_terminations:
                self.level = min(cfg.level, self.level + cfg.level_step)
            self._steps, self._error_sum, self._terminations, self._samples = 0, 0.0, 0, 0
            self._window = {"assist/window_error": error, "assist/window_terminations": rate}
        return {"assist/level": self.level, **self._window}

    def state_dict(self) -> dict[str, float]:
        """The level (what a resumed run continues from)."""
        return {"assist_level": float(self.level)}

    def load_state_dict(self, state: dict) -> None:
        """Restores `state_dict`; a state without a level (a run without the assistant) keeps the
        configured start level."""
        if "assist_level" in state:
            level = float(state["assist_level"])
            if not 0.0 <= level <= self.cfg.level:
                raise ValueError(
                    f"checkpoint's assist level {level} lies outside [0, AssistConfig.level = "
                    f"{self.cfg.level}]"
                )
            self.level = level


def _rotation_matrix(quat: torch.Tensor) -> torch.Tensor:
    """(N, 3, 3) rotation matrices of (N, 4) quaternions (w, x, y, z), normalised first."""
    w, x, y, z = (quat / torch.linalg.vector_norm(quat, dim=1, keepdim=True)).unbind(dim=1)
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    rows = (
        (x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw)),
        (2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw)),
        (2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2),
    )
    return torch.stack([torch.stack(row, dim=1) for row in rows], dim=1)
