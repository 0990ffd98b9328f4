//! Speed of the perception path, one core: point integration (20k-point clouds, the
//! Mid-360's 10 Hz frame), `fill_nan_min` on a 200 x 200 map with 20 % NaN, and one robot's
//! 9 x 7 patch (it runs every control tick).
//!
//! `cargo bench -p tgmp-perception --bench perception`; points per second = 20 000 / time.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tgmp_perception::{
    ElevationMap, ElevationMapConfig, FillOptions, Filler, GridView, MapGeometry, PatchSampler,
    SensorPose,
};

const CLOUD: usize = 20_000;

/// A cloud like a Mid-360 frame over rough ground: points 0.5 to 7 m away all around,
/// heights within 0.3 m of the ground 1.5 m below the sensor, with 1 % NaN rows.
fn cloud(rng: &mut ChaCha8Rng) -> Vec<[f64; 3]> {
    (0..CLOUD)
        .map(|_| {
            if rng.random::<f64>() < 0.01 {
                return [f64::NAN; 3];
            }
            let r = rng.random_range(0.5..7.0);
            let a = rng.random_range(0.0..std::f64::consts::TAU);
            [r * a.cos(), r * a.sin(), -1.5 + rng.random_range(-0.3..0.3)]
        })
        .collect()
}

fn integration(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let clouds: Vec<_> = (0..8).map(|_| cloud(&mut rng)).collect();
    let mut map = ElevationMap::new(ElevationMapConfig::default()).unwrap();
    let pose = SensorPose::new([0.3, -0.2, 1.5], [0.999, 0.0, 0.0, 0.044_710_2]);
    let pose = SensorPose::from_isometry(&pose.to_isometry(1e-2).unwrap());
    let mut group = c.benchmark_group("integrate");
    group.throughput(Throughput::Elements(CLOUD as u64));
    let mut k = 0;
    group.bench_function("20k points", |b| {
        b.iter(|| {
            k = (k + 1) % clouds.len();
            black_box(map.integrate(black_box(&clouds[k]), &pose).unwrap())
        });
    });
    group.finish();
}

fn filling(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (rows, cols) = (200, 200);
    let grid: Vec<f64> = (0..rows * cols)
        .map(|_| {
            if rng.random::<f64>() < 0.2 {
                f64::NAN
            } else {
                rng.random::<f64>()
            }
        })
        .collect();
    let mut out = vec![0.0; grid.len()];
    let mut filler = Filler::new();
    c.bench_function("fill_nan_min 200x200 20% NaN", |b| {
        b.iter(|| {
            black_box(
                filler
                    .fill(
                        black_box(&grid),
                        rows,
                        cols,
                        FillOptions::default(),
                        &mut out,
                    )
                    .unwrap(),
            )
        });
    });
}

fn patch(c: &mut Criterion) {
    let (rows, cols) = (200, 200);
    let heights: Vec<f64> = (0..rows * cols)
        .map(|k| 0.01 * ((k / cols) as f64).sin() + 0.02 * ((k % cols) as f64).cos())
        .collect();
    let geometry = MapGeometry {
        rows,
        cols,
        resolution: 0.05,
        origin: [-5.0, -5.0],
    };
    let grid = GridView::new(&heights, geometry).unwrap();
    let mut sampler = PatchSampler::default();
    let mut out = [0.0; 63];
    c.bench_function("patch 9x7 one robot", |b| {
        b.iter(|| {
            black_box(
                sampler
                    .sample(
                        &grid,
                        black_box([0.12, -0.3, 0.85]),
                        black_box(0.4),
                        &mut out,
                    )
                    .unwrap(),
            )
        });
    });
}

criterion_group!(benches, integration, filling, patch);
criterion_main!(benches);
