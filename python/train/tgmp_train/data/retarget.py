"""Retargeting human BVH motion to the Kuavo by inverse kinematics over MuJoCo (mink).

Pipeline, per clip:

1. Human forward kinematics (:mod:`tgmp_train.data.bvh`), subsampled to the output frame rate, and
   turned into a canonical frame where the rest-pose human faces +x with its left on +y (the
   robot's conventions).
2. Scaling by body size: leg points are scaled by robot leg length / human leg length about the
   ground (the human's stance ankle height is mapped to the robot's ankle height above its sole),
   arm points by the arm-length ratio about the robot's own shoulder.
3. Targets for mink frame tasks: base pose (from the human pelvis), foot pose (ankle position,
   heading and pitch from the ankle-toe vector, no roll), knee, elbow and wrist positions; a
   posture task towards the default stance regularises the redundant joints, and MuJoCo's joint
   ranges are hard limits. Each frame starts from the previous solution.
4. Ground registration: the whole motion is shifted vertically so that the lower sole centre
   (MuJoCo sites at the Rust end-effector points) sits on z = 0, taking the median over frames.

The result is a :class:`Motion` with ``local_body_pos`` and ``link_body_list`` filled in, written by
:func:`tgmp_train.data.gmr.save_gmr_pickle` in GMR's own layout.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import mink
import mujoco
import numpy as np
import numpy.typing as npt
import tgmp
from scipy.spatial.transform import Rotation

from tgmp_train.data.bvh import BvhMotion, load_bvh
from tgmp_train.data.errors import FrameRateError
from tgmp_train.data.gmr import save_gmr_pickle
from tgmp_train.data.kuavo_mujoco import BASE_BODY, ROOT_POS, ROOT_QUAT, KuavoMujoco
from tgmp_train.data.motion import ClampReport, Motion, clamp_to_limits
from tgmp_train.data.robot import RobotSpec
from tgmp_train.robot_assets import KUAVO_URDF

logger = logging.getLogger("tgmp_train")

FloatArray = npt.NDArray[np.float64]

#: The default standing pose of the 26 policy joints (tgmp-core ``kuavo::DEFAULT_Q0``), radians.
DEFAULT_STANCE: tuple[float, ...] = tuple(tgmp.DEFAULT_Q0)


@dataclass(frozen=True)
class HumanSkeletonMap:
    """Which human joints play which robot role (defaults: the CMU BVH skeleton)."""

    pelvis: str = "Hips"
    """The root joint whose orientation drives the robot base."""
    hips: tuple[str, str] = ("LeftHip", "RightHip")
    """Left and right hip joints (upper-leg origins)."""
    knees: tuple[str, str] = ("LeftKnee", "RightKnee")
    """Left and right knees."""
    ankles: tuple[str, str] = ("LeftAnkle", "RightAnkle")
    """Left and right ankles."""
    toes: tuple[str, str] = ("LeftToe", "RightToe")
    """Left and right toe joints (give the foot heading and pitch)."""
    shoulders: tuple[str, str] = ("LeftShoulder", "RightShoulder")
    """Left and right shoulder joints (upper-arm origins)."""
    elbows: tuple[str, str] = ("LeftElbow", "RightElbow")
    """Left and right elbows."""
    wrists: tuple[str, str] = ("LeftWrist", "RightWrist")
    """Left and right wrists."""


@dataclass(frozen=True)
class RobotSkeletonMap:
    """The robot bodies matched to the human joints of :class:`HumanSkeletonMap`."""

    hips: tuple[str, str] = ("leg_l3_link", "leg_r3_link")
    """Hip-pitch links (hip centres)."""
    knees: tuple[str, str] = ("leg_l4_link", "leg_r4_link")
    """Knee links."""
    feet: tuple[str, str] = ("leg_l6_link", "leg_r6_link")
    """Ankle-roll links (the feet)."""
    shoulders: tuple[str, str] = ("zarm_l1_link", "zarm_r1_link")
    """Shoulder-pitch links."""
    elbows: tuple[str, str] = ("zarm_l4_link", "zarm_r4_link")
    """Elbow links."""
    wrists: tuple[str, str] = ("zarm_l7_link", "zarm_r7_link")
    """Wrist-pitch links."""


@dataclass(frozen=True)
class RetargetConfig:
    """Settings of :func:`retarget_bvh`."""

    fps: float = 30.0
    """Output frame rate, Hz (the BVH is subsampled by the nearest integer stride)."""
    base_position_cost: float = 5.0
    """Cost on the base position error."""
    base_orientation_cost: float = 0.5
    """Cost on the base orientation error."""
    foot_position_cost: float = 10.0
    """Cost on each ankle position error."""
    foot_orientation_cost: float = 2.0
    """Cost on each foot orientation error."""
    knee_position_cost: float = 0.5
    """Cost on each knee position error."""
    elbow_position_cost: float = 0.5
    """Cost on each elbow position error."""
    wrist_position_cost: float = 1.0
    """Cost on each wrist position error."""
    posture_cost: float = 0.1
    """Cost pulling the joints towards the default stance."""
    iterations: int = 40
    """IK iterations per frame (fewer when converged)."""
    step_dt: float = 0.2
    """Integration step of each IK iteration, seconds (mink's ``dt``)."""
    damping: float = 1e-3
    """Levenberg-Marquardt damping of the IK least squares."""
    convergence: float = 1e-4
    """Stop a frame's iterations when the joint update norm falls below this (rad)."""
    restart_error: float = 0.05
    """Weighted squared task error above which a frame is solved again from the default stance
    (the better of the two solutions is kept): recovers from IK local minima after extreme poses."""
    stance_percentile: float = 10.0
    """Percentile of the human's lower ankle height taken as its stance ankle height."""
    stance_band: float = 0.02
    """Human ankle height above its stance height below which a foot counts as flat on the ground
    (sets the foot-pitch baseline), metres."""
    solver: str = "daqp"
    """QP solver used by mink."""
    human: HumanSkeletonMap = field(default_factory=HumanSkeletonMap)
    """Human joints."""
    robot: RobotSkeletonMap = field(default_factory=RobotSkeletonMap)
    """Robot bodies."""


@dataclass(frozen=True)
class RetargetReport:
    """How well the IK met its targets, and what was adjusted after it.

    Attributes:
        leg_scale: Robot / human leg length.
        arm_scale: Robot / human arm length.
        foot_error_mean: Mean ankle position error over frames and feet, metres.
        foot_error_max: Largest ankle position error, metres.
        wrist_error_mean: Mean wrist position error, metres.
        ground_offset: Vertical shift applied for ground registration, metres.
        clamp: Joint-limit clamping report of the output.
    """

    leg_scale: float
    arm_scale: float
    foot_error_mean: float
    foot_error_max: float
    wrist_error_mean: float
    ground_offset: float
    clamp: ClampReport


def canonical_basis(bvh: BvhMotion, human: HumanSkeletonMap) -> FloatArray:
    """The frame in which the rest-pose human faces +x with its left on +y.

    Args:
        bvh: The human motion.
        human: Which joints are the hips.

    Returns:
        Shape (3, 3): columns (forward, left, up) in the z-up world; ``p @ basis`` expresses world
        points in the canonical frame.
    """
    rest = np.zeros((len(bvh.joint_names), 3))
    for j, parent in enumerate(bvh.parents):
        rest[j] = bvh.offsets[j] + (rest[parent] if parent >= 0 else 0.0)
    rest = rest @ bvh.basis.T
    left = rest[bvh.index(human.hips[0])] - rest[bvh.index(human.hips[1])]
    up = np.array([0.0, 0.0, 1.0])
    left = left - left.dot(up) * up
    left /= np.linalg.norm(left)
    forward = np.cross(left, up)
    return np.stack([forward, left, up], axis=1)


def _segment(bvh: BvhMotion, child: str) -> float:
    return float(np.linalg.norm(bvh.offsets[bvh.index(child)]))


def _foot_rotation(ankle: FloatArray, toe: FloatArray, stance: npt.NDArray[np.bool_]) -> FloatArray:
    """Foot orientation from the ankle-toe vector: heading and pitch relative to stance, no roll."""
    d = toe - ankle
    yaw = np.arctan2(d[:, 1], d[:, 0])
    angle = np.arctan2(-d[:, 2], np.linalg.norm(d[:, :2], axis=1))
    baseline = np.median(angle[stance]) if stance.any() else np.median(angle)
    return Rotation.from_euler("ZY", np.stack([yaw, angle - baseline], axis=1)).as_matrix()


def _quat_wxyz(rotation: FloatArray) -> FloatArray:
    return Rotation.from_matrix(rotation).as_quat(scalar_first=True)


def _solve_frame(
    configuration: mink.Configuration,
    tasks: list[mink.Task],
    limits: list[mink.ConfigurationLimit],
    config: RetargetConfig,
) -> FloatArray:
    """Iterates the IK from the current configuration; returns the final ``qpos`` (a copy)."""
    for _ in range(config.iterations):
        velocity = mink.solve_ik(
            configuration, tasks, config.step_dt, config.solver, damping=config.damping, limits=limits
        )
        configuration.integrate_inplace(velocity, config.step_dt)
        if np.linalg.norm(velocity) * config.step_dt < config.convergence:
            break
    return configuration.q.copy()


def _task_error(configuration: mink.Configuration, tasks: list[mink.Task]) -> float:
    """Weighted squared error of the frame tasks at the current configuration."""
    return float(sum(np.sum((task.cost * task.compute_error(configuration)) ** 2) for task in tasks))


def _task_error_of(configuration: mink.Configuration, tasks: list[mink.Task], qpos: FloatArray) -> float:
    """Weighted squared error of the frame tasks at ``qpos``, leaving the configuration there."""
    current = configuration.q.copy()
    configuration.update(qpos)
    error = _task_error(configuration, tasks)
    configuration.update(current)
    return error


def retarget_bvh(
    bvh: BvhMotion, robot: RobotSpec, config: RetargetConfig | None = None
) -> tuple[Motion, RetargetReport]:
    """Retargets a human BVH clip to the robot.

    Args:
        bvh: The human motion (metres, z up).
        robot: The robot (project URDF).
        config: Settings; defaults when omitted.

    Returns:
        The robot motion at ``config.fps`` (GMR fields filled in) and a report.

    Raises:
        FrameRateError: ``config.fps`` above the clip's frame rate or not positive.
        MotionFormatError: The skeleton lacks a joint of the map.
    """
    config = config or RetargetConfig()
    if not config.fps > 0 or config.fps > bvh.fps * 1.0001:
        raise FrameRateError(f"output fps {config.fps} must be in (0, {bvh.fps:.3f}]")
    human, rmap = config.human, config.robot
    step = max(1, round(bvh.fps / config.fps))
    positions, rotations = bvh.forward_kinematics()
    basis = canonical_basis(bvh, human)
    positions = positions[::step] @ basis
    rotations = basis.T @ rotations[::step] @ basis
    num_frames = positions.shape[0]

    def joint(name: str) -> FloatArray:
        return positions[:, bvh.index(name)]

    kuavo = KuavoMujoco.build(robot)
    model = kuavo.model
    data = mujoco.MjData(model)
    data.qpos[:] = kuavo.qpos(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(len(DEFAULT_STANCE)))
    mujoco.mj_kinematics(model, data)

    def body(name: str) -> FloatArray:
        return data.xpos[model.body(name).id].copy()

    robot_leg = np.linalg.norm(body(rmap.knees[0]) - body(rmap.hips[0])) + np.linalg.norm(
        body(rmap.feet[0]) - body(rmap.knees[0])
    )
    robot_arm = np.linalg.norm(body(rmap.elbows[0]) - body(rmap.shoulders[0])) + np.linalg.norm(
        body(rmap.wrists[0]) - body(rmap.elbows[0])
    )
    leg_scale = float(robot_leg / (_segment(bvh, human.knees[0]) + _segment(bvh, human.ankles[0])))
    arm_scale = float(robot_arm / (_segment(bvh, human.elbows[0]) + _segment(bvh, human.wrists[0])))
    hip_mid_offset = 0.5 * (body(rmap.hips[0]) + body(rmap.hips[1]))
    shoulder_offsets = [body(s) for s in rmap.shoulders]
    ankle_height = float(body(rmap.feet[0])[2] - data.site_xpos[kuavo.site_ids[0]][2])

    ankles = [joint(a) for a in human.ankles]
    lowest_ankle = np.minimum(ankles[0][:, 2], ankles[1][:, 2])
    ground = float(np.percentile(lowest_ankle, config.stance_percentile))
    origin = np.array([0.0, 0.0, ground])
    lift = np.array([0.0, 0.0, ankle_height])

    def lower(p: FloatArray) -> FloatArray:
        return leg_scale * (p - origin) + lift

    base_rot = rotations[:, bvh.index(human.pelvis)]
    hip_mid = lower(0.5 * (joint(human.hips[0]) + joint(human.hips[1])))
    base_pos = hip_mid - np.einsum("tij,j->ti", base_rot, hip_mid_offset)
    foot_pos = [lower(a) for a in ankles]
    foot_rot = [
        _foot_rotation(ankles[k], joint(human.toes[k]), ankles[k][:, 2] < ground + config.stance_band)
        for k in range(2)
    ]
    knee_pos = [lower(joint(k)) for k in human.knees]
    shoulder_pos = [base_pos + np.einsum("tij,j->ti", base_rot, o) for o in shoulder_offsets]
    elbow_pos = [
        shoulder_pos[k] + arm_scale * (joint(human.elbows[k]) - joint(human.shoulders[k])) for k in range(2)
    ]
    wrist_pos = [
        shoulder_pos[k] + arm_scale * (joint(human.wrists[k]) - joint(human.shoulders[k])) for k in range(2)
    ]

    def frame_task(name: str, position_cost: float, orientation_cost: float) -> mink.FrameTask:
        return mink.FrameTask(name, "body", position_cost=position_cost, orientation_cost=orientation_cost)

    base_task = frame_task(BASE_BODY, config.base_position_cost, config.base_orientation_cost)
    foot_tasks = [frame_task(f, config.foot_position_cost, config.foot_orientation_cost) for f in rmap.feet]
    knee_tasks = [frame_task(k, config.knee_position_cost, 0.0) for k in rmap.knees]
    elbow_tasks = [frame_task(e, config.elbow_position_cost, 0.0) for e in rmap.elbows]
    wrist_tasks = [frame_task(w, config.wrist_position_cost, 0.0) for w in rmap.wrists]
    posture = mink.PostureTask(model, cost=config.posture_cost)
    stance_qpos = kuavo.qpos(base_pos[0], _quat_wxyz(base_rot[0]), DEFAULT_STANCE)
    posture.set_target(stance_qpos)
    tasks = [base_task, *foot_tasks, *knee_tasks, *elbow_tasks, *wrist_tasks, posture]
    limits = [mink.ConfigurationLimit(model)]
    configuration = mink.Configuration(model, stance_qpos)

    def se3(rotation: FloatArray, translation: FloatArray) -> mink.SE3:
        return mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rotation), translation)

    identity = np.eye(3)
    qpos_out = np.empty((num_frames, model.nq))
    foot_err = np.empty((num_frames, 2))
    wrist_err = np.empty((num_frames, 2))
    for t in range(num_frames):
        base_task.set_target(se3(base_rot[t], base_pos[t]))
        for k in range(2):
            foot_tasks[k].set_target(se3(foot_rot[k][t], foot_pos[k][t]))
            knee_tasks[k].set_target(se3(identity, knee_pos[k][t]))
            elbow_tasks[k].set_target(se3(identity, elbow_pos[k][t]))
            wrist_tasks[k].set_target(se3(identity, wrist_pos[k][t]))
        warm = _solve_frame(configuration, tasks, limits, config)
        if _task_error(configuration, tasks[:-1]) > config.restart_error:
            configuration.update(kuavo.qpos(base_pos[t], _quat_wxyz(base_rot[t]), DEFAULT_STANCE))
            _solve_frame(configuration, tasks, limits, config)
            if _task_error(configuration, tasks[:-1]) > _task_error_of(configuration, tasks[:-1], warm):
                configuration.update(warm)
        qpos_out[t] = configuration.q
        for k in range(2):
            foot_err[t, k] = np.linalg.norm(
                configuration.get_transform_frame_to_world(rmap.feet[k], "body").translation()
                - foot_pos[k][t]
            )
            wrist_err[t, k] = np.linalg.norm(
                configuration.get_transform_frame_to_world(rmap.wrists[k], "body").translation()
                - wrist_pos[k][t]
            )

    root_pos = qpos_out[:, ROOT_POS].copy()
    root_quat = qpos_out[:, ROOT_QUAT].copy()
    dof_pos = qpos_out[:, kuavo.joint_qpos]
    soles = kuavo.site_positions(root_pos, root_quat, dof_pos)[:, :2, 2]
    offset = float(np.median(soles.min(axis=1)))
    root_pos[:, 2] -= offset

    link_names = tuple(model.body(b).name for b in range(1, model.nbody))
    local = np.empty((num_frames, len(link_names), 3))
    for t in range(num_frames):
        data.qpos[:] = kuavo.qpos(root_pos[t], root_quat[t], dof_pos[t])
        mujoco.mj_kinematics(model, data)
        base_id = model.body(BASE_BODY).id
        local[t] = (data.xpos[1:] - data.xpos[base_id]) @ data.xmat[base_id].reshape(3, 3)
    motion = Motion(
        fps=bvh.fps / step,
        root_pos=root_pos,
        root_quat=root_quat,
        dof_pos=dof_pos,
        joint_names=robot.joint_names,
        local_body_pos=local,
        link_body_list=link_names,
    )
    motion, clamp = clamp_to_limits(motion, robot)
    report = RetargetReport(
        leg_scale=leg_scale,
        arm_scale=arm_scale,
        foot_error_mean=float(foot_err.mean()),
        foot_error_max=float(foot_err.max()),
        wrist_error_mean=float(wrist_err.mean()),
        ground_offset=offset,
        clamp=clamp,
    )
    return motion, report


@dataclass
class RetargetArgs:
    """``tgmp-train retarget``: a human BVH clip retargeted to the robot, written as a GMR pickle."""

    bvh: Path
    """Human motion (BVH)."""
    output: Path
    """Robot motion file to write (GMR ``.pkl``), the input of ``collect-motions`` and ``train-expert``."""
    urdf: Path = KUAVO_URDF
    """Robot URDF."""
    scale: float = 1.0
    """Factor from the BVH's length unit to metres (0.01 for centimetres)."""
    up_axis: Literal["y", "z"] = "y"
    """The BVH's up axis."""
    config: RetargetConfig = field(default_factory=RetargetConfig)
    """IK settings."""


def retarget_file(args: RetargetArgs) -> RetargetReport:
    """Loads ``args.bvh``, retargets it and writes ``args.output``.

    Returns:
        The retargeting report (also logged).

    Raises:
        MotionFormatError: The BVH file is malformed (the message names the file and the problem).
        FrameRateError: The requested frame rate is above the BVH's.
    """
    bvh = load_bvh(args.bvh, scale=args.scale, up_axis=args.up_axis)
    motion, report = retarget_bvh(bvh, RobotSpec.from_urdf(args.urdf), args.config)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    save_gmr_pickle(motion, args.output)
    logger.info(
        "wrote %s: %d frames at %.1f Hz; ankle error mean %.3f m (max %.3f m), wrist %.3f m; "
        "%d joint values clamped to their limits",
        args.output,
        motion.num_frames,
        motion.fps,
        report.foot_error_mean,
        report.foot_error_max,
        report.wrist_error_mean,
        report.clamp.values_clamped,
    )
    return report
