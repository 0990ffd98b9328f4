"""Speed of tgmp's perception path, printed side by side with its baselines (one run).

1. ``fill_nan_min`` on a 200 x 200 map with 20 % NaN: tgmp against scipy's vectorised fill
   (``minimum_filter`` over the map with NaN replaced by +inf, then kept where the map is NaN).
2. Point integration of 20k-point clouds through ``tgmp.ElevationMap.integrate`` (the Rust point
   loop is single-threaded, so this is one core; the figure includes the binding's array checks).
3. Patch sampling for one robot through ``tgmp.sample_patch`` on a filled 200 x 200 grid (includes
   the binding's per-call overhead and the grid check; the Rust-only figure is the criterion bench
   ``cargo bench -p tgmp-perception --bench perception``).

Run: ``.venv/bin/python benchmarks/bench_perception.py`` after
``.venv/bin/maturin develop --release -m crates/tgmp-py/Cargo.toml``.
"""

import timeit

import numpy as np
import tgmp
from scipy.ndimage import minimum_filter


def scipy_fill(grid: np.ndarray) -> np.ndarray:
    """The vectorised scipy baseline: (H, W) -> (H, W)."""
    unknown = np.isnan(grid)
    low = minimum_filter(np.where(unknown, np.inf, grid), size=5, mode="constant", cval=np.inf)
    return np.where(unknown, np.where(np.isfinite(low), low, np.nan), grid)


def best_seconds(fn, number: int, repeat: int = 7) -> float:
    """Best mean time of one call over `repeat` runs of `number` calls, seconds."""
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number


def main() -> None:
    rng = np.random.default_rng(0)
    grid = rng.normal(size=(200, 200))
    grid[rng.random(grid.shape) < 0.2] = np.nan
    assert np.array_equal(tgmp.fill_nan_min(grid), scipy_fill(grid), equal_nan=True)
    t_tgmp = best_seconds(lambda: tgmp.fill_nan_min(grid), 200)
    t_scipy = best_seconds(lambda: scipy_fill(grid), 200)
    print("fill_nan_min 200x200, 20% NaN, window 5")
    print(f"  tgmp   {t_tgmp * 1e3:8.3f} ms")
    print(f"  scipy  {t_scipy * 1e3:8.3f} ms   (tgmp is {t_scipy / t_tgmp:.1f}x faster)")

    n = 20_000
    clouds = []
    for _ in range(8):
        r = rng.uniform(0.5, 7.0, n)
        a = rng.uniform(0.0, 2 * np.pi, n)
        clouds.append(np.column_stack([r * np.cos(a), r * np.sin(a), -1.5 + rng.uniform(-0.3, 0.3, n)]))
    pose = np.array([0.3, -0.2, 1.5, 1.0, 0.0, 0.0, 0.0])
    elevation = tgmp.ElevationMap()
    k = iter(range(10**9))
    t_int = best_seconds(lambda: elevation.integrate(clouds[next(k) % 8], pose), 50)
    print("point integration, 20k-point clouds, one core (Python binding)")
    print(f"  tgmp   {t_int * 1e3:8.3f} ms per cloud = {n / t_int / 1e6:.1f} M points/s")

    filled = tgmp.fill_nan_min(grid)
    base_pos = np.array([[0.12, -0.3, 0.85]])
    base_yaw = np.array([0.4])
    t_patch = best_seconds(lambda: tgmp.sample_patch(filled, (-5.0, -5.0), 0.05, base_pos, base_yaw), 2000)
    print("patch sampling 9x7, one robot (Python binding, grid check included)")
    print(f"  tgmp   {t_patch * 1e6:8.2f} us")


if __name__ == "__main__":
    main()
