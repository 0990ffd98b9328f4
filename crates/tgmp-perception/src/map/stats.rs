//! Counters of what the map did with its input.

/// What one [`crate::ElevationMap::integrate`] call did with its points.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CloudReport {
    /// Points in the cloud.
    pub points: usize,
    /// Points fused into a cell.
    pub fused: usize,
    /// Points skipped for a NaN or infinite coordinate.
    pub non_finite: usize,
    /// Points skipped for lying outside `[min-range, max-range]` from the sensor.
    pub out_of_range: usize,
    /// Points skipped for lying outside `[min-height, max-height]` relative to the sensor.
    pub out_of_height: usize,
    /// Points skipped for falling outside the map window.
    pub out_of_window: usize,
}

/// Counters accumulated over the map's life (warnings are counted here, never logged).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MapStats {
    /// Clouds that went through the point loop (empty ones excluded).
    pub clouds_integrated: u64,
    /// Empty clouds (accepted, nothing to do).
    pub clouds_empty: u64,
    /// Clouds rejected for a NaN, infinite or non-unit sensor pose.
    pub clouds_rejected_pose: u64,
    /// Clouds rejected for holding more points than the capacity.
    pub clouds_rejected_size: u64,
    /// Points fused into a cell.
    pub points_fused: u64,
    /// Points skipped for a NaN or infinite coordinate.
    pub points_non_finite: u64,
    /// Points skipped by the range filter.
    pub points_out_of_range: u64,
    /// Points skipped by the height filter.
    pub points_out_of_height: u64,
    /// Points skipped for falling outside the window.
    pub points_out_of_window: u64,
}

impl MapStats {
    pub(crate) fn add(&mut self, report: &CloudReport) {
        let widen = |n: usize| u64::try_from(n).unwrap_or(u64::MAX);
        self.clouds_integrated += 1;
        self.points_fused += widen(report.fused);
        self.points_non_finite += widen(report.non_finite);
        self.points_out_of_range += widen(report.out_of_range);
        self.points_out_of_height += widen(report.out_of_height);
        self.points_out_of_window += widen(report.out_of_window);
    }
}
