//! Generators: every kind builds, is deterministic, validates its parameters, and has the
//! geometry its parameters describe.

use tgmp_core::terrain::generate::{EVALUATION_SETTINGS, TRAINING_SETTINGS, kind_params};
use tgmp_core::terrain::{Command, KIND_NAMES, Params, Terrain, TerrainError};

const DOWN: [f64; 3] = [0.0, 0.0, -1.0];

/// Surface height under (x, y) seen from z = 50, `None` over a void.
fn ground(t: &Terrain, x: f64, y: f64) -> Option<f64> {
    let mut out = [0.0];
    t.ray_cast(&[[x, y, 50.0]], &[DOWN], f64::INFINITY, &mut out)
        .unwrap();
    out[0].is_finite().then(|| 50.0 - out[0])
}

fn gen_kind(kind: &str, params: Params, seed: u64) -> Terrain {
    Terrain::generate(kind, &params, seed).unwrap_or_else(|e| panic!("{kind}: {e}"))
}

#[test]
fn every_kind_builds_with_defaults_and_stands_on_ground_at_its_start() {
    for kind in KIND_NAMES {
        let t = gen_kind(kind, Params::new(), 7);
        assert_eq!(t.tiles().len(), 1, "{kind}");
        let info = &t.tiles()[0];
        assert_eq!(info.kind, kind);
        let z = ground(&t, info.start[0], info.start[1])
            .unwrap_or_else(|| panic!("{kind}: no ground at start"));
        assert!(
            (z - info.start[2]).abs() < 1e-6,
            "{kind}: start z {} vs ground {z}",
            info.start[2]
        );
        let z = ground(&t, info.goal[0], info.goal[1])
            .unwrap_or_else(|| panic!("{kind}: no ground at goal"));
        assert!(
            (z - info.goal[2]).abs() < 1e-6,
            "{kind}: goal z {} vs ground {z}",
            info.goal[2]
        );
        assert!(!t.to_mjcf().is_empty());
    }
}

#[test]
fn same_seed_same_geometry_and_random_kinds_depend_on_the_seed() {
    for kind in KIND_NAMES {
        let a = gen_kind(kind, Params::new(), 42).to_mjcf();
        let b = gen_kind(kind, Params::new(), 42).to_mjcf();
        assert_eq!(a, b, "{kind}");
    }
    for kind in ["wavy_slope", "wavy_beam", "irregular_gaps", "course"] {
        let a = gen_kind(kind, Params::new(), 1).to_mjcf();
        let b = gen_kind(kind, Params::new(), 2).to_mjcf();
        assert_ne!(a, b, "{kind}");
    }
}

#[test]
fn all_training_and_evaluation_settings_build() {
    for (kind, name, values) in TRAINING_SETTINGS {
        for &v in values {
            gen_kind(kind, Params::new().with(name, v), 0);
        }
    }
    for mode in Command::NAMES {
        let t = gen_kind("flat", Params::new().with("mode", mode), 0);
        assert_eq!(t.tiles()[0].command.name(), mode);
    }
    for (kind, name, value) in EVALUATION_SETTINGS {
        let specs = kind_params(kind).unwrap();
        let spec = specs.iter().find(|s| s.name == name).unwrap();
        assert!(
            matches!(spec.default, tgmp_core::terrain::generate::ParamDefault::Number { value: v, .. } if v == value)
        );
        let t = gen_kind(kind, Params::new(), 0);
        assert_eq!(t.tiles()[0].size, [8.0, 8.0], "{kind}");
    }
}

#[test]
fn bad_kinds_and_parameters_are_named() {
    let err = Terrain::generate("lava", &Params::new(), 0).unwrap_err();
    assert_eq!(err, TerrainError::UnknownKind("lava".into()));
    assert!(err.to_string().contains("lava"));
    let err = Terrain::generate("gap", &Params::new().with("widht", 0.2), 0).unwrap_err();
    assert!(
        matches!(&err, TerrainError::UnknownParameter { name, .. } if name == "widht"),
        "{err}"
    );
    let err = Terrain::generate("gap", &Params::new().with("width", -0.1), 0).unwrap_err();
    assert!(
        matches!(err, TerrainError::ParameterOutOfRange { name: "width", value, .. } if value == -0.1)
    );
    let err = Terrain::generate("slope_up", &Params::new().with("angle", 90.0), 0).unwrap_err();
    assert!(matches!(
        err,
        TerrainError::ParameterOutOfRange { name: "angle", .. }
    ));
    let err = Terrain::generate("wavy_slope", &Params::new().with("cell", 0.0), 0).unwrap_err();
    assert!(matches!(
        err,
        TerrainError::ParameterOutOfRange { name: "cell", .. }
    ));
    let err = Terrain::generate("stairs_up", &Params::new().with("steps", 2.5), 0).unwrap_err();
    assert!(matches!(
        err,
        TerrainError::ParameterType { name: "steps", .. }
    ));
    let err = Terrain::generate("flat", &Params::new().with("mode", "sideways"), 0).unwrap_err();
    assert!(matches!(
        err,
        TerrainError::ParameterType { name: "mode", .. }
    ));
    let err = Terrain::generate("flat", &Params::new().with("mode", 1.0), 0).unwrap_err();
    assert!(matches!(
        err,
        TerrainError::ParameterType { name: "mode", .. }
    ));
    let err = Terrain::generate("gap", &Params::new().with("count", 20.0), 0).unwrap_err();
    assert!(matches!(err, TerrainError::DoesNotFit { .. }), "{err}");
    let err = Terrain::generate(
        "irregular_gaps",
        &Params::new().with("min_width", 0.5).with("max_width", 0.2),
        0,
    )
    .unwrap_err();
    assert!(matches!(
        err,
        TerrainError::ParameterOrder {
            low: "min_width",
            ..
        }
    ));
}

#[test]
fn stairs_have_the_asked_risers_and_treads() {
    for (kind, sign) in [("stairs_up", 1.0), ("stairs_down", -1.0)] {
        let t = gen_kind(kind, Params::new().with("step_height", 0.15), 0);
        // Run-up platform 1.5 m, then treads of 0.28 m.
        assert!(ground(&t, 1.4, 4.0).unwrap().abs() < 1e-12);
        for k in 1..10 {
            let x = 1.5 + (k as f64 - 0.5) * 0.28;
            let z = ground(&t, x, 4.0).unwrap();
            assert!(
                (z - sign * 0.15 * k as f64).abs() < 1e-12,
                "{kind} step {k}: {z}"
            );
        }
    }
}

#[test]
fn gaps_are_bottomless_and_as_wide_as_asked() {
    let t = gen_kind("gap", Params::new().with("width", 0.3), 0);
    // One gap centred in the 8 m tile: [3.85, 4.15].
    assert!(ground(&t, 3.84, 4.0).is_some());
    assert!(ground(&t, 3.86, 4.0).is_none());
    assert!(ground(&t, 4.14, 4.0).is_none());
    assert!(ground(&t, 4.16, 4.0).is_some());
}

#[test]
fn beams_are_as_wide_as_asked() {
    let t = gen_kind("beam", Params::new().with("width", 0.2), 0);
    assert!(ground(&t, 4.0, 4.09).is_some());
    assert!(ground(&t, 4.0, 4.11).is_none());
    assert!(ground(&t, 4.0, 3.91).is_some());
    assert!(ground(&t, 4.0, 3.89).is_none());
}

#[test]
fn stages_rise_by_their_height() {
    let t = gen_kind("stage", Params::new().with("height", 0.2), 0);
    assert!((ground(&t, 4.0, 1.0).unwrap() - 0.2).abs() < 1e-12);
    assert!(ground(&t, 2.9, 1.0).unwrap().abs() < 1e-12);
}

#[test]
fn slopes_rise_at_their_angle() {
    for (kind, sign) in [("slope_up", 1.0), ("slope_down", -1.0)] {
        let t = gen_kind(kind, Params::new().with("angle", 20.0), 0);
        let tan = 20f64.to_radians().tan();
        for x in [1.6, 2.5, 4.0, 6.4] {
            let z = ground(&t, x, 3.0).unwrap();
            assert!(
                (z - sign * tan * (x - 1.5)).abs() < 1e-9,
                "{kind} at {x}: {z}"
            );
        }
        assert!((t.tiles()[0].goal[2] - sign * tan * 5.0).abs() < 1e-9);
    }
}

#[test]
fn grids_place_tiles_by_row_and_column() {
    let a = gen_kind("stage", Params::new(), 0);
    let b = gen_kind("gap", Params::new(), 0);
    let grid = Terrain::grid(&[vec![a.clone(), b.clone()], vec![b, a]], [8.0, 8.0]).unwrap();
    assert_eq!(grid.tiles().len(), 4);
    assert_eq!(grid.tiles()[1].origin, [0.0, 8.0]);
    assert_eq!(grid.tiles()[2].origin, [8.0, 0.0]);
    // Row 0 column 0 is the stage; row 1 column 0 the gap.
    assert!((ground(&grid, 4.0, 4.0).unwrap() - 0.3).abs() < 1e-12);
    assert!(ground(&grid, 12.0, 4.0).is_none());
    assert_eq!(grid.tiles()[3].start, [8.75, 12.0, 0.0]);
}
