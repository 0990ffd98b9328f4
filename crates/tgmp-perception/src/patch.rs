//! The 9 x 7 height-scan patch sampled from a (filled) elevation grid.
//!
//! The points are those of `tgmp_core::scan::HeightScanner`'s own [`ScanPattern`] (the same
//! object, placed with [`ScanPattern::world_xy`]), and the values follow the scanner's
//! convention: surface z minus base z, clipped to the scanner's `clip = [min, max]`. So a
//! policy trained on ray casts reads the same numbers from the map.
//!
//! Interpolation: bilinear between the four cell centres around each point. A corner that is
//! NaN or outside the grid is left out and the weights of the others are renormalised; when
//! no corner with non-zero weight is known the point is *unknown* and reads `clip[0]`, as a ray
//! that misses does in the scanner (a bottomless gap). Unknown points are counted in the
//! [`PatchReport`] so that a caller can treat them as a fault.

use rayon::prelude::*;
use tgmp_core::scan::{HeightScanner, ScanPattern};

use crate::error::PatchError;
use crate::map::MapGeometry;

/// A checked, borrowed height grid: row-major `rows x cols`, cell `(i, j)` centred at
/// `origin + (i, j) * resolution`, NaN = unknown.
#[derive(Debug, Clone, Copy)]
pub struct GridView<'a> {
    heights: &'a [f64],
    geometry: MapGeometry,
}

impl<'a> GridView<'a> {
    /// Checks `heights` against `geometry`.
    ///
    /// # Errors
    /// [`PatchError::Shape`] (wrong length or no cell), [`PatchError::Resolution`],
    /// [`PatchError::Origin`], or [`PatchError::Infinite`] for an infinite height.
    pub fn new(heights: &'a [f64], geometry: MapGeometry) -> Result<Self, PatchError> {
        let expected = geometry.len();
        if heights.len() != expected || expected == 0 {
            return Err(PatchError::Shape {
                rows: geometry.rows,
                cols: geometry.cols,
                expected,
                got: heights.len(),
            });
        }
        if !(geometry.resolution.is_finite() && geometry.resolution > 0.0) {
            return Err(PatchError::Resolution {
                resolution: geometry.resolution,
            });
        }
        if geometry.origin.iter().any(|v| !v.is_finite()) {
            return Err(PatchError::Origin {
                origin: geometry.origin,
            });
        }
        if let Some(index) = heights.iter().position(|v| v.is_infinite()) {
            return Err(PatchError::Infinite {
                index,
                value: heights[index],
            });
        }
        Ok(Self { heights, geometry })
    }

    /// The grid's placement.
    #[must_use]
    pub const fn geometry(&self) -> MapGeometry {
        self.geometry
    }

    /// Bilinear height at map point `(x, y)` (see the module docs); `None` when unknown.
    #[must_use]
    pub fn bilinear(&self, x: f64, y: f64) -> Option<f64> {
        let g = &self.geometry;
        let u = (x - g.origin[0]) / g.resolution;
        let v = (y - g.origin[1]) / g.resolution;
        let (u0, v0) = (u.floor(), v.floor());
        let (fu, fv) = (u - u0, v - v0);
        let (mut sum, mut weight) = (0.0, 0.0);
        for (di, wu) in [(0.0, 1.0 - fu), (1.0, fu)] {
            let i = u0 + di;
            if wu == 0.0 || i < 0.0 || i >= g.rows as f64 {
                continue;
            }
            for (dj, wv) in [(0.0, 1.0 - fv), (1.0, fv)] {
                let j = v0 + dj;
                if wv == 0.0 || j < 0.0 || j >= g.cols as f64 {
                    continue;
                }
                // 0 <= i < rows and 0 <= j < cols, integral: exact conversions.
                let h = self.heights[i as usize * g.cols + j as usize];
                if h.is_finite() {
                    sum += wu * wv * h;
                    weight += wu * wv;
                }
            }
        }
        (weight > 0.0).then(|| sum / weight)
    }
}

/// An owned height grid that passed [`GridView::new`]'s checks once, so that its views need no
/// second pass over the cells: the control loop checks a map when it arrives and samples it
/// every tick.
#[derive(Debug, Clone)]
pub struct Grid {
    heights: Vec<f64>,
    geometry: MapGeometry,
}

impl Grid {
    /// Takes `heights` (row major, `geometry.len()` values) after [`GridView::new`]'s checks.
    ///
    /// # Errors
    /// The check's [`PatchError`], with the buffer handed back for reuse.
    pub fn new(heights: Vec<f64>, geometry: MapGeometry) -> Result<Self, (PatchError, Vec<f64>)> {
        match GridView::new(&heights, geometry) {
            Ok(_) => Ok(Self { heights, geometry }),
            Err(e) => Err((e, heights)),
        }
    }

    /// The grid, borrowed.
    #[must_use]
    pub fn view(&self) -> GridView<'_> {
        GridView {
            heights: &self.heights,
            geometry: self.geometry,
        }
    }

    /// The height buffer, for reuse.
    #[must_use]
    pub fn into_heights(self) -> Vec<f64> {
        self.heights
    }
}

/// What a patch sampling did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PatchReport {
    /// Points sampled.
    pub points: usize,
    /// Points with no known height around them (they read `clip[0]`).
    pub unknown: usize,
}

/// Samples height-scan patches from grids with a [`HeightScanner`]'s pattern and clip.
#[derive(Debug, Clone)]
pub struct PatchSampler {
    scanner: HeightScanner,
    xy: Vec<[f64; 2]>,
}

impl Default for PatchSampler {
    fn default() -> Self {
        Self::new(HeightScanner::default())
    }
}

impl PatchSampler {
    /// A sampler of `scanner`'s pattern and clip range.
    #[must_use]
    pub fn new(scanner: HeightScanner) -> Self {
        let xy = vec![[0.0; 2]; scanner.pattern().len()];
        Self { scanner, xy }
    }

    /// The scanner whose pattern and clip this sampler uses.
    #[must_use]
    pub const fn scanner(&self) -> &HeightScanner {
        &self.scanner
    }

    /// The pattern ((9, 7) points by default).
    #[must_use]
    pub fn pattern(&self) -> &ScanPattern {
        self.scanner.pattern()
    }

    /// One robot's patch: `out[k]` (length `pattern().len()`, x index major) for a base at
    /// `base_pos` with yaw `base_yaw`. Allocates nothing (one control tick).
    ///
    /// # Errors
    /// [`PatchError::NonFinitePose`] or [`PatchError::BufferSize`]; `out` is then untouched.
    pub fn sample(
        &mut self,
        grid: &GridView<'_>,
        base_pos: [f64; 3],
        base_yaw: f64,
        out: &mut [f64],
    ) -> Result<PatchReport, PatchError> {
        check_pose(0, base_pos, base_yaw)?;
        if out.len() != self.xy.len() {
            return Err(PatchError::BufferSize {
                expected: self.xy.len(),
                got: out.len(),
            });
        }
        let clip = self.scanner.clip();
        Ok(sample_one(
            self.scanner.pattern(),
            clip,
            grid,
            base_pos,
            base_yaw,
            &mut self.xy,
            out,
        ))
    }

    /// Patches of `N` robots into `out` (`N * pattern().len()` values, robot-major), in
    /// parallel over robots.
    ///
    /// # Errors
    /// [`PatchError::NonFinitePose`] naming the first bad robot, or [`PatchError::BufferSize`]
    /// when `base_yaw` or `out` does not match `base_pos`; `out` is then untouched.
    pub fn sample_batch(
        &self,
        grid: &GridView<'_>,
        base_pos: &[[f64; 3]],
        base_yaw: &[f64],
        out: &mut [f64],
    ) -> Result<PatchReport, PatchError> {
        let len = self.xy.len();
        if base_yaw.len() != base_pos.len() {
            return Err(PatchError::BufferSize {
                expected: base_pos.len(),
                got: base_yaw.len(),
            });
        }
        if out.len() != base_pos.len() * len {
            return Err(PatchError::BufferSize {
                expected: base_pos.len() * len,
                got: out.len(),
            });
        }
        for (index, (&p, &yaw)) in base_pos.iter().zip(base_yaw).enumerate() {
            check_pose(index, p, yaw)?;
        }
        let pattern = self.scanner.pattern();
        let clip = self.scanner.clip();
        let unknown = out
            .par_chunks_mut(len)
            .zip(base_pos.par_iter().zip(base_yaw.par_iter()))
            .map_init(
                || vec![[0.0; 2]; len],
                |xy, (chunk, (&p, &yaw))| {
                    sample_one(pattern, clip, grid, p, yaw, xy, chunk).unknown
                },
            )
            .sum();
        Ok(PatchReport {
            points: out.len(),
            unknown,
        })
    }
}

fn check_pose(index: usize, p: [f64; 3], yaw: f64) -> Result<(), PatchError> {
    if p.iter().all(|v| v.is_finite()) && yaw.is_finite() {
        Ok(())
    } else {
        Err(PatchError::NonFinitePose {
            index,
            pose: [p[0], p[1], p[2], yaw],
        })
    }
}

fn sample_one(
    pattern: &ScanPattern,
    clip: [f64; 2],
    grid: &GridView<'_>,
    base_pos: [f64; 3],
    base_yaw: f64,
    xy: &mut [[f64; 2]],
    out: &mut [f64],
) -> PatchReport {
    // `xy` has the pattern's length by construction.
    let placed = pattern.world_xy(base_pos[0], base_pos[1], base_yaw, xy);
    debug_assert!(placed.is_ok());
    let mut report = PatchReport {
        points: out.len(),
        unknown: 0,
    };
    for (o, &[x, y]) in out.iter_mut().zip(xy.iter()) {
        *o = match grid.bilinear(x, y) {
            Some(h) => (h - base_pos[2]).clamp(clip[0], clip[1]),
            None => {
                report.unknown += 1;
                clip[0]
            }
        };
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use tgmp_core::scan::DEFAULT_CLIP;

    fn plane(rows: usize, cols: usize, f: impl Fn(f64, f64) -> f64) -> (Vec<f64>, MapGeometry) {
        let geometry = MapGeometry {
            rows,
            cols,
            resolution: 0.05,
            origin: [-1.0, -1.0],
        };
        let mut heights = Vec::new();
        for i in 0..rows {
            for j in 0..cols {
                heights.push(f(-1.0 + i as f64 * 0.05, -1.0 + j as f64 * 0.05));
            }
        }
        (heights, geometry)
    }

    #[test]
    fn reproduces_a_plane_exactly() {
        let f = |x: f64, y: f64| 0.2 + 0.3 * x - 0.1 * y;
        let (heights, geometry) = plane(60, 60, f);
        let grid = GridView::new(&heights, geometry).unwrap();
        let mut sampler = PatchSampler::default();
        let mut out = [0.0; 63];
        let base = [0.1, -0.05, 0.9];
        let report = sampler.sample(&grid, base, 0.7, &mut out).unwrap();
        assert_eq!(
            report,
            PatchReport {
                points: 63,
                unknown: 0
            }
        );
        let mut xy = [[0.0; 2]; 63];
        sampler
            .pattern()
            .world_xy(base[0], base[1], 0.7, &mut xy)
            .unwrap();
        for (v, p) in out.iter().zip(&xy) {
            approx::assert_relative_eq!(*v, f(p[0], p[1]) - 0.9, epsilon = 1e-12);
        }
    }

    #[test]
    fn skips_unknown_corners_and_reports_holes() {
        let (mut heights, geometry) = plane(40, 40, |_, _| 0.0);
        // A 10 x 10 hole around (0, 0) and one NaN corner elsewhere.
        for i in 15..25 {
            for j in 15..25 {
                heights[i * 40 + j] = f64::NAN;
            }
        }
        let grid = GridView::new(&heights, geometry).unwrap();
        assert!(grid.bilinear(0.0, 0.0).is_none());
        assert_eq!(grid.bilinear(-0.28, 0.0), Some(0.0));
        let sampler = PatchSampler::default();
        let mut out = vec![0.0; 2 * 63];
        let report = sampler
            .sample_batch(
                &grid,
                &[[0.0, 0.0, 1.0], [5.0, 5.0, 1.0]],
                &[0.0, 0.0],
                &mut out,
            )
            .unwrap();
        assert!(report.unknown > 63 && report.unknown < 126);
        assert!(out[63..].iter().all(|&v| v == DEFAULT_CLIP[0]));
    }

    #[test]
    fn clips_like_the_scanner() {
        let (heights, geometry) = plane(40, 40, |x, _| if x > 0.2 { 5.0 } else { -10.0 });
        let grid = GridView::new(&heights, geometry).unwrap();
        let mut out = [0.0; 63];
        PatchSampler::default()
            .sample(&grid, [-0.5, 0.0, 0.0], 0.0, &mut out)
            .unwrap();
        let [low, high] = DEFAULT_CLIP;
        assert!(out.iter().all(|&v| (low..=high).contains(&v)));
        assert_eq!(out[0], low);
        assert_eq!(out[62], high);
    }

    #[test]
    fn rejects_bad_grids_and_poses() {
        let (mut heights, geometry) = plane(4, 4, |_, _| 0.0);
        assert!(matches!(
            GridView::new(&heights[..15], geometry),
            Err(PatchError::Shape { .. })
        ));
        heights[3] = f64::NEG_INFINITY;
        assert!(matches!(
            GridView::new(&heights, geometry),
            Err(PatchError::Infinite { index: 3, .. })
        ));
        heights[3] = 0.0;
        let grid = GridView::new(&heights, geometry).unwrap();
        let mut out = [7.0; 63];
        let mut sampler = PatchSampler::default();
        assert!(matches!(
            sampler.sample(&grid, [0.0, f64::NAN, 0.0], 0.0, &mut out),
            Err(PatchError::NonFinitePose { index: 0, .. })
        ));
        assert!(out.iter().all(|&v| v == 7.0));
        assert!(matches!(
            sampler.sample(&grid, [0.0; 3], 0.0, &mut out[..62]),
            Err(PatchError::BufferSize {
                expected: 63,
                got: 62
            })
        ));
    }
}
