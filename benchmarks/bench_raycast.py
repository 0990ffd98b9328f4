"""Height-scan ray casts: tgmp vs MuJoCo's mj_ray (Python loop) and mj_multiRay, in one run.

For each terrain (the 8 m x 8 m evaluation tiles of `stairs_up` and `gap`), 2,048 robots at
random poses on the tile take the 9 x 7 height scan (63 rays each, 129,024 rays):

* ``tgmp ray_cast``: one ``Terrain.ray_cast`` call with all rays (straight down from the scan
  start points), in parallel on all cores;
* ``tgmp scan``: ``HeightScanner.scan`` (the same rays, clipped values);
* ``mj_ray loop``: ``mujoco.mj_ray`` called once per ray from Python, on the ``to_mjcf()`` scene;
* ``mj_multiRay``: one ``mujoco.mj_multiRay`` call per robot with its 63 rays. mj_multiRay casts
  all rays from one point, so each robot's rays leave the centre of its scan-start grid towards
  its 63 ground points (same number of rays, a fan instead of parallel rays).

MuJoCo rates are measured on a subset of robots (they are linear in the ray count). Usage:
``.venv/bin/python benchmarks/bench_raycast.py [--robots 2048] [--repeats 5]``; build tgmp with
``.venv/bin/maturin develop --release -m crates/tgmp-py/Cargo.toml`` first for release figures.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass

import mujoco
import numpy as np
import tgmp


@dataclass
class Row:
    """One line of the result table."""

    terrain: str
    backend: str
    rays: int
    seconds: float

    @property
    def rate(self) -> float:
        """Rays per second."""
        return self.rays / self.seconds


def robot_poses(terrain: tgmp.Terrain, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random base poses on the tile: (n, 3) positions 0.85 m above the ground, (n,) yaws."""
    info = terrain.tile_info
    x0, y0 = info.origin
    sx, sy = info.size
    xy = np.column_stack([rng.uniform(x0 + 1.0, x0 + sx - 1.0, n), rng.uniform(y0 + 1.0, y0 + sy - 1.0, n)])
    top = terrain.bounds[1][2] + 1.0
    down = np.tile([0.0, 0.0, -1.0], (n, 1))
    dist = terrain.ray_cast(np.column_stack([xy, np.full(n, top)]), down, 100.0)
    ground = np.where(np.isfinite(dist), top - dist, 0.0)
    return np.column_stack([xy, ground + 0.85]), rng.uniform(-np.pi, np.pi, n)


def best_of(repeats: int, fn) -> float:
    """Smallest wall time of `repeats` calls of `fn`, seconds."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def bench_terrain(
    name: str, robots: int, repeats: int, mj_robots: int, rng: np.random.Generator
) -> list[Row]:
    """Times every backend on one terrain kind."""
    terrain = tgmp.Terrain.generate(name)
    scanner = tgmp.HeightScanner()
    pos, yaw = robot_poses(terrain, robots, rng)
    starts = scanner.points(pos, yaw)  # (N, 9, 7, 3)
    origins = np.ascontiguousarray(starts.reshape(-1, 3))
    dirs = np.tile([0.0, 0.0, -1.0], (origins.shape[0], 1))
    max_dist = scanner.clip[1] - scanner.clip[0]
    rows = [
        Row(
            name,
            "tgmp ray_cast",
            origins.shape[0],
            best_of(repeats, lambda: terrain.ray_cast(origins, dirs, max_dist)),
        ),
        Row(name, "tgmp scan", origins.shape[0], best_of(repeats, lambda: scanner.scan(terrain, pos, yaw))),
    ]

    model = mujoco.MjModel.from_xml_string(terrain.to_mjcf())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geomid = np.zeros(1, np.int32)
    sub = origins[: mj_robots * 63]
    down = np.array([0.0, 0.0, -1.0])

    def mj_loop() -> np.ndarray:
        out = np.empty(sub.shape[0])
        for k, p in enumerate(sub):
            out[k] = mujoco.mj_ray(model, data, p, down, None, 1, -1, geomid)
        return out

    rows.append(Row(name, "mj_ray loop", sub.shape[0], best_of(max(1, repeats // 2), mj_loop)))
    ours = terrain.ray_cast(sub, dirs[: sub.shape[0]], max_dist)
    theirs = mj_loop()
    theirs = np.where((theirs < 0) | (theirs > max_dist), np.inf, theirs)
    same = np.isfinite(ours) == np.isfinite(theirs)
    both = np.isfinite(ours) & np.isfinite(theirs)
    worst = float(np.max(np.abs(ours[both] - theirs[both]))) if both.any() else 0.0
    print(
        f"  {name}: tgmp vs mj_ray on {sub.shape[0]} rays: "
        f"hit/miss agree {same.mean():.4%}, max |diff| {worst:.2e} m"
    )

    fan_from = starts[:mj_robots].mean(axis=(1, 2))  # (R, 3)
    targets = starts[:mj_robots].reshape(mj_robots, 63, 3) - np.array([0.0, 0.0, max_dist])
    fan = targets - fan_from[:, None, :]
    fan /= np.linalg.norm(fan, axis=2, keepdims=True)
    fan = np.ascontiguousarray(fan.reshape(mj_robots, 63 * 3))
    ids = np.zeros(63, np.int32)
    dist = np.zeros(63)

    def mj_multi() -> None:
        for r in range(mj_robots):
            mujoco.mj_multiRay(model, data, fan_from[r], fan[r], None, 1, -1, ids, dist, None, 63, 10.0)

    rows.append(Row(name, "mj_multiRay", mj_robots * 63, best_of(repeats, mj_multi)))
    return rows


def main() -> None:
    """Runs the benchmark and prints the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=2048, help="robots scanned per terrain")
    parser.add_argument("--repeats", type=int, default=5, help="timed repetitions (best is kept)")
    parser.add_argument("--mujoco-robots", type=int, default=256, help="robots timed with MuJoCo")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    print(
        f"height scans: {args.robots} robots x 63 rays, {os.cpu_count()} CPU cores, "
        f"mujoco {mujoco.__version__}"
    )
    rows: list[Row] = []
    for name in ["stairs_up", "gap"]:
        rows.extend(bench_terrain(name, args.robots, args.repeats, min(args.mujoco_robots, args.robots), rng))
    print(f"{'terrain':<10} {'backend':<14} {'rays':>8} {'seconds':>9} {'Mrays/s':>9} {'vs mj_ray':>10}")
    for name in ["stairs_up", "gap"]:
        base = next(r.rate for r in rows if r.terrain == name and r.backend == "mj_ray loop")
        for r in (r for r in rows if r.terrain == name):
            print(
                f"{r.terrain:<10} {r.backend:<14} {r.rays:>8} {r.seconds:>9.4f} "
                f"{r.rate / 1e6:>9.3f} {r.rate / base:>9.1f}x"
            )


if __name__ == "__main__":
    main()
