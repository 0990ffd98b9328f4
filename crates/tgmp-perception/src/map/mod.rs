//! The elevation map: a robot-centred 2.5-D grid fused from LiDAR point clouds.
//!
//! Cells are squares of `resolution` aligned with the map (world) frame; the cell of world
//! point `(x, y)` has the global index `(floor(x / res), floor(y / res))`. The window is
//! `rows x cols` cells; [`ElevationMap::move_to`] slides it by whole cells so that it stays
//! centred on the robot. Storage is a ring buffer (row and column offsets): moving clears
//! only the cells that left the window and keeps every cell that stays inside, without
//! copying.
//!
//! Reading the map ([`ElevationMap::write_heights`]) yields the window in row-major order,
//! row = x index, column = y index (the height-scan layout of docs/specification.md section 2), with
//! NaN for unknown cells. Cell `(i, j)` is centred at
//! `(origin_x + i * resolution, origin_y + j * resolution)` ([`MapGeometry`]).
//!
//! Fusion: see [`cell`] for the rule. Filtering: a point is kept when it is finite, its
//! distance from the sensor lies in `[min-range, max-range]` and its height relative to the
//! sensor (map z minus sensor z) lies in `[min-height, max-height]`.

mod cell;
mod config;
mod stats;

pub use config::{ElevationMapConfig, MAX_CELLS_PER_SIDE};
pub use stats::{CloudReport, MapStats};

use cell::{Cell, Fusion};

use crate::error::MapError;
use crate::pose::SensorPose;

/// Where the window lies: enough to place every cell of a grid read from the map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapGeometry {
    /// Cells along x (rows of the grid).
    pub rows: usize,
    /// Cells along y (columns of the grid).
    pub cols: usize,
    /// Cell edge, metres.
    pub resolution: f64,
    /// Centre of cell `(0, 0)` in the map frame (x, y), metres.
    pub origin: [f64; 2],
}

impl MapGeometry {
    /// Number of cells, `rows * cols`.
    #[must_use]
    pub const fn len(&self) -> usize {
        self.rows * self.cols
    }

    /// Whether the grid has no cells (never true for a map built from a valid config).
    #[must_use]
    pub const fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A robot-centred elevation map (see the module docs).
///
/// All buffers are allocated in [`ElevationMap::new`]; integrating clouds, moving and
/// reading the map allocate nothing.
#[derive(Debug, Clone)]
pub struct ElevationMap {
    config: ElevationMapConfig,
    fusion: Fusion,
    rows: usize,
    cols: usize,
    inv_resolution: f64,
    /// Global index of the window's first cell along x and y.
    first: [i64; 2],
    /// Storage row and column of the window's first cell.
    offset: [usize; 2],
    cells: Vec<Cell>,
    stats: MapStats,
}

impl ElevationMap {
    /// An empty map (every cell unknown) whose window is centred on the map origin.
    ///
    /// # Errors
    /// [`MapError::InvalidConfig`] naming the first bad field.
    pub fn new(config: ElevationMapConfig) -> Result<Self, MapError> {
        let (rows, cols) = config.cells()?;
        let fusion = Fusion {
            variance: config.height_noise * config.height_noise,
            gate2: config.gate_sigmas * config.gate_sigmas,
            min_points: config.min_points,
        };
        let mut map = Self {
            inv_resolution: 1.0 / config.resolution,
            config,
            fusion,
            rows,
            cols,
            first: [0, 0],
            offset: [0, 0],
            cells: vec![Cell::EMPTY; rows * cols],
            stats: MapStats::default(),
        };
        map.first = map.first_for(0.0, 0.0);
        map.offset = [ring(map.first[0], map.rows), ring(map.first[1], map.cols)];
        Ok(map)
    }

    /// The configuration the map was built with.
    #[must_use]
    pub const fn config(&self) -> &ElevationMapConfig {
        &self.config
    }

    /// Counters of everything integrated or rejected so far.
    #[must_use]
    pub const fn stats(&self) -> &MapStats {
        &self.stats
    }

    /// The window's placement.
    #[must_use]
    pub fn geometry(&self) -> MapGeometry {
        let res = self.config.resolution;
        MapGeometry {
            rows: self.rows,
            cols: self.cols,
            resolution: res,
            origin: [
                (self.first[0] as f64 + 0.5) * res,
                (self.first[1] as f64 + 0.5) * res,
            ],
        }
    }

    /// Forgets every cell (the window stays where it is; the counters are kept).
    pub fn clear(&mut self) {
        self.cells.fill(Cell::EMPTY);
    }

    fn first_for(&self, x: f64, y: f64) -> [i64; 2] {
        // `as` saturates for out-of-range floats; finite inputs are checked by callers.
        let gx = (x * self.inv_resolution).floor() as i64;
        let gy = (y * self.inv_resolution).floor() as i64;
        [
            gx.saturating_sub((self.rows / 2) as i64),
            gy.saturating_sub((self.cols / 2) as i64),
        ]
    }

    /// Slides the window by whole cells so that the cell holding `(x, y)` is its centre
    /// cell (`(rows / 2, cols / 2)`). Cells that stay inside keep their heights; cells
    /// entering the window are unknown.
    ///
    /// # Errors
    /// [`MapError::NonFiniteCentre`] when `x` or `y` is not finite (the map is unchanged).
    pub fn move_to(&mut self, x: f64, y: f64) -> Result<(), MapError> {
        if !(x.is_finite() && y.is_finite()) {
            return Err(MapError::NonFiniteCentre { x, y });
        }
        let new_first = self.first_for(x, y);
        let shift = [
            new_first[0].saturating_sub(self.first[0]),
            new_first[1].saturating_sub(self.first[1]),
        ];
        if shift == [0, 0] {
            return Ok(());
        }
        let (rows, cols) = (self.rows, self.cols);
        if shift[0].unsigned_abs() >= rows as u64 || shift[1].unsigned_abs() >= cols as u64 {
            self.cells.fill(Cell::EMPTY);
        } else {
            // Storage rows whose global index leaves the window are reused by the entering
            // ones: clear them. Same for columns.
            let leaving_rows = leaving(self.offset[0], shift[0], rows);
            for k in 0..leaving_rows.1 {
                let r = (leaving_rows.0 + k) % rows;
                self.cells[r * cols..(r + 1) * cols].fill(Cell::EMPTY);
            }
            let leaving_cols = leaving(self.offset[1], shift[1], cols);
            for r in 0..rows {
                let row = &mut self.cells[r * cols..(r + 1) * cols];
                for k in 0..leaving_cols.1 {
                    row[(leaving_cols.0 + k) % cols] = Cell::EMPTY;
                }
            }
        }
        self.first = new_first;
        self.offset = [ring(new_first[0], rows), ring(new_first[1], cols)];
        Ok(())
    }

    /// Fuses one point cloud given in the sensor frame, the sensor at `pose` in the map
    /// frame. Reuses the map's buffers: no allocation.
    ///
    /// Points with a NaN or infinite coordinate are skipped and counted, as are points
    /// removed by the range, height and window filters ([`CloudReport`], [`MapStats`]).
    /// An empty cloud is accepted and changes nothing.
    ///
    /// # Errors
    /// [`MapError::NonFinitePosition`], [`MapError::NonFiniteQuaternion`] or
    /// [`MapError::NonUnitQuaternion`] for a bad pose, [`MapError::CloudTooLarge`] for a cloud
    /// above `max-points-per-cloud`. The cloud is then rejected whole, counted, and the map
    /// is unchanged.
    pub fn integrate(
        &mut self,
        points: &[[f64; 3]],
        pose: &SensorPose,
    ) -> Result<CloudReport, MapError> {
        let iso = match pose.to_isometry(self.config.quaternion_tolerance) {
            Ok(iso) => iso,
            Err(e) => {
                self.stats.clouds_rejected_pose += 1;
                return Err(e);
            }
        };
        if points.len() > self.config.max_points_per_cloud {
            self.stats.clouds_rejected_size += 1;
            return Err(MapError::CloudTooLarge {
                points: points.len(),
                capacity: self.config.max_points_per_cloud,
            });
        }
        if points.is_empty() {
            self.stats.clouds_empty += 1;
            return Ok(CloudReport::default());
        }
        let m = iso.rotation.to_rotation_matrix().into_inner();
        let t = iso.translation.vector;
        let rot = [
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ];
        let report = self.fuse_points(points, &rot, [t.x, t.y, t.z]);
        self.stats.add(&report);
        Ok(report)
    }

    fn fuse_points(
        &mut self,
        points: &[[f64; 3]],
        rot: &[[f64; 3]; 3],
        t: [f64; 3],
    ) -> CloudReport {
        let cfg = &self.config;
        let (min_r2, max_r2) = (cfg.min_range * cfg.min_range, cfg.max_range * cfg.max_range);
        let (min_h, max_h) = (cfg.min_height, cfg.max_height);
        let inv = self.inv_resolution;
        let (rows, cols) = (self.rows, self.cols);
        let (rows_i, cols_i) = (rows as i64, cols as i64);
        let [fx, fy] = self.first;
        let [ox, oy] = self.offset;
        let fusion = self.fusion;
        let mut report = CloudReport {
            points: points.len(),
            ..CloudReport::default()
        };
        for &[px, py, pz] in points {
            let r2 = px * px + py * py + pz * pz;
            if !r2.is_finite() {
                report.non_finite += 1;
                continue;
            }
            if r2 < min_r2 || r2 > max_r2 {
                report.out_of_range += 1;
                continue;
            }
            let dz = rot[2][0] * px + rot[2][1] * py + rot[2][2] * pz;
            if dz < min_h || dz > max_h {
                report.out_of_height += 1;
                continue;
            }
            let x = rot[0][0] * px + rot[0][1] * py + rot[0][2] * pz + t[0];
            let y = rot[1][0] * px + rot[1][1] * py + rot[1][2] * pz + t[1];
            let i = ((x * inv).floor() as i64).saturating_sub(fx);
            let j = ((y * inv).floor() as i64).saturating_sub(fy);
            if i < 0 || i >= rows_i || j < 0 || j >= cols_i {
                report.out_of_window += 1;
                continue;
            }
            // In range: 0 <= i < rows, 0 <= j < cols.
            let mut r = i as usize + ox;
            if r >= rows {
                r -= rows;
            }
            let mut c = j as usize + oy;
            if c >= cols {
                c -= cols;
            }
            self.cells[r * cols + c].fuse(dz + t[2], &fusion);
            report.fused += 1;
        }
        report
    }

    /// The height of the cell holding map point `(x, y)`: `None` outside the window,
    /// `Some(NaN)` for an unknown cell.
    #[must_use]
    pub fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let i = ((x * self.inv_resolution).floor() as i64).saturating_sub(self.first[0]);
        let j = ((y * self.inv_resolution).floor() as i64).saturating_sub(self.first[1]);
        let (i, j) = (usize::try_from(i).ok()?, usize::try_from(j).ok()?);
        (i < self.rows && j < self.cols).then(|| self.cell(i, j).height(self.fusion.min_points))
    }

    fn cell(&self, i: usize, j: usize) -> &Cell {
        let r = (i + self.offset[0]) % self.rows;
        let c = (j + self.offset[1]) % self.cols;
        &self.cells[r * self.cols + c]
    }

    /// Copies the window into `out` (row-major, `rows * cols` values, NaN = unknown) and
    /// returns where it lies. Allocates nothing: `out` can be a message's fixed array.
    ///
    /// # Errors
    /// [`MapError::BufferSize`] when `out.len() != rows * cols`.
    pub fn write_heights(&self, out: &mut [f64]) -> Result<MapGeometry, MapError> {
        self.write_with(out, |h| h)
    }

    /// As [`Self::write_heights`], rounding each height to `f32` (the message's element type
    /// where the link is bandwidth-bound).
    ///
    /// # Errors
    /// [`MapError::BufferSize`] when `out.len() != rows * cols`.
    pub fn write_heights_f32(&self, out: &mut [f32]) -> Result<MapGeometry, MapError> {
        self.write_with(out, |h| h as f32)
    }

    fn write_with<T>(
        &self,
        out: &mut [T],
        convert: impl Fn(f64) -> T,
    ) -> Result<MapGeometry, MapError> {
        let geometry = self.geometry();
        if out.len() != geometry.len() {
            return Err(MapError::BufferSize {
                expected: geometry.len(),
                got: out.len(),
            });
        }
        let (rows, cols) = (self.rows, self.cols);
        let min_points = self.fusion.min_points;
        for i in 0..rows {
            let r = (i + self.offset[0]) % rows;
            let stored = &self.cells[r * cols..(r + 1) * cols];
            let dst = &mut out[i * cols..(i + 1) * cols];
            let split = cols - self.offset[1];
            let (tail, head) = dst.split_at_mut(split);
            for (d, cell) in tail.iter_mut().zip(&stored[self.offset[1]..]) {
                *d = convert(cell.height(min_points));
            }
            for (d, cell) in head.iter_mut().zip(&stored[..self.offset[1]]) {
                *d = convert(cell.height(min_points));
            }
        }
        Ok(geometry)
    }

    /// The window as a new row-major vector (allocates; see [`Self::write_heights`]).
    #[must_use]
    pub fn heights(&self) -> (Vec<f64>, MapGeometry) {
        let geometry = self.geometry();
        let mut out = vec![f64::NAN; geometry.len()];
        // The buffer has the window's size by construction.
        let _ = self.write_heights(&mut out);
        (out, geometry)
    }
}

/// Storage index of global index `g` in a ring of `n` slots.
fn ring(g: i64, n: usize) -> usize {
    // rem_euclid of a positive modulus is in 0..n.
    g.rem_euclid(n as i64) as usize
}

/// Storage slots that leave a ring of `n` slots whose first slot is `offset` when the
/// window shifts by `shift` (0 < |shift| < n): (first slot, how many), wrapping.
fn leaving(offset: usize, shift: i64, n: usize) -> (usize, usize) {
    let k = shift.unsigned_abs() as usize;
    if shift > 0 {
        // The first k global indices leave: slots offset .. offset + k.
        (offset, k)
    } else if shift < 0 {
        // The last k leave: slots offset + n - k .. offset + n.
        ((offset + n - k) % n, k)
    } else {
        (0, 0)
    }
}

#[cfg(test)]
mod tests;
