"""Tests of tgmp's perception bindings: NaN filling against scipy, the elevation map, the
simulated LiDAR and patch sampling against the ray-cast height scan."""

import numpy as np
import pytest
import tgmp
from scipy.ndimage import minimum_filter
from scipy.spatial.transform import Rotation


def reference_fill(grid: np.ndarray, window: int) -> np.ndarray:
    """docs/specification.md section 3 with scipy: minimum over the window with NaN (and the outside) as +inf.

    Args:
        grid: (H, W) heights, NaN = unknown.
        window: odd window side.

    Returns:
        (H, W) filled heights.
    """
    unknown = np.isnan(grid)
    low = minimum_filter(np.where(unknown, np.inf, grid), size=window, mode="constant", cval=np.inf)
    filled = np.where(np.isfinite(low), low, np.nan)
    return np.where(unknown, filled, grid)


def pose7(position, rotation: Rotation) -> np.ndarray:
    """[x, y, z, qw, qx, qy, qz] of a position and a scipy rotation."""
    x, y, z, w = rotation.as_quat()
    return np.array([*position, w, x, y, z])


@pytest.mark.parametrize("window", [1, 3, 5, 7, 11])
def test_fill_matches_scipy_exactly(window: int) -> None:
    rng = np.random.default_rng(window)
    for shape in [(1, 1), (1, 17), (23, 1), (40, 37), (200, 200)]:
        for share in [0.0, 0.2, 0.6, 0.95, 1.0]:
            grid = rng.normal(size=shape)
            grid[rng.random(shape) < share] = np.nan
            got = tgmp.fill_nan_min(grid, window=window)
            np.testing.assert_array_equal(got, reference_fill(grid, window))


def test_fill_passes_repeat_the_rule_and_accept_float32() -> None:
    rng = np.random.default_rng(0)
    grid = rng.normal(size=(60, 50))
    grid[rng.random(grid.shape) < 0.8] = np.nan
    twice = reference_fill(reference_fill(grid, 5), 5)
    np.testing.assert_array_equal(tgmp.fill_nan_min(grid, window=5, passes=2), twice)
    single = grid.astype(np.float32)
    np.testing.assert_array_equal(tgmp.fill_nan_min(single), reference_fill(single.astype(np.float64), 5))


def test_fill_rejects_bad_input() -> None:
    grid = np.zeros((4, 4))
    for window in [0, 4]:
        with pytest.raises(ValueError, match="window"):
            tgmp.fill_nan_min(grid, window=window)
    with pytest.raises(ValueError, match="passes"):
        tgmp.fill_nan_min(grid, passes=0)
    grid[1, 2] = np.inf
    with pytest.raises(ValueError, match=r"\(1, 2\)"):
        tgmp.fill_nan_min(grid)
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        tgmp.fill_nan_min(np.zeros(5))
    with pytest.raises(ValueError, match="float32 or float64"):
        tgmp.fill_nan_min(np.zeros((3, 3), dtype=np.int64))


def flat_cloud(sensor_height: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """Points on the plane z = 0 seen from a level sensor at `sensor_height`, sensor frame (n, 3)."""
    xy = rng.uniform(-3.0, 3.0, size=(n, 2))
    return np.column_stack([xy, np.full(n, -sensor_height)])


def test_map_fuses_a_tilted_sensor_into_world_heights() -> None:
    rng = np.random.default_rng(1)
    elevation = tgmp.ElevationMap(resolution=0.1, size=(4.0, 4.0))
    assert elevation.shape == (40, 40)
    rotation = Rotation.from_euler("xyz", [0.1, -0.2, 0.7])
    position = np.array([0.2, -0.1, 1.2])
    world = np.column_stack([rng.uniform(-1.9, 1.9, size=(4000, 2)), np.full(4000, 0.25)])
    world[:, 2] += 0.1 * world[:, 0]
    sensor = np.ascontiguousarray(rotation.inv().apply(world - position))
    report = elevation.integrate(sensor, pose7(position, rotation))
    assert report["fused"] == 4000
    heights = elevation.heights()
    i, j = np.nonzero(np.isfinite(heights))
    assert len(i) > 1000
    cx = elevation.origin[0] + i * elevation.resolution
    # Cell means of points spread over the cell: within half a cell of slope from the centre.
    np.testing.assert_allclose(heights[i, j], 0.25 + 0.1 * cx, atol=0.1 * 0.05 + 1e-9)


def test_bad_clouds_are_counted_and_leave_the_map_unchanged() -> None:
    rng = np.random.default_rng(2)
    elevation = tgmp.ElevationMap(resolution=0.1, size=(6.0, 6.0), max_points_per_cloud=1000)
    level = pose7([0.0, 0.0, 1.0], Rotation.identity())
    elevation.integrate(flat_cloud(1.0, 1000, rng), level)
    before = elevation.heights()
    junk = flat_cloud(1.0, 10, rng)
    junk[::2, 0] = np.nan
    junk[1::2, 2] = np.inf
    assert elevation.integrate(junk, level)["non_finite"] == 10
    assert elevation.integrate(np.zeros((0, 3)), level)["points"] == 0
    for bad in ([0, 0, 1, 1.2, 0, 0, 0], [0, 0, 1, np.nan, 0, 0, 0], [0, np.inf, 1, 1, 0, 0, 0]):
        with pytest.raises(tgmp.PerceptionError):
            elevation.integrate(flat_cloud(1.0, 5, rng), np.array(bad, dtype=float))
    with pytest.raises(tgmp.PerceptionError, match="capacity"):
        elevation.integrate(flat_cloud(1.0, 1001, rng), level)
    with pytest.raises(ValueError, match=r"\(7,\)"):
        elevation.integrate(junk, np.zeros(6))
    np.testing.assert_array_equal(elevation.heights(), before)
    stats = elevation.stats
    assert (stats["clouds_rejected_pose"], stats["clouds_rejected_size"], stats["clouds_empty"]) == (3, 1, 1)
    assert stats["points_non_finite"] == 10


def test_moving_the_map_keeps_the_overlap() -> None:
    rng = np.random.default_rng(3)
    elevation = tgmp.ElevationMap(resolution=0.1, size=(6.0, 6.0))
    level = pose7([0.0, 0.0, 1.0], Rotation.identity())
    elevation.integrate(flat_cloud(1.0, 20000, rng), level)
    before, origin = elevation.heights(), elevation.origin
    elevation.move_to(1.0, -0.5)
    after = elevation.heights()
    shift_i = round((elevation.origin[0] - origin[0]) / 0.1)
    shift_j = round((elevation.origin[1] - origin[1]) / 0.1)
    assert (shift_i, shift_j) == (10, -5)
    np.testing.assert_array_equal(after[:-10, 5:], before[10:, :-5])
    assert np.isnan(after[-10:, :]).all() and np.isnan(after[:, :5]).all()


def test_lidar_points_lie_on_the_terrain() -> None:
    terrain = tgmp.Terrain.from_boxes(np.array([[0.0, 0.0, -0.5]]), np.array([[30.0, 30.0, 0.5]]))
    lidar = tgmp.Lidar(range_noise=0.0, dropout=0.0, seed=3)
    rotation = Rotation.from_euler("y", 0.3)
    position = np.array([0.5, 0.2, 1.5])
    points = lidar.scan(terrain, pose7(position, rotation), duration=0.05)
    assert points.shape[1] == 3 and 0 < len(points) < 10000
    world = rotation.apply(points) + position
    np.testing.assert_allclose(world[:, 2], 0.0, atol=1e-9)
    # Independent oracle: the terrain's own ray cast along each point's direction.
    directions = np.ascontiguousarray(rotation.apply(points / np.linalg.norm(points, axis=1, keepdims=True)))
    distance = terrain.ray_cast(np.repeat(position[None], len(points), axis=0), directions, 40.0)
    np.testing.assert_allclose(distance, np.linalg.norm(points, axis=1), rtol=1e-12)


def test_patch_of_a_plane_matches_the_height_scan() -> None:
    res, n = 0.05, 120
    origin = (-3.0, -3.0)
    x = origin[0] + res * np.arange(n)
    y = origin[1] + res * np.arange(n)
    grid = 0.3 + 0.2 * x[:, None] - 0.1 * y[None, :]
    terrain = tgmp.Terrain.from_heightfield(grid, res, origin=origin)
    scanner = tgmp.HeightScanner()
    base_pos = np.array([[0.1, 0.2, 1.0], [-0.5, 0.3, 0.7], [1.0, -1.0, 0.9]])
    base_yaw = np.array([0.0, 1.3, -2.5])
    truth = scanner.scan(terrain, base_pos, base_yaw)
    got = tgmp.sample_patch(grid, origin, res, base_pos, base_yaw, scanner=scanner)
    assert got.shape == (3, 9, 7)
    np.testing.assert_allclose(got, truth, atol=1e-5)


def test_patch_reads_unknown_as_the_low_clip() -> None:
    grid = np.full((40, 40), np.nan)
    got = tgmp.sample_patch(grid, (0.0, 0.0), 0.05, np.array([[1.0, 1.0, 1.0]]), np.zeros(1))
    np.testing.assert_array_equal(got, np.full((1, 9, 7), tgmp.HeightScanner().clip[0]))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        tgmp.sample_patch(grid, (0.0, 0.0), 0.05, np.zeros((1, 2)), np.zeros(1))
    with pytest.raises(tgmp.PerceptionError, match="resolution"):
        tgmp.sample_patch(grid, (0.0, 0.0), -1.0, np.zeros((1, 3)), np.zeros(1))


def test_walking_on_flat_ground_the_patch_matches_the_height_scan() -> None:
    terrain = tgmp.Terrain.generate("flat")
    tile = terrain.tiles[0]
    mount = tgmp.kuavo_lidar_mount(inverted=True)
    mount_rotation = Rotation.from_quat(np.roll(mount[3:], -1))
    lidar = tgmp.Lidar(seed=5)
    elevation = tgmp.ElevationMap()
    scanner = tgmp.HeightScanner()
    errors = []
    x, y = tile.start[0], tile.start[1]
    base_z = tile.start[2] + 0.852
    # The sensor sees the ground from about 0.7 m ahead: compare once the robot has walked 1.5 m.
    for step in range(30):
        base = np.array([x, y, base_z])
        sensor_position = base + mount[:3]
        elevation.move_to(x + 2.0, y)
        elevation.integrate(
            lidar.scan(terrain, pose7(sensor_position, mount_rotation)),
            pose7(sensor_position, mount_rotation),
        )
        if step >= 15:
            patch = elevation.sample_patch(base[None], np.zeros(1), scanner=scanner)
            errors.append(np.abs(patch - scanner.scan(terrain, base[None], np.zeros(1))))
        x += 0.1
    assert np.median(errors) <= 0.02
