//! Ray casts against boxes and height fields, checked against closed-form intersections.

use proptest::prelude::*;
use tgmp_core::terrain::{RayCastError, RayMode, Terrain, TerrainBox, TerrainError};

const DOWN: [f64; 3] = [0.0, 0.0, -1.0];

fn cast(t: &Terrain, o: [f64; 3], d: [f64; 3]) -> f64 {
    let mut out = [0.0];
    t.ray_cast(&[o], &[d], f64::INFINITY, &mut out).unwrap();
    out[0]
}

/// Slab-method ray/box intersection in the box frame of a box turned by `yaw` about z: the
/// first crossing of the surface at t >= 0 (the exit when starting inside), independent of
/// the library.
fn slab(center: [f64; 3], half: [f64; 3], yaw: f64, o: [f64; 3], d: [f64; 3]) -> f64 {
    let (s, c) = yaw.sin_cos();
    let rel = [o[0] - center[0], o[1] - center[1], o[2] - center[2]];
    let lo = [c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], rel[2]];
    let ld = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]];
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for k in 0..3 {
        if ld[k] == 0.0 {
            if lo[k].abs() > half[k] {
                return f64::INFINITY;
            }
        } else {
            let a = (-half[k] - lo[k]) / ld[k];
            let b = (half[k] - lo[k]) / ld[k];
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    if t0 > t1 || t1 < 0.0 {
        f64::INFINITY
    } else if t0 >= 0.0 {
        t0
    } else {
        t1
    }
}

#[test]
fn downward_rays_hit_the_top_of_an_axis_aligned_box() {
    let t = Terrain::from_boxes(&[[0.0, 0.0, -0.5]], &[[1.0, 2.0, 0.5]], None).unwrap();
    for x in [-0.99, -0.5, 0.0, 0.7] {
        for y in [-1.9, 0.0, 1.3] {
            assert!((cast(&t, [x, y, 3.0], DOWN) - 3.0).abs() < 1e-12);
        }
    }
    assert_eq!(cast(&t, [1.01, 0.0, 3.0], DOWN), f64::INFINITY);
    assert_eq!(cast(&t, [0.0, 0.0, 3.0], [0.0, 0.0, 1.0]), f64::INFINITY);
}

#[test]
fn distance_is_along_the_unit_direction() {
    let t = Terrain::from_boxes(&[[0.0, 0.0, -0.5]], &[[5.0, 5.0, 0.5]], None).unwrap();
    // Direction (0, 0, -7) is normalised: the distance is 2, not 2/7.
    assert!((cast(&t, [0.0, 0.0, 2.0], [0.0, 0.0, -7.0]) - 2.0).abs() < 1e-12);
    // A 45-degree ray from height 1 travels sqrt(2).
    let d = cast(&t, [0.0, 0.0, 1.0], [1.0, 0.0, -1.0]);
    assert!((d - 2f64.sqrt()).abs() < 1e-12, "{d}");
}

#[test]
fn rays_inside_a_box_exit_in_surface_mode_and_stop_in_solid_mode() {
    let t = Terrain::from_boxes(&[[0.0, 0.0, 0.0]], &[[1.0, 1.0, 1.0]], None).unwrap();
    assert!((cast(&t, [0.0, 0.0, 0.25], DOWN) - 1.25).abs() < 1e-12);
    let solid = t.cast_ray([0.0, 0.0, 0.25], DOWN, 10.0, RayMode::Solid);
    assert_eq!(solid, Some(0.0));
}

#[test]
fn max_distance_cuts_hits_off() {
    let t = Terrain::from_boxes(&[[0.0, 0.0, -0.5]], &[[1.0, 1.0, 0.5]], None).unwrap();
    let mut out = [0.0; 2];
    t.ray_cast(
        &[[0.0, 0.0, 2.0], [0.0, 0.0, 0.5]],
        &[DOWN, DOWN],
        1.0,
        &mut out,
    )
    .unwrap();
    assert_eq!(out[0], f64::INFINITY);
    assert!((out[1] - 0.5).abs() < 1e-12);
}

#[test]
fn bad_rays_are_named() {
    let t = Terrain::from_boxes(&[[0.0, 0.0, 0.0]], &[[1.0, 1.0, 1.0]], None).unwrap();
    let mut out = [0.0; 3];
    let origins = [[0.0, 0.0, 5.0]; 3];
    let err = t
        .ray_cast(&origins, &[DOWN, [0.0; 3], DOWN], 10.0, &mut out)
        .unwrap_err();
    assert!(
        matches!(err, RayCastError::InvalidDirection { index: 1, .. }),
        "{err}"
    );
    let err = t
        .ray_cast(
            &[[0.0, 0.0, 5.0], [0.0, f64::NAN, 0.0], [0.0; 3]],
            &[DOWN; 3],
            10.0,
            &mut out,
        )
        .unwrap_err();
    assert!(
        matches!(err, RayCastError::NonFiniteOrigin { index: 1, .. }),
        "{err}"
    );
    let err = t
        .ray_cast(&origins, &[DOWN; 3], -1.0, &mut out)
        .unwrap_err();
    assert_eq!(err, RayCastError::InvalidMaxDistance(-1.0));
    let err = t.ray_cast(&origins, &[DOWN; 2], 1.0, &mut out).unwrap_err();
    assert!(matches!(err, RayCastError::LengthMismatch { .. }));
}

#[test]
fn bad_boxes_and_empty_terrains_are_refused() {
    let err = Terrain::from_boxes(&[[0.0; 3], [0.0; 3]], &[[1.0; 3], [1.0, -0.2, 1.0]], None)
        .unwrap_err();
    assert_eq!(
        err,
        TerrainError::NonPositiveHalfExtent {
            index: 1,
            axis: 1,
            value: -0.2
        }
    );
    assert_eq!(
        Terrain::from_boxes(&[], &[], None).unwrap_err(),
        TerrainError::Empty
    );
    let err = Terrain::from_boxes(&[[0.0, f64::INFINITY, 0.0]], &[[1.0; 3]], None).unwrap_err();
    assert!(matches!(err, TerrainError::NonFinite { index: 0, .. }));
    let err = Terrain::from_boxes(&[[0.0; 3]], &[[1.0; 3]], Some(&[0.1, 0.2])).unwrap_err();
    assert!(matches!(
        err,
        TerrainError::LengthMismatch { what: "yaw", .. }
    ));
    assert!(TerrainBox::new([0.0; 3], [1.0; 3], [0.0; 4]).is_err());
}

#[test]
fn heightfield_cells_use_the_mujoco_diagonal() {
    // Only sample (1, 1) is raised: the diagonal (0,0)-(1,1) puts z = 0.25 at (0.75, 0.25);
    // the other diagonal would give 0 there.
    let t = Terrain::from_heightfield(&[0.0, 0.0, 0.0, 1.0], 2, 2, 1.0, [0.0, 0.0], 0.5).unwrap();
    assert!((5.0 - cast(&t, [0.75, 0.25, 5.0], DOWN) - 0.25).abs() < 1e-12);
    assert!((5.0 - cast(&t, [0.25, 0.75, 5.0], DOWN) - 0.25).abs() < 1e-12);
    assert!((5.0 - cast(&t, [0.5, 0.5, 5.0], DOWN) - 0.5).abs() < 1e-12);
    // The solid reaches 0.5 below the lowest sample: a ray from below hits the bottom face.
    assert!((cast(&t, [0.5, 0.5, -2.0], [0.0, 0.0, 1.0]) - 1.5).abs() < 1e-12);
}

#[test]
fn heightfield_side_walls_follow_the_boundary_profile() {
    // A ramp rising along x from 0 to 1 over 2 m; the wall at x = 2 is 1 m tall.
    let heights: Vec<f64> = (0..3).flat_map(|i| [0.5 * i as f64; 3]).collect();
    let t = Terrain::from_heightfield(&heights, 3, 3, 1.0, [0.0, 0.0], 1.0).unwrap();
    // Horizontal ray travelling -x at z = 0.9 hits the x = 2 wall (top there is 1.0).
    assert!((cast(&t, [3.0, 1.0, 0.9], [-1.0, 0.0, 0.0]) - 1.0).abs() < 1e-12);
    // Along +y at z = 0.7 and x = 1.5 it hits the y = 0 wall (profile there is 0.75).
    assert!((cast(&t, [1.5, -1.0, 0.7], [0.0, 1.0, 0.0]) - 1.0).abs() < 1e-12);
    // At z = 0.8 and x = 1.5 it passes over the y = 0 wall and meets the surface further in:
    // the top at x = 1.5 is 0.75 < 0.8, so it never hits.
    assert_eq!(cast(&t, [1.5, -1.0, 0.8], [0.0, 1.0, 0.0]), f64::INFINITY);
}

#[test]
fn planar_heightfields_are_exact_to_float32() {
    let (rows, cols, cell) = (41, 31, 0.1);
    let plane = |x: f64, y: f64| 0.3 * x - 0.2 * y + 1.0;
    let heights: Vec<f64> = (0..rows)
        .flat_map(|i| (0..cols).map(move |j| plane(i as f64 * cell, j as f64 * cell)))
        .collect();
    let t = Terrain::from_heightfield(&heights, rows, cols, cell, [0.0, 0.0], 1.0).unwrap();
    let mut k = 0.0_f64;
    while k < 1.0 {
        let (x, y) = (0.05 + 3.9 * k, 0.03 + 2.9 * ((k * 7.3) % 1.0));
        let z = 10.0 - cast(&t, [x, y, 10.0], DOWN);
        assert!(
            (z - plane(x, y)).abs() < 1e-6,
            "({x}, {y}): {z} vs {}",
            plane(x, y)
        );
        k += 0.013;
    }
}

#[test]
fn union_and_translation_move_the_geometry() {
    let a = Terrain::from_boxes(&[[0.0, 0.0, -0.5]], &[[0.5, 0.5, 0.5]], None).unwrap();
    let moved = a.translated([10.0, -3.0, 0.25]).unwrap();
    assert!((cast(&moved, [10.2, -3.1, 5.0], DOWN) - 4.75).abs() < 1e-12);
    assert_eq!(cast(&moved, [0.0, 0.0, 5.0], DOWN), f64::INFINITY);
    let both = Terrain::union(&[(&a, [0.0; 3]), (&a, [2.0, 0.0, 1.0])]).unwrap();
    assert!((cast(&both, [0.0, 0.0, 5.0], DOWN) - 5.0).abs() < 1e-12);
    assert!((cast(&both, [2.0, 0.0, 5.0], DOWN) - 4.0).abs() < 1e-12);
    let err = a.translated([f64::NAN, 0.0, 0.0]).unwrap_err();
    assert!(matches!(err, TerrainError::InvalidOffset { index: 0, .. }));
    assert_eq!(Terrain::union(&[]).unwrap_err(), TerrainError::Empty);
}

proptest! {
    #[test]
    fn rotated_box_matches_the_slab_method(
        yaw in -3.2f64..3.2,
        ox in -3.0f64..3.0, oy in -3.0f64..3.0, oz in -3.0f64..3.0,
        dx in -1.0f64..1.0, dy in -1.0f64..1.0, dz in -1.0f64..1.0,
    ) {
        prop_assume!(dx * dx + dy * dy + dz * dz > 1e-3);
        let center = [0.3, -0.2, 0.1];
        let half = [1.2, 0.4, 0.7];
        let t = Terrain::from_boxes(&[center], &[half], Some(&[yaw])).unwrap();
        let n = (dx * dx + dy * dy + dz * dz).sqrt();
        let d = [dx / n, dy / n, dz / n];
        let expected = slab(center, half, yaw, [ox, oy, oz], d);
        let got = cast(&t, [ox, oy, oz], d);
        if expected.is_finite() && got.is_finite() {
            prop_assert!((expected - got).abs() < 1e-9, "expected {expected}, got {got}");
        } else {
            // Misses must agree except for rays grazing an edge.
            prop_assert!(expected == got || (expected.is_finite() && expected < 1e-9) || got < 1e-9,
                "expected {expected}, got {got}");
        }
    }

    #[test]
    fn many_boxes_give_the_nearest_hit(seed in 0u64..1000) {
        // A row of 50 unit-spaced boxes of varying heights: the nearest downward hit is the
        // box under the ray, whatever the BVH layout.
        let heights: Vec<f64> = (0..50).map(|k| 0.1 + ((k as u64 * 7919 + seed) % 13) as f64 * 0.05).collect();
        let centers: Vec<[f64; 3]> = heights.iter().enumerate().map(|(k, h)| [k as f64, 0.0, 0.5 * h]).collect();
        let halves: Vec<[f64; 3]> = heights.iter().map(|h| [0.45, 0.45, 0.5 * h]).collect();
        let t = Terrain::from_boxes(&centers, &halves, None).unwrap();
        for (k, h) in heights.iter().enumerate() {
            prop_assert!((10.0 - cast(&t, [k as f64 + 0.1, 0.2, 10.0], DOWN) - h).abs() < 1e-12);
        }
    }
}
