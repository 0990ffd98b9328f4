//! The MCAP logger: a handle for the control thread and a writer thread behind bounded queues.
//!
//! The control thread only moves fixed-size records into preallocated queue slots
//! (`try_send`); when a queue is full the record is dropped and counted, never waited for.
//! The writer thread encodes records to JSON and writes them into zstd-compressed MCAP chunks,
//! closing a chunk when it reaches `log.chunk-bytes` or is older than `log.max-chunk-age-s` and
//! handing it to the operating system then, so a killed process loses at most the open chunk;
//! closed chunks are synced to the disk (`File::sync_data`) at least every
//! `log.fsync-interval-s`, so a power cut loses at most that much more. The header, the run
//! metadata and the channel definitions form a chunk of their own, written when the log is
//! created, so that every later complete chunk of a cut log can be read
//! ([`super::recover`]). Dropping the handle (or [`Logger::finish`]) lets the thread drain the
//! queues and write the summary and footer.
//!
//! Elevation maps (256 KiB each) travel in their own short queue; a marker in the main queue
//! keeps their order relative to everything else, which replay relies on.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mcap::records::MessageHeader;

use super::channels::{self, EVENTS_TOPIC, Message, RUN_METADATA, TICK_TOPIC};
use super::foxglove::{self, Grid};
use super::json::{self, StatusRecord, TickRecord, TransitionRecord};
use crate::config::{LogConfig, ServicesConfig};
use crate::msg::{
    ElevationMap, OperatorCommand, PointCloud, RobotCommand, RobotState, RuntimeStatus,
};
use crate::state_machine::Transition;

/// Maps, and separately point clouds, the writer may hold queued at once.
const MAP_QUEUE: usize = 8;

/// Errors of the logger.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The output file could not be created.
    #[error("cannot create log {path}: {source}")]
    Create {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("MCAP write to {path} failed: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The mcap error.
        source: mcap::McapError,
    },
    /// Syncing the file to the disk failed.
    #[error("cannot sync log {path} to the disk: {source}")]
    Sync {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The writer thread could not be started.
    #[error("cannot start the log writer thread: {0}")]
    Thread(std::io::Error),
    /// The writer thread panicked.
    #[error("the log writer thread panicked")]
    Panicked,
}

/// What a finished log holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LogSummary {
    /// Messages written.
    pub messages: u64,
    /// Records dropped on full queues.
    pub drops: u64,
}

/// One record of the main queue. Records are moved by value into preallocated queue slots:
/// boxing the large variants would allocate on the control thread.
#[derive(Debug, Clone, Copy)]
#[allow(clippy::large_enum_variant)]
enum Record {
    State { recv_ns: u64, msg: RobotState },
    Operator { recv_ns: u64, msg: OperatorCommand },
    Command { msg: RobotCommand },
    Status { msg: RuntimeStatus },
    Tick(TickRecord),
    Transition { time_ns: u64, t: Transition },
    Map { recv_ns: u64, id: u64 },
    Points { recv_ns: u64, id: u64 },
}

/// A side queue of large messages (maps, point clouds): the message goes into a bounded queue
/// of its own, and a small marker with its id into the main queue, which keeps the order.
#[derive(Debug)]
struct Bulk<T> {
    tx: Option<SyncSender<(u64, T)>>,
    next: u64,
}

impl<T> Bulk<T> {
    fn new(capacity: usize) -> (Self, Receiver<(u64, T)>) {
        let (tx, rx) = sync_channel(capacity);
        (
            Self {
                tx: Some(tx),
                next: 0,
            },
            rx,
        )
    }

    /// Queues `value`; returns its id, or None when it was dropped (queue full or closed).
    fn push(&mut self, value: T, blocking: bool) -> Option<u64> {
        let tx = self.tx.as_ref()?;
        let id = self.next;
        let sent = if blocking {
            tx.send((id, value)).is_ok()
        } else {
            tx.try_send((id, value)).is_ok()
        };
        sent.then(|| {
            self.next += 1;
            id
        })
    }
}

/// The message with `id` from a side queue. Messages are queued before their marker, so it is
/// waiting (older ones belong to markers that were dropped on a full main queue).
fn take<T>(rx: &Receiver<(u64, T)>, id: u64) -> Option<T> {
    loop {
        match rx.recv() {
            Ok((got, value)) if got == id => return Some(value),
            Ok((got, _)) if got < id => {}
            Ok(_) | Err(_) => return None,
        }
    }
}

/// The control thread's handle of the logger. Every method returns at once.
#[derive(Debug)]
pub struct Logger {
    records: Option<SyncSender<Record>>,
    maps: Bulk<ElevationMap>,
    clouds: Bulk<Box<PointCloud>>,
    blocking: bool,
    drops: Arc<AtomicU64>,
    thread: Option<JoinHandle<Result<LogSummary, LogError>>>,
}

/// Topic names of the service channels.
#[derive(Debug, Clone)]
struct Topics {
    state: String,
    command: String,
    points: String,
    elevation: String,
    operator: String,
    status: String,
}

impl Logger {
    /// Creates the log file and starts the writer thread. `metadata` (for example the resolved
    /// config and the policy contract) is stored in the `tgmp.run` metadata record.
    ///
    /// # Errors
    /// [`LogError::Create`] when the file cannot be created, [`LogError::Mcap`] when the header
    /// cannot be written, [`LogError::Thread`] when the thread cannot start.
    pub fn create(
        path: &Path,
        config: &LogConfig,
        services: &ServicesConfig,
        metadata: BTreeMap<String, String>,
    ) -> Result<Self, LogError> {
        Self::create_with(path, config, services, metadata, false)
    }

    /// As [`Logger::create`], but a full queue makes the caller wait instead of dropping the
    /// record: for offline tools (replay) that must log everything, never for the control loop.
    ///
    /// # Errors
    /// As [`Logger::create`].
    pub fn create_blocking(
        path: &Path,
        config: &LogConfig,
        services: &ServicesConfig,
        metadata: BTreeMap<String, String>,
    ) -> Result<Self, LogError> {
        Self::create_with(path, config, services, metadata, true)
    }

    fn create_with(
        path: &Path,
        config: &LogConfig,
        services: &ServicesConfig,
        metadata: BTreeMap<String, String>,
        blocking: bool,
    ) -> Result<Self, LogError> {
        let create_err = |source| LogError::Create {
            path: path.to_owned(),
            source,
        };
        let file = File::create(path).map_err(create_err)?;
        // A second handle of the same open file, for `sync_data` under the buffered writer.
        let sync = file.try_clone().map_err(create_err)?;
        let mcap_err = |source| LogError::Mcap {
            path: path.to_owned(),
            source,
        };
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(config.chunk_bytes))
            .profile("")
            .library(concat!("tgmp-runtime ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(mcap_err)?;
        writer
            .write_metadata(&mcap::records::Metadata {
                name: RUN_METADATA.into(),
                metadata,
            })
            .map_err(mcap_err)?;
        let topics = Topics {
            state: services.robot_state.clone(),
            command: services.robot_command.clone(),
            points: services.points.clone(),
            elevation: services.elevation.clone(),
            operator: services.operator.clone(),
            status: services.status.clone(),
        };
        let channels = Channels::add(&mut writer, &topics).map_err(mcap_err)?;
        // Close the chunk that holds the schemas and channels: every message chunk needs them.
        writer.flush().map_err(mcap_err)?;
        let (records, records_rx) = sync_channel(config.queue_capacity);
        let (maps, maps_rx) = Bulk::new(MAP_QUEUE);
        let (clouds, clouds_rx) = Bulk::new(MAP_QUEUE);
        let drops = Arc::new(AtomicU64::new(0));
        let thread_drops = Arc::clone(&drops);
        let intervals = Intervals {
            max_chunk_age: Duration::from_secs_f64(config.max_chunk_age_s),
            fsync: Duration::from_secs_f64(config.fsync_interval_s),
        };
        let out_path = path.to_owned();
        let thread = std::thread::Builder::new()
            .name("tgmp-log".into())
            .spawn(move || {
                let mut w = WriterThread {
                    writer,
                    sync,
                    channels,
                    path: out_path,
                    sequence: 0,
                    messages: 0,
                };
                w.run(&records_rx, &maps_rx, &clouds_rx, intervals)?;
                Ok(LogSummary {
                    messages: w.messages,
                    drops: thread_drops.load(Ordering::Relaxed),
                })
            })
            .map_err(LogError::Thread)?;
        Ok(Self {
            records: Some(records),
            maps,
            clouds,
            blocking,
            drops,
            thread: Some(thread),
        })
    }

    /// Records dropped so far because a queue was full.
    pub fn drops(&self) -> u64 {
        self.drops.load(Ordering::Relaxed)
    }

    fn push(&self, record: Record) {
        let Some(tx) = &self.records else { return };
        if self.blocking {
            if tx.send(record).is_err() {
                self.drops.fetch_add(1, Ordering::Relaxed);
            }
            return;
        }
        match tx.try_send(record) {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.drops.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Logs a received robot state.
    pub fn state(&self, recv_ns: u64, msg: &RobotState) {
        self.push(Record::State { recv_ns, msg: *msg });
    }

    /// Logs a received operator command.
    pub fn operator(&self, recv_ns: u64, msg: &OperatorCommand) {
        self.push(Record::Operator { recv_ns, msg: *msg });
    }

    /// Logs a sent command.
    pub fn command(&self, msg: &RobotCommand) {
        self.push(Record::Command { msg: *msg });
    }

    /// Logs a status.
    pub fn status(&self, msg: &RuntimeStatus) {
        self.push(Record::Status { msg: *msg });
    }

    /// Logs one tick.
    pub fn tick(&self, record: &TickRecord) {
        self.push(Record::Tick(*record));
    }

    /// Logs a transition.
    pub fn transition(&self, time_ns: u64, t: &Transition) {
        self.push(Record::Transition { time_ns, t: *t });
    }

    /// Logs a received elevation map.
    pub fn map(&mut self, recv_ns: u64, map: &ElevationMap) {
        let id = self.maps.push(*map, self.blocking);
        self.push_marker(id.map(|id| Record::Map { recv_ns, id }));
    }

    /// Logs a received point cloud (as a `foxglove.PointCloud`). It is copied into a box: call
    /// this from a perception thread, not from the control thread.
    pub fn points(&mut self, recv_ns: u64, cloud: &PointCloud) {
        let mut copy = PointCloud::zeroed_box();
        *copy = *cloud;
        let id = self.clouds.push(copy, self.blocking);
        self.push_marker(id.map(|id| Record::Points { recv_ns, id }));
    }

    /// Queues the marker of a message sent to a side queue, or counts the message as dropped.
    fn push_marker(&mut self, marker: Option<Record>) {
        match marker {
            Some(record) => self.push(record),
            None => {
                self.drops.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Closes the queues, waits for the writer to drain them and finish the file.
    ///
    /// # Errors
    /// The writer's [`LogError`], or [`LogError::Panicked`].
    pub fn finish(mut self) -> Result<LogSummary, LogError> {
        self.close()
    }

    fn close(&mut self) -> Result<LogSummary, LogError> {
        self.records = None;
        self.maps.tx = None;
        self.clouds.tx = None;
        match self.thread.take() {
            Some(handle) => handle.join().map_err(|_| LogError::Panicked)?,
            None => Ok(LogSummary::default()),
        }
    }
}

impl Drop for Logger {
    fn drop(&mut self) {
        // A failure here has nowhere to go; `finish` reports it to callers that care.
        let _ = self.close();
    }
}

#[derive(Debug, Clone, Copy)]
struct Channels {
    state: u16,
    command: u16,
    points: u16,
    elevation: u16,
    operator: u16,
    status: u16,
    tick: u16,
    events: u16,
}

impl Channels {
    fn add<W: std::io::Write + std::io::Seek>(
        w: &mut mcap::Writer<W>,
        topics: &Topics,
    ) -> Result<Self, mcap::McapError> {
        Ok(Self {
            state: Self::channel::<RobotState, W>(w, &topics.state)?,
            command: Self::channel::<RobotCommand, W>(w, &topics.command)?,
            points: Self::channel::<foxglove::PointCloud, W>(w, &topics.points)?,
            elevation: Self::channel::<Grid, W>(w, &topics.elevation)?,
            operator: Self::channel::<OperatorCommand, W>(w, &topics.operator)?,
            status: Self::channel::<StatusRecord, W>(w, &topics.status)?,
            tick: Self::channel::<TickRecord, W>(w, TICK_TOPIC)?,
            events: Self::channel::<TransitionRecord, W>(w, EVENTS_TOPIC)?,
        })
    }

    /// Adds the channel of `M` on `topic` with its schema.
    fn channel<M: Message, W: std::io::Write + std::io::Seek>(
        w: &mut mcap::Writer<W>,
        topic: &str,
    ) -> Result<u16, mcap::McapError> {
        // Serialising a `Value` into memory cannot fail.
        let schema = serde_json::to_vec(&channels::schema::<M>()).unwrap_or_default();
        let schema = w.add_schema(M::SCHEMA_NAME, "jsonschema", &schema)?;
        w.add_channel(schema, topic, "json", &BTreeMap::new())
    }
}

/// How long the writer thread lets a chunk stay open and closed chunks wait for `fsync`.
#[derive(Debug, Clone, Copy)]
struct Intervals {
    max_chunk_age: Duration,
    fsync: Duration,
}

struct WriterThread {
    writer: mcap::Writer<BufWriter<File>>,
    /// The log file itself, for `sync_data`.
    sync: File,
    channels: Channels,
    path: PathBuf,
    sequence: u32,
    messages: u64,
}

impl WriterThread {
    /// Writes records until the queues close, then finishes the file and syncs it. A chunk is
    /// closed (and its bytes handed to the operating system) once it is `max_chunk_age` old;
    /// bytes handed over are synced to the disk within `fsync` of their hand-over.
    fn run(
        &mut self,
        records: &Receiver<Record>,
        maps: &Receiver<(u64, ElevationMap)>,
        clouds: &Receiver<(u64, Box<PointCloud>)>,
        intervals: Intervals,
    ) -> Result<(), LogError> {
        let mut chunk_opened: Option<Instant> = None;
        // The header and the channels chunk were handed over at creation.
        let mut unsynced: Option<Instant> = Some(Instant::now());
        loop {
            let close_at = chunk_opened.map(|t| t + intervals.max_chunk_age);
            let sync_at = unsynced.map(|t| t + intervals.fsync);
            let received = match close_at.into_iter().chain(sync_at).min() {
                Some(at) => records.recv_timeout(at.saturating_duration_since(Instant::now())),
                None => records.recv().map_err(|_| RecvTimeoutError::Disconnected),
            };
            match received {
                Ok(record) => {
                    self.write(record, maps, clouds)?;
                    chunk_opened.get_or_insert_with(Instant::now);
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            let now = Instant::now();
            if close_at.is_some_and(|t| now >= t) {
                self.writer.flush().map_err(|e| self.err(e))?;
                chunk_opened = None;
                unsynced.get_or_insert(now);
            }
            if sync_at.is_some_and(|t| now >= t) {
                self.sync_data()?;
                unsynced = None;
            }
        }
        // `finish` writes the summary, footer and end magic and flushes the buffer.
        self.writer.finish().map_err(|e| self.err(e))?;
        self.sync_data()
    }

    fn sync_data(&self) -> Result<(), LogError> {
        self.sync.sync_data().map_err(|source| LogError::Sync {
            path: self.path.clone(),
            source,
        })
    }

    fn err(&self, source: mcap::McapError) -> LogError {
        LogError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    fn write(
        &mut self,
        record: Record,
        maps: &Receiver<(u64, ElevationMap)>,
        clouds: &Receiver<(u64, Box<PointCloud>)>,
    ) -> Result<(), LogError> {
        let ch = self.channels;
        let (channel, log_time, publish_time, data) = match record {
            Record::State { recv_ns, msg } => (ch.state, recv_ns, msg.time_ns, json::encode(&msg)),
            Record::Operator { recv_ns, msg } => {
                (ch.operator, recv_ns, msg.time_ns, json::encode(&msg))
            }
            Record::Command { msg } => (ch.command, msg.time_ns, msg.time_ns, json::encode(&msg)),
            Record::Status { msg } => (
                ch.status,
                msg.time_ns,
                msg.time_ns,
                json::encode(&StatusRecord::from(&msg)),
            ),
            Record::Tick(record) => (
                ch.tick,
                record.time_ns,
                record.time_ns,
                json::encode(&record),
            ),
            Record::Transition { time_ns, t } => (
                ch.events,
                time_ns,
                time_ns,
                json::encode(&TransitionRecord::new(time_ns, &t)),
            ),
            Record::Map { recv_ns, id } => {
                let Some(map) = take(maps, id) else {
                    return Ok(());
                };
                (
                    ch.elevation,
                    recv_ns,
                    map.time_ns,
                    json::encode(&Grid::from_map(&map)),
                )
            }
            Record::Points { recv_ns, id } => {
                let Some(cloud) = take(clouds, id) else {
                    return Ok(());
                };
                (
                    ch.points,
                    recv_ns,
                    cloud.time_ns,
                    json::encode(&foxglove::PointCloud::from(&*cloud)),
                )
            }
        };
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time,
            publish_time,
        };
        self.writer
            .write_to_known_channel(&header, &data)
            .map_err(|e| self.err(e))?;
        self.messages += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::LogReader;

    #[test]
    fn a_map_beyond_the_capacity_stalls_neither_the_writer_nor_its_shutdown() {
        let path =
            std::env::temp_dir().join(format!("tgmp-log-huge-map-{}.mcap", std::process::id()));
        let (done, finished) = std::sync::mpsc::channel();
        let file = path.clone();
        std::thread::spawn(move || {
            let mut log = Logger::create(
                &file,
                &LogConfig::default(),
                &ServicesConfig::default(),
                BTreeMap::new(),
            )
            .unwrap();
            let mut map = ElevationMap::zeroed_box();
            map.resolution = 0.05;
            for (rows, cols) in [(u32::MAX, u32::MAX), (1 << 20, 1 << 20), (65_537, 1)] {
                map.rows = rows;
                map.cols = cols;
                log.map(7, &map);
            }
            let _ = done.send(log.finish());
        });
        let summary = finished
            .recv_timeout(Duration::from_secs(60))
            .expect("the log writer stalled on a huge map")
            .unwrap();
        assert_eq!(
            summary,
            LogSummary {
                messages: 3,
                drops: 0
            }
        );
        let bytes = std::fs::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        let mut reader = LogReader::new(&bytes).unwrap();
        let maps: Vec<Vec<u8>> = reader
            .by_ref()
            .filter_map(|r| match r {
                mcap::records::Record::Message { data, .. } => Some(data.into_owned()),
                _ => None,
            })
            .collect();
        assert!(reader.extent().is_finished());
        assert_eq!(maps.len(), 3);
        for data in maps {
            assert!(data.len() < 1024, "{} bytes", data.len());
            let back = json::decode::<Grid>(&data).unwrap().to_map().unwrap();
            assert!(back.valid_heights().is_none());
        }
    }
}
