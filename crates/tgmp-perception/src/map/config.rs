//! Configuration of the elevation map.

use serde::{Deserialize, Serialize};

use crate::error::MapError;

/// Largest number of cells along one side of the map (a guard against absurd allocations).
pub const MAX_CELLS_PER_SIDE: usize = 4096;

/// Size, filtering and fusion of an [`crate::ElevationMap`].
///
/// Read from TOML with kebab-case keys; an unknown key is an error, a missing one takes the
/// default below.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct ElevationMapConfig {
    /// Edge of a square cell, metres. Default 0.05.
    pub resolution: f64,
    /// Extent of the window along x, metres; rounded to a whole number of cells. Default 10.
    ///
    /// The Kuavo's head LiDAR first sees flat ground about 4.3 m ahead of the robot (see
    /// [`crate::lidar`]), so the window must reach well beyond that for the ground under
    /// the robot to have been seen before the robot gets there.
    pub length_x: f64,
    /// Extent of the window along y, metres; rounded to a whole number of cells. Default 10.
    pub length_y: f64,
    /// Points closer to the sensor than this are dropped (the robot's own body, the
    /// all-zero points some drivers emit for no return), metres. Default 0.3.
    pub min_range: f64,
    /// Points farther from the sensor than this are dropped, metres. Default 8.
    pub max_range: f64,
    /// Lowest accepted point height relative to the sensor origin (map z minus sensor z),
    /// metres. Default -3.
    pub min_height: f64,
    /// Highest accepted point height relative to the sensor origin, metres; drops ceilings
    /// and overhangs. Default 0.3.
    pub max_height: f64,
    /// Standard deviation of one point's height measurement, metres (the variance `r`
    /// of the fusion rule). Default 0.02 (Livox Mid-360 range noise).
    pub height_noise: f64,
    /// Gate of the fusion rule in standard deviations: a point is consistent with a height
    /// hypothesis `(h, var)` when `(z - h)^2 <= gate_sigmas^2 * (var + r)`. Default 4.
    pub gate_sigmas: f64,
    /// Points a hypothesis needs before the cell reports a height (and before a higher
    /// challenger replaces the cell's height). Default 2.
    pub min_points: u32,
    /// Capacity: a cloud with more points is rejected whole. Default 65536.
    pub max_points_per_cloud: usize,
    /// Accepted deviation of the sensor quaternion's norm from 1. Default 1e-3.
    pub quaternion_tolerance: f64,
}

impl Default for ElevationMapConfig {
    fn default() -> Self {
        Self {
            resolution: 0.05,
            length_x: 10.0,
            length_y: 10.0,
            min_range: 0.3,
            max_range: 8.0,
            min_height: -3.0,
            max_height: 0.3,
            height_noise: 0.02,
            gate_sigmas: 4.0,
            min_points: 2,
            max_points_per_cloud: 65_536,
            quaternion_tolerance: 1e-3,
        }
    }
}

fn invalid(field: &'static str, value: f64, reason: &'static str) -> MapError {
    MapError::InvalidConfig {
        field,
        value,
        reason,
    }
}

fn positive(field: &'static str, value: f64) -> Result<(), MapError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, value, "must be positive and finite"))
    }
}

impl ElevationMapConfig {
    /// Cells along x and y: `round(length / resolution)`.
    ///
    /// # Errors
    /// As [`Self::validate`].
    pub fn cells(&self) -> Result<(usize, usize), MapError> {
        self.validate()?;
        Ok((
            cells_along("length-x", self.length_x, self.resolution)?,
            cells_along("length-y", self.length_y, self.resolution)?,
        ))
    }

    /// Checks every field.
    ///
    /// # Errors
    /// [`MapError::InvalidConfig`] naming the first bad field.
    pub fn validate(&self) -> Result<(), MapError> {
        positive("resolution", self.resolution)?;
        positive("length-x", self.length_x)?;
        positive("length-y", self.length_y)?;
        positive("max-range", self.max_range)?;
        positive("height-noise", self.height_noise)?;
        positive("gate-sigmas", self.gate_sigmas)?;
        if !(self.min_range.is_finite() && self.min_range >= 0.0 && self.min_range < self.max_range)
        {
            return Err(invalid(
                "min-range",
                self.min_range,
                "must be finite, >= 0 and below max-range",
            ));
        }
        if !(self.min_height.is_finite()
            && self.max_height.is_finite()
            && self.min_height < self.max_height)
        {
            return Err(invalid(
                "min-height",
                self.min_height,
                "min-height and max-height must be finite with min-height < max-height",
            ));
        }
        if self.min_points == 0 {
            return Err(invalid("min-points", 0.0, "must be >= 1"));
        }
        if self.max_points_per_cloud == 0 {
            return Err(invalid("max-points-per-cloud", 0.0, "must be >= 1"));
        }
        if !(self.quaternion_tolerance.is_finite() && self.quaternion_tolerance >= 0.0) {
            return Err(invalid(
                "quaternion-tolerance",
                self.quaternion_tolerance,
                "must be finite and >= 0",
            ));
        }
        cells_along("length-x", self.length_x, self.resolution)?;
        cells_along("length-y", self.length_y, self.resolution)?;
        Ok(())
    }
}

fn cells_along(field: &'static str, length: f64, resolution: f64) -> Result<usize, MapError> {
    let cells = (length / resolution).round();
    if cells >= 1.0 && cells <= MAX_CELLS_PER_SIDE as f64 {
        // In 1..=MAX_CELLS_PER_SIDE, so the conversion is exact.
        Ok(cells as usize)
    } else {
        Err(invalid(
            field,
            length,
            "length / resolution must round to 1..=4096 cells",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_square() {
        assert_eq!(ElevationMapConfig::default().cells(), Ok((200, 200)));
    }

    #[test]
    fn names_the_bad_field() {
        let config = ElevationMapConfig {
            resolution: -1.0,
            ..ElevationMapConfig::default()
        };
        assert!(matches!(
            config.validate(),
            Err(MapError::InvalidConfig {
                field: "resolution",
                ..
            })
        ));
        let config = ElevationMapConfig {
            min_range: 9.0,
            ..ElevationMapConfig::default()
        };
        assert!(matches!(
            config.validate(),
            Err(MapError::InvalidConfig {
                field: "min-range",
                ..
            })
        ));
    }
}
