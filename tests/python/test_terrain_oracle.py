"""tgmp's ray casts against MuJoCo's mj_ray on the `to_mjcf()` scene of every terrain kind.

The oracle is MuJoCo itself: each terrain is exported with `Terrain.to_mjcf`, loaded with
`mujoco.MjModel.from_xml_string`, and thousands of random rays (straight down, slanted and
horizontal) are cast by both. Hits and misses must agree and distances match to 1e-5 m.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import tgmp

TOLERANCE = 1e-5
RAYS_PER_FAMILY = 1500


def mujoco_scene(terrain: tgmp.Terrain) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The compiled MuJoCo model of a terrain's MJCF, with positions computed."""
    model = mujoco.MjModel.from_xml_string(terrain.to_mjcf())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def mj_ray_all(
    model: mujoco.MjModel, data: mujoco.MjData, origins: np.ndarray, dirs: np.ndarray
) -> np.ndarray:
    """mj_ray for each (origin, unit direction) pair: (N,) distances, inf on a miss."""
    geomid = np.zeros(1, np.int32)
    out = np.empty(len(origins))
    for k in range(len(origins)):
        out[k] = mujoco.mj_ray(model, data, origins[k], dirs[k], None, 1, -1, geomid)
    return np.where(out < 0, np.inf, out)


def random_rays(
    terrain: tgmp.Terrain, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Downward, slanted and horizontal ray families over the terrain's bounds."""
    (x0, y0, z0), (x1, y1, z1) = terrain.bounds
    top = z1 + 1.0
    n = RAYS_PER_FAMILY

    def xy(count: int) -> np.ndarray:
        return np.column_stack(
            [rng.uniform(x0 - 0.5, x1 + 0.5, count), rng.uniform(y0 - 0.5, y1 + 0.5, count)]
        )

    down_o = np.column_stack([xy(n), np.full(n, top)])
    down_d = np.tile([0.0, 0.0, -1.0], (n, 1))

    slant_o = np.column_stack([xy(n), rng.uniform(top, top + 2.0, n)])
    slant_d = np.column_stack([rng.normal(size=(n, 2)), -rng.uniform(0.2, 1.0, n)])
    slant_d /= np.linalg.norm(slant_d, axis=1, keepdims=True)

    # Horizontal rays from points outside every solid: above the surface found by MuJoCo
    # straight down (all generated terrains are height maps: no overhangs).
    cand = xy(4 * n)
    z = rng.uniform(max(z0, -1.5), z1 + 0.3, 4 * n)
    surface = top - mj_ray_all(
        model, data, np.column_stack([cand, np.full(4 * n, top)]), np.tile([0.0, 0.0, -1.0], (4 * n, 1))
    )
    keep = np.flatnonzero(z > surface + 1e-3)[:n]
    flat_o = np.column_stack([cand[keep], z[keep]])
    angle = rng.uniform(-np.pi, np.pi, len(keep))
    flat_d = np.column_stack([np.cos(angle), np.sin(angle), np.zeros(len(keep))])
    return {"down": (down_o, down_d), "slanted": (slant_o, slant_d), "horizontal": (flat_o, flat_d)}


def assert_agree(terrain: tgmp.Terrain, seed: int) -> None:
    """Casts every family with both engines and checks hits, misses and distances."""
    model, data = mujoco_scene(terrain)
    rng = np.random.default_rng(seed)
    for family, (origins, dirs) in random_rays(terrain, model, data, rng).items():
        ours = terrain.ray_cast(origins, dirs, np.inf)
        theirs = mj_ray_all(model, data, origins, dirs)
        disagree = np.isfinite(ours) != np.isfinite(theirs)
        assert not disagree.any(), (
            f"{family}: {disagree.sum()} hit/miss disagreements, first at origin {origins[disagree][0]}, "
            f"dir {dirs[disagree][0]}: tgmp {ours[disagree][0]}, mujoco {theirs[disagree][0]}"
        )
        hit = np.isfinite(ours)
        assert hit.sum() > len(ours) // 10, f"{family}: too few hits to mean anything ({hit.sum()})"
        err = np.abs(ours[hit] - theirs[hit])
        assert err.max() < TOLERANCE, f"{family}: max distance error {err.max():.3g} m"


@pytest.mark.parametrize("kind", tgmp.Terrain.kinds())
def test_every_kind_matches_mujoco(kind: str) -> None:
    terrain = tgmp.Terrain.generate(kind, seed=3)
    assert_agree(terrain, seed=sum(map(ord, kind)))


@pytest.mark.parametrize(
    ("kind", "params"),
    [
        ("gap", {"width": 0.1, "count": 3}),
        ("beam", {"width": 0.2}),
        ("stairs_down", {"step_height": 0.2}),
        ("slope_down", {"angle": 20.0}),
        ("wavy_slope", {"angle": -12.0, "size_y": 3.0, "cell": 0.1}),
        ("wavy_beam", {"angle": -10.0, "lateral": 0.3}),
    ],
)
def test_training_settings_match_mujoco(kind: str, params: dict[str, float]) -> None:
    assert_agree(tgmp.Terrain.generate(kind, seed=11, **params), seed=5)


def test_rotated_boxes_and_a_random_heightfield_match_mujoco() -> None:
    rng = np.random.default_rng(1)
    m = 40
    boxes = tgmp.Terrain.from_boxes(
        np.column_stack([rng.uniform(-4, 4, (m, 2)), rng.uniform(-0.5, 0.5, m)]),
        rng.uniform(0.05, 0.8, (m, 3)),
        yaw=rng.uniform(-np.pi, np.pi, m),
    )
    heights = rng.normal(0.0, 0.2, (23, 17))
    field = tgmp.Terrain.from_heightfield(heights, 0.25, origin=(-1.0, 5.0), base_depth=0.5)
    both = tgmp.Terrain.union([(boxes, (0.0, 0.0, 0.0)), (field, (0.5, 0.0, 0.3))])
    assert both.num_boxes == m and both.num_heightfields == 1
    assert_agree(both, seed=2)


def test_mujoco_reads_the_quantised_elevations() -> None:
    rng = np.random.default_rng(4)
    heights = rng.uniform(-0.3, 0.7, (12, 9))
    terrain = tgmp.Terrain.from_heightfield(heights, 0.1, origin=(2.0, -1.0))
    model, data = mujoco_scene(terrain)
    nrow, ncol = int(model.hfield_nrow[0]), int(model.hfield_ncol[0])
    assert (nrow, ncol) == (9, 12)
    stored = model.hfield_data.reshape(nrow, ncol).T * model.hfield_size[0, 2] + data.geom_xpos[0, 2]
    # float32 normalisation of a 1 m range: within 1e-7 m of the requested heights.
    np.testing.assert_allclose(stored, heights, atol=1e-7, rtol=0)
    np.testing.assert_allclose(data.geom_xpos[0, :2], [2.0 + 0.55, -1.0 + 0.4], atol=1e-12)
    assert model.hfield_data.min() == 0.0 and model.hfield_data.max() == 1.0


def test_the_mjcf_attaches_into_another_scene() -> None:
    terrain = tgmp.Terrain.generate("stairs_up", step_height=0.1)
    scene = mujoco.MjSpec.from_string("<mujoco><worldbody><light pos='0 0 5'/></worldbody></mujoco>")
    scene.attach(
        mujoco.MjSpec.from_string(terrain.to_mjcf()), frame=scene.worldbody.add_frame(), prefix="terrain/"
    )
    model = scene.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert model.ngeom == terrain.num_boxes
    origin = np.array([1.5 + 0.14, 4.0, 5.0])
    got = mujoco.mj_ray(model, data, origin, np.array([0.0, 0.0, -1.0]), None, 1, -1, np.zeros(1, np.int32))
    assert abs(got - (5.0 - 0.1)) < 1e-12
