//! The mission log: every message in and out and every executive decision, as an MCAP
//! file that Foxglove, `mcap` CLI or the Python `mcap` reader open directly.
//!
//! Topics: `/link/in/<agent>` and `/link/out/<agent>` (the messages, JSON),
//! `/executive/event` (decisions and what the monitor saw), `/executive/plan` (each
//! plan applied, in the planning spec's JSON), `/executive/summary` (the end of the
//! mission). Messages are JSON without a schema, which MCAP allows. Beside them,
//! [`foxglove`] writes the agents' poses, paths and the tasks with Foxglove's published
//! JSON schemas, so Foxglove's 3D panel replays the mission as a map.
//!
//! Writing happens on its own thread behind a channel, so the executive never waits
//! on the disk. The writer closes a chunk and flushes at least once a second, so a
//! crash loses at most the last second; [`summarize`] reads a file cut short by a crash
//! up to its last whole chunk.

pub mod foxglove;
mod summary;

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde::Serialize;

pub use summary::{LogSummary, SummaryError, summarize, summarize_file};

/// Longest time between two flushes to disk.
pub const FLUSH_PERIOD: Duration = Duration::from_secs(1);

/// Why the log could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LogError {
    /// The file could not be created.
    #[error(
        "cannot create mission log {path}: {source} - check the directory exists and is writable"
    )]
    Create {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("mission log {path}: {source}")]
    Mcap {
        /// The file.
        path: String,
        /// What the writer said.
        source: mcap::McapError,
    },
    /// The log file cannot be read back.
    // The OS error is shown in the message, not chained as a source, so a report
    // prints it once.
    #[error("cannot read mission log {path}: {error}")]
    Read {
        /// The file.
        path: String,
        /// The OS error.
        error: std::io::Error,
    },
    /// The file was read but is not a mission log.
    #[error("cannot read mission log {path}: {error}")]
    Summary {
        /// The file.
        path: String,
        /// What is wrong with its bytes.
        error: SummaryError,
    },
    /// The writer thread panicked, so the file may end early.
    #[error("cannot finish the mission log: its writer thread panicked - the file may end early")]
    WriterPanicked,
}

struct Record {
    topic: String,
    log_time_ns: u64,
    json: Vec<u8>,
    schema: Option<&'static LogSchema>,
}

/// A JSON Schema the messages of a topic follow, stored once in the file (MCAP schema
/// encoding `jsonschema`), so a reader knows the messages by name.
#[derive(Debug)]
pub struct LogSchema {
    /// The schema's name, for example `foxglove.PosesInFrame`.
    pub name: &'static str,
    /// Builds the schema document.
    pub build: fn() -> serde_json::Value,
}

/// A cheap, cloneable handle to the mission log; a disabled log drops everything.
#[derive(Clone)]
pub struct MissionLog {
    tx: Option<mpsc::Sender<Record>>,
}

/// The writer thread; [`LogWriter::finish`] closes the file properly.
pub struct LogWriter {
    handle: Option<JoinHandle<Result<u64, LogError>>>,
}

impl std::fmt::Debug for MissionLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.tx.is_some() {
            "MissionLog(on)"
        } else {
            "MissionLog(off)"
        })
    }
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

impl MissionLog {
    /// A log that records nothing.
    pub fn disabled() -> Self {
        Self { tx: None }
    }

    /// Creates `path` and starts the writer thread.
    pub fn create(path: &Path) -> Result<(Self, LogWriter), LogError> {
        let shown = path.display().to_string();
        let file = File::create(path).map_err(|source| LogError::Create {
            path: shown.clone(),
            source,
        })?;
        let writer = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .create(BufWriter::new(file))
            .map_err(|source| LogError::Mcap {
                path: shown.clone(),
                source,
            })?;
        let (tx, rx) = mpsc::channel();
        let path = path.to_path_buf();
        let handle = std::thread::Builder::new()
            .name("mission-log".into())
            .spawn(move || {
                let result = write_loop(writer, rx, &path);
                if let Err(e) = &result {
                    // Said at once, not only when the mission ends and the log is closed.
                    tracing::error!("{e}: the mission log stopped; later records are lost");
                }
                result
            })
            .map_err(|source| LogError::Create {
                path: shown,
                source,
            })?;
        Ok((
            Self { tx: Some(tx) },
            LogWriter {
                handle: Some(handle),
            },
        ))
    }

    /// Whether anything is recorded.
    pub fn is_enabled(&self) -> bool {
        self.tx.is_some()
    }

    /// Records `value` as JSON on `topic`, stamped now.
    pub fn record(&self, topic: impl Into<String>, value: &impl Serialize) {
        self.send(topic.into(), None, value);
    }

    /// Records `value` on `topic` as a message of `schema`, stamped now.
    pub fn record_with_schema(
        &self,
        topic: impl Into<String>,
        schema: &'static LogSchema,
        value: &impl Serialize,
    ) {
        self.send(topic.into(), Some(schema), value);
    }

    fn send(&self, topic: String, schema: Option<&'static LogSchema>, value: &impl Serialize) {
        let Some(tx) = &self.tx else { return };
        // Our own types always serialise; a failure would be a bug, not input.
        let Ok(json) = serde_json::to_vec(value) else {
            return;
        };
        let _ = tx.send(Record {
            topic,
            log_time_ns: now_ns(),
            json,
            schema,
        });
    }

    /// A message received from `agent`.
    pub fn link_in(&self, agent: &str, message: &impl Serialize) {
        if self.is_enabled() {
            self.record(format!("/link/in/{agent}"), message);
        }
    }

    /// A message sent to `agent`.
    pub fn link_out(&self, agent: &str, message: &impl Serialize) {
        if self.is_enabled() {
            self.record(format!("/link/out/{agent}"), message);
        }
    }
}

impl LogWriter {
    /// Waits for the writer to drain and close the file (every [`MissionLog`] handle
    /// must be dropped first); returns the number of messages written.
    pub fn finish(mut self) -> Result<u64, LogError> {
        match self.handle.take().map(JoinHandle::join) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(LogError::WriterPanicked),
            None => Ok(0),
        }
    }
}

fn write_loop(
    mut writer: mcap::Writer<BufWriter<File>>,
    rx: mpsc::Receiver<Record>,
    path: &Path,
) -> Result<u64, LogError> {
    let shown = path.display().to_string();
    let err = |source| LogError::Mcap {
        path: shown.clone(),
        source,
    };
    let mut channels: HashMap<String, u16> = HashMap::new();
    let mut sequence = 0u32;
    let mut written = 0u64;
    let mut last_flush = Instant::now();
    loop {
        let wait = FLUSH_PERIOD.saturating_sub(last_flush.elapsed());
        match rx.recv_timeout(wait) {
            Ok(rec) => {
                let id = match channels.get(&rec.topic) {
                    Some(id) => *id,
                    None => {
                        // The writer stores each distinct schema once.
                        let schema_id = match rec.schema {
                            Some(s) => {
                                let doc = serde_json::to_vec(&(s.build)()).unwrap_or_default();
                                writer.add_schema(s.name, "jsonschema", &doc).map_err(err)?
                            }
                            None => 0,
                        };
                        let id = writer
                            .add_channel(schema_id, &rec.topic, "json", &BTreeMap::new())
                            .map_err(err)?;
                        channels.insert(rec.topic.clone(), id);
                        id
                    }
                };
                sequence = sequence.wrapping_add(1);
                let header = mcap::records::MessageHeader {
                    channel_id: id,
                    sequence,
                    log_time: rec.log_time_ns,
                    publish_time: rec.log_time_ns,
                };
                writer
                    .write_to_known_channel(&header, &rec.json)
                    .map_err(err)?;
                written += 1;
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        if last_flush.elapsed() >= FLUSH_PERIOD {
            writer.flush().map_err(err)?;
            last_flush = Instant::now();
        }
    }
    writer.finish().map_err(err)?;
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_reach_the_disk_within_a_second_without_closing_the_log() {
        let path =
            std::env::temp_dir().join(format!("mission-log-flush-{}.mcap", std::process::id()));
        let (log, writer) = MissionLog::create(&path).unwrap();
        for i in 0..10 {
            log.record(
                "/executive/event",
                &serde_json::json!({"kind": "tick", "i": i}),
            );
        }
        // What a crash right now would leave: the file as it is on disk.
        let deadline = Instant::now() + 3 * FLUSH_PERIOD;
        let read = loop {
            let bytes = std::fs::read(&path).unwrap();
            let s = summarize(&bytes).unwrap_or_default();
            if s.events.len() == 10 || Instant::now() > deadline {
                break s;
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        assert_eq!(
            read.events.len(),
            10,
            "every record flushed within the flush period"
        );
        drop(log);
        assert_eq!(writer.finish().unwrap(), 10);
        let closed = summarize_file(&path).unwrap();
        assert!(!closed.truncated);
        assert_eq!(closed.per_topic.get("/executive/event"), Some(&10));
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn a_file_that_is_not_mcap_is_refused_with_a_reason() {
        let err = summarize(b"not a log").unwrap_err();
        assert!(matches!(err, SummaryError::NoMagic), "{err:?}");
        assert!(err.to_string().starts_with("not an MCAP file"), "{err}");
    }
}
