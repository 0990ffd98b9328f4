"""Build the MuJoCo model of one Kuavo robot standing on the whole terrain grid.

The model holds one robot and every terrain tile; the N robots of the environment are N states of
this one model (stepped by `mujoco.rollout`), each placed on its own tile. Robots therefore never
touch each other, and domain randomisation of model parameters (mass, CoM, friction) lives in a few
copies of the model (see `backend.py`).

Robot geoms collide with the terrain only (`contype`/`conaffinity` bits below) unless
`RobotConfig.self_collision` is set. Each policy joint gets a MuJoCo `position` actuator, which is
exactly the contract's PD law `tau = clip(Kp (q* - q) - Kd qdot, -effort, effort)` evaluated inside every
physics step; the two head joints get a PD holding them at yaw 0 and `RobotConfig.head_pitch`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np

from tgmp_train.envs.config import HEAD_JOINTS, POLICY_JOINTS, RobotConfig, SimConfig

#: Prefix of every robot element in the scene.
ROBOT_PREFIX = "robot/"

# Collision bits: robot geoms (2) collide with terrain geoms (1) only.
_TERRAIN_CONTYPE, _TERRAIN_CONAFFINITY = 1, 2
_ROBOT_CONTYPE, _ROBOT_CONAFFINITY = 2, 1
_ROBOT_SELF_BITS = 3

# Contact-sensor integer parameters: data bits (found = 1, force = 2), reduce (3 = net force), num.
_CONTACT_FOUND_FORCE = (3, 3, 1)

_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


class SceneError(ValueError):
    """The robot description or the terrain MJCF cannot make a scene (names the bad element)."""


@dataclass(frozen=True)
class SceneLayout:
    """Where each quantity the environment reads lives in the compiled model and its state.

    Attributes:
        qpos_joints: (26,) qpos addresses of the policy joints.
        qvel_joints: (26,) qvel addresses of the policy joints.
        qpos_root: qpos address of the free joint (7 numbers: position, quaternion w x y z).
        qvel_root: qvel address of the free joint (6 numbers: world linear, body-frame angular).
        joint_limits: (26, 2) position limits of the policy joints, rad.
        effort_limits: (26,) torque limits of the policy joints, Nm.
        policy_actuators: (26,) actuator ids of the policy joints' PD actuators.
        base_body: body id of the base link.
        foot_bodies: (2,) body ids of the left and right foot links.
        sensor_torque: slice of sensordata with the 26 actuator torques.
        sensor_foot_pos: slice with the two foot-link origins (2 x 3, world).
        sensor_foot_quat: slice with the two foot-link orientations (2 x 4, w x y z, world).
        sensor_sole_pos: slice with the two sole-centre positions (2 x 3, world).
        sensor_sole_vel: slice with the two sole-centre linear velocities (2 x 3, world).
        sensor_foot_contact: slice with per foot [found, fx, fy, fz] (2 x 4, net force, world).
        sensor_robot_contact: slice with [found, fx, fy, fz] of the whole robot against the terrain.
        terrain_geoms: (G,) geom ids of the terrain.
        robot_geoms: (R,) geom ids of the robot.
    """

    qpos_joints: np.ndarray
    qvel_joints: np.ndarray
    qpos_root: int
    qvel_root: int
    joint_limits: np.ndarray
    effort_limits: np.ndarray
    policy_actuators: np.ndarray
    base_body: int
    foot_bodies: np.ndarray
    sensor_torque: slice
    sensor_foot_pos: slice
    sensor_foot_quat: slice
    sensor_sole_pos: slice
    sensor_sole_vel: slice
    sensor_foot_contact: slice
    sensor_robot_contact: slice
    terrain_geoms: np.ndarray
    robot_geoms: np.ndarray


def load_robot_spec(cfg: RobotConfig) -> mujoco.MjSpec:
    """Parse the robot URDF into an MjSpec, keeping static links as bodies until the scene compiles.

    Any `<mujoco>` compiler block in the URDF is replaced so that the base link stays a body (it gets
    the free joint later) and visual-only geometry is dropped.

    Args:
        cfg: Robot configuration (its `urdf` is read).

    Returns:
        The robot's spec.

    Raises:
        SceneError: The file is missing, or is not a URDF MuJoCo can read.
    """
    if not cfg.urdf.is_file():
        raise SceneError(f"robot URDF not found: {cfg.urdf}")
    root = ET.parse(cfg.urdf).getroot()
    for element in root.findall("mujoco"):
        root.remove(element)
    block = ET.SubElement(root, "mujoco")
    ET.SubElement(block, "compiler", fusestatic="false", discardvisual="true", balanceinertia="true")
    try:
        return mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
    except ValueError as err:
        raise SceneError(f"MuJoCo cannot read {cfg.urdf}: {err}") from err


def build_scene(
    robot_cfg: RobotConfig, sim_cfg: SimConfig, terrain_mjcf: str, friction: float
) -> tuple[mujoco.MjSpec, mujoco.MjModel, SceneLayout]:
    """Compose robot and terrain into one model.

    Args:
        robot_cfg: Robot, PD gains and joint dynamics.
        sim_cfg: Timestep, integrator and solver settings.
        terrain_mjcf: MJCF of the terrain (`tgmp.Terrain.to_mjcf()`), geoms in its worldbody.
        friction: Sliding friction of terrain and robot geoms.

    Returns:
        The scene spec, its compiled model, and the layout of the quantities the environment reads.

    Raises:
        SceneError: A configured joint or link is missing, the config has the wrong length, or the
            terrain MJCF does not parse.
    """
    for name in ("q0", "kp", "kd", "armature", "damping", "frictionloss"):
        if len(getattr(robot_cfg, name)) != len(POLICY_JOINTS):
            raise SceneError(f"RobotConfig.{name} has {len(getattr(robot_cfg, name))} values, expected 26")
    limits = robot_cfg.effort_limits
    if limits is not None and (
        len(limits) != len(POLICY_JOINTS) or not all(math.isfinite(e) and e > 0.0 for e in limits)
    ):
        raise SceneError(f"RobotConfig.effort_limits must be 26 finite torques > 0 Nm, got {list(limits)}")
    try:
        scene = mujoco.MjSpec.from_string(terrain_mjcf)
    except ValueError as err:
        raise SceneError(f"terrain MJCF does not parse: {err}") from err
    _configure_options(scene, sim_cfg)
    terrain_geom_names = _tag_terrain(scene, friction)

    robot = load_robot_spec(robot_cfg)
    base = robot.body(robot_cfg.base_link)
    if base is None:
        raise SceneError(f"base link {robot_cfg.base_link!r} not in {robot_cfg.urdf}")
    robot_base = scene.worldbody.add_frame().attach_body(base, ROBOT_PREFIX, "")
    robot_base.add_freejoint(name=ROBOT_PREFIX + "root")
    _configure_joints(scene, robot_cfg)
    _configure_robot_geoms(robot_base, robot_cfg, friction)
    _add_actuators(scene, robot_cfg)
    _add_sensors(scene, robot_cfg)
    _add_visuals(scene)
    try:
        model = scene.compile()
    except ValueError as err:
        raise SceneError(f"scene does not compile: {err}") from err
    return scene, model, _layout(model, robot_cfg, terrain_geom_names)


def _configure_options(scene: mujoco.MjSpec, sim_cfg: SimConfig) -> None:
    if sim_cfg.integrator not in _INTEGRATORS:
        raise SceneError(f"unknown integrator {sim_cfg.integrator!r}; known: {sorted(_INTEGRATORS)}")
    scene.compiler.fusestatic = True
    scene.option.timestep = sim_cfg.timestep
    scene.option.integrator = _INTEGRATORS[sim_cfg.integrator]
    scene.option.iterations = sim_cfg.iterations
    scene.option.ls_iterations = sim_cfg.ls_iterations


def _tag_terrain(scene: mujoco.MjSpec, friction: float) -> list[str]:
    names = []
    for index, geom in enumerate(scene.worldbody.geoms):
        if not geom.name:
            geom.name = f"terrain_{index}"
        geom.contype = _TERRAIN_CONTYPE
        geom.conaffinity = _TERRAIN_CONAFFINITY
        geom.friction = [friction, geom.friction[1], geom.friction[2]]
        names.append(geom.name)
    if not names:
        raise SceneError("terrain MJCF has no geoms in its worldbody")
    return names


def _configure_joints(scene: mujoco.MjSpec, cfg: RobotConfig) -> None:
    for i, name in enumerate(POLICY_JOINTS):
        joint = _joint(scene, name)
        joint.armature = cfg.armature[i]
        joint.damping = [cfg.damping[i], 0.0, 0.0]
        joint.frictionloss = cfg.frictionloss[i]
        if cfg.effort_limits is not None:
            joint.actfrcrange = [-cfg.effort_limits[i], cfg.effort_limits[i]]
    for name in HEAD_JOINTS:
        _joint(scene, name)


def _joint(scene: mujoco.MjSpec, name: str) -> mujoco.MjsJoint:
    joint = scene.joint(ROBOT_PREFIX + name)
    if joint is None:
        raise SceneError(f"joint {name!r} not in the robot URDF")
    return joint


def _configure_robot_geoms(base: mujoco.MjsBody, cfg: RobotConfig, friction: float) -> None:
    bits = (
        (_ROBOT_SELF_BITS, _ROBOT_SELF_BITS) if cfg.self_collision else (_ROBOT_CONTYPE, _ROBOT_CONAFFINITY)
    )
    for geom in base.find_all(mujoco.mjtObj.mjOBJ_GEOM):
        geom.contype, geom.conaffinity = bits
        geom.condim = 3
        geom.friction = [friction, geom.friction[1], geom.friction[2]]


def _add_actuators(scene: mujoco.MjSpec, cfg: RobotConfig) -> None:
    gains = [(name, cfg.kp[i], cfg.kd[i]) for i, name in enumerate(POLICY_JOINTS)]
    gains += [(name, cfg.head_kp, cfg.head_kd) for name in HEAD_JOINTS]
    for name, kp, kd in gains:
        joint = _joint(scene, name)
        effort = float(joint.actfrcrange[1])
        if effort <= 0.0:
            raise SceneError(f"joint {name!r} has no effort limit in the URDF")
        actuator = scene.add_actuator(
            name=ROBOT_PREFIX + name.removesuffix("_joint") + "_pd",
            target=joint.name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
        )
        actuator.set_to_position(kp=kp, kv=kd)
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = [-effort, effort]
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE


def _add_sensors(scene: mujoco.MjSpec, cfg: RobotConfig) -> None:
    for name in POLICY_JOINTS:
        scene.add_sensor(
            name=ROBOT_PREFIX + name + "_tau",
            type=mujoco.mjtSensor.mjSENS_ACTUATORFRC,
            objtype=mujoco.mjtObj.mjOBJ_ACTUATOR,
            objname=ROBOT_PREFIX + name.removesuffix("_joint") + "_pd",
        )
    sites = []
    for link in cfg.foot_links:
        body = scene.body(ROBOT_PREFIX + link)
        if body is None:
            raise SceneError(f"foot link {link!r} not in the robot URDF")
        site = body.add_site(name=ROBOT_PREFIX + link + "_sole", pos=list(cfg.sole_center))
        sites.append(site.name)
    frame_sensors = (
        # XBODY: the link frame (MuJoCo's BODY is the inertial frame, here 5.4 cm off and with x and
        # z swapped, not the link frame that `tgmp.foothold_distances` and `tgmp.FootGeometry` use).
        (mujoco.mjtSensor.mjSENS_FRAMEPOS, mujoco.mjtObj.mjOBJ_XBODY, "pos"),
        (mujoco.mjtSensor.mjSENS_FRAMEQUAT, mujoco.mjtObj.mjOBJ_XBODY, "quat"),
        (mujoco.mjtSensor.mjSENS_FRAMEPOS, mujoco.mjtObj.mjOBJ_SITE, "sole_pos"),
        (mujoco.mjtSensor.mjSENS_FRAMELINVEL, mujoco.mjtObj.mjOBJ_SITE, "sole_vel"),
    )
    for kind, objtype, suffix in frame_sensors:
        for link, site in zip(cfg.foot_links, sites, strict=True):
            target = site if objtype == mujoco.mjtObj.mjOBJ_SITE else ROBOT_PREFIX + link
            scene.add_sensor(
                name=f"{ROBOT_PREFIX}{link}_{suffix}", type=kind, objtype=objtype, objname=target
            )
    for link in (*cfg.foot_links, cfg.base_link):
        scene.add_sensor(
            name=ROBOT_PREFIX + link + "_contact",
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_XBODY,
            objname=ROBOT_PREFIX + link,
            reftype=mujoco.mjtObj.mjOBJ_BODY,
            refname="world",
            intprm=list(_CONTACT_FOUND_FORCE),
        )


def _add_visuals(scene: mujoco.MjSpec) -> None:
    scene.worldbody.add_light(
        pos=[0.0, 0.0, 10.0], dir=[0.0, 0.0, -1.0], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    )
    scene.visual.global_.offwidth = 1280
    scene.visual.global_.offheight = 720


def _sensor_slice(model: mujoco.MjModel, first: str, count: int) -> slice:
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, ROBOT_PREFIX + first)
    if sid < 0:
        raise SceneError(f"sensor {first!r} missing from the compiled scene")
    start = int(model.sensor_adr[sid])
    width = int(sum(model.sensor_dim[sid : sid + count]))
    return slice(start, start + width)


def _layout(model: mujoco.MjModel, cfg: RobotConfig, terrain_geom_names: list[str]) -> SceneLayout:
    joint_ids = [model.joint(ROBOT_PREFIX + name).id for name in POLICY_JOINTS]
    root = model.joint(ROBOT_PREFIX + "root").id
    base = model.body(ROBOT_PREFIX + cfg.base_link).id
    feet = np.array([model.body(ROBOT_PREFIX + link).id for link in cfg.foot_links])
    terrain = np.array([model.geom(name).id for name in terrain_geom_names])
    robot = np.array([g for g in range(model.ngeom) if model.body_rootid[model.geom_bodyid[g]] == base])
    left, right = cfg.foot_links
    return SceneLayout(
        qpos_joints=model.jnt_qposadr[joint_ids].copy(),
        qvel_joints=model.jnt_dofadr[joint_ids].copy(),
        qpos_root=int(model.jnt_qposadr[root]),
        qvel_root=int(model.jnt_dofadr[root]),
        joint_limits=model.jnt_range[joint_ids].copy(),
        effort_limits=model.jnt_actfrcrange[joint_ids, 1].copy(),
        policy_actuators=np.array(
            [model.actuator(ROBOT_PREFIX + name.removesuffix("_joint") + "_pd").id for name in POLICY_JOINTS]
        ),
        base_body=base,
        foot_bodies=feet,
        sensor_torque=_sensor_slice(model, POLICY_JOINTS[0] + "_tau", len(POLICY_JOINTS)),
        sensor_foot_pos=_sensor_slice(model, f"{left}_pos", 2),
        sensor_foot_quat=_sensor_slice(model, f"{left}_quat", 2),
        sensor_sole_pos=_sensor_slice(model, f"{left}_sole_pos", 2),
        sensor_sole_vel=_sensor_slice(model, f"{left}_sole_vel", 2),
        sensor_foot_contact=_sensor_slice(model, f"{left}_contact", 2),
        sensor_robot_contact=_sensor_slice(model, f"{cfg.base_link}_contact", 1),
        terrain_geoms=terrain,
        robot_geoms=robot,
    )
