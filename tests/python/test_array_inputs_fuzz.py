"""Hostile arrays into the `tgmp` module: any dtype, shape, memory layout and value either gives the
answer of the same input as contiguous float64 or is refused with a ValueError naming the argument;
never a panic, a crash or an answer for input the contract refuses (issue 17, item 6).

The contract every array argument follows: float32 or float64, C-contiguous, finite, and the
documented shape; an accepted array gives the answer of its contiguous float64 copy. (A
Fortran-ordered float32 array was read in memory order as if it were C order: a silent wrong
answer this property found.)
Examples per property: ``TGMP_FUZZ_EXAMPLES`` (default 150)."""

from __future__ import annotations

import os
import pathlib

import numpy as np
import pytest
import tgmp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

ROOT = pathlib.Path(__file__).resolve().parents[2]
URDF = ROOT / "assets" / "robots" / "kuavo_s45" / "kuavo_s45.urdf"
EXAMPLES = int(os.environ.get("TGMP_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])

DTYPES = [np.float64, np.float32, np.int64, np.uint8, np.bool_, np.complex128]


@st.composite
def hostile_arrays(draw: st.DrawFn, shapes: list[tuple[int, ...]]) -> np.ndarray:
    """An array of one of ``shapes`` or a random other shape, any dtype, maybe non-finite values,
    maybe non-contiguous (a strided view or a Fortran-ordered copy). A zero quaternion and the like
    are refused by name like any other bad value."""
    if draw(st.booleans()):
        shape = draw(st.sampled_from(shapes))
    else:
        shape = draw(hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=6))
    dtype = draw(st.sampled_from(DTYPES))
    finite = draw(st.booleans())
    elements = (
        st.floats(-3.0, 3.0, width=32) if finite else st.floats(allow_nan=True, allow_infinity=True, width=32)
    )
    if not np.issubdtype(dtype, np.floating):
        elements = None
    array = draw(hnp.arrays(dtype, shape, elements=elements))
    layout = draw(st.sampled_from(["c", "strided", "fortran"]))
    if layout == "strided" and array.ndim:
        doubled = np.repeat(array, 2, axis=-1)
        array = doubled[..., ::2]
    elif layout == "fortran":
        array = np.asfortranarray(array)
    return array


def _conforms(array: np.ndarray, shapes: list[tuple[int, ...]]) -> bool:
    return (
        array.dtype in (np.float32, np.float64)
        and array.flags.c_contiguous
        and any(array.shape == s for s in shapes)
        and bool(np.all(np.isfinite(array)))
    )


def _check(call, args: dict[str, np.ndarray], shapes: dict[str, list[tuple[int, ...]]]) -> None:
    """Runs ``call(**args)``: refused with a ValueError naming an argument, or accepted only when
    every argument conforms, with the same answer as with contiguous float64 copies."""
    try:
        out = call(**args)
    except ValueError as err:
        message = str(err)
        named = [name for name in args if message.startswith(name)]
        assert named or "shape" in message, message
        return
    described = [(k, v.dtype, v.shape, v.flags.c_contiguous) for k, v in args.items()]
    assert all(_conforms(args[name], shapes[name]) for name in args), (
        f"accepted non-conforming input: {described}"
    )
    exact = call(**{k: np.ascontiguousarray(v, dtype=np.float64) for k, v in args.items()})
    for a, b in zip(
        out if isinstance(out, tuple) else (out,),
        exact if isinstance(exact, tuple) else (exact,),
        strict=True,
    ):
        np.testing.assert_array_equal(a, b)


@pytest.fixture(scope="module")
def robot() -> tgmp.RobotModel:
    return tgmp.RobotModel.from_urdf(URDF)


@FUZZ
@given(data=st.data())
def test_forward_kinematics_takes_only_conforming_joint_arrays(
    robot: tgmp.RobotModel, data: st.DataObject
) -> None:
    shapes = [(robot.dof,), (3, robot.dof), (0, robot.dof)]
    q = data.draw(hostile_arrays(shapes))
    _check(lambda q: robot.forward_kinematics(q), {"q": q}, {"q": shapes})
    _check(lambda q: robot.end_effector_positions(q), {"q": q}, {"q": shapes})


@FUZZ
@given(data=st.data())
def test_base_frame_takes_only_conforming_quaternions(data: st.DataObject) -> None:
    n = data.draw(st.integers(0, 4))
    shapes = {"base_quat": [(n, 4)], "lin_vel_world": [(n, 3)]}
    quat = data.draw(hostile_arrays(shapes["base_quat"]))
    vel = data.draw(hostile_arrays(shapes["lin_vel_world"]))
    _check(
        lambda base_quat, lin_vel_world: tgmp.base_frame(base_quat, lin_vel_world),
        {"base_quat": quat, "lin_vel_world": vel},
        shapes,
    )


@FUZZ
@given(data=st.data())
def test_the_height_scanner_takes_only_conforming_poses(data: st.DataObject) -> None:
    scanner = tgmp.HeightScanner()
    terrain = tgmp.Terrain.generate("stairs_up", seed=0)
    n = data.draw(st.integers(0, 3))
    shapes = {"base_pos": [(n, 3)], "base_yaw": [(n,)]}
    pos = data.draw(hostile_arrays(shapes["base_pos"]))
    yaw = data.draw(hostile_arrays(shapes["base_yaw"]))
    _check(
        lambda base_pos, base_yaw: scanner.scan(terrain, base_pos, base_yaw),
        {"base_pos": pos, "base_yaw": yaw},
        shapes,
    )
    _check(
        lambda base_pos, base_yaw: scanner.points(base_pos, base_yaw),
        {"base_pos": pos, "base_yaw": yaw},
        shapes,
    )


def test_a_huge_robot_count_is_refused_before_anything_is_allocated() -> None:
    with pytest.raises(ValueError, match="1 to 65536 robots, got 1099511627776"):
        tgmp.ObservationBuilder(2**40)
    with pytest.raises(ValueError, match="got 0"):
        tgmp.ObservationBuilder(0)
    with pytest.raises(OverflowError):
        tgmp.ObservationBuilder(-1)
