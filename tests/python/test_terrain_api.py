"""The terrain bindings: bad inputs raise clear errors; height scans and foothold values mean
what docs/specification.md sections 2-3 say."""

from __future__ import annotations

import numpy as np
import pytest
import tgmp


def slab_terrain(parts: list[tuple[float, float, float]]) -> tgmp.Terrain:
    """Full-width slabs (x0, x1, top), each 1 m thick, across y in [-5, 5]."""
    centers = np.array([[0.5 * (a + b), 0.0, top - 0.5] for a, b, top in parts])
    halves = np.array([[0.5 * (b - a), 5.0, 0.5] for a, b, _ in parts])
    return tgmp.Terrain.from_boxes(centers, halves)


FLAT = slab_terrain([(-5.0, 5.0, 0.0)])


class TestConstructionErrors:
    def test_shapes_are_named(self) -> None:
        with pytest.raises(ValueError, match=r"centers must have shape \(M, 3\)"):
            tgmp.Terrain.from_boxes(np.zeros((2, 2)), np.ones((2, 3)))
        with pytest.raises(ValueError, match=r"half_extents must have shape \(2, 3\)"):
            tgmp.Terrain.from_boxes(np.zeros((2, 3)), np.ones((3, 3)))
        with pytest.raises(ValueError, match=r"yaw must have shape \(2,\)"):
            tgmp.Terrain.from_boxes(np.zeros((2, 3)), np.ones((2, 3)), yaw=np.zeros(3))
        with pytest.raises(ValueError, match=r"heights must have shape \(R, C\)"):
            tgmp.Terrain.from_heightfield(np.zeros(5), 0.1)

    def test_bad_values_raise(self) -> None:
        with pytest.raises(tgmp.TerrainError, match="half extent -0.5"):
            tgmp.Terrain.from_boxes(np.zeros((1, 3)), np.array([[1.0, -0.5, 1.0]]))
        with pytest.raises(ValueError, match="non-finite"):
            tgmp.Terrain.from_boxes(np.array([[0.0, np.nan, 0.0]]), np.ones((1, 3)))
        with pytest.raises(tgmp.TerrainError, match="at least one"):
            tgmp.Terrain.from_boxes(np.zeros((0, 3)), np.zeros((0, 3)))
        with pytest.raises(tgmp.TerrainError, match="cell size"):
            tgmp.Terrain.from_heightfield(np.zeros((3, 3)), 0.0)
        with pytest.raises(tgmp.TerrainError, match="2 x 2"):
            tgmp.Terrain.from_heightfield(np.zeros((1, 3)), 0.1)
        with pytest.raises(ValueError, match="float32 or float64"):
            tgmp.Terrain.from_boxes(np.zeros((1, 3), dtype=np.int64), np.ones((1, 3)))
        with pytest.raises(ValueError, match="C-contiguous"):
            tgmp.Terrain.from_boxes(np.zeros((3, 2)).T, np.ones((2, 3)))

    def test_generate_names_bad_kinds_and_parameters(self) -> None:
        with pytest.raises(tgmp.TerrainError, match="lava"):
            tgmp.Terrain.generate("lava")
        with pytest.raises(tgmp.TerrainError, match="widht"):
            tgmp.Terrain.generate("gap", widht=0.3)
        with pytest.raises(tgmp.TerrainError, match="width.*-0.1"):
            tgmp.Terrain.generate("gap", width=-0.1)
        with pytest.raises(tgmp.TerrainError, match="angle.*90"):
            tgmp.Terrain.generate("slope_up", angle=90.0)
        with pytest.raises(tgmp.TerrainError, match="mode"):
            tgmp.Terrain.generate("flat", mode="sideways")
        with pytest.raises(tgmp.TerrainError, match="number or a string"):
            tgmp.Terrain.generate("gap", width=[0.1])

    def test_kinds_and_parameters_are_listed(self) -> None:
        kinds = tgmp.Terrain.kinds()
        assert {"flat", "gap", "beam", "stage", "stairs_up", "stairs_down", "slope_up", "slope_down"} <= set(
            kinds
        )
        assert {"wavy_slope", "wavy_beam", "irregular_gaps", "course"} <= set(kinds)
        params = tgmp.Terrain.kind_params("stairs_up")
        assert params["step_height"][0] == 0.13 and params["tread"][0] == 0.28
        assert tgmp.Terrain.kind_params("flat")["mode"][1] == [
            "forward",
            "backward",
            "turn_left",
            "turn_right",
        ]


class TestRayCast:
    def test_distances_are_along_the_unit_direction(self) -> None:
        origins = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 1.0], [9.0, 0.0, 1.0]])
        dirs = np.array([[0.0, 0.0, -7.0], [1.0, 0.0, -1.0], [0.0, 0.0, -1.0]], dtype=np.float32)
        d = FLAT.ray_cast(origins, dirs, 10.0)
        np.testing.assert_allclose(d[:2], [2.0, np.sqrt(2.0)], rtol=0, atol=1e-12)
        assert d[2] == np.inf
        assert FLAT.ray_cast(origins[:1], dirs[:1], 1.5)[0] == np.inf

    def test_bad_rays_raise(self) -> None:
        o = np.zeros((2, 3))
        with pytest.raises(ValueError, match=r"directions must have shape \(2, 3\)"):
            FLAT.ray_cast(o, np.zeros((3, 3)), 1.0)
        with pytest.raises(ValueError, match="ray 1 has direction"):
            FLAT.ray_cast(o, np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 0.0]]), 1.0)
        with pytest.raises(ValueError, match="non-finite"):
            FLAT.ray_cast(np.array([[np.inf, 0.0, 0.0]]), np.array([[0.0, 0.0, -1.0]]), 1.0)
        with pytest.raises(ValueError, match="max distance"):
            FLAT.ray_cast(o, np.tile([0.0, 0.0, -1.0], (2, 1)), -1.0)


class TestTilesAndComposition:
    def test_generated_tiles_report_start_and_goal(self) -> None:
        t = tgmp.Terrain.generate("stairs_up", step_height=0.1)
        info = t.tile_info
        assert info is not None and info.kind == "stairs_up" and info.command == "forward"
        assert info.size == (8.0, 8.0) and info.heading == 0.0
        assert info.start == (0.75, 4.0, 0.0)
        assert info.goal[0] == 7.25 and info.goal_direction == (1.0, 0.0)
        assert info.reached(np.array([[7.3, 1.0], [7.0, 4.0]])) == [True, False]
        back = tgmp.Terrain.generate("flat", mode="backward").tile_info
        assert back is not None and back.command == "backward" and back.heading == pytest.approx(np.pi)

    def test_grid_translation_and_union(self) -> None:
        a, b = tgmp.Terrain.generate("stage"), tgmp.Terrain.generate("gap")
        grid = tgmp.Terrain.grid([[a, b], [b, a]], (8.0, 8.0))
        assert [t.origin for t in grid.tiles] == [(0.0, 0.0), (0.0, 8.0), (8.0, 0.0), (8.0, 8.0)]
        moved = a.translated((1.0, 2.0, 3.0))
        assert moved.tile_info is not None and moved.tile_info.start == (1.75, 6.0, 3.0)
        d = moved.ray_cast(np.array([[5.0, 6.0, 10.0]]), np.array([[0.0, 0.0, -1.0]]))
        assert d[0] == pytest.approx(10.0 - 3.3)
        with pytest.raises(ValueError, match="parts\\[0\\]"):
            tgmp.Terrain.union([(a,)])
        with pytest.raises(tgmp.TerrainError, match="at least one"):
            tgmp.Terrain.union([])


class TestHeightScan:
    def test_pattern(self) -> None:
        s = tgmp.HeightScanner()
        assert s.shape == (9, 7)
        off = s.pattern_offsets
        assert off.shape == (9, 7, 2)
        np.testing.assert_allclose(off[0, 0], [-0.1, -0.3])
        np.testing.assert_allclose(off[8, 6], [0.7, 0.3], atol=1e-12)
        np.testing.assert_allclose(off[:, 3, 1], 0.0, atol=1e-12)  # centred on the base's y
        pts = s.points(np.array([[1.0, 2.0, 0.8]]), np.array([np.pi / 2]))
        assert pts.shape == (1, 9, 7, 3)
        # Turned 90 degrees: forward is +y, left is -x.
        np.testing.assert_allclose(pts[0, 8, 3], [1.0, 2.7, 0.8 + s.ray_start_height], atol=1e-12)

    def test_values(self) -> None:
        s = tgmp.HeightScanner()
        # Ground, a bottomless gap over x in (0.15, 0.45), then a 0.3 m stage beyond 0.45.
        t = slab_terrain([(-5.0, 0.15, 0.0), (0.45, 5.0, 0.3)])
        v = s.scan(t, np.array([[0.0, 0.0, 0.85], [0.0, 0.0, 0.85]]), np.array([0.0, np.pi]))
        assert v.shape == (2, 9, 7)
        x = s.pattern_offsets[:, 0, 0]
        expected = np.where(x < 0.15, -0.85, np.where(x < 0.45, s.clip[0], -0.55))
        np.testing.assert_allclose(v[0], np.repeat(expected[:, None], 7, axis=1), atol=1e-12)
        # Facing -x only ground is ahead.
        np.testing.assert_allclose(v[1], -0.85, atol=1e-12)

    def test_bad_inputs(self) -> None:
        s = tgmp.HeightScanner()
        with pytest.raises(ValueError, match=r"base_yaw must have shape \(1,\)"):
            s.scan(FLAT, np.zeros((1, 3)), np.zeros(2))
        with pytest.raises(ValueError, match="non-finite"):
            s.scan(FLAT, np.full((1, 3), np.nan), np.zeros(1))
        with pytest.raises(ValueError, match="resolution"):
            tgmp.HeightScanner(resolution=0.0)
        with pytest.raises(ValueError, match="multiple of the resolution"):
            tgmp.HeightScanner(size=(0.85, 0.6))
        with pytest.raises(ValueError, match="clip"):
            tgmp.HeightScanner(clip=(1.0, -1.0))


class TestFoothold:
    def test_stair_edge_and_riser(self) -> None:
        foot = tgmp.FootGeometry.kuavo()
        sole_z = foot.sole_points[0, 2]
        sole_mid = foot.sole_points[4, 0]
        toe_x = foot.toe_origins[0, 0]
        # A 0.15 m step for x < 0 and the floor beyond: sole centre 1 cm past the edge.
        edge = slab_terrain([(-2.0, 0.0, 0.15), (0.0, 2.0, 0.0)])
        d_toe, d_sole = tgmp.foothold_distances(
            edge, np.array([[0.01 - sole_mid, 0.0, 0.15 - sole_z]]), np.array([[1.0, 0, 0, 0]])
        )
        assert d_sole[0] == pytest.approx(0.15, abs=1e-12)
        assert d_toe[0] == pytest.approx(foot.toe_max_distance)
        # Toe 1 mm before a riser.
        riser = slab_terrain([(-2.0, 0.0, 0.0), (0.0, 2.0, 0.15)])
        d_toe, d_sole = tgmp.foothold_distances(
            riser, np.array([[-0.001 - toe_x, 0.0, -sole_z]]), np.array([[1.0, 0, 0, 0]])
        )
        assert d_toe[0] == pytest.approx(0.001, abs=1e-12)
        assert d_sole[0] == pytest.approx(0.0, abs=1e-12)

    def test_reward_formula(self) -> None:
        d_toe = np.array([0.0, 0.015, 0.03, 0.2])
        d_sole = np.array([0.5, 0.12, 0.01, 3.0])
        r_toe, r_sole = tgmp.foothold_reward(d_toe, d_sole, np.array([0.0, 1.0, 1.0, 1.0]), 0.03, 0.02)
        np.testing.assert_allclose(r_toe, [-1.0, -0.125, 0.0, 0.0], atol=1e-15)
        np.testing.assert_allclose(r_sole, [0.0, -0.1, 0.0, -1.0], atol=1e-15)
        r_toe_b, r_sole_b = tgmp.foothold_reward(d_toe, d_sole, np.array([False, True, True, True]))
        np.testing.assert_allclose(r_sole_b, r_sole)
        np.testing.assert_allclose(r_toe_b, r_toe)

    def test_sole_points_in_the_world_match_scipy(self) -> None:
        from scipy.spatial.transform import Rotation

        foot = tgmp.FootGeometry.kuavo()
        rng = np.random.default_rng(4)
        pos = rng.normal(size=(5, 3))
        quat = rng.normal(size=(5, 4))  # not normalised: the binding normalises
        points = foot.sole_points_world(pos, quat)
        expected = pos[:, None, :] + np.stack(
            [Rotation.from_quat(q, scalar_first=True).apply(foot.sole_points) for q in quat]
        )
        assert points.shape == (5, foot.sole_points.shape[0], 3)
        np.testing.assert_allclose(points, expected, atol=1e-12)
        with pytest.raises(ValueError, match=r"foot_quat must have shape \(5, 4\)"):
            foot.sole_points_world(pos, quat[:4])
        with pytest.raises(ValueError, match="quaternion"):
            foot.sole_points_world(pos, np.zeros((5, 4)))
        pos[2, 1] = np.nan
        with pytest.raises(ValueError, match="foot_pos"):
            foot.sole_points_world(pos, quat)

    def test_bad_inputs(self) -> None:
        with pytest.raises(ValueError, match=r"foot_quat must have shape \(1, 4\)"):
            tgmp.foothold_distances(FLAT, np.zeros((1, 3)), np.zeros((1, 3)))
        with pytest.raises(ValueError, match="quaternion"):
            tgmp.foothold_distances(FLAT, np.zeros((1, 3)), np.zeros((1, 4)))
        with pytest.raises(ValueError, match="d_toe_thr"):
            tgmp.foothold_reward(np.zeros(1), np.zeros(1), np.ones(1), 0.0, 0.02)
        with pytest.raises(ValueError, match=r"contact must have shape \(2,\)"):
            tgmp.foothold_reward(np.zeros(2), np.zeros(2), np.ones(3))
        with pytest.raises(ValueError, match="toe direction"):
            tgmp.FootGeometry(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))
