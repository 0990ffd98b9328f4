//! The per-cell fusion rule.
//!
//! A cell holds two height hypotheses, each a Gaussian `(mean, var)` with a point count:
//! the *primary* (what the cell reports) and a *challenger* (points that disagree with it).
//! A point of height `z` and variance `r` is *consistent* with a hypothesis `(h, var)` when
//! `(z - h)^2 <= g^2 (var + r)`, `g` the gate in standard deviations.
//!
//! 1. An empty cell takes the point as its primary.
//! 2. A point consistent with the primary is fused into it (a scalar Kalman update:
//!    `h += k (z - h)`, `var *= 1 - k`, `k = var / (var + r)`).
//! 3. Otherwise it is fused into the challenger when consistent with it, else it replaces
//!    the challenger.
//! 4. The challenger replaces the primary when it is *higher* and holds at least
//!    `min_points` points (a step top wins over points on its riser or under its edge, but
//!    one stray high point does not), or when it holds more points than the primary (the
//!    majority wins, so a surface that really changed takes over).
//!
//! The cell reports the primary's mean once the primary holds `min_points` points, NaN
//! before. Isolated outliers, high or low, therefore never reach the reported height: a low
//! one only ever lands in the challenger, a high one needs `min_points - 1` consistent
//! companions before it counts.

/// Fusion constants shared by every cell of one map.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fusion {
    /// Measurement variance `r`, m^2.
    pub(crate) variance: f64,
    /// Gate squared, `g^2`.
    pub(crate) gate2: f64,
    /// Points before a hypothesis counts.
    pub(crate) min_points: u32,
}

/// One cell's state. `count == 0` is an empty cell.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Cell {
    mean: f64,
    var: f64,
    challenger_mean: f64,
    challenger_var: f64,
    count: u32,
    challenger_count: u32,
}

impl Cell {
    /// The empty cell.
    pub(crate) const EMPTY: Self = Self {
        mean: 0.0,
        var: 0.0,
        challenger_mean: 0.0,
        challenger_var: 0.0,
        count: 0,
        challenger_count: 0,
    };

    /// The reported height: the primary's mean once it holds `min_points` points, else NaN.
    #[inline]
    pub(crate) fn height(&self, min_points: u32) -> f64 {
        if self.count >= min_points {
            self.mean
        } else {
            f64::NAN
        }
    }

    /// Fuses one point of height `z` (see the module docs).
    #[inline]
    pub(crate) fn fuse(&mut self, z: f64, fusion: &Fusion) {
        let r = fusion.variance;
        if self.count == 0 {
            self.mean = z;
            self.var = r;
            self.count = 1;
            return;
        }
        let d = z - self.mean;
        if d * d <= fusion.gate2 * (self.var + r) {
            let k = self.var / (self.var + r);
            self.mean += k * d;
            self.var *= 1.0 - k;
            self.count = self.count.saturating_add(1);
            return;
        }
        self.challenge(z, fusion);
    }

    #[cold]
    fn challenge(&mut self, z: f64, fusion: &Fusion) {
        let r = fusion.variance;
        let d = z - self.challenger_mean;
        if self.challenger_count > 0 && d * d <= fusion.gate2 * (self.challenger_var + r) {
            let k = self.challenger_var / (self.challenger_var + r);
            self.challenger_mean += k * d;
            self.challenger_var *= 1.0 - k;
            self.challenger_count = self.challenger_count.saturating_add(1);
        } else {
            self.challenger_mean = z;
            self.challenger_var = r;
            self.challenger_count = 1;
        }
        let higher = self.challenger_mean > self.mean && self.challenger_count >= fusion.min_points;
        if higher || self.challenger_count > self.count {
            self.mean = self.challenger_mean;
            self.var = self.challenger_var;
            self.count = self.challenger_count;
            self.challenger_count = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FUSION: Fusion = Fusion {
        variance: 0.02 * 0.02,
        gate2: 16.0,
        min_points: 2,
    };

    fn cell_of(points: &[f64]) -> Cell {
        let mut cell = Cell::EMPTY;
        for &z in points {
            cell.fuse(z, &FUSION);
        }
        cell
    }

    #[test]
    fn one_point_is_not_enough() {
        assert!(cell_of(&[0.3]).height(2).is_nan());
        approx::assert_relative_eq!(cell_of(&[0.3, 0.3]).height(2), 0.3);
    }

    #[test]
    fn consistent_points_average() {
        approx::assert_relative_eq!(
            cell_of(&[0.29, 0.31, 0.30, 0.30]).height(2),
            0.30,
            epsilon = 1e-12
        );
    }

    #[test]
    fn isolated_outliers_are_ignored() {
        let cell = cell_of(&[0.3, 0.3, 0.3, 2.0, 0.3, -1.0, 0.3]);
        approx::assert_relative_eq!(cell.height(2), 0.3, epsilon = 1e-12);
    }

    #[test]
    fn a_step_top_wins_over_riser_points() {
        let cell = cell_of(&[0.02, 0.0, 0.01, 0.3, 0.3, 0.01]);
        approx::assert_relative_eq!(cell.height(2), 0.3, epsilon = 1e-12);
    }

    #[test]
    fn a_lower_surface_takes_over_by_majority() {
        let cell = cell_of(&[0.5, 0.5, 0.0, 0.0, 0.0]);
        approx::assert_relative_eq!(cell.height(2), 0.0, epsilon = 1e-12);
    }
}
