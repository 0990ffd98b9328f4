//! The raw height scan from the latest elevation map.
//!
//! When a map arrives it is copied, its unknown cells are filled once with
//! `tgmp_perception::Filler` (the paper's 5 x 5 minimum fill) and the result is checked once
//! (`tgmp_perception::Grid`); every tick
//! `tgmp_perception::patch::PatchSampler` samples the 9 x 7 pattern of the contract (the
//! `tgmp_core::scan::HeightScanner` pattern, yaw-aligned at the base) from the filled grid by
//! bilinear interpolation, giving `surface z - base z` clipped to the contract's range. Points
//! with no known cell around them are counted; the controller treats any as a map fault.
//! Buffers are sized at construction (the second grid buffer at the first map); a tick and a
//! map update allocate nothing after that.

use tgmp_core::obs::{SCAN_LEN, SCAN_NX, SCAN_NY};
use tgmp_core::scan::{HeightScanner, ScanError, ScanPattern};
use tgmp_perception::patch::{Grid, PatchSampler};
use tgmp_perception::{FillOptions, Filler, MapGeometry};

use crate::contract::HeightScanContract;
use crate::msg::{ElevationMap, GRID_CAPACITY};

/// The latest filled map and the scan sampler.
#[derive(Debug, Clone)]
pub struct TerrainInput {
    sampler: PatchSampler,
    filler: Filler,
    source: Vec<f64>,
    /// The filled, checked map in use.
    grid: Option<Grid>,
    /// The buffer the next map is filled into.
    spare: Vec<f64>,
    received_ns: Option<u64>,
}

impl TerrainInput {
    /// An input with no map yet, sampling the contract's pattern.
    ///
    /// # Errors
    /// [`ScanError`] when the pattern or clip is invalid (a contract that passed validation
    /// never is).
    pub fn new(pattern: &HeightScanContract) -> Result<Self, ScanError> {
        let size = [
            (SCAN_NX - 1) as f64 * pattern.resolution,
            (SCAN_NY - 1) as f64 * pattern.resolution,
        ];
        let scan = ScanPattern::new(size, pattern.resolution, [pattern.x_min, pattern.y_min])?;
        let scanner = HeightScanner::new(scan, pattern.clip)?;
        Ok(Self {
            sampler: PatchSampler::new(scanner),
            filler: Filler::new(),
            source: vec![f64::NAN; GRID_CAPACITY],
            grid: None,
            spare: Vec::with_capacity(GRID_CAPACITY),
            received_ns: None,
        })
    }

    /// Receive time of the map in use, `None` before the first valid map.
    pub fn received_ns(&self) -> Option<u64> {
        self.received_ns
    }

    /// Takes a new map (received at `now_ns`); returns false, keeping the previous map, when the
    /// map is invalid (dimensions beyond capacity, bad resolution or origin, infinite heights).
    pub fn update(&mut self, map: &ElevationMap, now_ns: u64) -> bool {
        let Some(heights) = map.valid_heights() else {
            return false;
        };
        if !(map.origin[0].is_finite() && map.origin[1].is_finite()) || heights.is_empty() {
            return false;
        }
        let n = heights.len();
        for (dst, &h) in self.source[..n].iter_mut().zip(heights) {
            *dst = f64::from(h);
        }
        let (rows, cols) = (map.rows as usize, map.cols as usize);
        let mut filled = std::mem::take(&mut self.spare);
        filled.clear();
        filled.resize(n, f64::NAN);
        if self
            .filler
            .fill(
                &self.source[..n],
                rows,
                cols,
                FillOptions::default(),
                &mut filled,
            )
            .is_err()
        {
            self.spare = filled;
            return false;
        }
        let geometry = MapGeometry {
            rows,
            cols,
            resolution: map.resolution,
            origin: map.origin,
        };
        match Grid::new(filled, geometry) {
            Ok(grid) => {
                self.spare = match self.grid.replace(grid) {
                    Some(old) => old.into_heights(),
                    None => Vec::with_capacity(GRID_CAPACITY),
                };
                self.received_ns = Some(now_ns);
                true
            }
            Err((_, buffer)) => {
                self.spare = buffer;
                false
            }
        }
    }

    /// Writes the 63 raw scan values (x index first) for a base at `base_pos` with heading
    /// `yaw`; returns false when there is no map, the pose is not finite, or any point has no
    /// known cell around it.
    pub fn sample(&mut self, base_pos: &[f64; 3], yaw: f64, out: &mut [f64; SCAN_LEN]) -> bool {
        let Some(grid) = &self.grid else {
            return false;
        };
        match self.sampler.sample(&grid.view(), *base_pos, yaw, out) {
            Ok(report) => report.unknown == 0,
            Err(_) => false,
        }
    }
}

/// Heading of a base quaternion about world z: tgmp-core's, which the training environment uses.
pub use tgmp_core::obs::base::yaw as yaw_of;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contract::PolicyContract;

    fn input() -> TerrainInput {
        let c = PolicyContract::kuavo_default(vec![1.0; 26], vec![1.0; 26], 0.5);
        TerrainInput::new(&c.height_scan).unwrap()
    }

    fn plane_map(rows: u32, cols: u32, f: impl Fn(f64, f64) -> f64) -> Box<ElevationMap> {
        let mut map = ElevationMap::zeroed_box();
        map.origin = [-2.0, -2.0];
        map.resolution = 0.05;
        map.rows = rows;
        map.cols = cols;
        for i in 0..rows as usize {
            for j in 0..cols as usize {
                let x = map.origin[0] + i as f64 * map.resolution;
                let y = map.origin[1] + j as f64 * map.resolution;
                map.heights[i * cols as usize + j] = f(x, y) as f32;
            }
        }
        map
    }

    #[test]
    fn a_sloped_plane_is_sampled_exactly_in_the_yawed_frame() {
        let mut t = input();
        // Plane z = 0.1 x - 0.05 y is reproduced exactly by bilinear interpolation.
        assert!(t.update(&plane_map(80, 80, |x, y| 0.1 * x - 0.05 * y), 7));
        assert_eq!(t.received_ns(), Some(7));
        let base = [0.3, -0.2, 0.9];
        let yaw = 0.7f64;
        let mut out = [0.0; SCAN_LEN];
        assert!(t.sample(&base, yaw, &mut out));
        for i in 0..SCAN_NX {
            for j in 0..SCAN_NY {
                let (px, py) = (-0.1 + 0.1 * i as f64, -0.3 + 0.1 * j as f64);
                let x = base[0] + yaw.cos() * px - yaw.sin() * py;
                let y = base[1] + yaw.sin() * px + yaw.cos() * py;
                let expected = 0.1 * x - 0.05 * y - base[2];
                assert!((out[i * SCAN_NY + j] - expected).abs() < 1e-5, "({i}, {j})");
            }
        }
    }

    #[test]
    fn unknown_cells_are_filled_or_reported() {
        let mut map = plane_map(80, 80, |_, _| 0.0);
        // One unknown cell in the middle is filled from its 5 x 5 window.
        map.heights[40 * 80 + 40] = f32::NAN;
        let mut t = input();
        assert!(t.update(&map, 0));
        let mut out = [0.0; SCAN_LEN];
        assert!(t.sample(&[0.0, 0.0, 0.8], 0.0, &mut out));
        assert!(out.iter().all(|&v| (v + 0.8).abs() < 1e-9));
        // A base near the map edge puts scan points off the map: reported as unknown.
        assert!(!t.sample(&[1.7, 0.0, 0.8], 0.0, &mut out));
        // A map of unknown cells stays unknown after filling.
        let mut t = input();
        assert!(t.update(&plane_map(80, 80, |_, _| f64::NAN), 0));
        assert!(!t.sample(&[0.0, 0.0, 0.8], 0.0, &mut out));
    }

    #[test]
    fn invalid_maps_are_refused_and_the_old_one_kept() {
        let mut t = input();
        let mut out = [0.0; SCAN_LEN];
        assert!(!t.sample(&[0.0; 3], 0.0, &mut out), "no map yet");
        assert!(t.update(&plane_map(80, 80, |_, _| 0.2), 1));
        let mut bad = plane_map(80, 80, |_, _| 0.0);
        bad.resolution = 0.0;
        assert!(!t.update(&bad, 2));
        let mut bad = plane_map(80, 80, |_, _| 0.0);
        bad.heights[5] = f32::INFINITY;
        assert!(!t.update(&bad, 3));
        assert_eq!(t.received_ns(), Some(1));
        assert!(t.sample(&[0.0, 0.0, 0.0], 0.0, &mut out));
        assert!(out.iter().all(|&v| (v - 0.2).abs() < 1e-6));
        assert!(
            !t.sample(&[f64::NAN, 0.0, 0.0], 0.0, &mut out),
            "a NaN pose is refused"
        );
    }
}
