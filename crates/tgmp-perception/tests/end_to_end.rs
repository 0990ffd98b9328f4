//! End to end on every evaluation terrain: a robot walks across the tile, its head LiDAR
//! scans, the elevation map fuses the scans, the map is filled and the 9 x 7 patch sampled;
//! each patch is compared with `HeightScanner::scan` (ray casts on the true terrain) at the
//! same pose.
//!
//! The Kuavo's LiDAR (URDF `radar` frame) first sees flat ground about 4.2 m ahead, so each
//! tile gets a 5 m flat run-up before it (the robot walks towards the tile as it would on
//! the real course) and the map window is centred 2 m ahead of the robot. Errors are
//! collected while the base is over the tile, from its start to its goal line.
//!
//! Figures: `cargo test --release -p tgmp-perception --test end_to_end -- --nocapture`.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use tgmp_core::kuavo::DEFAULT_BASE_HEIGHT;
use tgmp_core::scan::HeightScanner;
use tgmp_core::terrain::{Params, RayMode, Terrain};
use tgmp_perception::{
    ElevationMap, ElevationMapConfig, FillOptions, Filler, GridView, Lidar, LidarConfig,
    MountOrientation, PatchSampler, SensorPose, kuavo_radar_mount,
};

/// Robot speed, m/s, and scan period, s (Mid-360 frames at 10 Hz).
const SPEED: f64 = 1.0;
const SCAN_PERIOD: f64 = 0.1;
/// Length of the flat run-up before the tile, metres.
const RUN_UP: f64 = 5.0;
/// How far ahead of the base the map window is centred, metres.
const MAP_AHEAD: f64 = 2.0;

struct Errors {
    kind: &'static str,
    median: f64,
    p95: f64,
    patches: usize,
    unknown: usize,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let k = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[k]
}

fn ground_below(terrain: &Terrain, x: f64, y: f64) -> Option<f64> {
    let top = 20.0;
    terrain
        .cast_ray([x, y, top], [0.0, 0.0, -1.0], 40.0, RayMode::Surface)
        .map(|d| top - d)
}

fn run(kind: &'static str, orientation: MountOrientation) -> Errors {
    let tile = Terrain::generate(kind, &Params::new(), 0).unwrap();
    let info = tile.tiles()[0].clone();
    let [ox, oy] = info.origin;
    let [_, sy] = info.size;
    let run_up = Terrain::from_boxes(
        &[[ox - 0.5 * RUN_UP, oy + 0.5 * sy, -0.5]],
        &[[0.5 * RUN_UP, 0.5 * sy, 0.5]],
        None,
    )
    .unwrap();
    let terrain = Terrain::union(&[(&run_up, [0.0; 3]), (&tile, [0.0; 3])]).unwrap();

    let mut map = ElevationMap::new(ElevationMapConfig::default()).unwrap();
    let mut lidar = Lidar::new(LidarConfig::default()).unwrap();
    let scanner = HeightScanner::default();
    let mut sampler = PatchSampler::new(scanner.clone());
    let mut filler = Filler::new();
    let mount = kuavo_radar_mount(0.0, 0.0, orientation);
    let n = sampler.pattern().len();
    let (mut grid, mut filled) = (Vec::new(), Vec::new());
    let (mut patch, mut truth) = (vec![0.0; n], vec![0.0; n]);
    let mut points = Vec::new();
    let mut errors = Vec::new();
    let (mut patches, mut unknown) = (0, 0);

    let (heading, y) = (info.heading, info.start[1]);
    let (x_start, x_goal) = (info.start[0], info.goal[0]);
    let mut ground = info.start[2];
    let mut x = ox - RUN_UP + 0.5;
    while x <= x_goal {
        ground = ground_below(&terrain, x, y).unwrap_or(ground);
        let base = [x, y, ground + DEFAULT_BASE_HEIGHT];
        let base_iso = Isometry3::from_parts(
            Translation3::new(base[0], base[1], base[2]),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading),
        );
        let sensor = SensorPose::from_isometry(&(base_iso * mount));
        lidar
            .scan(&terrain, &sensor, SCAN_PERIOD, &mut points)
            .unwrap();
        map.move_to(x + MAP_AHEAD * heading.cos(), y + MAP_AHEAD * heading.sin())
            .unwrap();
        map.integrate(&points, &sensor).unwrap();
        if x >= x_start {
            let (heights, geometry) = map.heights();
            grid.clone_from(&heights);
            filled.resize(grid.len(), 0.0);
            filler
                .fill(
                    &grid,
                    geometry.rows,
                    geometry.cols,
                    FillOptions::default(),
                    &mut filled,
                )
                .unwrap();
            let view = GridView::new(&filled, geometry).unwrap();
            unknown += sampler
                .sample(&view, base, heading, &mut patch)
                .unwrap()
                .unknown;
            scanner
                .scan(&terrain, &[base], &[heading], &mut truth)
                .unwrap();
            errors.extend(patch.iter().zip(&truth).map(|(a, b)| (a - b).abs()));
            patches += 1;
        }
        x += SPEED * SCAN_PERIOD;
    }
    errors.sort_by(f64::total_cmp);
    Errors {
        kind,
        median: percentile(&errors, 0.5),
        p95: percentile(&errors, 0.95),
        patches,
        unknown,
    }
}

const KINDS: [&str; 8] = [
    "flat",
    "gap",
    "beam",
    "stage",
    "stairs_up",
    "stairs_down",
    "slope_up",
    "slope_down",
];

fn table(orientation: MountOrientation) -> Vec<Errors> {
    let results: Vec<Errors> = KINDS.iter().map(|&kind| run(kind, orientation)).collect();
    eprintln!("mount {orientation:?}");
    eprintln!("terrain      patches  unknown pts  median err m  p95 err m");
    for r in &results {
        eprintln!(
            "{:<12} {:>7}  {:>11}  {:>12.4}  {:>9.4}",
            r.kind, r.patches, r.unknown, r.median, r.p95
        );
    }
    results
}

fn assert_median(results: &[Errors], kinds: &[&str], orientation: MountOrientation) {
    for r in results.iter().filter(|r| kinds.contains(&r.kind)) {
        assert!(
            r.median <= 0.02,
            "{orientation:?} mount, {}: median error {} m",
            r.kind,
            r.median
        );
    }
}

/// The inverted mount sees the ground from 0.7 m ahead: flat, slopes and stairs both ways
/// must match the ray-cast scan to 2 cm (median).
#[test]
fn inverted_mount_patches_match_the_height_scan() {
    let orientation = MountOrientation::Inverted;
    let kinds = ["flat", "slope_up", "slope_down", "stairs_up", "stairs_down"];
    assert_median(&table(orientation), &kinds, orientation);
}

/// The upright mount never sees closer than 4.2 m and cannot see descending terrain at all
/// (see `tgmp_perception::lidar`): only flat and ascending terrain are required to match.
#[test]
fn upright_mount_patches_match_on_terrain_it_can_see() {
    let orientation = MountOrientation::Upright;
    let kinds = ["flat", "slope_up", "stairs_up"];
    assert_median(&table(orientation), &kinds, orientation);
}
