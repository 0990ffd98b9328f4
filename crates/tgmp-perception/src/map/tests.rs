use super::*;

fn small() -> ElevationMapConfig {
    ElevationMapConfig {
        resolution: 0.1,
        length_x: 2.0,
        length_y: 1.0,
        ..ElevationMapConfig::default()
    }
}

const LEVEL: SensorPose = SensorPose::new([0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0]);

/// Two points at height `z` over each cell centre of the window (sensor at `LEVEL`).
fn cover(map: &ElevationMap, z: impl Fn(f64, f64) -> f64) -> Vec<[f64; 3]> {
    let g = map.geometry();
    let mut points = Vec::new();
    for i in 0..g.rows {
        for j in 0..g.cols {
            let x = g.origin[0] + i as f64 * g.resolution;
            let y = g.origin[1] + j as f64 * g.resolution;
            for _ in 0..2 {
                points.push([x, y, z(x, y) - 1.0]);
            }
        }
    }
    points
}

fn same(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

#[test]
fn window_is_centred_and_starts_unknown() {
    let map = ElevationMap::new(small()).unwrap();
    let g = map.geometry();
    assert_eq!((g.rows, g.cols), (20, 10));
    approx::assert_relative_eq!(g.origin[0], -0.95, epsilon = 1e-12);
    approx::assert_relative_eq!(g.origin[1], -0.45, epsilon = 1e-12);
    assert!(map.heights().0.iter().all(|h| h.is_nan()));
}

#[test]
fn points_land_in_their_cells() {
    let mut map = ElevationMap::new(small()).unwrap();
    let cloud = cover(&map, |x, y| 0.1 * x - 0.05 * y);
    let report = map.integrate(&cloud, &LEVEL).unwrap();
    assert_eq!(report.fused, cloud.len());
    let (heights, g) = map.heights();
    for i in 0..g.rows {
        for j in 0..g.cols {
            let x = g.origin[0] + i as f64 * g.resolution;
            let y = g.origin[1] + j as f64 * g.resolution;
            approx::assert_relative_eq!(
                heights[i * g.cols + j],
                0.1 * x - 0.05 * y,
                epsilon = 1e-9
            );
        }
    }
}

#[test]
fn the_sensor_pose_is_applied() {
    let mut map = ElevationMap::new(small()).unwrap();
    // Sensor at (0.3, 0.2, 1.0) yawed by +90 degrees: its x axis is the map's y axis.
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let pose = SensorPose::new([0.3, 0.2, 1.0], [h, 0.0, 0.0, h]);
    map.integrate(&[[0.1, -0.5, -0.8]; 2], &pose).unwrap();
    // Sensor-frame (0.1, -0.5) -> map (0.3 + 0.5, 0.2 + 0.1).
    approx::assert_relative_eq!(map.height_at(0.8, 0.3).unwrap(), 0.2, epsilon = 1e-12);
}

#[test]
fn filters_count_what_they_drop() {
    let mut map = ElevationMap::new(small()).unwrap();
    let cloud = [
        [0.1, 0.0, -0.05], // closer than min-range 0.3
        [9.0, 0.0, -1.0],  // beyond max-range 8
        [0.5, 0.0, 0.5],   // above max-height 0.3
        [5.0, 0.0, -1.0],  // outside the 2 m window
        [0.5, 0.0, -1.0],  // kept
        [f64::NAN, 0.0, 0.0],
        [f64::INFINITY, 0.0, 0.0],
    ];
    let report = map.integrate(&cloud, &LEVEL).unwrap();
    assert_eq!(
        report,
        CloudReport {
            points: 7,
            fused: 1,
            non_finite: 2,
            out_of_range: 2,
            out_of_height: 1,
            out_of_window: 1,
        }
    );
    assert_eq!(map.stats().points_non_finite, 2);
}

#[test]
fn moving_keeps_the_overlap_and_clears_the_rest() {
    let mut map = ElevationMap::new(small()).unwrap();
    let cloud = cover(&map, |x, y| x + 10.0 * y);
    map.integrate(&cloud, &LEVEL).unwrap();
    for (x, y) in [
        (0.3, 0.0),
        (0.3, -0.2),
        (-0.45, 0.61),
        (5.0, 5.0),
        (0.0, 0.0),
    ] {
        let before = map.clone();
        map.move_to(x, y).unwrap();
        let (heights, g) = map.heights();
        for i in 0..g.rows {
            for j in 0..g.cols {
                let cx = g.origin[0] + i as f64 * g.resolution;
                let cy = g.origin[1] + j as f64 * g.resolution;
                let want = before.height_at(cx, cy).unwrap_or(f64::NAN);
                let got = heights[i * g.cols + j];
                assert!(
                    got.to_bits() == want.to_bits(),
                    "({cx}, {cy}): {got} vs {want}"
                );
            }
        }
    }
}

#[test]
fn bad_clouds_leave_the_map_as_it_was() {
    let config = ElevationMapConfig {
        max_points_per_cloud: 100,
        ..small()
    };
    let mut map = ElevationMap::new(config).unwrap();
    let cloud = cover(&map, |_, _| 0.0);
    map.integrate(&cloud[..100], &LEVEL).unwrap();
    let before = map.heights().0;
    let moved = [[0.5, 0.0, -0.5]; 4];
    let poses = [
        SensorPose::new([0.0, 0.0, 1.0], [1.1, 0.0, 0.0, 0.0]),
        SensorPose::new([0.0, 0.0, 1.0], [f64::NAN, 0.0, 0.0, 0.0]),
        SensorPose::new([0.0, f64::NAN, 1.0], [1.0, 0.0, 0.0, 0.0]),
        SensorPose::new([0.0, 0.0, f64::INFINITY], [1.0, 0.0, 0.0, 0.0]),
    ];
    for pose in &poses {
        assert!(map.integrate(&moved, pose).is_err());
    }
    assert!(matches!(
        map.integrate(&cloud[..101], &LEVEL),
        Err(MapError::CloudTooLarge {
            points: 101,
            capacity: 100
        })
    ));
    assert_eq!(map.integrate(&[], &LEVEL), Ok(CloudReport::default()));
    let junk = [
        [f64::NAN, 0.5, -1.0],
        [f64::INFINITY, 0.0, -1.0],
        [0.5, f64::NEG_INFINITY, -1.0],
    ];
    assert_eq!(map.integrate(&junk, &LEVEL).unwrap().non_finite, 3);
    assert!(map.move_to(f64::NAN, 0.0).is_err());
    assert!(same(&map.heights().0, &before));
    let stats = map.stats();
    assert_eq!(
        (
            stats.clouds_rejected_pose,
            stats.clouds_rejected_size,
            stats.clouds_empty
        ),
        (4, 1, 1)
    );
    assert_eq!(stats.points_non_finite, 3);
}

#[test]
fn writes_into_caller_buffers() {
    let mut map = ElevationMap::new(small()).unwrap();
    map.integrate(&cover(&map, |x, _| x), &LEVEL).unwrap();
    let mut wide = vec![0.0; 200];
    let mut narrow = vec![0.0_f32; 200];
    let g = map.write_heights(&mut wide).unwrap();
    assert_eq!(map.write_heights_f32(&mut narrow).unwrap(), g);
    for (a, b) in wide.iter().zip(&narrow) {
        assert_eq!(*a as f32, *b);
    }
    assert_eq!(
        map.write_heights(&mut [0.0; 3]),
        Err(MapError::BufferSize {
            expected: 200,
            got: 3
        })
    );
}
