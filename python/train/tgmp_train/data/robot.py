"""The robot as the motion code sees it: policy joints, their limits and the end-effector kinematics.

Everything geometric comes from the project's URDF through the Rust core (``tgmp.RobotModel``); this
module only selects the 26 policy joints (tgmp ``POLICY_JOINTS``) and holds the arrays once.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import tgmp

from tgmp_train.data.errors import WrongRobotError
from tgmp_train.robot_assets import KUAVO_URDF

#: The 26 policy joints in policy order (tgmp-core ``kuavo::POLICY_JOINTS``).
POLICY_JOINT_NAMES: tuple[str, ...] = tuple(tgmp.POLICY_JOINTS)
#: Number of policy joints.
NUM_JOINTS: int = tgmp.NUM_ACTIONS
#: End effectors of the expert state, in state order (tgmp-core ``kuavo::END_EFFECTORS``).
END_EFFECTOR_NAMES: tuple[str, ...] = ("left_sole", "right_sole", "left_hand", "right_hand")
#: Size of the expert state ``s_t = [q (26), qdot (26), p_ee (4 x 3)]``.
STATE_DIM: int = tgmp.EXPERT_STATE_DIM


def default_urdf_path() -> Path:
    """The project's robot description (the repository's Kuavo 4Pro URDF), installed with the package."""
    return KUAVO_URDF


@dataclass(frozen=True)
class RobotSpec:
    """The policy joints of a robot model and their position limits.

    Attributes:
        urdf_path: The URDF the model was read from.
        model: The Rust robot model (``tgmp.RobotModel``).
        joint_names: The 26 policy joint names, policy order.
        lower: Lower position limits, shape (26,), radians.
        upper: Upper position limits, shape (26,), radians.
        model_index: Index of each policy joint in ``model.joint_names``, shape (26,).
        state_builder: The Rust expert-state assembler (``tgmp.ExpertStateBuilder``), the same one
            the environment uses for the policy's states.
    """

    urdf_path: Path
    model: tgmp.RobotModel
    joint_names: tuple[str, ...]
    lower: npt.NDArray[np.float64]
    upper: npt.NDArray[np.float64]
    model_index: npt.NDArray[np.int64]
    state_builder: tgmp.ExpertStateBuilder

    @classmethod
    def from_urdf(cls, path: str | Path | None = None) -> RobotSpec:
        """Reads a robot description and selects its policy joints.

        Args:
            path: URDF file; the project's Kuavo 4Pro model when omitted.

        Returns:
            The robot spec.

        Raises:
            tgmp.UrdfError: The file is not a valid robot description.
            WrongRobotError: The model lacks one of the 26 policy joints.
        """
        urdf = Path(path) if path is not None else default_urdf_path()
        model = tgmp.RobotModel.from_urdf(str(urdf))
        names = list(model.joint_names)
        missing = [name for name in POLICY_JOINT_NAMES if name not in names]
        if missing:
            raise WrongRobotError(f"{urdf} lacks the policy joints {missing}")
        index = np.array([names.index(name) for name in POLICY_JOINT_NAMES], dtype=np.int64)
        limits = np.asarray(model.joint_limits, dtype=np.float64)[index]
        return cls(
            urdf,
            model,
            POLICY_JOINT_NAMES,
            limits[:, 0].copy(),
            limits[:, 1].copy(),
            index,
            tgmp.ExpertStateBuilder(model),
        )

    def full_configuration(self, q: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Scatters policy-joint positions into the model's joint vector (other joints at 0).

        Args:
            q: Policy joint positions, shape (N, 26).

        Returns:
            Model joint positions, shape (N, n_model_joints), C-contiguous float64.
        """
        q = np.asarray(q, dtype=np.float64)
        full = np.zeros((q.shape[0], len(self.model.joint_names)), dtype=np.float64)
        full[:, self.model_index] = q
        return full

    def end_effector_positions(self, q: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """End-effector positions in the root frame, computed by the Rust kinematics.

        Args:
            q: Policy joint positions, shape (N, 26).

        Returns:
            Left sole centre, right sole centre, left hand, right hand, shape (N, 4, 3), metres.
        """
        return np.asarray(self.model.end_effector_positions(self.full_configuration(q)), dtype=np.float64)

    def expert_states(self, q: npt.ArrayLike, qdot: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Expert states ``s_t = [q, qdot, p_ee]`` assembled by the Rust core.

        Args:
            q: Policy joint positions, shape (N, 26), radians.
            qdot: Policy joint velocities, shape (N, 26), rad/s.

        Returns:
            Shape (N, 64): q, qdot, then left sole, right sole, left hand, right hand (root frame).
        """
        return np.asarray(
            self.state_builder.build(
                np.ascontiguousarray(q, dtype=np.float64), np.ascontiguousarray(qdot, dtype=np.float64)
            ),
            dtype=np.float64,
        )
