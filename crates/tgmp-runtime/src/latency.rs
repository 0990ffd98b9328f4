//! Per-stage latency of the control tick, recorded without allocating.
//!
//! [`Histogram`] counts durations in buckets of [`BUCKET_NS`] up to [`RANGE_NS`] (longer ones in
//! an overflow bucket, the exact maximum kept apart), so recording is a fixed-size array write
//! and percentiles come out to one bucket. [`StageLatencies`] holds one per stage of a tick.

/// Width of a bucket, ns.
pub const BUCKET_NS: u64 = 100;
/// Durations at or beyond this land in the overflow bucket, ns (10 ms, half a 50 Hz period).
pub const RANGE_NS: u64 = 10_000_000;
const BUCKETS: usize = (RANGE_NS / BUCKET_NS) as usize;

/// A latency histogram (see the module docs).
#[derive(Debug, Clone)]
pub struct Histogram {
    counts: Box<[u32]>,
    overflow: u64,
    total: u64,
    max_ns: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self {
            counts: vec![0; BUCKETS].into_boxed_slice(),
            overflow: 0,
            total: 0,
            max_ns: 0,
        }
    }
}

impl Histogram {
    /// Counts one duration.
    pub fn record(&mut self, ns: u64) {
        self.total += 1;
        self.max_ns = self.max_ns.max(ns);
        match self.counts.get_mut((ns / BUCKET_NS) as usize) {
            Some(c) => *c = c.saturating_add(1),
            None => self.overflow += 1,
        }
    }

    /// Durations recorded.
    pub fn count(&self) -> u64 {
        self.total
    }

    /// Longest duration, ns (0 when empty).
    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }

    /// The `q`-quantile (0..=1) as the upper edge of its bucket, ns; the maximum when it falls
    /// in the overflow bucket; 0 when empty.
    pub fn quantile_ns(&self, q: f64) -> u64 {
        if self.total == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.total as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += u64::from(c);
            if seen >= rank {
                return ((i as u64 + 1) * BUCKET_NS).min(self.max_ns);
            }
        }
        self.max_ns
    }
}

/// A stage of a tick, in the order they run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Taking the received messages.
    Receive,
    /// Sampling the height scan.
    Patch,
    /// Building the observation.
    Observation,
    /// The policy network.
    Inference,
    /// Fault checks, state machine and command clamps.
    Safety,
    /// Sending the command (and status).
    Publish,
    /// Handing records to the logger.
    Log,
    /// The whole tick.
    Tick,
}

impl Stage {
    /// Every stage, in the order they run.
    pub const ALL: [Self; 8] = [
        Self::Receive,
        Self::Patch,
        Self::Observation,
        Self::Inference,
        Self::Safety,
        Self::Publish,
        Self::Log,
        Self::Tick,
    ];

    /// The stage's name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Self::Receive => "receive",
            Self::Patch => "patch",
            Self::Observation => "observation",
            Self::Inference => "inference",
            Self::Safety => "safety",
            Self::Publish => "publish",
            Self::Log => "log",
            Self::Tick => "tick",
        }
    }
}

/// One histogram per [`Stage`].
#[derive(Debug, Clone, Default)]
pub struct StageLatencies {
    stages: [Histogram; Stage::ALL.len()],
}

impl StageLatencies {
    /// Records `ns` for `stage`.
    pub fn record(&mut self, stage: Stage, ns: u64) {
        self.stages[stage as usize].record(ns);
    }

    /// `(name, histogram)` per stage.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, &Histogram)> {
        Stage::ALL
            .map(Stage::name)
            .into_iter()
            .zip(self.stages.iter())
    }

    /// A table of p50 / p99 / max per stage in microseconds, one line per stage that recorded
    /// anything.
    pub fn table(&self) -> String {
        let mut out = format!(
            "{:<12} {:>8} {:>9} {:>9} {:>9}\n",
            "stage", "samples", "p50 us", "p99 us", "max us"
        );
        for (name, h) in self.iter().filter(|(_, h)| h.count() > 0) {
            out.push_str(&format!(
                "{name:<12} {:>8} {:>9.1} {:>9.1} {:>9.1}\n",
                h.count(),
                h.quantile_ns(0.5) as f64 / 1e3,
                h.quantile_ns(0.99) as f64 / 1e3,
                h.max_ns() as f64 / 1e3,
            ));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_a_sorted_reference_to_one_bucket() {
        let mut h = Histogram::default();
        let mut values: Vec<u64> = (0..1000_u64).map(|i| (i * 7919) % 50_000).collect();
        for &v in &values {
            h.record(v);
        }
        values.sort_unstable();
        for q in [0.5, 0.9, 0.99] {
            let exact = values[(q * 1000.0_f64).ceil() as usize - 1];
            let got = h.quantile_ns(q);
            assert!(
                got >= exact && got <= exact + BUCKET_NS,
                "q {q}: {got} vs {exact}"
            );
        }
        assert_eq!(h.max_ns(), *values.last().unwrap());
        assert_eq!(h.count(), 1000);
    }

    #[test]
    fn overflow_reports_the_maximum() {
        let mut h = Histogram::default();
        h.record(5);
        h.record(RANGE_NS * 3);
        assert_eq!(h.quantile_ns(1.0), RANGE_NS * 3);
        assert_eq!(h.quantile_ns(0.5), BUCKET_NS);
        assert_eq!(Histogram::default().quantile_ns(0.5), 0);
    }

    #[test]
    fn each_stage_records_under_its_own_name() {
        let mut latencies = StageLatencies::default();
        for (i, stage) in Stage::ALL.into_iter().enumerate() {
            for _ in 0..=i {
                latencies.record(stage, 1_000);
            }
        }
        let counts: Vec<(&str, u64)> = latencies.iter().map(|(n, h)| (n, h.count())).collect();
        assert_eq!(
            counts,
            [
                ("receive", 1),
                ("patch", 2),
                ("observation", 3),
                ("inference", 4),
                ("safety", 5),
                ("publish", 6),
                ("log", 7),
                ("tick", 8),
            ]
        );
    }
}
