"""tgmp.PolicyContract: the runtime's policy contract from Python (build, JSON, validate, check)."""

from __future__ import annotations

import json
import math
import pathlib

import pytest

tgmp = pytest.importorskip("tgmp", reason="the tgmp bindings are not built (maturin develop)")

URDF = pathlib.Path(__file__).resolve().parents[2] / "assets" / "robots" / "kuavo_s45" / "kuavo_s45.urdf"


def training_contract(**overrides: object) -> tgmp.PolicyContract:
    """A contract built as training builds it, from an ObservationBuilder's config."""
    builder = tgmp.ObservationBuilder(1, ang_vel_scale=0.3, joint_vel_scale=0.07)
    values = {
        **builder.config,
        "kp": [80.0] * tgmp.NUM_ACTIONS,
        "kd": [2.0] * tgmp.NUM_ACTIONS,
        "action_scale": 0.25,
        "policy_dt": 0.02,
        "head_pitch": tgmp.DEFAULT_HEAD_PITCH,
        "height_scan_resolution": 0.1,
        "height_scan_offset": (-0.1, -0.3),
    }
    values.update(overrides)
    return tgmp.PolicyContract(**values)


def test_frame_terms_are_the_layouts() -> None:
    assert [name for name, _ in tgmp.FRAME_TERMS] == [
        "base_ang_vel",
        "projected_gravity",
        "joint_pos",
        "joint_vel",
        "last_action",
    ]
    assert sum(size for _, size in tgmp.FRAME_TERMS) == tgmp.ACTOR_FRAME_DIM


def test_the_training_values_and_the_layout_make_the_contract() -> None:
    contract = training_contract()
    contract.validate()
    data = json.loads(contract.to_json())
    assert data["version"] == tgmp.CONTRACT_VERSION == 3
    assert data["observation"]["gait_period_steps"] == contract.gait_period_steps == 0
    assert data["joint_names"] == tgmp.POLICY_JOINTS
    assert data["q0"] == tgmp.DEFAULT_Q0
    assert data["head_pitch"] == contract.head_pitch == tgmp.DEFAULT_HEAD_PITCH
    assert data["observation"]["history_len"] == tgmp.HISTORY_LEN
    frame = [(t["name"], t["size"], t["scale"]) for t in data["observation"]["frame"]]
    assert [(n, s) for n, s, _ in frame] == [tuple(t) for t in tgmp.FRAME_TERMS]
    assert frame[0][2] == 0.3 and frame[3][2] == 0.07
    assert data["height_scan"]["clip"] == list(tgmp.HEIGHT_SCAN_CLIP)
    assert (data["height_scan"]["nx"], data["height_scan"]["ny"]) == tgmp.SCAN_SHAPE


def test_json_round_trips() -> None:
    contract = training_contract(head_pitch=0.2, policy_dt=0.025)
    again = tgmp.PolicyContract.from_json(contract.to_json())
    assert again == contract
    assert again.to_json() == contract.to_json()
    assert (again.head_pitch, again.policy_dt) == (0.2, 0.025)
    assert again != training_contract()


def test_the_gait_period_of_the_builder_reaches_the_contract() -> None:
    builder = tgmp.ObservationBuilder(1, gait_period_steps=40)
    contract = training_contract(**builder.config)
    contract.validate()
    assert contract.gait_period_steps == 40
    assert json.loads(contract.to_json())["observation"]["gait_period_steps"] == 40


@pytest.mark.parametrize("version", [1, 2])
def test_contracts_from_before_the_gait_clock_are_refused(version: int) -> None:
    data = json.loads(training_contract().to_json())
    data["version"] = version
    del data["observation"]["gait_period_steps"]
    with pytest.raises(tgmp.ContractError, match=f"contract version {version}.*423-wide proprio"):
        tgmp.PolicyContract.from_json(json.dumps(data))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(version=7), "contract version 7"),
        (lambda d: d.pop("head_pitch"), "missing field `head_pitch`"),
        (lambda d: d.update(gain=1.0), "unknown field `gain`"),
    ],
)
def test_unreadable_json_names_the_problem(edit, message: str) -> None:
    data = json.loads(training_contract().to_json())
    edit(data)
    with pytest.raises(tgmp.ContractError, match=message):
        tgmp.PolicyContract.from_json(json.dumps(data))
    assert issubclass(tgmp.ContractError, tgmp.TgmpError)


def test_validate_names_the_field() -> None:
    data = json.loads(training_contract().to_json())
    data["joint_names"].pop()
    contract = tgmp.PolicyContract.from_json(json.dumps(data))
    with pytest.raises(tgmp.ContractError, match="`joint_names` has 25 entries, expected 26"):
        contract.validate()

    kp = [80.0] * tgmp.NUM_ACTIONS
    kp[5] = math.nan
    with pytest.raises(tgmp.ContractError, match=r"`kp`\[5\] = NaN is invalid"):
        training_contract(kp=kp).validate()
    with pytest.raises(tgmp.ContractError, match="`head_pitch`"):
        training_contract(head_pitch=math.inf).validate()
    with pytest.raises(tgmp.ContractError, match="`q0` has 25 entries"):
        training_contract(q0=tgmp.DEFAULT_Q0[:25])


def test_check_against_the_urdf_and_the_runtime_settings() -> None:
    contract = training_contract()
    contract.check(URDF)
    contract.check(tgmp.RobotModel.from_urdf(str(URDF)), head_pitch=tgmp.DEFAULT_HEAD_PITCH)

    q0 = list(tgmp.DEFAULT_Q0)
    q0[3] = -1.0  # the knee's limits are [0, 2.53]
    with pytest.raises(tgmp.ContractError, match="q0 of `leg_l4_joint` = -1 rad is outside"):
        training_contract(q0=q0).check(URDF)
    with pytest.raises(tgmp.ContractError, match="head target of `zhead_2_joint` = 0.6 rad"):
        training_contract(head_pitch=0.6).check(URDF)
    with pytest.raises(
        tgmp.ContractError, match="head_pitch = 0.45 rad, config gains.head-pitch-rad = 0 rad"
    ):
        contract.check(URDF, head_pitch=0.0)
    with pytest.raises(tgmp.ContractError, match="policy_dt = 0.02 s"):
        contract.check(URDF, policy_dt=0.01)
    with pytest.raises(tgmp.ContractError, match="height_scan.y_min = -0.3, config gives -0.2"):
        contract.check(URDF, height_scan_offset=(-0.1, -0.2))
    with pytest.raises(tgmp.UrdfError):
        contract.check(URDF.with_name("missing.urdf"))


def test_the_template_is_a_checked_contract() -> None:
    contract = tgmp.PolicyContract.from_json(json.dumps(tgmp.Policy.contract_template()))
    contract.check(URDF)
    assert contract.head_pitch == tgmp.DEFAULT_HEAD_PITCH
