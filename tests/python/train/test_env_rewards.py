"""Each reward term and termination against values worked out by hand on a constructed state."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import tgmp
import torch
from tgmp_train.data.robot import RobotSpec
from tgmp_train.envs import config as config_module
from tgmp_train.envs.config import (
    REWARD_GROUPS,
    RewardConfig,
    RewardTermWeights,
    TerminationConfig,
    term,
    term_group,
)
from tgmp_train.envs.rewards import (
    LEG_FLEX,
    REWARD_TERMS,
    StepState,
    compute_rewards,
    gait_joint_reference,
    gait_stance,
    gait_stride_rate,
)
from tgmp_train.envs.terminations import Outcome, evaluation_outcome, termination_flags

URDF = Path(__file__).resolve().parents[3] / "assets" / "robots" / "kuavo_s45" / "kuavo_s45.urdf"


def constructed_state() -> StepState:
    """Two robots; robot 0 carries hand-picked values, robot 1 is at rest (tensors, as the
    environment hands them over)."""
    n = 2
    z = np.zeros((n, 26))
    q = z.copy()
    q[0, 0] = 0.7  # 0.7 - 0.66322512 above the upper limit of leg_l1 (hand value below)
    q[0, 3] = -0.1  # 0.1 below the knee's lower limit 0
    qd = z.copy()
    qd[0, :3] = [1.0, -2.0, 3.0]
    tau = z.copy()
    tau[0, :3] = [10.0, 5.0, -2.0]
    qdd = z.copy()
    qdd[0, 5] = 100.0
    limits = np.tile([-1.0, 1.0], (26, 1))
    limits[0] = [-0.31415927, 0.66322512]
    limits[3] = [0.0, 2.53072742]
    a, a1, a2 = z.copy(), z.copy(), z.copy()
    a[0, 0], a1[0, 0], a2[0, 0] = 1.0, 0.5, 0.5
    a[0, 1], a1[0, 1], a2[0, 1] = -1.0, 0.0, 1.0
    foot_vel = np.zeros((n, 2, 3))
    foot_vel[0, 0] = [0.3, 0.4, 9.0]  # slides 0.5 m/s in xy while in contact; z is ignored
    foot_vel[0, 1] = [1.0, 1.0, 0.0]  # in the air: no slide penalty
    foot_force = np.zeros((n, 2, 3))
    foot_force[0, 0] = [0.0, 300.0, 400.0]  # |f| = 500 N
    foot_force[0, 1] = [0.0, 0.0, 650.0]
    values = dict(
        base_lin_vel=np.array([[0.8, 0.1, 5.0], [0.0, 0.0, 0.0]]),
        base_ang_vel=np.array([[0.0, 0.0, 0.3], [0.0, 0.0, 0.0]]),
        projected_gravity=np.array([[0.0, 0.0, -1.0], [math.sin(1.2), 0.0, -math.cos(1.2)]]),
        base_height=np.array([0.85, 0.40]),
        q=q,
        qd=qd,
        qdd=qdd,
        tau=tau,
        joint_limits=limits,
        action=a,
        last_action=a1,
        last_last_action=a2,
        command=np.array([[1.0, -0.1, 0.5], [0.0, 0.0, 0.0]]),
        foot_vel=foot_vel,
        foot_force=foot_force,
        foot_contact=np.array([[True, False], [False, False]]),
        d_toe=np.array([[0.025, 0.2], [np.inf, 0.05]]),
        d_sole=np.array([[0.07, 0.5], [0.0, 0.0]]),
        # Robot 0's left foot lands after 0.5 s in the air; robot 1's after 0.6 s, but standing.
        touchdown_air_time=np.array([[0.5, 0.0], [0.6, 0.0]]),
        # Robot 0 stands on its left foot (0.3 s) with the right in the air (0.25 s); robot 1's
        # feet are both in the air.
        feet_air_time=np.array([[0.0, 0.25], [0.6, 0.1]]),
        feet_contact_time=np.array([[0.3, 0.0], [0.0, 0.0]]),
        non_foot_contact=np.array([False, True]),
        terminated=np.array([False, True]),
        feet_height=np.array([[0.0, 0.10], [0.3, 0.02]]),
        # Robot 0 averaged 0.05 m/s slower and 0.05 m/s further right than its command.
        mean_lin_vel=np.array([[0.95, -0.15], [0.0, 0.0]]),
        # Robot 0 at a quarter of its gait (left stance, right swing); robot 1 at 0.7 (left
        # swing, right stance: its right foot is in the air out of turn).
        gait_phase=np.array([0.25, 0.7]),
        q0=np.zeros(26),
        # Robot 0's left sole 0.15 m ahead of the base and 0.1 m to its left, as it lands; robot
        # 1's feet at their neutral places.
        feet_xy=np.array([[[0.15, 0.1], [-0.3, -0.1]], [[0.0, 0.1], [0.0, -0.1]]]),
        feet_neutral_xy=np.array([[0.0, 0.1], [0.0, -0.1]]),
    )
    # The landings the feet-placement term pays: robot 0's left foot's, robot 1's left foot's.
    values["placement_landed"] = np.array([[True, False], [True, False]])
    # Robot 0 moves (its offset is the environment's zero); robot 1 stands where it began.
    values["stand_offset"] = np.array([[0.0, 0.0], [0.0, 0.0]])
    tensors = {name: torch.from_numpy(value) for name, value in values.items()}
    return StepState(**tensors, stance_seconds=0.4)


#: Thresholds the hand values below assume (set explicitly: the defaults may change).
CFG = RewardConfig(
    toe_threshold=0.05,
    sole_threshold=0.02,
    contact_force_threshold=500.0,
    tracking_sigma=1.0,
    tracking_sigma_mean=0.01,
    base_height_target=0.8,
    soft_joint_limit=1.0,
    placement_sigma=0.0025,
    placement_min_air_time=0.1,
)

# Hand-computed values for robot 0 (robot 1 in comments where it matters).
EXPECTED_ROBOT0 = {
    # |(0.8, 0.1) - (1.0, -0.1)|^2 = 0.04 + 0.04 = 0.08
    "lin_vel_tracking": math.exp(-0.08),
    # (0.3 - 0.5)^2 = 0.04
    "ang_vel_tracking": math.exp(-0.04),
    # |(0.95, -0.15) - (1.0, -0.1)|^2 = 0.005, sigma_mean 0.01
    "lin_vel_tracking_mean": math.exp(-0.5),
    "joint_vel": 1.0 + 4.0 + 9.0,
    "joint_acc": 100.0**2,
    "joint_torque": 100.0 + 25.0 + 4.0,
    # tau . qd = 10 - 10 - 6 = -6
    "joint_power": 6.0,
    # (0.5)^2 + (-1)^2
    "action_rate": 0.25 + 1.0,
    # joint 0: (1 - 0.5) - (0.5 - 0.5) = 0.5; joint 1: (-1 - 0) - (0 - 1) = 0
    "action_smoothness": 0.25,
    "joint_limit": (0.7 - 0.66322512) + 0.1,
    # left foot in contact, 0.3^2 + 0.4^2
    "feet_slide": 0.25,
    # max(0, 500 - 500) + max(0, 650 - 500)
    "contact_force": 150.0,
    "termination": 0.0,
    # toe threshold 0.05: ((0.05 - 0.025) / 0.05)^3 = 0.125; 0.2 m is beyond the threshold
    "foothold_toe": -0.125,
    # sole threshold 0.02: left foot in contact, clip(0.07 - 0.02) = 0.05; right foot in the air
    "foothold_sole": -0.05,
    # one touchdown after 0.5 s, target 0.4 s, command |(1.0, -0.1)| > 0.1
    "feet_air_time": 0.5 - 0.4,
    # single stance: min(0.3 in contact, 0.25 in the air) below the 0.4 s cap, moving
    "single_stance": 0.25,
    # upright
    "orientation": 0.0,
    # 0.85 m against the 0.8 m asked
    "base_height": 0.05**2,
    # the left foot stands and the right swings, as scheduled
    "gait_contact": 1.0,
    # the swinging right foot is 0.10 m up, 0.02 m above the 0.08 m asked
    "swing_height": 0.02**2,
    # phase 0.25: the right leg is 0.2 / 0.45 into its swing, flexed by 0.25 sin(pi 0.2 / 0.45)
    # (hip -1, knee 2, ankle -1); the left leg's reference is q0 = 0, against q_l1 0.7, q_l4 -0.1
    "gait_joint_ref": (lambda e: math.exp(-2.0 * e) - 0.2 * min(e, 0.5))(
        math.sqrt(0.7**2 + 0.1**2 + 6 * (0.25 * math.sin(math.pi * 0.2 / 0.45)) ** 2)
    ),
    # the left foot lands after 0.5 s; asked for (0, 0.1) + 0.4 / 2 * (1.0, -0.1) = (0.2, 0.08),
    # it lands at (0.15, 0.1): 0.05^2 + 0.02^2 = 0.0029 m^2 off; the right foot is in the air
    "feet_placement": math.exp(-0.0029 / 0.0025),
    # robot 0 is commanded to move: its feet's speed costs nothing
    "stand_still": 0.0,
    # robot 0 is commanded to move: no stand to hold
    "stand_position": 0.0,
    # robot 0 is commanded to move: no stand to pay
    "stand_velocity": 0.0,
}


def test_soft_joint_limits_penalise_the_outer_part_of_each_range() -> None:
    s = constructed_state()
    soft = dataclasses.replace(CFG, soft_joint_limit=0.9)
    value = REWARD_TERMS["joint_limit"](s, soft)
    # leg_l1 [-0.31415927, 0.66322512]: the middle 90 % ends at 0.17453293 + 0.9 * 0.48869219;
    # the knee [0, 2.53072742] starts at 1.26536371 - 0.9 * 1.26536371 (robot 1's knee at 0 too).
    upper_l1 = 0.17453293 + 0.9 * 0.48869219
    lower_knee = 0.1 * 1.26536371
    np.testing.assert_allclose(value, [(0.7 - upper_l1) + (lower_knee + 0.1), lower_knee], rtol=1e-6)
    with pytest.raises(ValueError, match="soft_joint_limit"):
        RewardConfig(soft_joint_limit=0.0)


@pytest.mark.parametrize("name", sorted(REWARD_TERMS))
def test_each_term_matches_the_hand_value(name: str) -> None:
    value = REWARD_TERMS[name](constructed_state(), CFG)
    assert value.shape == (2,)
    assert float(value[0]) == pytest.approx(EXPECTED_ROBOT0[name], rel=1e-12, abs=1e-12)


def test_terms_at_rest() -> None:
    value = {name: float(fn(constructed_state(), CFG)[1]) for name, fn in REWARD_TERMS.items()}
    assert value["lin_vel_tracking"] == 1.0 and value["ang_vel_tracking"] == 1.0
    assert value["lin_vel_tracking_mean"] == 1.0
    assert value["termination"] == 1.0
    # A toe distance of inf (no terrain below) and exactly the threshold give no penalty.
    assert value["foothold_toe"] == 0.0
    assert all(value[k] == 0.0 for k in ("joint_vel", "joint_torque", "feet_slide", "contact_force"))
    # A zero command asks for no steps; a 1.2 rad tilt costs sin(1.2)^2.
    assert value["feet_air_time"] == 0.0
    assert value["single_stance"] == 0.0
    assert value["orientation"] == pytest.approx(math.sin(1.2) ** 2)
    # Robot 1's left foot lands on its neutral place on a zero command.
    assert value["feet_placement"] == 1.0


def test_feet_placement_pays_the_landings_it_is_told_and_needs_its_inputs() -> None:
    s = constructed_state()
    # Robot 0's landing is not one the term pays (a flicker, or its second in a gait cycle).
    unpaid = dataclasses.replace(s, placement_landed=torch.tensor([[False, False], [True, False]]))
    assert REWARD_TERMS["feet_placement"](unpaid, CFG).tolist() == [0.0, 1.0]
    # A backward command asks for the landing behind the neutral place: robot 1 commanded -0.5 m/s
    # lands 0.1 m behind it (0.4 s / 2 * 0.5).
    behind = dataclasses.replace(
        s,
        command=torch.tensor([[1.0, -0.1, 0.5], [-0.5, 0.0, 0.0]], dtype=torch.float64),
        feet_xy=torch.tensor([[[0.15, 0.1], [-0.3, -0.1]], [[-0.1, 0.1], [0.0, -0.1]]], dtype=torch.float64),
    )
    assert float(REWARD_TERMS["feet_placement"](behind, CFG)[1]) == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(ValueError, match="feet_placement needs StepState.feet_xy"):
        REWARD_TERMS["feet_placement"](dataclasses.replace(s, stance_seconds=None), CFG)
    with pytest.raises(ValueError, match="placement_sigma"):
        RewardConfig(placement_sigma=0.0)
    with pytest.raises(ValueError, match="placement_min_air_time"):
        RewardConfig(placement_min_air_time=-0.1)


def test_the_foothold_terms_share_one_rust_call_per_state_and_thresholds(monkeypatch) -> None:
    from tgmp_train.envs import rewards

    calls = []
    real = rewards.tgmp.foothold_reward

    def counting(*args, **kwargs):
        calls.append(kwargs["d_toe_thr"])
        return real(*args, **kwargs)

    monkeypatch.setattr(rewards.tgmp, "foothold_reward", counting)
    s = constructed_state()
    _, terms = compute_rewards(s, RewardConfig(weights=RewardTermWeights(), toe_threshold=0.05), dt=1.0)
    assert len(calls) == 1
    assert float(terms["foothold_toe"][0]) == pytest.approx(EXPECTED_ROBOT0["foothold_toe"])
    # Other thresholds on the same state, and a changed copy of it, are computed afresh.
    wide = REWARD_TERMS["foothold_toe"](s, dataclasses.replace(CFG, toe_threshold=0.1))
    assert float(wide[0]) == pytest.approx(-((0.075 / 0.1) ** 3))
    higher = dataclasses.replace(s, d_toe=torch.tensor([[0.05, 0.2], [np.inf, 0.05]], dtype=torch.float64))
    assert float(REWARD_TERMS["foothold_toe"](higher, CFG)[0]) == 0.0
    assert calls == [0.05, 0.1, 0.05]


def test_single_stance_is_capped_and_needs_exactly_one_foot_down() -> None:
    s = constructed_state()
    long = dataclasses.replace(
        s, feet_air_time=s.feet_air_time * 4, feet_contact_time=s.feet_contact_time * 4
    )
    assert float(REWARD_TERMS["single_stance"](long, CFG)[0]) == CFG.air_time_target
    both = dataclasses.replace(s, foot_contact=torch.tensor([[True, True], [False, False]]))
    assert float(REWARD_TERMS["single_stance"](both, CFG)[0]) == 0.0
    still = dataclasses.replace(s, command=torch.zeros((2, 3), dtype=torch.float64))
    assert float(REWARD_TERMS["single_stance"](still, CFG)[0]) == 0.0


def test_stand_still_charges_the_feet_speed_of_a_robot_told_to_stand() -> None:
    s = constructed_state()
    foot_vel = s.foot_vel.clone()
    foot_vel[1, 0] = torch.tensor([0.3, 0.0, 0.4], dtype=torch.float64)  # 0.5 m/s, in contact or not
    foot_vel[1, 1] = torch.tensor([0.0, -0.12, 0.0], dtype=torch.float64)
    moved = dataclasses.replace(s, foot_vel=foot_vel)
    assert float(REWARD_TERMS["stand_still"](moved, CFG)[1]) == pytest.approx(0.62, abs=1e-12)
    # Planted feet cost nothing; a turn on the spot or a creep above moving_command is motion.
    assert float(REWARD_TERMS["stand_still"](s, CFG)[1]) == 0.0
    for command in ([0.0, 0.0, 0.5], [0.0, 0.15, 0.0]):
        told = dataclasses.replace(moved, command=torch.tensor([command] * 2, dtype=torch.float64))
        assert float(REWARD_TERMS["stand_still"](told, CFG)[1]) == 0.0
    # Below moving_command a command still asks to stand.
    slow = dataclasses.replace(moved, command=torch.tensor([[0.05, 0.0, 0.0]] * 2, dtype=torch.float64))
    assert float(REWARD_TERMS["stand_still"](slow, CFG)[1]) == pytest.approx(0.62, abs=1e-12)


def test_stand_position_pays_a_stand_for_staying_where_it_began() -> None:
    s = constructed_state()
    cfg = dataclasses.replace(CFG, stand_sigma=0.01)
    assert float(REWARD_TERMS["stand_position"](s, cfg)[1]) == 1.0
    drifted = dataclasses.replace(
        s, stand_offset=torch.tensor([[0.0, 0.0], [0.06, -0.08]], dtype=torch.float64)
    )
    # 0.1 m from where the stand began, sigma 0.01 m^2
    assert float(REWARD_TERMS["stand_position"](drifted, cfg)[1]) == pytest.approx(math.exp(-1.0), rel=1e-12)
    with pytest.raises(ValueError, match="stand_offset"):
        REWARD_TERMS["stand_position"](dataclasses.replace(s, stand_offset=None), cfg)


def test_stand_velocity_pays_a_stand_that_does_not_creep() -> None:
    s = constructed_state()
    cfg = dataclasses.replace(CFG, stand_velocity_sigma=0.0025)
    assert float(REWARD_TERMS["stand_velocity"](s, cfg)[1]) == 1.0
    creep = torch.tensor([[0.95, -0.15], [0.03, -0.04]], dtype=torch.float64)
    crept = dataclasses.replace(s, mean_lin_vel=creep)
    # a 5 cm/s mean creep, sigma (5 cm/s)^2
    assert float(REWARD_TERMS["stand_velocity"](crept, cfg)[1]) == pytest.approx(math.exp(-1.0), rel=1e-12)
    turn = dataclasses.replace(s, command=torch.tensor([[0.0, 0.0, 0.5]] * 2, dtype=torch.float64))
    assert float(REWARD_TERMS["stand_velocity"](turn, cfg)[1]) == 0.0, "a turn on the spot is no stand"
    with pytest.raises(ValueError, match="stand_velocity_sigma"):
        dataclasses.replace(CFG, stand_velocity_sigma=0.0)


def test_gait_terms_follow_the_clock_schedule() -> None:
    s = constructed_state()
    # Robot 1, phase 0.7: the left foot swings (in the air: right), the right foot should stand.
    assert float(REWARD_TERMS["gait_contact"](s, CFG)[1]) == 0.5
    # Only the scheduled swing foot off the ground pays: the left at 0.3 m.
    assert float(REWARD_TERMS["swing_height"](s, CFG)[1]) == pytest.approx((0.3 - 0.08) ** 2)
    np.testing.assert_array_equal(
        gait_stance(torch.tensor([0.0, 0.25, 0.52, 0.55, 0.99], dtype=torch.float64), 0.55),
        [[True, True], [True, False], [True, True], [False, True], [False, True]],
    )
    # Mid-swing of the left leg (phase 0.55 + 0.225): the full amplitude, the right leg at q0.
    ref = gait_joint_reference(
        torch.tensor([0.775], dtype=torch.float64), torch.zeros(26, dtype=torch.float64), CFG
    )
    np.testing.assert_allclose(ref[0, :6], [0.0, 0.0, -0.25, 0.5, -0.25, 0.0], atol=1e-12)
    np.testing.assert_array_equal(ref[0, 6:], 0.0)
    no_clock = dataclasses.replace(s, gait_phase=None)
    with pytest.raises(ValueError, match="need a gait clock"):
        REWARD_TERMS["gait_contact"](no_clock, CFG)


def test_a_still_command_holds_both_feet_in_stance_for_the_gait_terms() -> None:
    s = constructed_state()
    held_cfg = dataclasses.replace(CFG, gait_still_stance=True)
    names = ("gait_contact", "swing_height", "gait_joint_ref")
    plain = {n: REWARD_TERMS[n](s, CFG) for n in names}
    held = {n: REWARD_TERMS[n](s, held_cfg) for n in names}
    # Robot 0 is commanded to move: the clock's schedule stands.
    for n in names:
        assert float(held[n][0]) == float(plain[n][0]), n
    # Robot 1, zero command, phase 0.7 with both feet in the air: both should stand, none swings,
    # and the reference is q0, which is its pose.
    assert float(plain["gait_contact"][1]) == 0.5 and float(held["gait_contact"][1]) == 0.0
    assert float(plain["swing_height"][1]) > 0.0 and float(held["swing_height"][1]) == 0.0
    assert float(plain["gait_joint_ref"][1]) < 1.0 and float(held["gait_joint_ref"][1]) == 1.0
    # A turn on the spot moves: the clock's schedule stands.
    turn = dataclasses.replace(s, command=torch.tensor([[0.0, 0.0, 0.5]] * 2, dtype=torch.float64))
    assert float(REWARD_TERMS["gait_contact"](turn, held_cfg)[1]) == 0.5


def test_the_gait_reference_lifts_the_swing_sole_level() -> None:
    """Forward kinematics of the URDF (tgmp, checked against MuJoCo elsewhere): the reference's
    mid-swing flexion raises the sole towards the hip and keeps it level."""
    robot = tgmp.RobotModel.from_urdf(str(URDF))
    q0 = np.zeros(robot.dof)
    q0[:26] = tgmp.DEFAULT_Q0
    swing = q0.copy()
    swing[:12] += 0.25 * LEG_FLEX * np.repeat([1.0, 0.0], 6)
    poses = robot.forward_kinematics(np.stack([q0, swing]))
    foot = robot.link_index("leg_l6_link")
    lift = poses[1, foot, 2] - poses[0, foot, 2]
    assert 0.05 < lift < 0.15, lift
    quat = poses[:, foot, 3:]
    assert abs(abs(float(np.dot(quat[0], quat[1]))) - 1.0) < 1e-6


def _mujoco_legs():
    """The URDF in MuJoCo (base fixed, the independent oracle): the model, its data and the
    qpos address of each leg joint, left then right."""
    mujoco = pytest.importorskip("mujoco")
    from tgmp_train.envs.config import RobotConfig
    from tgmp_train.envs.scene import load_robot_spec

    model = load_robot_spec(RobotConfig(urdf=URDF)).compile()
    adr = [model.joint(f"leg_{side}{k}_joint").qposadr[0] for side in "lr" for k in range(1, 7)]
    return mujoco, model, mujoco.MjData(model), np.array(adr)


def _feet(legs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's positions (M, 2, 3) and orientations (M, 2, 4) of both ankle-pitch links for M
    leg poses (M, 12)."""
    mujoco, model, data, adr = _mujoco_legs()
    pos, quat = [], []
    for q in legs:
        data.qpos[:] = 0.0
        data.qpos[adr] = q
        mujoco.mj_kinematics(model, data)
        ids = [model.body(f"leg_{side}6_link").id for side in "lr"]
        pos.append(data.xpos[ids].copy())
        quat.append(data.xquat[ids].copy())
    return np.array(pos), np.array(quat)


def test_the_stride_rate_is_half_a_stance_over_the_hip_to_ankle_distance() -> None:
    robot = RobotSpec.from_urdf(URDF)
    q0 = np.asarray(tgmp.DEFAULT_Q0)
    mujoco, model, data, adr = _mujoco_legs()
    data.qpos[adr] = q0[:12]
    mujoco.mj_kinematics(model, data)
    hip, ankle = data.xpos[model.body("leg_l3_link").id], data.xpos[model.body("leg_l5_link").id]
    length = float(np.linalg.norm(ankle - hip))
    assert 0.5 < length < 0.7, length
    assert gait_stride_rate(robot, q0, 0.44) == pytest.approx(0.22 / length, rel=1e-9)


@pytest.mark.parametrize("speed", [0.5, -0.3, 1.0])
def test_the_stride_reference_carries_the_stance_foot_back_at_the_commanded_speed(speed: float) -> None:
    """MuJoCo's kinematics of the reference over one gait cycle: each stance foot moves from in
    front of the hip to behind it (forward command) by the commanded speed times the stance
    duration, at a steady pace and with the sole level, and the swing brings it back."""
    robot = RobotSpec.from_urdf(URDF)
    q0 = torch.from_numpy(np.asarray(tgmp.DEFAULT_Q0, dtype=np.float64))
    stance_seconds = 0.44
    rate = gait_stride_rate(robot, q0.numpy(), stance_seconds)
    cfg = RewardConfig(stance_fraction=0.55)
    phase = torch.linspace(0.0, 1.0, 41, dtype=torch.float64)[:-1]
    command = torch.full_like(phase, speed)
    ref = gait_joint_reference(phase, q0, cfg, command, rate).numpy()
    pos, quat = _feet(ref)
    pos0, quat0 = _feet(q0[:12].numpy()[None])
    stance = gait_stance(phase, cfg.stance_fraction).numpy()
    for leg in range(2):
        x = pos[:, leg, 0]
        start = np.flatnonzero(stance[:, leg] & ~np.roll(stance[:, leg], 1))[0]
        order = np.roll(np.arange(40), -start)  # the cycle from this leg's touchdown
        xs = x[order]
        n_stance = int(stance[:, leg].sum())
        travel = xs[n_stance - 1] - xs[0]
        # From touchdown (leg phase 0) to the last stance sample, a part of the stance (the foot's
        # x is the sine of the swept angle about the hip: within 1 % of linear in the angle).
        last = float((phase[order[n_stance - 1]] + 0.5 * leg) % 1.0)
        expected = -speed * stance_seconds * last / cfg.stance_fraction
        assert travel == pytest.approx(expected, rel=0.02), (leg, travel, expected)
        pace = np.diff(xs[:n_stance])
        assert np.all(np.sign(pace) == -np.sign(speed))
        assert pace.max() / pace.min() < 1.1
        # Centred on the q0 foot, and back in front (or behind) at the end of the swing.
        assert xs[0] + xs[n_stance] == pytest.approx(2 * pos0[0, leg, 0], abs=0.2 * abs(travel))
        assert np.sign(xs[-1] - pos0[0, leg, 0]) == np.sign(speed)
        # The sole keeps q0's orientation over the stance (the swing's lift is checked below).
        dots = np.abs(np.einsum("mi,i->m", quat[order[:n_stance], leg], quat0[0, leg]))
        np.testing.assert_allclose(dots, 1.0, atol=1e-9)


def test_the_stride_is_off_unless_asked_and_is_none_on_a_zero_command() -> None:
    q0 = torch.zeros(26, dtype=torch.float64)
    phase = torch.tensor([0.1, 0.4, 0.7], dtype=torch.float64)
    plain = gait_joint_reference(phase, q0, CFG)
    zero = gait_joint_reference(phase, q0, CFG, torch.zeros(3, dtype=torch.float64), 0.37)
    np.testing.assert_array_equal(plain, zero)
    moving = gait_joint_reference(phase, q0, CFG, torch.full((3,), 0.5, dtype=torch.float64), 0.37)
    assert float(torch.abs(moving - plain).max()) > 0.1
    s = constructed_state()
    stride_cfg = dataclasses.replace(CFG, gait_stride=True)
    with pytest.raises(ValueError, match="gait_stride needs StepState.gait_stride_rate"):
        REWARD_TERMS["gait_joint_ref"](s, stride_cfg)
    # Robot 0 is commanded 1 m/s forward: its reference strides, so its reward changes; robot 1's
    # command is zero and its reward does not.
    striding = dataclasses.replace(s, gait_stride_rate=0.37)
    paid = REWARD_TERMS["gait_joint_ref"](striding, stride_cfg)
    before = REWARD_TERMS["gait_joint_ref"](s, CFG)
    assert float(paid[0]) != float(before[0])
    assert float(paid[1]) == float(before[1])


def test_every_term_has_a_weight() -> None:
    assert set(REWARD_TERMS) == set(RewardTermWeights.__dataclass_fields__)


def test_every_term_declares_its_group_beside_its_weight() -> None:
    groups = {name: term_group(name) for name in REWARD_TERMS}
    assert {n for n, g in groups.items() if g == "task"} == {
        "lin_vel_tracking",
        "lin_vel_tracking_mean",
        "ang_vel_tracking",
    }
    assert {n for n, g in groups.items() if g == "foothold"} == {"foothold_toe", "foothold_sole"}
    assert set(groups.values()) == set(REWARD_GROUPS)
    with pytest.raises(KeyError, match="no reward term 'feet_slid'"):
        term_group("feet_slid")
    with pytest.raises(ValueError, match="reward group must be one of"):
        term(1.0, "style")


def test_a_term_without_a_group_is_refused_not_filed_under_reg(monkeypatch: pytest.MonkeyPatch) -> None:
    @dataclasses.dataclass
    class Forgotten(RewardTermWeights):
        new_term: float = 1.0

    monkeypatch.setattr(config_module, "RewardTermWeights", Forgotten)
    with pytest.raises(KeyError, match="'new_term' declares no group"):
        term_group("new_term")


def test_weighted_sum_uses_the_paper_weights_and_dt() -> None:
    dt = 0.02
    total, terms = compute_rewards(constructed_state(), CFG, dt)
    paper = {
        "lin_vel_tracking": 5.0,
        "ang_vel_tracking": 3.0,
        "joint_vel": -2.0e-3,
        "joint_acc": -2.5e-7,
        "joint_torque": -1.0e-5,
        "joint_power": -2.0e-5,
        "action_rate": -0.005,
        "action_smoothness": -0.01,
        "joint_limit": -1.0,
        "feet_slide": -0.1,
        "contact_force": -0.001,
        "termination": -200.0,
        "foothold_toe": 1.0,
        "foothold_sole": 1.0,
    }
    # The opt-in terms are off by default: the paper's table is the default total.
    assert RewardTermWeights().feet_air_time == 0.0 and RewardTermWeights().orientation == 0.0
    assert RewardTermWeights().single_stance == 0.0
    assert RewardTermWeights().gait_contact == 0.0 and RewardTermWeights().swing_height == 0.0
    assert RewardTermWeights().gait_joint_ref == 0.0
    expected = sum(paper[k] * dt * EXPECTED_ROBOT0[k] for k in paper)
    assert float(total[0]) == pytest.approx(expected, rel=1e-12)
    assert float(terms["termination"][1]) == pytest.approx(-200.0 * dt)


def test_termination_flags_on_a_constructed_state() -> None:
    s = constructed_state()
    flags = termination_flags(s, TerminationConfig(max_joint_acc=50.0))
    # Robot 0: past two joint limits and 100 rad/s^2 > 50; robot 1: non-foot contact, low and tilted 1.2 rad.
    assert flags["joint_limit"].tolist() == [True, False]
    assert flags["joint_acc"].tolist() == [True, False]
    assert flags["non_foot_contact"].tolist() == [False, True]
    assert flags["fall"].tolist() == [False, True]
    flags = termination_flags(
        s, TerminationConfig(joint_limit_margin=0.2, max_joint_acc=150.0, min_base_height=0.3)
    )
    assert flags["joint_limit"].tolist() == [False, False]
    assert flags["joint_acc"].tolist() == [False, False]
    assert flags["fall"].tolist() == [False, True]  # still tilted beyond 1.0 rad


def test_evaluation_outcomes() -> None:
    n = 5
    none = torch.zeros(n, dtype=torch.bool)
    flags = {k: none.clone() for k in ("non_foot_contact", "joint_limit", "joint_acc", "fall")}
    flags["non_foot_contact"][1] = True
    flags["joint_acc"][2] = True
    reached = torch.tensor([True, True, False, False, False])
    elapsed = torch.tensor([5.0, 5.0, 5.0, 20.0, 3.0], dtype=torch.float64)
    outcome = evaluation_outcome(flags, reached, elapsed, time_limit=20.0)
    assert outcome.tolist() == [
        Outcome.SUCCESS,
        Outcome.NON_FOOT_CONTACT,  # a collision in the step that reaches the goal is a failure
        Outcome.JOINT_ACC,
        Outcome.TIMEOUT,
        Outcome.RUNNING,
    ]
