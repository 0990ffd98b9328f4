//! Property tests of the elevation map's window: moving it keeps every cell that stays
//! inside and forgets the others, for any sequence of moves; rejected clouds change nothing.

use proptest::prelude::*;
use tgmp_perception::{ElevationMap, ElevationMapConfig, SensorPose};

const LEVEL: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

fn config() -> ElevationMapConfig {
    ElevationMapConfig {
        resolution: 0.1,
        length_x: 1.7,
        length_y: 1.1,
        min_range: 0.0,
        max_range: 100.0,
        min_height: -100.0,
        max_height: 100.0,
        ..ElevationMapConfig::default()
    }
}

/// A height unique to the world cell holding (x, y).
fn label(x: f64, y: f64) -> f64 {
    let (i, j) = ((x / 0.1).floor(), (y / 0.1).floor());
    0.001 * i + 0.1 * j
}

/// Two points over every cell centre of the window, heights `label`, sensor at 1 m.
fn cover(map: &ElevationMap) -> (Vec<[f64; 3]>, SensorPose) {
    let g = map.geometry();
    let sensor = [g.origin[0], g.origin[1], 1.0];
    let mut points = Vec::new();
    for i in 0..g.rows {
        for j in 0..g.cols {
            let x = g.origin[0] + i as f64 * g.resolution;
            let y = g.origin[1] + j as f64 * g.resolution;
            for _ in 0..2 {
                points.push([x - sensor[0], y - sensor[1], label(x, y) - 1.0]);
            }
        }
    }
    (points, SensorPose::new(sensor, LEVEL))
}

proptest! {
    #[test]
    fn moves_keep_exactly_the_cells_that_stay(
        moves in prop::collection::vec((-2.5f64..2.5, -2.5f64..2.5, any::<bool>()), 1..12)
    ) {
        let mut map = ElevationMap::new(config()).unwrap();
        // `known` is the reference: world cells seen and not yet left.
        let mut known: std::collections::HashMap<(i64, i64), f64> = Default::default();
        for (x, y, observe) in moves {
            map.move_to(x, y).unwrap();
            let g = map.geometry();
            let inside = |(i, j): (i64, i64)| {
                let (ci, cj) = (((g.origin[0] / 0.1).floor()) as i64, ((g.origin[1] / 0.1).floor()) as i64);
                i >= ci && i < ci + g.rows as i64 && j >= cj && j < cj + g.cols as i64
            };
            known.retain(|&k, _| inside(k));
            if observe {
                let (points, pose) = cover(&map);
                map.integrate(&points, &pose).unwrap();
                for i in 0..g.rows {
                    for j in 0..g.cols {
                        let cx = g.origin[0] + i as f64 * 0.1;
                        let cy = g.origin[1] + j as f64 * 0.1;
                        known.insert(((cx / 0.1).floor() as i64, (cy / 0.1).floor() as i64), label(cx, cy));
                    }
                }
            }
            let (heights, g) = map.heights();
            for i in 0..g.rows {
                for j in 0..g.cols {
                    let cx = g.origin[0] + i as f64 * 0.1;
                    let cy = g.origin[1] + j as f64 * 0.1;
                    let key = ((cx / 0.1).floor() as i64, (cy / 0.1).floor() as i64);
                    let got = heights[i * g.cols + j];
                    match known.get(&key) {
                        Some(&want) => prop_assert!((got - want).abs() < 1e-9, "{} vs {}", got, want),
                        None => prop_assert!(got.is_nan()),
                    }
                }
            }
        }
    }

    #[test]
    fn rejected_clouds_change_nothing(
        w in -2.0f64..2.0, scale in prop::sample::select(vec![0.5, 1.01, 2.0, f64::NAN]),
        extra in 0usize..3,
    ) {
        let mut map = ElevationMap::new(ElevationMapConfig { max_points_per_cloud: 4, ..config() }).unwrap();
        let (points, pose) = cover(&map);
        map.integrate(&points[..4], &pose).unwrap();
        let before = map.heights().0;
        let q = [scale, 0.0, 0.0, 0.0];
        prop_assert!(map.integrate(&points[..4], &SensorPose::new([w, 0.0, 1.0], q)).is_err());
        prop_assert!(map.integrate(&points[..5 + extra], &pose).is_err());
        let after = map.heights().0;
        prop_assert!(before.iter().zip(&after).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}
