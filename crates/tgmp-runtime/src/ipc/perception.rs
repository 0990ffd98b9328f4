//! The perception process: point clouds in (`tgmp/perception/points`), elevation maps out
//! (`tgmp/perception/elevation`) at `perception.publish-hz`, with tgmp-perception's
//! [`ElevationMap`](tgmp_perception::ElevationMap) in between.
//!
//! Each cloud moves the map window to the sensor's (x, y) and is fused; clouds the map rejects
//! (NaN pose, too many points...) are counted and leave the map as it was. The published grid is
//! the raw map (NaN = unknown); the runtime fills it. While no cloud has been fused for
//! `perception.stale-after-s` (a silent or frozen LiDAR, or none yet), no map is published: the
//! runtime's map then goes stale and a walking robot stands (`safety.stale-map-action`) instead
//! of walking on a republished old map. With a log path, every received cloud (as
//! a `foxglove.PointCloud`) and every published map go into an MCAP log on the logger's thread.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use tgmp_perception::{ElevationMap as Map, MapError, SensorPose};

use crate::config::RuntimeConfig;
use crate::log::{LogError, LogSummary, Logger};
use crate::msg::{ElevationMap, GRID_CAPACITY, POINT_CAPACITY, PointCloud};
use crate::replay::META_CONFIG;

use super::services::{self, ServiceError};

/// Errors of the perception process.
#[derive(Debug, thiserror::Error)]
pub enum PerceptionError {
    /// An iceoryx2 service or port failed.
    #[error(transparent)]
    Service(#[from] ServiceError),
    /// The map configuration is invalid.
    #[error("invalid elevation map configuration: {0}")]
    Map(#[from] MapError),
    /// The log could not be created or finished.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The configured map does not fit one message.
    #[error("the map has {cells} cells, a message holds {GRID_CAPACITY}")]
    TooLarge {
        /// Cells of the configured map.
        cells: usize,
    },
}

/// What a perception run did.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct PerceptionSummary {
    /// Clouds received.
    pub clouds: u64,
    /// Clouds the map rejected (bad pose, too many points).
    pub rejected: u64,
    /// Points fused.
    pub fused_points: u64,
    /// Maps published.
    pub published: u64,
    /// Publish periods without a map because no cloud was fused for `perception.stale-after-s`.
    pub withheld: u64,
    /// The log, when one was written.
    pub log: Option<LogSummary>,
}

/// Runs the perception process until `max_publishes` maps were sent or a termination signal,
/// logging clouds and maps to `log` when given.
///
/// # Errors
/// [`PerceptionError`] when a service cannot be opened, the map config is invalid or the log
/// cannot be written.
pub fn run_perception(
    config: &RuntimeConfig,
    max_publishes: Option<u64>,
    log: Option<&Path>,
) -> Result<PerceptionSummary, PerceptionError> {
    let names = &config.services;
    let mut map = Map::new(config.perception.map.clone())?;
    let geometry = map.geometry();
    if geometry.len() > GRID_CAPACITY {
        return Err(PerceptionError::TooLarge {
            cells: geometry.len(),
        });
    }
    let mut logger = match log {
        Some(path) => {
            let mut meta = BTreeMap::new();
            meta.insert(
                META_CONFIG.to_owned(),
                toml::to_string(config).unwrap_or_default(),
            );
            Some(Logger::create(path, &config.log, names, meta)?)
        }
        None => None,
    };
    let epoch = Instant::now();
    let node = services::node("tgmp-perception")?;
    let points_sub = services::subscriber::<PointCloud>(&node, &names.points)?;
    let map_pub = services::publisher::<ElevationMap>(&node, &names.elevation)?;
    let period = Duration::from_secs_f64(1.0 / config.perception.publish_hz);
    let stale_after = Duration::from_secs_f64(config.perception.stale_after_s);
    let mut last_fused: Option<Instant> = None;
    let mut points: Vec<[f64; 3]> = Vec::with_capacity(POINT_CAPACITY);
    let mut out = ElevationMap::zeroed_box();
    let mut summary = PerceptionSummary::default();
    let mut latest_time_ns = 0;
    let mut next = Instant::now() + period;
    loop {
        let wait = next.saturating_duration_since(Instant::now());
        if node.wait(wait).is_err() {
            break;
        }
        while let Some(cloud) = points_sub.receive().map_err(|e| ServiceError::Receive {
            name: names.points.clone(),
            source: Box::new(e),
        })? {
            summary.clouds += 1;
            if let Some(l) = &mut logger {
                l.points(epoch.elapsed().as_nanos() as u64, &cloud);
            }
            let pose = SensorPose::new(cloud.sensor_pos, cloud.sensor_quat);
            points.clear();
            points.extend(cloud.valid_points().iter().map(|p| p.map(f64::from)));
            let moved = map.move_to(cloud.sensor_pos[0], cloud.sensor_pos[1]);
            match moved.and_then(|()| map.integrate(&points, &pose)) {
                Ok(report) => {
                    summary.fused_points += report.fused as u64;
                    latest_time_ns = cloud.time_ns;
                    last_fused = Some(Instant::now());
                }
                Err(_) => summary.rejected += 1,
            }
        }
        if Instant::now() < next {
            continue;
        }
        next += period;
        if last_fused.is_none_or(|t| t.elapsed() > stale_after) {
            summary.withheld += 1;
            continue;
        }
        let n = geometry.len();
        let g = map.write_heights_f32(&mut out.heights[..n])?;
        out.time_ns = latest_time_ns;
        out.sequence += 1;
        out.origin = g.origin;
        out.resolution = g.resolution;
        out.rows = g.rows as u32;
        out.cols = g.cols as u32;
        services::send(&map_pub, &names.elevation, &*out)?;
        if let Some(l) = &mut logger {
            l.map(epoch.elapsed().as_nanos() as u64, &out);
        }
        summary.published += 1;
        if max_publishes.is_some_and(|m| summary.published >= m) {
            break;
        }
    }
    if let Some(l) = logger {
        summary.log = Some(l.finish()?);
    }
    Ok(summary)
}
