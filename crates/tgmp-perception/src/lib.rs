//! Point clouds to elevation maps, NaN filling, height-scan patches and a simulated LiDAR.
//!
//! On the robot the policy sees the terrain through a LiDAR-built elevation map rather than
//! through ray casts on a known mesh. This crate is that path:
//!
//! - [`ElevationMap`]: a robot-centred grid fused from point clouds (sensor frame + sensor
//!   pose), with range and height filtering, an outlier-robust per-cell rule and a ring
//!   buffer that slides with the robot;
//! - [`fill_nan_min`]: the paper's 5 x 5 minimum filling of unknown cells;
//! - [`patch`]: the 9 x 7 height-scan patch sampled from a filled grid, in the same
//!   convention as `tgmp_core::scan::HeightScanner`;
//! - [`lidar`]: a Livox Mid-360-like sensor cast against a `tgmp_core` terrain.
//!
//! ```
//! use tgmp_perception::{ElevationMap, ElevationMapConfig, FillOptions, SensorPose, fill_nan_min};
//!
//! let mut map = ElevationMap::new(ElevationMapConfig::default())?;
//! // A sensor 1.5 m above flat ground at z = 0, looking along +x; two points per cell.
//! let pose = SensorPose::new([0.0, 0.0, 1.5], [1.0, 0.0, 0.0, 0.0]);
//! let cloud: Vec<[f64; 3]> = (0..40).map(|k| [1.0 + 0.025 * f64::from(k / 2), 0.0, -1.5]).collect();
//! let report = map.integrate(&cloud, &pose)?;
//! assert_eq!(report.fused, 40);
//! assert_eq!(map.height_at(1.2, 0.0), Some(0.0));
//!
//! let (grid, geometry) = map.heights();
//! let (filled, _) = fill_nan_min(&grid, geometry.rows, geometry.cols, FillOptions::default())?;
//! assert_eq!(filled.len(), geometry.len());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod error;
pub mod fill;
pub mod lidar;
pub mod map;
pub mod patch;
pub mod pose;

pub use error::{FillError, LidarError, MapError, PatchError};
pub use fill::{FillOptions, FillReport, Filler, fill_nan_min};
pub use lidar::{Lidar, LidarConfig, MountOrientation, ScanReport, kuavo_radar_mount};
pub use map::{CloudReport, ElevationMap, ElevationMapConfig, MapGeometry, MapStats};
pub use patch::{Grid, GridView, PatchReport, PatchSampler};
pub use pose::SensorPose;
