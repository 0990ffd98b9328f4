"""The command probe on real MuJoCo rollouts: a standing robot (stiff legs, zero action) answers
no command, the counterfactual's halves differ only in what their policy input shows, and reference
starts go both ways."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import tgmp
import torch
from stiff_legs import stiffen_legs
from tgmp_train.data.gmr import save_gmr_pickle
from tgmp_train.data.motion import Motion
from tgmp_train.envs import EnvConfig, KuavoEnv
from tgmp_train.envs.rewards import LEG_STRIDE
from tgmp_train.eval.command_probe import (
    ProbeConfig,
    counterfactual,
    landings,
    probe_env,
    reference_starts,
    sweep,
)
from tgmp_train.eval.walking import start_poses


def _env() -> EnvConfig:
    env = EnvConfig()
    stiffen_legs(env.robot)
    env.domain_rand.enabled = False
    return env


def test_a_standing_robot_answers_no_command() -> None:
    # A zero command first: the policy input's scale is the builder's, not read off the robots.
    cfg = ProbeConfig(policy=Path("unused.pt"), sweep=(0.0, -0.3, 0.5), trials=2, duration=3.0)
    result = sweep(cfg, lambda proprio, scan: torch.zeros(proprio.shape[0], 26), _env())
    assert set(result) == {0.0, -0.3, 0.5}
    for vx, up, limited, landing in result.values():
        # It never lifts a foot: no landing to place.
        assert up == 1.0 and abs(vx) < 0.05 and limited == 0.0 and np.isnan(landing)


def test_a_dropped_robot_lands_its_feet_where_the_urdf_puts_them() -> None:
    """Two stiff-legged robots dropped 10 cm with one leg swung forward 0.2 rad about the hip and
    the other back: each foot's landing, as the probe counts it, against tgmp's forward kinematics
    of the pose (relative to the q0 place), and only once per foot, after its fall."""
    cfg = _env()
    cfg.num_envs = 2
    cfg.terrain.kinds = ("flat",)
    env = KuavoEnv(cfg)
    pos, quat, q = start_poses(env)
    q = q.copy()
    q[0, :6] += 0.2 * LEG_STRIDE[:6]  # the left hip flexed: the left foot forward
    q[1, :6] -= 0.2 * LEG_STRIDE[:6]  # extended: back
    pos = pos.copy()
    pos[:, 2] += 0.1
    env.place(np.arange(2), pos, quat, q)
    expected = env.robot_spec.end_effector_positions(q)[:, :2, 0] - env.feet_neutral_xy[None, :, 0].numpy()
    assert expected[0, 0] > 0.1 and expected[1, 0] < -0.1
    hold = torch.as_tensor((q - np.asarray(cfg.robot.q0)) / cfg.robot.action_scale, dtype=torch.float32)
    seen = np.zeros((2, 2), dtype=int)
    for _ in range(40):
        env.step(hold)
        x, step = landings(env)
        seen += step
        np.testing.assert_allclose(x[step], expected[step], atol=0.01)
    np.testing.assert_array_equal(seen, 1)
    env.close()


@pytest.mark.parametrize(("action", "limited"), [(4.0, False), (5.5, True)])
def test_a_leg_joint_pushed_past_its_stop_counts_as_torque_limited(action: float, limited: bool) -> None:
    """The left hip yaw's target driven past its stop (0.785 rad; stiff legs: kp 200, limit 100 Nm),
    ramped over a second: at 4 units (target 1.0 rad) the PD law asks 200 x 0.215 = 43 Nm at the
    stop, within the limit; at 5.5 (target 1.375 rad) 118 Nm, which the limit clips, on every step
    after the settling time."""
    env = _env()
    env.termination.joint_limit_margin = 0.5  # the joint rests on its stop
    calls = [0]

    def twist(proprio: torch.Tensor, scan: torch.Tensor) -> torch.Tensor:
        calls[0] += 1
        a = torch.zeros(proprio.shape[0], 26)
        a[:, 1] = action * min(1.0, calls[0] / 50)
        return a

    cfg = ProbeConfig(policy=Path("unused.pt"), sweep=(0.0,), trials=2, duration=3.0)
    _, up, share, _ = sweep(cfg, twist, env)[0.0]
    assert up == 1.0
    assert share == (pytest.approx(1.0) if limited else 0.0)


def test_the_shown_half_sees_its_command_and_a_blind_policy_scores_both_halves_alike() -> None:
    seen_inputs = []

    def blind(proprio: torch.Tensor, scan: torch.Tensor) -> torch.Tensor:
        seen_inputs.append(proprio[:, tgmp.HISTORY_DIM].clone())
        return torch.zeros(proprio.shape[0], 26)

    cfg = ProbeConfig(policy=Path("unused.pt"), sweep=(), command=0.5, seen=1.0, trials=2, duration=2.0)
    out = counterfactual(cfg, blind, _env())
    shown = seen_inputs[-1].numpy()
    # Each half's input is what the observation builder itself writes for its command.
    for command, rows in ((0.5, shown[:2]), (1.0, shown[2:])):
        env = probe_env(cfg, 1, _env())
        env.commands[:, 0] = command
        built = env.place(np.arange(1), *start_poses(env)).proprio[0, tgmp.HISTORY_DIM]
        env.close()
        np.testing.assert_allclose(rows, float(built), rtol=1e-6)
        assert float(built) != 0.0
    # A policy that ignores its input moves both halves alike: every term, speed and survival agree.
    assert out["up"] == (1.0, 1.0)
    for name, (a, b) in out.items():
        assert a == pytest.approx(b, rel=1e-9, abs=1e-9), name
    assert "lin_vel_tracking" in out and out["lin_vel_tracking"][0] > 0.0
    with pytest.raises(ValueError, match="--seen"):
        counterfactual(ProbeConfig(policy=Path("unused.pt")), blind, _env())


def test_reference_starts_split_by_the_direction_of_the_frame(tmp_path: Path) -> None:
    """Robots started in a straight 0.4 m/s walk, as it is and played backwards: each direction is
    commanded at its frame's speed and, with stiff legs and zero action, coasts that way for the
    first second; a trial too short for the last window is refused."""
    frames, fps, speed = 60, 50.0, 0.4
    t = np.arange(frames) / fps
    pos = np.stack([speed * t, np.zeros_like(t), np.full_like(t, 0.85)], axis=1)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (frames, 1))
    q = np.tile(np.asarray(EnvConfig().robot.q0), (frames, 1))
    walk = tmp_path / "walk.pkl"
    save_gmr_pickle(Motion(fps=fps, root_pos=pos, root_quat=quat, dof_pos=q), walk)
    cfg = ProbeConfig(policy=Path("unused.pt"), sweep=(), trials=12, duration=3.5, starts=(walk,))
    result = reference_starts(cfg, lambda proprio, scan: torch.zeros(proprio.shape[0], 26), _env())
    assert set(result) == {"forward", "backward"}
    assert result["forward"]["robots"] + result["backward"]["robots"] == 24
    for name, sign in (("forward", 1.0), ("backward", -1.0)):
        r = result[name]
        assert r["robots"] >= 3 and r["command"] == pytest.approx(sign * speed, abs=0.01)
        assert sign * r["0-1 s"] > 0.05
        assert set(r) == {"robots", "command", "up", "0-1 s", "1-3 s", "3-end s"}
    with pytest.raises(ValueError, match="--duration must exceed 3"):
        reference_starts(
            dataclasses.replace(cfg, duration=2.0), lambda p, s: torch.zeros(p.shape[0], 26), _env()
        )
    with pytest.raises(ValueError, match="set --starts"):
        reference_starts(
            dataclasses.replace(cfg, starts=()), lambda p, s: torch.zeros(p.shape[0], 26), _env()
        )
