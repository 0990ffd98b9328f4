//! Property tests of `fill_nan_min`: it changes only NaN cells, each filled value is a value
//! of its window in the input, a grid without NaN comes back unchanged, and repeated passes
//! equal repeated single passes.

use proptest::prelude::*;
use tgmp_perception::{FillOptions, fill_nan_min};

/// A grid of `rows x cols` heights in [-1, 1] with roughly `nan_share` of them NaN.
fn grid() -> impl Strategy<Value = (usize, usize, Vec<f64>)> {
    (1usize..24, 1usize..24, 0.0f64..1.0).prop_flat_map(|(rows, cols, nan_share)| {
        let cell = (-1.0f64..1.0, 0.0f64..1.0)
            .prop_map(move |(v, u)| if u < nan_share { f64::NAN } else { v });
        (
            Just(rows),
            Just(cols),
            prop::collection::vec(cell, rows * cols),
        )
    })
}

fn window() -> impl Strategy<Value = usize> {
    (0usize..6).prop_map(|k| 2 * k + 1)
}

proptest! {
    #[test]
    fn never_changes_a_finite_cell((rows, cols, g) in grid(), w in window()) {
        let (out, _) = fill_nan_min(&g, rows, cols, FillOptions { window: w, passes: 1 }).unwrap();
        for (a, b) in g.iter().zip(&out) {
            if a.is_finite() {
                prop_assert_eq!(a.to_bits(), b.to_bits());
            }
        }
    }

    #[test]
    fn a_filled_value_is_the_minimum_of_its_window((rows, cols, g) in grid(), w in window()) {
        let (out, report) = fill_nan_min(&g, rows, cols, FillOptions { window: w, passes: 1 }).unwrap();
        let r = w / 2;
        let mut left = 0;
        for i in 0..rows {
            for j in 0..cols {
                if !g[i * cols + j].is_nan() {
                    continue;
                }
                let window: Vec<f64> = (i.saturating_sub(r)..(i + r + 1).min(rows))
                    .flat_map(|a| (j.saturating_sub(r)..(j + r + 1).min(cols)).map(move |b| (a, b)))
                    .map(|(a, b)| g[a * cols + b])
                    .filter(|v| v.is_finite())
                    .collect();
                let v = out[i * cols + j];
                if window.is_empty() {
                    prop_assert!(v.is_nan());
                    left += 1;
                } else {
                    prop_assert!(window.contains(&v));
                    prop_assert!(window.iter().all(|&x| x >= v));
                }
            }
        }
        prop_assert_eq!(report.unknown_after, left);
    }

    #[test]
    fn a_grid_without_nan_is_unchanged(
        rows in 1usize..24, cols in 1usize..24, w in window(), passes in 1usize..4, seed in any::<u64>()
    ) {
        let g: Vec<f64> = (0..rows * cols)
            .map(|k| ((k as u64).wrapping_mul(seed | 1) % 1000) as f64 * 1e-3 - 0.5)
            .collect();
        let (out, report) = fill_nan_min(&g, rows, cols, FillOptions { window: w, passes }).unwrap();
        prop_assert_eq!(&out, &g);
        prop_assert_eq!(report.passes_run, 0);
    }

    #[test]
    fn passes_compose((rows, cols, g) in grid(), w in window(), passes in 1usize..5) {
        let once = FillOptions { window: w, passes: 1 };
        let mut step = g.clone();
        for _ in 0..passes {
            step = fill_nan_min(&step, rows, cols, once).unwrap().0;
        }
        let (many, _) = fill_nan_min(&g, rows, cols, FillOptions { window: w, passes }).unwrap();
        prop_assert!(step.iter().zip(&many).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}
