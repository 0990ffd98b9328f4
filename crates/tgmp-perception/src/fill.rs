//! NaN filling of a height grid by the minimum of each unknown cell's window.
//!
//! [`fill_nan_min`] implements docs/specification.md section 3 exactly: every NaN cell takes the minimum
//! of the finite cells of the `window x window` square centred on it *in the input grid*
//! (clipped at the grid's borders); a NaN cell whose window holds no finite value stays NaN;
//! finite cells are never changed. With `passes > 1` the rule is applied again to the output
//! of the previous pass, so holes up to about `passes * (window - 1)` cells wide close; the
//! passes stop early once no NaN is left or a pass changed nothing.
//!
//! The minimum filter is separable (the minimum over a square is the minimum over columns of
//! minima over rows). Windows up to [`DIRECT_MAX_WINDOW`] are compiled per size: the row pass
//! and the column pass are each one branch-free loop over `window` shifted lines of a
//! `+inf`-padded copy (the column pass only on rows that hold a NaN, fused with writing the
//! result), which the compiler vectorises; wider windows use the van Herk / Gil-Werman scheme
//! (block-wise prefix and suffix minima: three comparisons per cell whatever the window).
//! NaN is read as `+inf` inside the filter; an `+inf` result means "no finite value".

use crate::error::FillError;

/// Widest window filtered by shifted-line minima; wider ones use van Herk / Gil-Werman.
pub const DIRECT_MAX_WINDOW: usize = 7;

/// `min(a, b)` for values that are never NaN (compiles to one min instruction).
#[inline]
fn lesser(a: f64, b: f64) -> f64 {
    if b < a { b } else { a }
}

/// How to fill: the window and the number of passes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FillOptions {
    /// Side of the square window, cells; odd and >= 1. Default 5 (the paper's 5 x 5).
    pub window: usize,
    /// Passes of the rule, each on the previous pass's output; >= 1. Default 1.
    pub passes: usize,
}

impl Default for FillOptions {
    fn default() -> Self {
        Self {
            window: 5,
            passes: 1,
        }
    }
}

impl FillOptions {
    /// Checks the window and the passes.
    ///
    /// # Errors
    /// [`FillError::InvalidWindow`] for an even or zero window, [`FillError::InvalidPasses`]
    /// for zero passes.
    pub fn validate(&self) -> Result<(), FillError> {
        if self.window == 0 || self.window.is_multiple_of(2) {
            return Err(FillError::InvalidWindow {
                window: self.window,
            });
        }
        if self.passes == 0 {
            return Err(FillError::InvalidPasses {
                passes: self.passes,
            });
        }
        Ok(())
    }
}

/// What a fill did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FillReport {
    /// NaN cells in the input.
    pub unknown_before: usize,
    /// NaN cells left in the output.
    pub unknown_after: usize,
    /// Passes actually run (fewer than asked when the grid was complete early).
    pub passes_run: usize,
}

/// Reusable buffers of [`Filler`], sized on first use and then kept: filling grids of one
/// size allocates nothing after the first call.
#[derive(Debug, Clone, Default)]
pub struct Filler {
    /// The current pass's input with NaN as `+inf`: one padded line for small windows, the
    /// whole grid for wide ones.
    source: Vec<f64>,
    /// Row-pass result: a ring of `window` rows for small windows, the whole grid for wide ones.
    rows_min: Vec<f64>,
    /// Column-pass result (wide windows).
    min: Vec<f64>,
    /// Prefix and suffix minima of one line (padded).
    prefix: Vec<f64>,
    suffix: Vec<f64>,
    /// Prefix and suffix minima of whole rows, for the column pass (padded rows x cols).
    prefix_rows: Vec<f64>,
    suffix_rows: Vec<f64>,
}

impl Filler {
    /// A filler with empty buffers.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Fills the `rows x cols` row-major `grid` into `out` (see the module docs).
    ///
    /// # Errors
    /// [`FillError::InvalidWindow`] / [`FillError::InvalidPasses`] for bad options,
    /// [`FillError::Shape`] when `grid` or `out` does not hold `rows * cols` values,
    /// [`FillError::Infinite`] for an infinite cell. `out` is untouched on error.
    pub fn fill(
        &mut self,
        grid: &[f64],
        rows: usize,
        cols: usize,
        options: FillOptions,
        out: &mut [f64],
    ) -> Result<FillReport, FillError> {
        options.validate()?;
        let expected = rows * cols;
        for got in [grid.len(), out.len()] {
            if got != expected {
                return Err(FillError::Shape {
                    rows,
                    cols,
                    expected,
                    got,
                });
            }
        }
        // Counters add with `wrapping_add`: a count of cells cannot overflow, and the overflow
        // check of the dev profile would keep these loops from vectorising.
        let mut unknown_before = 0_usize;
        let mut infinite = false;
        for &v in grid {
            unknown_before = unknown_before.wrapping_add(usize::from(v.is_nan()));
            infinite |= v.is_infinite();
        }
        if infinite {
            let index = grid
                .iter()
                .position(|v| v.is_infinite())
                .unwrap_or_default();
            return Err(FillError::Infinite {
                row: index / cols,
                col: index % cols,
                value: grid[index],
            });
        }
        out.copy_from_slice(grid);
        let mut report = FillReport {
            unknown_before,
            unknown_after: unknown_before,
            passes_run: 0,
        };
        let radius = options.window / 2;
        while report.passes_run < options.passes && report.unknown_after > 0 {
            let filled = self.pass(out, rows, cols, radius);
            report.passes_run += 1;
            report.unknown_after -= filled;
            if filled == 0 {
                break;
            }
        }
        Ok(report)
    }

    /// One pass in place on `grid`; returns how many NaN cells it filled.
    fn pass(&mut self, grid: &mut [f64], rows: usize, cols: usize, radius: usize) -> usize {
        match radius {
            0 => return 0,
            1 => return self.pass_direct::<1, 3>(grid, rows, cols),
            2 => return self.pass_direct::<2, 5>(grid, rows, cols),
            3 => return self.pass_direct::<3, DIRECT_MAX_WINDOW>(grid, rows, cols),
            _ => {}
        }
        let n = rows * cols;
        self.source.clear();
        self.source.extend(
            grid.iter()
                .map(|&v| if v.is_nan() { f64::INFINITY } else { v }),
        );
        self.rows_min.resize(n, f64::INFINITY);
        self.min.resize(n, f64::INFINITY);
        for (src, dst) in self
            .source
            .chunks_exact(cols)
            .zip(self.rows_min.chunks_exact_mut(cols))
        {
            line_min(src, dst, radius, &mut self.prefix, &mut self.suffix);
        }
        column_min(
            &self.rows_min,
            &mut self.min,
            rows,
            cols,
            radius,
            &mut self.prefix_rows,
            &mut self.suffix_rows,
        );
        self.apply(grid)
    }

    /// [`Self::pass`] for small windows, with the radius `R` and the window `W = 2R + 1`
    /// known at compile time.
    ///
    /// Rows are streamed: row `r` is copied with NaN as `+inf` into a line padded with `R`
    /// cells of `+inf` on each side, its row minima (one branch-free loop over `W` shifted
    /// slices) go into a ring of `W` rows, and then row `r - R`, whose `W` neighbours are all in
    /// the ring (rows outside the grid as `+inf`), is filled from the ring's column minima if
    /// it holds a NaN. A row is filled only after its own row minima were taken, so every
    /// minimum reads the pass's input. The buffers are one line and `W` rows, whatever the map.
    fn pass_direct<const R: usize, const W: usize>(
        &mut self,
        grid: &mut [f64],
        rows: usize,
        cols: usize,
    ) -> usize {
        self.source.clear();
        self.source.resize(cols + 2 * R, f64::INFINITY);
        self.rows_min.clear();
        self.rows_min.resize(W * cols, f64::INFINITY);
        let mut filled = 0;
        for r in 0..rows + R {
            let slot = &mut self.rows_min[(r % W) * cols..(r % W + 1) * cols];
            if r < rows {
                let line = &mut self.source[R..R + cols];
                for (p, &v) in line.iter_mut().zip(&grid[r * cols..(r + 1) * cols]) {
                    *p = if v.is_nan() { f64::INFINITY } else { v };
                }
                window_min::<R>(&self.source, slot);
            } else {
                slot.fill(f64::INFINITY);
            }
            if r >= R {
                let row = &mut grid[(r - R) * cols..(r - R + 1) * cols];
                if row.iter().any(|v| v.is_nan()) {
                    filled += column_fill::<W>(&self.rows_min, row);
                }
            }
        }
        filled
    }

    /// Writes the filter result into the NaN cells of `grid`; returns how many it filled.
    fn apply(&self, grid: &mut [f64]) -> usize {
        let mut filled = 0;
        for (g, &m) in grid.iter_mut().zip(&self.min) {
            if g.is_nan() && m.is_finite() {
                *g = m;
                filled += 1;
            }
        }
        filled
    }
}

/// Fills NaN cells of a `rows x cols` row-major grid by their window minimum (see the module
/// docs), returning the filled grid. Allocates; use [`Filler`] to reuse buffers.
///
/// # Errors
/// As [`Filler::fill`].
pub fn fill_nan_min(
    grid: &[f64],
    rows: usize,
    cols: usize,
    options: FillOptions,
) -> Result<(Vec<f64>, FillReport), FillError> {
    let mut out = vec![0.0; grid.len()];
    let report = Filler::new().fill(grid, rows, cols, options, &mut out)?;
    Ok((out, report))
}

/// `dst[k] = min(padded[k..=k + 2R])` for a line padded with `R` values on each side.
fn window_min<const R: usize>(padded: &[f64], dst: &mut [f64]) {
    for (d, w) in dst.iter_mut().zip(padded.windows(2 * R + 1)) {
        *d = w.iter().fold(w[0], |m, &v| lesser(m, v));
    }
}

/// Fills the NaN cells of `row` with the column minima of `block`, the `W` rows of row minima
/// around it in any order (`+inf` = no finite value); returns how many it filled. One
/// branch-free loop, so the random NaN pattern of a map costs no mispredictions.
fn column_fill<const W: usize>(block: &[f64], row: &mut [f64]) -> usize {
    let cols = row.len();
    let lines: [&[f64]; W] = std::array::from_fn(|t| &block[t * cols..(t + 1) * cols]);
    let mut filled = 0_usize;
    for (j, g) in row.iter_mut().enumerate() {
        let m = lines[1..]
            .iter()
            .fold(lines[0][j], |m, line| lesser(m, line[j]));
        let fill = g.is_nan() & (m < f64::INFINITY);
        filled = filled.wrapping_add(usize::from(fill));
        *g = if fill { m } else { *g };
    }
    filled
}

/// 1-D van Herk / Gil-Werman minimum over `[k - radius, k + radius]` (clipped) of `src`.
///
/// The line is padded by `radius` values of `+inf` on the left and up to a multiple of the
/// window `w = 2 radius + 1` on the right. In the padded line the window of output `k`
/// starts at `s = k` and ends at `e = k + w - 1`; with `prefix` the running minimum from the
/// start of each block and `suffix` the running minimum to its end, the window's minimum is
/// `min(suffix[s], prefix[e])` (one block when `s` starts a block, then `suffix[s]` covers it).
fn line_min(
    src: &[f64],
    dst: &mut [f64],
    radius: usize,
    prefix: &mut Vec<f64>,
    suffix: &mut Vec<f64>,
) {
    let n = src.len();
    if radius == 0 {
        dst.copy_from_slice(src);
        return;
    }
    let w = 2 * radius + 1;
    let padded = (n + 2 * radius).div_ceil(w) * w;
    prefix.clear();
    prefix.resize(padded, f64::INFINITY);
    suffix.clear();
    suffix.resize(padded, f64::INFINITY);
    let value = |p: usize| {
        if p >= radius && p - radius < n {
            src[p - radius]
        } else {
            f64::INFINITY
        }
    };
    let blocks = prefix.chunks_exact_mut(w).zip(suffix.chunks_exact_mut(w));
    for (start, (pre, suf)) in (0..padded).step_by(w).zip(blocks) {
        let mut run = f64::INFINITY;
        for (k, p) in pre.iter_mut().enumerate() {
            run = lesser(run, value(start + k));
            *p = run;
        }
        let mut run = f64::INFINITY;
        for (k, s) in suf.iter_mut().enumerate().rev() {
            run = lesser(run, value(start + k));
            *s = run;
        }
    }
    for (k, d) in dst.iter_mut().enumerate() {
        *d = suffix[k].min(prefix[k + w - 1]);
    }
}

/// The column pass of the separable filter: [`line_min`] along x for every column at once,
/// working on whole rows so that the inner loops run over contiguous memory.
fn column_min(
    src: &[f64],
    dst: &mut [f64],
    rows: usize,
    cols: usize,
    radius: usize,
    prefix: &mut Vec<f64>,
    suffix: &mut Vec<f64>,
) {
    if radius == 0 {
        dst.copy_from_slice(src);
        return;
    }
    let w = 2 * radius + 1;
    let padded = (rows + 2 * radius).div_ceil(w) * w;
    prefix.clear();
    prefix.resize(padded * cols, f64::INFINITY);
    suffix.clear();
    suffix.resize(padded * cols, f64::INFINITY);
    let row_of = |p: usize| {
        (p >= radius && p - radius < rows)
            .then(|| &src[(p - radius) * cols..(p - radius + 1) * cols])
    };
    for block in (0..padded).step_by(w) {
        for p in block..block + w {
            let (done, rest) = prefix.split_at_mut(p * cols);
            let here = &mut rest[..cols];
            match (row_of(p), p == block) {
                (Some(row), true) => here.copy_from_slice(row),
                (Some(row), false) => {
                    let before = &done[(p - 1) * cols..];
                    for ((h, &b), &v) in here.iter_mut().zip(before).zip(row) {
                        *h = b.min(v);
                    }
                }
                (None, true) => here.fill(f64::INFINITY),
                (None, false) => here.copy_from_slice(&done[(p - 1) * cols..]),
            }
        }
        for p in (block..block + w).rev() {
            let (here_and_before, after) = suffix.split_at_mut((p + 1) * cols);
            let here = &mut here_and_before[p * cols..];
            let last = p == block + w - 1;
            match (row_of(p), last) {
                (Some(row), true) => here.copy_from_slice(row),
                (Some(row), false) => {
                    for ((h, &a), &v) in here.iter_mut().zip(&after[..cols]).zip(row) {
                        *h = a.min(v);
                    }
                }
                (None, true) => here.fill(f64::INFINITY),
                (None, false) => here.copy_from_slice(&after[..cols]),
            }
        }
    }
    for k in 0..rows {
        let s = &suffix[k * cols..(k + 1) * cols];
        let e = &prefix[(k + w - 1) * cols..(k + w) * cols];
        for ((d, &a), &b) in dst[k * cols..(k + 1) * cols].iter_mut().zip(s).zip(e) {
            *d = a.min(b);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Direct definition, for comparison.
    fn naive(grid: &[f64], rows: usize, cols: usize, window: usize) -> Vec<f64> {
        let r = window / 2;
        let mut out = grid.to_vec();
        for i in 0..rows {
            for j in 0..cols {
                if !grid[i * cols + j].is_nan() {
                    continue;
                }
                let mut m = f64::INFINITY;
                for a in i.saturating_sub(r)..(i + r + 1).min(rows) {
                    for b in j.saturating_sub(r)..(j + r + 1).min(cols) {
                        let v = grid[a * cols + b];
                        if v.is_finite() {
                            m = m.min(v);
                        }
                    }
                }
                out[i * cols + j] = if m.is_finite() { m } else { f64::NAN };
            }
        }
        out
    }

    fn same(a: &[f64], b: &[f64]) -> bool {
        a.iter()
            .zip(b)
            .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
    }

    #[test]
    fn matches_the_definition_for_every_window_and_shape() {
        let mut state = 12345_u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1_u64 << 53) as f64
        };
        for (rows, cols) in [(1, 1), (1, 7), (7, 1), (3, 4), (13, 9), (20, 31)] {
            for window in [1, 3, 5, 7, 9, 21] {
                for nan_fraction in [0.0, 0.2, 0.7, 1.0] {
                    let grid: Vec<f64> = (0..rows * cols)
                        .map(|_| {
                            let v = next();
                            if next() < nan_fraction { f64::NAN } else { v }
                        })
                        .collect();
                    let options = FillOptions { window, passes: 1 };
                    let (got, report) = fill_nan_min(&grid, rows, cols, options).unwrap();
                    let want = naive(&grid, rows, cols, window);
                    assert!(same(&got, &want), "{rows}x{cols} window {window}");
                    assert_eq!(
                        report.unknown_after,
                        want.iter().filter(|v| v.is_nan()).count()
                    );
                }
            }
        }
    }

    #[test]
    fn repeated_passes_close_wide_holes() {
        let (rows, cols) = (1, 12);
        let mut grid = vec![f64::NAN; 12];
        grid[0] = 1.0;
        let once = fill_nan_min(
            &grid,
            rows,
            cols,
            FillOptions {
                window: 5,
                passes: 1,
            },
        )
        .unwrap();
        assert_eq!(once.1.unknown_after, 9);
        let many = fill_nan_min(
            &grid,
            rows,
            cols,
            FillOptions {
                window: 5,
                passes: 10,
            },
        )
        .unwrap();
        assert!(many.0.iter().all(|&v| v == 1.0));
        assert_eq!(many.1.passes_run, 6);
        let twice = naive(&naive(&grid, rows, cols, 5), rows, cols, 5);
        let got = fill_nan_min(
            &grid,
            rows,
            cols,
            FillOptions {
                window: 5,
                passes: 2,
            },
        )
        .unwrap();
        assert!(same(&got.0, &twice));
    }

    #[test]
    fn rejects_bad_input() {
        let grid = [0.0, f64::NAN, f64::INFINITY, 1.0];
        assert_eq!(
            fill_nan_min(&grid, 2, 2, FillOptions::default()),
            Err(FillError::Infinite {
                row: 1,
                col: 0,
                value: f64::INFINITY
            })
        );
        assert_eq!(
            fill_nan_min(&grid[..3], 2, 2, FillOptions::default()),
            Err(FillError::Shape {
                rows: 2,
                cols: 2,
                expected: 4,
                got: 3
            })
        );
        for window in [0, 4] {
            assert_eq!(
                fill_nan_min(&[0.0], 1, 1, FillOptions { window, passes: 1 }),
                Err(FillError::InvalidWindow { window })
            );
        }
        assert_eq!(
            fill_nan_min(
                &[0.0],
                1,
                1,
                FillOptions {
                    window: 3,
                    passes: 0
                }
            ),
            Err(FillError::InvalidPasses { passes: 0 })
        );
    }
}
