"""The project's Kuavo 4Pro URDF against Leju's reference model (../shared/robots/kuavo_s45).

Both models are loaded in MuJoCo (the reference without its meshes, as SOURCE.md says) and must give
the same pose for every common link at 1,000 random configurations within the joint limits; joints,
limits, masses and inertias must match the reference figures.
"""

from __future__ import annotations

import importlib.util
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
SHARED = REPO_ROOT.parent / "shared"
REFERENCE_DIR = SHARED / "robots" / "kuavo_s45"
PROJECT_URDF = REPO_ROOT / "assets" / "robots" / "kuavo_s45" / "kuavo_s45.urdf"
GENERATOR = PROJECT_URDF.parent / "generate.py"

POLICY_JOINTS = [f"leg_{s}{i}_joint" for s in "lr" for i in range(1, 7)] + [
    f"zarm_{s}{i}_joint" for s in "lr" for i in range(1, 8)
]
HEAD_JOINTS = ["zhead_1_joint", "zhead_2_joint"]
HEAD_VELOCITY_LIMIT = 3.0  # kuavo.json `joint_velocities_limit` of the head, rad/s
COMPILER = '<compiler discardvisual="true" fusestatic="false" balanceinertia="true" strippath="false"/>'


def _require_shared() -> None:
    if not REFERENCE_DIR.is_dir():
        pytest.skip(f"../shared is absent: no reference model at {REFERENCE_DIR}")


def reference_urdf_without_meshes(tmp_path: Path) -> Path:
    """Writes the reference URDF with every mesh visual/collision dropped and the project's compiler
    options, and returns its path."""
    root = ET.parse(REFERENCE_DIR / "biped_s45.urdf").getroot()
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                if element.find("geometry/mesh") is not None:
                    link.remove(element)
    for extension in root.findall("mujoco"):
        root.remove(extension)
    root.insert(0, ET.fromstring(f"<mujoco>{COMPILER}</mujoco>"))
    path = tmp_path / "reference.urdf"
    ET.ElementTree(root).write(path)
    return path


def body_poses(model: mujoco.MjModel, data: mujoco.MjData, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Positions (L, 3) and rotation matrices (L, 3, 3) of bodies `names` in the base_link frame."""
    base = model.body("base_link").id
    r_base = data.xmat[base].reshape(3, 3)
    ids = [model.body(n).id for n in names]
    pos = (data.xpos[ids] - data.xpos[base]) @ r_base
    rot = np.einsum("ji,njk->nik", r_base, data.xmat[ids].reshape(-1, 3, 3))
    return pos, rot


def urdf_joints(path: Path) -> dict[str, ET.Element]:
    return {j.get("name"): j for j in ET.parse(path).getroot().findall("joint")}


def urdf_links(path: Path) -> dict[str, ET.Element]:
    return {link.get("name"): link for link in ET.parse(path).getroot().findall("link")}


def floats(text: str | None) -> np.ndarray:
    return np.array([float(v) for v in (text or "0 0 0").split()])


def test_generator_reproduces_the_committed_urdf() -> None:
    spec = importlib.util.spec_from_file_location("kuavo_generate", GENERATOR)
    assert spec is not None and spec.loader is not None
    generator = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generator)
    assert generator.render() == PROJECT_URDF.read_text(), "kuavo_s45.urdf is stale: run generate.py"


def test_no_meshes_and_foot_boxes_span_the_contact_points() -> None:
    text = PROJECT_URDF.read_text()
    assert "<mesh" not in text and "<visual" not in text
    links = urdf_links(PROJECT_URDF)
    for foot in ("leg_l6_link", "leg_r6_link"):
        boxes = links[foot].findall("collision")
        assert len(boxes) == 1
        centre = floats(boxes[0].find("origin").get("xyz"))
        size = floats(boxes[0].find("geometry/box").get("size"))
        low, high = centre - size / 2, centre + size / 2
        np.testing.assert_allclose([low[0], high[0]], [-0.073164, 0.17084], atol=1e-6)
        np.testing.assert_allclose([low[1], high[1]], [-0.04773, 0.04773], atol=1e-6)
        np.testing.assert_allclose(low[2], -0.0595, atol=1e-6)


def test_joints_match_the_reference(tmp_path: Path) -> None:
    _require_shared()
    ours, ref = urdf_joints(PROJECT_URDF), urdf_joints(REFERENCE_DIR / "biped_s45.urdf")
    movable = [n for n, j in ours.items() if j.get("type") != "fixed"]
    assert movable == POLICY_JOINTS + HEAD_JOINTS
    velocity = json.loads((REFERENCE_DIR / "kuavo.json").read_text())["joint_velocity_limits"]
    for name, joint in ours.items():
        theirs = ref[name]
        assert joint.get("type") == theirs.get("type"), name
        assert joint.find("parent").get("link") == theirs.find("parent").get("link"), name
        assert joint.find("child").get("link") == theirs.find("child").get("link"), name
        np.testing.assert_allclose(
            floats(joint.find("origin").get("xyz")), floats(theirs.find("origin").get("xyz"))
        )
        np.testing.assert_allclose(
            floats(joint.find("origin").get("rpy")), floats(theirs.find("origin").get("rpy"))
        )
        if joint.get("type") == "fixed":
            continue
        np.testing.assert_array_equal(
            floats(joint.find("axis").get("xyz")), floats(theirs.find("axis").get("xyz"))
        )
        ours_limit, ref_limit = joint.find("limit"), theirs.find("limit")
        for attribute in ("lower", "upper", "effort"):
            assert float(ours_limit.get(attribute)) == float(ref_limit.get(attribute)), (name, attribute)
        index = movable.index(name)
        expected = velocity[index] if index < len(POLICY_JOINTS) else HEAD_VELOCITY_LIMIT
        assert float(ours_limit.get("velocity")) == expected, name


def test_masses_and_inertias_match_the_reference(tmp_path: Path) -> None:
    _require_shared()
    ours, ref = urdf_links(PROJECT_URDF), urdf_links(REFERENCE_DIR / "biped_s45.urdf")
    assert set(ours) == set(ref) - {"dummy_link"}
    for name, link in ours.items():
        mine, theirs = link.find("inertial"), ref[name].find("inertial")
        assert (mine is None) == (theirs is None), name
        if mine is None:
            continue
        assert float(mine.find("mass").get("value")) == float(theirs.find("mass").get("value")), name
        np.testing.assert_array_equal(
            floats(mine.find("origin").get("xyz")), floats(theirs.find("origin").get("xyz"))
        )
        for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            assert float(mine.find("inertia").get(key)) == float(theirs.find("inertia").get(key)), (name, key)

    # The same through MuJoCo's compiler (inertia balancing included).
    m_ours = mujoco.MjModel.from_xml_path(str(PROJECT_URDF))
    m_ref = mujoco.MjModel.from_xml_path(str(reference_urdf_without_meshes(tmp_path)))
    np.testing.assert_allclose(m_ours.body_subtreemass[m_ours.body("base_link").id], 51.71462, atol=1e-4)
    # Massless frames are left out: MuJoCo gives the reference's 5 mm contact spheres a density mass.
    for name in (n for n, link in ours.items() if link.find("inertial") is not None):
        b, r = m_ours.body(name).id, m_ref.body(name).id
        np.testing.assert_allclose(m_ours.body_mass[b], m_ref.body_mass[r], rtol=1e-12, err_msg=name)
        np.testing.assert_allclose(
            m_ours.body_inertia[b], m_ref.body_inertia[r], rtol=1e-9, atol=1e-15, err_msg=name
        )
        np.testing.assert_allclose(m_ours.body_ipos[b], m_ref.body_ipos[r], atol=1e-12, err_msg=name)


def test_forward_kinematics_matches_the_reference_at_random_configurations(tmp_path: Path) -> None:
    _require_shared()
    m_ours = mujoco.MjModel.from_xml_path(str(PROJECT_URDF))
    m_ref = mujoco.MjModel.from_xml_path(str(reference_urdf_without_meshes(tmp_path)))
    names = [m_ours.body(b).name for b in range(1, m_ours.nbody)]
    joints = [m_ours.joint(j).name for j in range(m_ours.njnt)]
    assert joints == POLICY_JOINTS + HEAD_JOINTS
    assert [m_ref.joint(j).name for j in range(m_ref.njnt)] == joints
    d_ours, d_ref = mujoco.MjData(m_ours), mujoco.MjData(m_ref)
    rng = np.random.default_rng(7)
    low, high = m_ours.jnt_range[:, 0], m_ours.jnt_range[:, 1]
    np.testing.assert_array_equal(m_ours.jnt_range, m_ref.jnt_range)
    worst_pos = worst_rot = 0.0
    for q in rng.uniform(low, high, size=(1000, m_ours.njnt)):
        d_ours.qpos[:] = q
        d_ref.qpos[:] = q
        mujoco.mj_kinematics(m_ours, d_ours)
        mujoco.mj_kinematics(m_ref, d_ref)
        p_ours, r_ours = body_poses(m_ours, d_ours, names)
        p_ref, r_ref = body_poses(m_ref, d_ref, names)
        worst_pos = max(worst_pos, float(np.abs(p_ours - p_ref).max()))
        worst_rot = max(worst_rot, float(np.abs(r_ours - r_ref).max()))
    assert worst_pos < 1e-6, worst_pos
    assert worst_rot < 1e-9, worst_rot


def test_tgmp_kinematics_of_the_project_urdf_matches_mujoco_on_the_reference(tmp_path: Path) -> None:
    _require_shared()
    tgmp = pytest.importorskip("tgmp")
    robot = tgmp.RobotModel.from_urdf(PROJECT_URDF)
    m_ref = mujoco.MjModel.from_xml_path(str(reference_urdf_without_meshes(tmp_path)))
    d_ref = mujoco.MjData(m_ref)
    rng = np.random.default_rng(11)
    limits = robot.joint_limits
    q = rng.uniform(limits[:, 0], limits[:, 1], size=(1000, robot.dof))
    poses = robot.forward_kinematics(q)
    names = robot.link_names
    for i in range(0, 1000, 10):
        d_ref.qpos[:] = q[i]
        mujoco.mj_kinematics(m_ref, d_ref)
        p_ref, _ = body_poses(m_ref, d_ref, names)
        np.testing.assert_allclose(poses[i, :, :3], p_ref, atol=1e-6)
