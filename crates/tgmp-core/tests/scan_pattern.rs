//! The 9 x 7 height scan: pattern layout, yaw alignment and the clipped values it reads.

use tgmp_core::scan::{DEFAULT_CLIP, HeightScanner, ScanError, ScanPattern};
use tgmp_core::terrain::Terrain;

fn slab(x0: f64, x1: f64, y0: f64, y1: f64, top: f64) -> ([f64; 3], [f64; 3]) {
    (
        [0.5 * (x0 + x1), 0.5 * (y0 + y1), top - 0.5],
        [0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.5],
    )
}

fn terrain(parts: &[([f64; 3], [f64; 3])]) -> Terrain {
    let c: Vec<_> = parts.iter().map(|p| p.0).collect();
    let h: Vec<_> = parts.iter().map(|p| p.1).collect();
    Terrain::from_boxes(&c, &h, None).unwrap()
}

fn scan_one(t: &Terrain, pos: [f64; 3], yaw: f64) -> Vec<f64> {
    let s = HeightScanner::default();
    let mut out = vec![0.0; 63];
    s.scan(t, &[pos], &[yaw], &mut out).unwrap();
    out
}

#[test]
fn default_pattern_is_nine_by_seven_in_front_of_the_base() {
    let p = ScanPattern::default();
    assert_eq!(p.shape(), (9, 7));
    assert_eq!(p.len(), 63);
    let o = p.offsets();
    assert_eq!(o[0], [-0.1, -0.3]);
    // x index first: the second point is one step left, the eighth one step forward.
    assert!((o[1][1] + 0.2).abs() < 1e-15 && o[1][0] == -0.1);
    assert!((o[7][0]).abs() < 1e-15 && o[7][1] == -0.3);
    assert!((o[62][0] - 0.7).abs() < 1e-12 && (o[62][1] - 0.3).abs() < 1e-12);
    assert_eq!(ScanPattern::new([0.8, 0.6], 0.1, [-0.1, -0.3]).unwrap(), p);
}

#[test]
fn bad_patterns_are_refused() {
    assert_eq!(
        ScanPattern::new([0.8, 0.6], 0.0, [0.0; 2]).unwrap_err(),
        ScanError::InvalidResolution(0.0)
    );
    assert!(matches!(
        ScanPattern::new([0.85, 0.6], 0.1, [0.0; 2]).unwrap_err(),
        ScanError::InvalidSize { axis: 0, .. }
    ));
    assert!(matches!(
        ScanPattern::new([0.8, -0.6], 0.1, [0.0; 2]).unwrap_err(),
        ScanError::InvalidSize { axis: 1, .. }
    ));
    assert!(ScanPattern::new([0.8, 0.6], 0.1, [f64::NAN, 0.0]).is_err());
    assert!(HeightScanner::new(ScanPattern::default(), [1.0, -1.0]).is_err());
    let s = HeightScanner::default();
    let t = terrain(&[slab(-5.0, 5.0, -5.0, 5.0, 0.0)]);
    let mut out = vec![0.0; 63];
    assert!(matches!(
        s.scan(&t, &[[0.0, 0.0, f64::NAN]], &[0.0], &mut out),
        Err(ScanError::NonFinitePose { index: 0 })
    ));
    assert!(matches!(
        s.scan(&t, &[[0.0; 3]], &[0.0, 1.0], &mut out),
        Err(ScanError::LengthMismatch { .. })
    ));
}

#[test]
fn points_turn_with_the_base_yaw() {
    let s = HeightScanner::default();
    let (base, yaw) = ([1.0, 2.0, 0.85], 0.7_f64);
    let mut pts = vec![[0.0; 3]; 63];
    s.points(&[base], &[yaw], &mut pts).unwrap();
    let (sn, cs) = yaw.sin_cos();
    for (p, o) in pts.iter().zip(s.pattern().offsets()) {
        assert!((p[0] - (base[0] + cs * o[0] - sn * o[1])).abs() < 1e-14);
        assert!((p[1] - (base[1] + sn * o[0] + cs * o[1])).abs() < 1e-14);
        assert_eq!(p[2], base[2] + DEFAULT_CLIP[1]);
    }
}

#[test]
fn flat_ground_reads_minus_the_base_height() {
    let t = terrain(&[slab(-5.0, 5.0, -5.0, 5.0, 0.0)]);
    for v in scan_one(&t, [0.3, -0.2, 0.85], 1.1) {
        assert!((v + 0.85).abs() < 1e-12, "{v}");
    }
}

#[test]
fn a_stage_ahead_reads_its_height_and_gaps_read_the_clip_minimum() {
    // Ground up to x = 0.25, a 0.3 m stage beyond it; the base faces +x at z = 0.85.
    let t = terrain(&[
        slab(-5.0, 0.25, -5.0, 5.0, 0.0),
        slab(0.25, 5.0, -5.0, 5.0, 0.3),
    ]);
    let values = scan_one(&t, [0.0, 0.0, 0.85], 0.0);
    for (v, o) in values.iter().zip(ScanPattern::default().offsets()) {
        let expected = if o[0] > 0.25 { -0.55 } else { -0.85 };
        assert!((v - expected).abs() < 1e-12, "{o:?}: {v}");
    }
    // A bottomless gap between x = 0.15 and 0.45.
    let t = terrain(&[
        slab(-5.0, 0.15, -5.0, 5.0, 0.0),
        slab(0.45, 5.0, -5.0, 5.0, 0.0),
    ]);
    let values = scan_one(&t, [0.0, 0.0, 0.85], 0.0);
    for (v, o) in values.iter().zip(ScanPattern::default().offsets()) {
        let expected = if o[0] > 0.15 && o[0] < 0.45 {
            DEFAULT_CLIP[0]
        } else {
            -0.85
        };
        assert!((v - expected).abs() < 1e-12, "{o:?}: {v}");
    }
}

#[test]
fn walls_above_the_ray_start_read_the_clip_maximum() {
    // A 5 m wall from x = 0.35: the rays start inside it (DEFAULT_CLIP[1] above the base).
    let wall = ([1.175, 0.0, 2.5], [0.825, 5.0, 2.5]);
    let t = terrain(&[slab(-5.0, 5.0, -5.0, 5.0, 0.0), wall]);
    let values = scan_one(&t, [0.0, 0.0, 0.85], 0.0);
    for (v, o) in values.iter().zip(ScanPattern::default().offsets()) {
        let expected = if o[0] > 0.35 { DEFAULT_CLIP[1] } else { -0.85 };
        assert!((v - expected).abs() < 1e-12, "{o:?}: {v}");
    }
}
