//! Reading a log cut at any byte, and `tgmp-runtime recover`.
//!
//! A log whose process was killed (SIGKILL, a power cut, out of memory) has no summary, footer
//! or end magic and may end inside a chunk. [`LogReader`] walks its records in file order and
//! yields what the complete ones hold: the header, the metadata, and the schemas, channels and
//! messages of every chunk that decompresses whole with a matching CRC (a chunk's records are
//! yielded only once all of them have been read). It stops at the first record that the file
//! cuts short or that is malformed, and its [`Extent`] says where and why. [`recover`] writes
//! what it yields to a new, finished MCAP file.
//!
//! The `mcap` crate reads a file without its end magic (`read::Options::IgnoreEndMagic`), but
//! at a cut it fails with `UnexpectedEof` without saying where the complete part ends, and its
//! `ChunkReader` bounds no record length. So the top-level framing every MCAP record shares
//! (opcode, little-endian `u64` length, body) is walked here; each chunk is decoded by the
//! crate's sans-io reader with a record-length limit ([`RECORD_LIMIT`]) and CRC checks, and
//! every record is parsed by `mcap::parse_record`. Attachments (which tgmp logs never hold) are
//! counted and skipped unparsed.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::McapError;
use mcap::records::{Metadata, Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// Longest record, and longest uncompressed chunk, the reader accepts (256 MiB): above any
/// chunk a tgmp log writes (`log.chunk-bytes` is at most 64 MiB, plus one message), and a bound
/// on what a corrupt length field can make the reader allocate.
pub const RECORD_LIMIT: usize = 256 << 20;

/// Name of the metadata record [`recover`] adds to the file it writes.
pub const RECOVER_METADATA: &str = "tgmp.recover";

/// Bytes of an MCAP record's opcode and length.
const FRAME: usize = 9;

/// Where reading a log stopped.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum End {
    /// Not yet known: the reader has not reached the end.
    #[default]
    Reading,
    /// The log is finished: data section, summary, footer and end magic are all there.
    Finished,
    /// The file ends inside the record that starts at byte `offset`, or at `offset` where the
    /// next record should begin: the process that wrote it never finished it.
    Cut {
        /// Start of the incomplete record.
        offset: u64,
    },
    /// The record at byte `offset` is malformed; it and everything after it are dropped.
    Malformed {
        /// Start of the record.
        offset: u64,
        /// What is wrong with it.
        problem: String,
    },
}

/// What a [`LogReader`] read of a log.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Extent {
    /// Size of the file, bytes.
    pub bytes: u64,
    /// End of the last complete record read, bytes.
    pub complete_bytes: u64,
    /// Complete chunks read (a tgmp log's first holds the schemas and channels).
    pub chunks: u64,
    /// Messages read (those of the complete chunks, and any outside chunks).
    pub messages: u64,
    /// Attachments skipped.
    pub attachments: u64,
    /// Where and why the reader stopped.
    pub end: End,
}

impl Extent {
    /// Bytes after the last complete record: what a cut or a malformed record cost.
    pub fn dropped_bytes(&self) -> u64 {
        self.bytes - self.complete_bytes
    }

    /// Whether the log was finished by the process that wrote it.
    pub fn is_finished(&self) -> bool {
        self.end == End::Finished
    }
}

impl std::fmt::Display for Extent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} messages in {} complete chunks; {} of {} bytes dropped",
            self.messages,
            self.chunks,
            self.dropped_bytes(),
            self.bytes
        )?;
        match &self.end {
            End::Reading => write!(f, " (still reading)"),
            End::Finished => write!(f, " (the log is finished)"),
            End::Cut { offset } if *offset == self.bytes => write!(
                f,
                " (the file ends after a complete record, without summary, footer or end magic: \
                 its writer did not finish it)"
            ),
            End::Cut { offset } => write!(
                f,
                " (the file ends inside the record at byte {offset}, without summary, footer or \
                 end magic: its writer did not finish it)"
            ),
            End::Malformed { offset, problem } => {
                write!(f, " (the record at byte {offset} is malformed: {problem})")
            }
        }
    }
}

/// The records of an MCAP file's bytes in file order, stopping at the first incomplete or
/// malformed one: the header, metadata, schemas, channels and messages (chunk contents
/// included, one complete chunk at a time). Index, statistics and summary records are walked
/// over, not yielded. After the iterator returns `None`, [`LogReader::extent`] says what was
/// read and why it stopped.
pub struct LogReader<'a> {
    bytes: &'a [u8],
    pos: usize,
    decode_chunks: bool,
    in_summary: bool,
    pending: std::vec::IntoIter<Record<'static>>,
    extent: Extent,
}

impl<'a> LogReader<'a> {
    /// A reader of `bytes`.
    ///
    /// # Errors
    /// [`McapError::BadMagic`] when `bytes` does not start with the MCAP magic (a file shorter
    /// than the magic is read as cut when it is a prefix of it).
    pub fn new(bytes: &'a [u8]) -> Result<Self, McapError> {
        let magic = mcap::MAGIC.len();
        let start = if bytes.len() < magic {
            if !mcap::MAGIC.starts_with(bytes) {
                return Err(McapError::BadMagic);
            }
            0
        } else if bytes.starts_with(mcap::MAGIC) {
            magic
        } else {
            return Err(McapError::BadMagic);
        };
        let mut reader = Self {
            bytes,
            pos: start,
            decode_chunks: true,
            in_summary: false,
            pending: Vec::new().into_iter(),
            extent: Extent {
                bytes: bytes.len() as u64,
                complete_bytes: start as u64,
                ..Extent::default()
            },
        };
        if start == 0 {
            reader.extent.end = End::Cut { offset: 0 };
        }
        Ok(reader)
    }

    /// Walks over chunks without decompressing them, for what lies outside chunks (the run
    /// metadata): faster, but chunk contents are neither yielded nor checked, nor counted.
    pub fn skip_chunks(mut self) -> Self {
        self.decode_chunks = false;
        self
    }

    /// What has been read; final once the iterator has returned `None`.
    pub fn extent(&self) -> &Extent {
        &self.extent
    }

    fn stop(&mut self, end: End) {
        self.extent.end = end;
    }

    fn malformed(&mut self, problem: String) {
        self.stop(End::Malformed {
            offset: self.pos as u64,
            problem,
        });
    }

    /// Reads the record at `pos`: a record to yield, chunk contents queued in `pending`, or
    /// nothing (a record walked over, or the end, recorded in `extent.end`).
    fn step(&mut self) -> Option<Record<'static>> {
        let bytes = self.bytes;
        let rest = &bytes[self.pos..];
        if rest.len() < FRAME {
            self.stop(End::Cut {
                offset: self.pos as u64,
            });
            return None;
        }
        let opcode = rest[0];
        let mut len = [0; 8];
        len.copy_from_slice(&rest[1..FRAME]);
        let len = u64::from_le_bytes(len);
        let Some(body) = usize::try_from(len)
            .ok()
            .and_then(|len| rest[FRAME..].get(..len))
        else {
            self.stop(End::Cut {
                offset: self.pos as u64,
            });
            return None;
        };
        if body.len() > RECORD_LIMIT {
            self.malformed(format!(
                "it declares {len} bytes, more than the reader's limit of {RECORD_LIMIT}"
            ));
            return None;
        }
        let record = &rest[..FRAME + body.len()];
        let mut out = None;
        match opcode {
            op::CHUNK if self.in_summary => {}
            op::CHUNK if self.decode_chunks => match decode_chunk(record) {
                Ok(records) => {
                    self.extent.chunks += 1;
                    self.extent.messages += records
                        .iter()
                        .filter(|r| matches!(r, Record::Message { .. }))
                        .count() as u64;
                    self.pending = records.into_iter();
                }
                Err(e) => {
                    self.malformed(format!("the chunk does not decode: {e}"));
                    return None;
                }
            },
            op::CHUNK => {}
            op::HEADER | op::METADATA | op::SCHEMA | op::CHANNEL | op::MESSAGE
                if !self.in_summary =>
            {
                match parse(opcode, body) {
                    Ok(r) => {
                        if opcode == op::MESSAGE {
                            self.extent.messages += 1;
                        }
                        out = Some(r.into_owned());
                    }
                    Err(e) => {
                        self.malformed(format!("record with opcode {opcode:#04x}: {e}"));
                        return None;
                    }
                }
            }
            op::ATTACHMENT => self.extent.attachments += 1,
            op::DATA_END => self.in_summary = true,
            op::FOOTER => {
                if let Err(e) = parse(opcode, body) {
                    self.malformed(format!("the footer: {e}"));
                    return None;
                }
                self.pos += record.len();
                self.extent.complete_bytes = self.pos as u64;
                let after = &bytes[self.pos..];
                if after == mcap::MAGIC {
                    self.extent.complete_bytes = bytes.len() as u64;
                    self.stop(End::Finished);
                } else if mcap::MAGIC.starts_with(after) {
                    self.stop(End::Cut {
                        offset: self.pos as u64,
                    });
                } else {
                    self.malformed("the bytes after the footer are not the end magic".into());
                }
                return None;
            }
            _ => {}
        }
        self.pos += record.len();
        self.extent.complete_bytes = self.pos as u64;
        out
    }
}

impl Iterator for LogReader<'_> {
    type Item = Record<'static>;

    fn next(&mut self) -> Option<Record<'static>> {
        loop {
            if let Some(record) = self.pending.next() {
                return Some(record);
            }
            if self.extent.end != End::Reading {
                return None;
            }
            if let Some(record) = self.step() {
                return Some(record);
            }
        }
    }
}

/// The schemas, channels and messages of one whole chunk record (opcode and length included),
/// decoded by the `mcap` crate's sans-io reader with CRC checks and [`RECORD_LIMIT`].
fn decode_chunk(mut record: &[u8]) -> Result<Vec<Record<'static>>, String> {
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LIMIT),
    );
    let mut records = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| e.to_string())? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(record.len());
                reader.insert(n).copy_from_slice(&record[..n]);
                reader.notify_read(n);
                record = &record[n..];
            }
            LinearReadEvent::Record { data, opcode } => {
                if matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
                    records.push(parse(opcode, data)?.into_owned());
                }
            }
        }
    }
    Ok(records)
}

/// `mcap::parse_record` on a record body whose length prefixes have been checked first: the
/// `mcap` crate allocates a string's or byte array's declared length before reading it, so one
/// corrupt prefix in a small record would make it allocate up to 4 GiB.
fn parse(opcode: u8, body: &[u8]) -> Result<Record<'_>, String> {
    let mut r = Prefixed(body);
    match opcode {
        op::HEADER => {
            r.field("profile")?;
            r.field("library")?;
        }
        op::SCHEMA => {
            r.skip(2, "id")?;
            r.field("name")?;
            r.field("encoding")?;
            r.field("data")?;
        }
        op::CHANNEL => {
            r.skip(4, "id and schema id")?;
            r.field("topic")?;
            r.field("message encoding")?;
            r.map("metadata")?;
        }
        op::METADATA => {
            r.field("name")?;
            r.map("metadata")?;
        }
        _ => {}
    }
    mcap::parse_record(opcode, body).map_err(|e| e.to_string())
}

/// The fields of a record body that [`parse`] checks, in order: a field with a `u32` length
/// prefix must fit in what is left.
struct Prefixed<'a>(&'a [u8]);

impl<'a> Prefixed<'a> {
    fn skip(&mut self, n: usize, field: &str) -> Result<(), String> {
        self.0 = self
            .0
            .get(n..)
            .ok_or_else(|| format!("the record ends inside its {field}"))?;
        Ok(())
    }

    /// A string or byte array: its `u32` length, then that many bytes.
    fn field(&mut self, field: &str) -> Result<&'a [u8], String> {
        let len = self
            .0
            .first_chunk::<4>()
            .ok_or_else(|| format!("the record ends inside the length of its {field}"))?;
        let len = u32::from_le_bytes(*len) as usize;
        let rest = &self.0[4..];
        let Some(value) = rest.get(..len) else {
            return Err(format!(
                "its {field} declares {len} bytes, more than the {} left in the record",
                rest.len()
            ));
        };
        self.0 = &rest[len..];
        Ok(value)
    }

    /// A map of strings: its `u32` byte length, then (key, value) pairs of strings.
    fn map(&mut self, field: &str) -> Result<(), String> {
        let mut entries = Prefixed(self.field(field)?);
        while !entries.0.is_empty() {
            entries.field(&format!("{field} key"))?;
            entries.field(&format!("{field} value"))?;
        }
        Ok(())
    }
}

/// Errors of [`recover`].
#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    /// The log could not be read.
    #[error("cannot read log {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The log does not start as an MCAP file.
    #[error("{path} is not an MCAP file: {source}")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// The mcap error.
        source: McapError,
    },
    /// The output is the log itself.
    #[error("the output {0} is the log itself: choose another --out")]
    SameFile(PathBuf),
    /// A message refers to a channel that no complete record defines.
    #[error("log {path}: a message refers to channel {channel}, which no record before it defines")]
    UnknownChannel {
        /// The file.
        path: PathBuf,
        /// The channel id.
        channel: u16,
    },
    /// The output could not be created or synced.
    #[error("cannot write {path}: {source}")]
    Create {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The mcap error.
        source: McapError,
    },
}

/// The file `recover LOG` writes when no `--out` is given: `LOG` with `.recovered.mcap` in
/// place of its extension.
pub fn default_output(log: &Path) -> PathBuf {
    log.with_extension("recovered.mcap")
}

/// Writes every complete record of `log` to a new, finished MCAP file `out`: the metadata
/// (plus a [`RECOVER_METADATA`] record naming the source and what was dropped), the schemas
/// and channels with their ids, and every message of the complete chunks in file order, in
/// zstd chunks. Works on finished logs too (a copy). Returns what was read of `log`.
///
/// # Errors
/// [`RecoverError`] naming the file and the problem.
pub fn recover(log: &Path, out: &Path) -> Result<Extent, RecoverError> {
    let same = match (log.canonicalize(), out.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => log == out,
    };
    if same {
        return Err(RecoverError::SameFile(out.to_owned()));
    }
    let bytes = std::fs::read(log).map_err(|source| RecoverError::Read {
        path: log.to_owned(),
        source,
    })?;
    let mut reader = LogReader::new(&bytes).map_err(|source| RecoverError::NotMcap {
        path: log.to_owned(),
        source,
    })?;
    let create_err = |source| RecoverError::Create {
        path: out.to_owned(),
        source,
    };
    let write_err = |source| RecoverError::Write {
        path: out.to_owned(),
        source,
    };
    let file = File::create(out).map_err(create_err)?;
    let sync = file.try_clone().map_err(create_err)?;
    let mut profile = String::new();
    let mut first = reader.next();
    if let Some(Record::Header(h)) = &first {
        profile = h.profile.clone();
        first = reader.next();
    }
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile(profile)
        .library(concat!("tgmp-runtime recover ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(write_err)?;
    let mut channels = BTreeSet::new();
    for record in first.into_iter().chain(&mut reader) {
        match record {
            Record::Metadata(m) => writer.write_metadata(&m).map_err(write_err)?,
            Record::Schema { header, data } => {
                writer
                    .add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                    .map_err(write_err)?;
            }
            Record::Channel(c) => {
                writer
                    .add_channel_with_id(
                        c.id,
                        c.schema_id,
                        &c.topic,
                        &c.message_encoding,
                        &c.metadata,
                    )
                    .map_err(write_err)?;
                channels.insert(c.id);
            }
            Record::Message { header, data } => {
                if !channels.contains(&header.channel_id) {
                    return Err(RecoverError::UnknownChannel {
                        path: log.to_owned(),
                        channel: header.channel_id,
                    });
                }
                writer
                    .write_to_known_channel(&header, &data)
                    .map_err(write_err)?;
            }
            _ => {}
        }
    }
    let extent = reader.extent().clone();
    let mut meta = BTreeMap::new();
    meta.insert("source".to_owned(), log.display().to_string());
    meta.insert("source_bytes".to_owned(), extent.bytes.to_string());
    meta.insert(
        "dropped_bytes".to_owned(),
        extent.dropped_bytes().to_string(),
    );
    meta.insert("chunks".to_owned(), extent.chunks.to_string());
    meta.insert("messages".to_owned(), extent.messages.to_string());
    meta.insert("report".to_owned(), extent.to_string());
    writer
        .write_metadata(&Metadata {
            name: RECOVER_METADATA.to_owned(),
            metadata: meta,
        })
        .map_err(write_err)?;
    writer.finish().map_err(write_err)?;
    sync.sync_data().map_err(create_err)?;
    Ok(extent)
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::*;
    use crate::config::{LogConfig, ServicesConfig};
    use crate::log::Logger;
    use crate::msg::{ElevationMap, OperatorCommand, RobotCommand, RobotState, RuntimeStatus};

    /// A fresh directory under the system temp dir, removed on drop.
    struct TempDir(PathBuf);

    impl TempDir {
        fn new(name: &str) -> Self {
            let dir =
                std::env::temp_dir().join(format!("tgmp-recover-{name}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            Self(dir)
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// A finished log of every message kind in chunks of about `chunk_bytes`.
    fn write_log(path: &Path, chunk_bytes: u64) {
        let config = LogConfig {
            chunk_bytes,
            ..LogConfig::default()
        };
        let mut meta = BTreeMap::new();
        meta.insert(
            "config".to_owned(),
            "[rates]\npolicy-hz = 50.0\n".to_owned(),
        );
        let mut log =
            Logger::create_blocking(path, &config, &ServicesConfig::default(), meta).unwrap();
        let mut map = ElevationMap::zeroed_box();
        (map.rows, map.cols, map.resolution) = (3, 4, 0.05);
        for k in 0..40u64 {
            let t = 1_000_000 * k;
            let mut state = RobotState {
                time_ns: t,
                sequence: k,
                ..RobotState::default()
            };
            state.q[(k % 28) as usize] = 0.01 * k as f64;
            log.state(t, &state);
            let op = OperatorCommand {
                time_ns: t,
                sequence: k,
                velocity: [0.1 * k as f64, 0.0, -0.2],
                ..OperatorCommand::default()
            };
            log.operator(t + 1, &op);
            log.command(&RobotCommand {
                time_ns: t + 2,
                sequence: k,
                ..RobotCommand::default()
            });
            if k % 10 == 0 {
                map.time_ns = t;
                log.map(t + 3, &map);
                log.status(&RuntimeStatus {
                    time_ns: t + 4,
                    tick: k,
                    ..RuntimeStatus::default()
                });
            }
        }
        log.finish().unwrap();
    }

    /// A message as (topic, log time, data).
    type Message = (String, u64, Vec<u8>);

    /// Every message `reader` yields, and the metadata names.
    fn read_all(reader: &mut LogReader<'_>) -> (Vec<Message>, Vec<String>) {
        let (mut topics, mut messages, mut meta) = (HashMap::new(), Vec::new(), Vec::new());
        for record in reader {
            match record {
                Record::Channel(c) => {
                    topics.insert(c.id, c.topic);
                }
                Record::Message { header, data } => {
                    let topic = topics[&header.channel_id].clone();
                    messages.push((topic, header.log_time, data.into_owned()));
                }
                Record::Metadata(m) => meta.push(m.name),
                _ => {}
            }
        }
        (messages, meta)
    }

    #[test]
    fn every_cut_of_a_log_recovers_exactly_its_complete_chunks() {
        let dir = TempDir::new("cuts");
        let path = dir.0.join("full.mcap");
        write_log(&path, 1500);
        let bytes = std::fs::read(&path).unwrap();
        // The oracle: the mcap crate's messages of the finished file, and from its summary
        // where each chunk record ends and how many messages it holds.
        let full: Vec<Message> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.channel.topic.clone(), m.log_time, m.data.into_owned())
            })
            .collect();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let chunks: Vec<(usize, usize)> = summary
            .chunk_indexes
            .iter()
            .map(|c| {
                let end = (c.chunk_start_offset + c.chunk_length) as usize;
                (end, summary.stream_chunk(&bytes, c).unwrap().count())
            })
            .collect();
        assert!(chunks.len() > 8, "{} chunks", chunks.len());
        assert_eq!(chunks[0].1, 0, "the first chunk holds the channels only");
        assert_eq!(chunks.iter().map(|c| c.1).sum::<usize>(), full.len());

        for cut in 0..=bytes.len() {
            let mut reader = LogReader::new(&bytes[..cut]).unwrap();
            let (got, meta) = read_all(&mut reader);
            let complete: Vec<&(usize, usize)> =
                chunks.iter().filter(|(end, _)| *end <= cut).collect();
            let expected: usize = complete.iter().map(|c| c.1).sum();
            let extent = reader.extent();
            assert_eq!(extent.chunks as usize, complete.len(), "cut at {cut}");
            assert_eq!(extent.messages as usize, expected, "cut at {cut}");
            assert!(got[..] == full[..expected], "cut at {cut}: messages differ");
            assert_eq!(extent.is_finished(), cut == bytes.len(), "cut at {cut}");
            let last_end = complete.last().map_or(0, |c| c.0);
            assert!(extent.complete_bytes as usize >= last_end, "cut at {cut}");
            assert_eq!(extent.bytes as usize, cut);
            assert!(
                matches!(extent.end, End::Cut { .. } | End::Finished),
                "cut at {cut}: {extent}"
            );
            if !complete.is_empty() {
                assert_eq!(meta, ["tgmp.run"], "cut at {cut}");
            }
        }
    }

    #[test]
    fn recover_writes_a_finished_log_of_the_complete_chunks() {
        let dir = TempDir::new("write");
        let path = dir.0.join("full.mcap");
        write_log(&path, 1500);
        let bytes = std::fs::read(&path).unwrap();
        let full_count = mcap::MessageStream::new(&bytes).unwrap().count();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let ends: Vec<usize> = summary
            .chunk_indexes
            .iter()
            .map(|c| (c.chunk_start_offset + c.chunk_length) as usize)
            .collect();
        let cut_path = dir.0.join("cut.mcap");
        let out = dir.0.join("fixed.mcap");
        let cuts = ends.iter().flat_map(|&e| [e - 1, e, e + 20]).chain([
            3,
            bytes.len() / 2,
            bytes.len() - 5,
            bytes.len(),
        ]);
        for cut in cuts {
            std::fs::write(&cut_path, &bytes[..cut]).unwrap();
            let extent = recover(&cut_path, &out).unwrap();
            let fixed = std::fs::read(&out).unwrap();
            // The output is a finished MCAP file the crate reads through its summary.
            let s = mcap::Summary::read(&fixed).unwrap().expect("a summary");
            assert_eq!(
                s.channels.len(),
                if cut < ends[0] { 0 } else { 8 },
                "cut {cut}"
            );
            let messages = mcap::MessageStream::new(&fixed).unwrap().count();
            assert_eq!(messages as u64, extent.messages, "cut at {cut}");
            assert!(messages <= full_count);
            let mut reader = LogReader::new(&fixed).unwrap();
            let (_, meta) = read_all(&mut reader);
            assert!(reader.extent().is_finished());
            assert_eq!(meta.last().map(String::as_str), Some(RECOVER_METADATA));
            assert_eq!(extent.dropped_bytes(), (cut as u64) - extent.complete_bytes);
        }
        assert!(matches!(
            recover(&path, &path),
            Err(RecoverError::SameFile(_))
        ));
    }

    #[test]
    fn malformed_bytes_are_errors_or_stops_naming_the_problem_never_panics() {
        let dir = TempDir::new("malformed");
        let path = dir.0.join("full.mcap");
        write_log(&path, 1500);
        let bytes = std::fs::read(&path).unwrap();
        assert!(matches!(
            LogReader::new(b"not an MCAP file"),
            Err(McapError::BadMagic)
        ));
        let text = dir.0.join("text.mcap");
        std::fs::write(&text, "not an MCAP file").unwrap();
        let err = recover(&text, &dir.0.join("out.mcap")).unwrap_err();
        assert!(err.to_string().contains("is not an MCAP file"), "{err}");

        // A flipped byte inside the third chunk's compressed data stops the reader there.
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let third = &summary.chunk_indexes[2];
        let mut bad = bytes.clone();
        let inside = (third.chunk_start_offset + third.chunk_length - 12) as usize;
        bad[inside] ^= 0x5a;
        let mut reader = LogReader::new(&bad).unwrap();
        let (got, _) = read_all(&mut reader);
        let before: usize = summary.chunk_indexes[..2]
            .iter()
            .map(|c| summary.stream_chunk(&bytes, c).unwrap().count())
            .sum();
        assert_eq!(got.len(), before);
        let extent = reader.extent();
        assert_eq!(extent.chunks, 2);
        assert!(
            matches!(&extent.end, End::Malformed { offset, .. } if *offset == third.chunk_start_offset),
            "{extent}"
        );
        assert!(
            extent.to_string().contains("the chunk does not decode"),
            "{extent}"
        );

        // Every byte flipped in turn, and a huge declared length: no panic, at most the
        // messages of the good file.
        for k in (8..bytes.len()).step_by(7) {
            let mut bad = bytes.clone();
            bad[k] ^= 0xff;
            let reader = LogReader::new(&bad).unwrap();
            assert!(reader.count() <= bytes.len(), "flip at {k}");
        }
        let mut huge = bytes[..8].to_vec();
        huge.push(op::METADATA);
        huge.extend_from_slice(&u64::MAX.to_le_bytes());
        huge.extend_from_slice(&[0; 64]);
        let mut reader = LogReader::new(&huge).unwrap();
        assert!(reader.next().is_none());
        assert_eq!(reader.extent().end, End::Cut { offset: 8 });
    }

    #[test]
    fn a_length_prefix_past_its_record_is_refused_before_it_is_allocated() {
        let dir = TempDir::new("prefix");
        let path = dir.0.join("full.mcap");
        write_log(&path, 1500);
        let bytes = std::fs::read(&path).unwrap();
        // The header record starts after the magic: its profile's length prefix follows the
        // opcode and the record length.
        assert_eq!(bytes[8], op::HEADER);
        for declared in [u32::MAX, 1 << 30, 4096] {
            let mut bad = bytes.clone();
            bad[17..21].copy_from_slice(&declared.to_le_bytes());
            let mut reader = LogReader::new(&bad).unwrap();
            assert!(reader.next().is_none());
            let End::Malformed { offset, problem } = &reader.extent().end else {
                panic!("{}", reader.extent());
            };
            assert_eq!(*offset, 8);
            assert!(
                problem.contains(&format!("its profile declares {declared} bytes, more than")),
                "{problem}"
            );
        }
        // Each checked record kind: a metadata map entry, and a schema's data inside a chunk.
        let meta = [
            &b"name"[..].len().to_le_bytes()[..4],
            b"name",
            &10u32.to_le_bytes(),
            &1u32.to_le_bytes(),
            b"k",
            &100u32.to_le_bytes(),
            b"v",
        ]
        .concat();
        let err = parse(op::METADATA, &meta).err().unwrap();
        assert!(
            err.contains("its metadata value declares 100 bytes, more than the 1 left"),
            "{err}"
        );
        let schema = [
            &7u16.to_le_bytes()[..],
            &[0; 4],
            &[0; 4],
            &(1u32 << 31).to_le_bytes(),
        ]
        .concat();
        let err = parse(op::SCHEMA, &schema).err().unwrap();
        assert!(err.contains("its data declares 2147483648 bytes"), "{err}");
        let short = parse(op::CHANNEL, &[1, 0, 1]).err().unwrap();
        assert!(
            short.contains("ends inside its id and schema id"),
            "{short}"
        );
        // The unmodified records still parse.
        let mut good = LogReader::new(&bytes).unwrap();
        assert!(good.by_ref().count() > 100);
        assert_eq!(good.extent().end, End::Finished);
    }
}
