//! Foothold distances on hand-built cases, with the expected values worked out by hand.

use tgmp_core::foothold::{
    DEFAULT_SOLE_THRESHOLD, DEFAULT_TOE_THRESHOLD, FootGeometry, FootholdError, TOE_MAX_DISTANCE,
    TOE_RAY_LIFT, reward_sole, reward_toe,
};
use tgmp_core::kuavo::{FOOT_HEEL_X, FOOT_SOLE_Z, FOOT_TOE_X, SOLE_CENTER};
use tgmp_core::terrain::{Terrain, TerrainBox};

const IDENTITY: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

fn slab(x0: f64, x1: f64, top: f64) -> TerrainBox {
    TerrainBox::from_min_max([x0, -2.0, top - 1.0], [x1, 2.0, top]).unwrap()
}

fn distances(t: &Terrain, pos: [f64; 3], quat: [f64; 4]) -> (f64, f64) {
    let (mut toe, mut sole) = ([0.0], [0.0]);
    FootGeometry::kuavo()
        .distances(t, &[pos], &[quat], &mut toe, &mut sole)
        .unwrap();
    (toe[0], sole[0])
}

#[test]
fn a_foot_half_over_a_stair_edge_has_a_large_sole_distance() {
    // A 0.15 m step for x < 0 and the lower floor beyond; the heel rests on the step, the sole
    // centre and toe hang 1 cm past the edge.
    let t = Terrain::new(vec![slab(-2.0, 0.0, 0.15), slab(0.0, 2.0, 0.0)], Vec::new()).unwrap();
    let pos = [0.01 - SOLE_CENTER[0], 0.0, 0.15 - FOOT_SOLE_Z];
    let (d_toe, d_sole) = distances(&t, pos, IDENTITY);
    // The hanging sole points are 0.15 above the floor.
    assert!((d_sole - 0.15).abs() < 1e-12, "{d_sole}");
    // Forward toe rays see nothing; the 30-degree rays start 0.17 above the floor and would
    // travel 0.17 / sin 30 = 0.34 > 0.3: no hit.
    assert_eq!(d_toe, TOE_MAX_DISTANCE);
    assert!(
        (reward_sole(d_sole, DEFAULT_SOLE_THRESHOLD, 1.0) + (0.15 - DEFAULT_SOLE_THRESHOLD)).abs()
            < 1e-12
    );
    // Heel 5 cm onto the step instead of the centre: still the same hanging distance.
    let pos = [-0.05 - FOOT_HEEL_X, 0.0, 0.15 - FOOT_SOLE_Z];
    let (_, d_sole) = distances(&t, pos, IDENTITY);
    assert!((d_sole - 0.15).abs() < 1e-12);
}

#[test]
fn a_toe_at_a_riser_has_zero_toe_distance() {
    // Floor for x < 0, a 0.15 m step from x = 0; the toe point is 1 mm before the riser.
    let t = Terrain::new(vec![slab(-2.0, 0.0, 0.0), slab(0.0, 2.0, 0.15)], Vec::new()).unwrap();
    let pos = [-0.001 - FOOT_TOE_X, 0.0, -FOOT_SOLE_Z];
    let (d_toe, d_sole) = distances(&t, pos, IDENTITY);
    assert!((d_toe - 0.001).abs() < 1e-12, "{d_toe}");
    assert!(d_sole.abs() < 1e-12, "{d_sole}");
    let r = reward_toe(d_toe, DEFAULT_TOE_THRESHOLD);
    let x = (DEFAULT_TOE_THRESHOLD - 0.001) / DEFAULT_TOE_THRESHOLD;
    assert!((r + x * x * x).abs() < 1e-12);
}

#[test]
fn a_foot_flat_on_a_slope_touches_with_its_whole_sole() {
    // A 15-degree plane through the origin, z = tan(15) x; the foot is pitched up the slope
    // with its sole centre on the plane.
    let a = 15f64.to_radians();
    let (s, c) = a.sin_cos();
    let (sh, ch) = (0.5 * a).sin_cos();
    // Rotation about y by -a maps the box's x axis onto (cos a, 0, sin a).
    let q = [ch, 0.0, -sh, 0.0];
    let ramp = TerrainBox::new([0.5 * s, 0.0, -0.5 * c], [5.0, 2.0, 0.5], q).unwrap();
    let t = Terrain::new(vec![ramp], Vec::new()).unwrap();
    // p = -R c_sole, with R = [[c, 0, -s], [0, 1, 0], [s, 0, c]] the pitch rotation.
    let rotated = [
        c * SOLE_CENTER[0] - s * SOLE_CENTER[2],
        0.0,
        s * SOLE_CENTER[0] + c * SOLE_CENTER[2],
    ];
    let pos = [-rotated[0], 0.0, -rotated[2]];
    let (d_toe, d_sole) = distances(&t, pos, q);
    assert!(d_sole.abs() < 1e-9, "{d_sole}");
    // Forward rays run parallel to the slope, TOE_RAY_LIFT above it; the 30-degree rays meet
    // it after TOE_RAY_LIFT / sin 30.
    assert!((d_toe - TOE_RAY_LIFT / 0.5).abs() < 1e-9, "{d_toe}");
    assert_eq!(reward_toe(d_toe, DEFAULT_TOE_THRESHOLD), 0.0);
    assert_eq!(reward_sole(d_sole, DEFAULT_SOLE_THRESHOLD, 1.0), 0.0);
}

#[test]
fn feet_over_a_void_read_the_maximum_distances() {
    let t = Terrain::new(vec![slab(5.0, 6.0, 0.0)], Vec::new()).unwrap();
    let (d_toe, d_sole) = distances(&t, [0.0, 0.0, 0.3], IDENTITY);
    assert_eq!(d_toe, TOE_MAX_DISTANCE);
    assert_eq!(d_sole, FootGeometry::kuavo().sole_max_distance());
}

#[test]
fn bad_feet_are_named() {
    let t = Terrain::new(vec![slab(-1.0, 1.0, 0.0)], Vec::new()).unwrap();
    let g = FootGeometry::kuavo();
    let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
    let err = g
        .distances(
            &t,
            &[[0.0; 3], [0.0; 3]],
            &[IDENTITY, [0.0; 4]],
            &mut a,
            &mut b,
        )
        .unwrap_err();
    assert!(matches!(
        err,
        FootholdError::InvalidQuaternion { index: 1, .. }
    ));
    let err = g
        .distances(
            &t,
            &[[0.0, f64::NAN, 0.0], [0.0; 3]],
            &[IDENTITY; 2],
            &mut a,
            &mut b,
        )
        .unwrap_err();
    assert!(matches!(
        err,
        FootholdError::NonFinitePosition { index: 0, .. }
    ));
    let err = g
        .distances(&t, &[[0.0; 3]], &[IDENTITY; 2], &mut a, &mut b)
        .unwrap_err();
    assert!(matches!(err, FootholdError::LengthMismatch { .. }));
    assert!(
        FootGeometry::new(
            vec![],
            vec![[1.0, 0.0, 0.0]],
            vec![[0.0; 3]],
            0.3,
            1.0,
            0.02
        )
        .is_err()
    );
    assert!(
        FootGeometry::new(
            vec![[0.0; 3]],
            vec![[0.0; 3]],
            vec![[0.0; 3]],
            0.3,
            1.0,
            0.02
        )
        .is_err()
    );
}
