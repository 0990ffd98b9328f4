"""The project URDF as a MuJoCo model with a free base, for retargeting and kinematic checks.

MuJoCo reads the URDF directly; visual and collision meshes (not shipped) are dropped first, the
root link gets a free joint, and sites are added at the expert-state end effectors. The site
offsets come from the Rust kinematics (``tgmp.RobotModel.end_effector_positions`` at the zero
pose), so the points are defined once, in the Rust core.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from tgmp_train.data.errors import WrongRobotError
from tgmp_train.data.robot import END_EFFECTOR_NAMES, NUM_JOINTS, RobotSpec

#: Root link of the floating base.
BASE_BODY = "base_link"
#: The bodies that carry the end effectors, in ``END_EFFECTOR_NAMES`` order.
END_EFFECTOR_BODIES: tuple[str, ...] = ("leg_l6_link", "leg_r6_link", "zarm_l7_link", "zarm_r7_link")
#: Index of the free joint's position in ``qpos`` and of its quaternion (w, x, y, z).
ROOT_POS = slice(0, 3)
ROOT_QUAT = slice(3, 7)


def _urdf_without_meshes(path: str) -> str:
    root = ET.parse(path).getroot()
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                if element.find("geometry/mesh") is not None:
                    link.remove(element)
    for element in root.findall("mujoco"):
        root.remove(element)
    return ET.tostring(root, encoding="unicode")


@dataclass(frozen=True)
class KuavoMujoco:
    """A MuJoCo model of the robot with a free base and end-effector sites.

    Attributes:
        model: The compiled model; ``qpos = [root pos (3), root quat wxyz (4), joints]``.
        joint_qpos: ``qpos`` address of each policy joint, policy order, shape (26,).
        site_ids: Site id of each end effector, ``END_EFFECTOR_NAMES`` order, shape (4,).
    """

    model: mujoco.MjModel
    joint_qpos: npt.NDArray[np.int64]
    site_ids: npt.NDArray[np.int64]

    @classmethod
    def build(cls, robot: RobotSpec) -> KuavoMujoco:
        """Builds the model from the robot's URDF.

        Args:
            robot: The robot (its URDF and Rust kinematics).

        Returns:
            The MuJoCo model.

        Raises:
            WrongRobotError: The URDF lacks the base or an end-effector body.
        """
        spec = mujoco.MjSpec.from_string(_urdf_without_meshes(str(robot.urdf_path)))
        names = {body.name for body in spec.bodies}
        missing = [b for b in (BASE_BODY, *END_EFFECTOR_BODIES) if b not in names]
        if missing:
            raise WrongRobotError(f"{robot.urdf_path} lacks the bodies {missing}")
        spec.body(BASE_BODY).add_freejoint()
        bare = spec.compile()
        data = mujoco.MjData(bare)
        mujoco.mj_kinematics(bare, data)
        ee_zero = robot.end_effector_positions(np.zeros((1, NUM_JOINTS)))[0]
        for name, body, point in zip(END_EFFECTOR_NAMES, END_EFFECTOR_BODIES, ee_zero, strict=True):
            b = bare.body(body).id
            local = data.xmat[b].reshape(3, 3).T @ (point - data.xpos[b])
            spec.body(body).add_site(name=name, pos=local.tolist())
        model = spec.compile()
        joint_qpos = np.array([model.joint(n).qposadr[0] for n in robot.joint_names], dtype=np.int64)
        site_ids = np.array([model.site(n).id for n in END_EFFECTOR_NAMES], dtype=np.int64)
        return cls(model, joint_qpos, site_ids)

    def qpos(
        self, root_pos: npt.ArrayLike, root_quat: npt.ArrayLike, dof_pos: npt.ArrayLike
    ) -> npt.NDArray[np.float64]:
        """Assembles one ``qpos`` vector.

        Args:
            root_pos: Base position, shape (3,).
            root_quat: Base orientation (w, x, y, z), shape (4,).
            dof_pos: Policy joint positions, shape (26,).

        Returns:
            Shape (nq,); joints outside the policy (the head) at their ``qpos0``.
        """
        qpos = self.model.qpos0.copy()
        qpos[ROOT_POS] = root_pos
        qpos[ROOT_QUAT] = root_quat
        qpos[self.joint_qpos] = dof_pos
        return qpos

    def site_positions(
        self, root_pos: npt.ArrayLike, root_quat: npt.ArrayLike, dof_pos: npt.ArrayLike
    ) -> npt.NDArray[np.float64]:
        """World positions of the end-effector sites for a sequence of frames.

        Args:
            root_pos: Base positions, shape (T, 3).
            root_quat: Base orientations (w, x, y, z), shape (T, 4).
            dof_pos: Policy joint positions, shape (T, 26).

        Returns:
            Site positions in ``END_EFFECTOR_NAMES`` order, shape (T, 4, 3), metres.
        """
        data = mujoco.MjData(self.model)
        root_pos, root_quat, dof_pos = (
            np.asarray(a, dtype=np.float64) for a in (root_pos, root_quat, dof_pos)
        )
        out = np.empty((root_pos.shape[0], len(self.site_ids), 3))
        for t in range(root_pos.shape[0]):
            data.qpos[:] = self.qpos(root_pos[t], root_quat[t], dof_pos[t])
            mujoco.mj_kinematics(self.model, data)
            out[t] = data.site_xpos[self.site_ids]
        return out
