//! `basestation log summary FILE`: what happened in a mission, read back from its log.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde_json::Value;

use super::LogError;

/// What a mission log holds, counted and in order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LogSummary {
    /// Messages per topic.
    pub per_topic: BTreeMap<String, u64>,
    /// Executive events in log order: (seconds since the first message, the event).
    pub events: Vec<(f64, Value)>,
    /// Plans applied, in order.
    pub plans: Vec<Value>,
    /// The end-of-mission summary, when the mission ended cleanly.
    pub end: Option<Value>,
    /// The file was cut short (a crash); everything up to the last whole chunk is here.
    pub truncated: bool,
}

/// Why bytes are not a mission log that can be read back.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SummaryError {
    /// The bytes do not start with the MCAP magic.
    #[error("not an MCAP file: it does not start with the MCAP magic bytes")]
    NoMagic,
    /// The MCAP reader refuses the file's start.
    // The reader's error is shown in the message, not chained as a source, so a
    // report prints it once.
    #[error("not an MCAP file: {0}")]
    Mcap(mcap::McapError),
}

/// Reads and summarises the log at `path`.
pub fn summarize_file(path: &Path) -> Result<LogSummary, LogError> {
    let shown = || path.display().to_string();
    let bytes = std::fs::read(path).map_err(|error| LogError::Read {
        path: shown(),
        error,
    })?;
    summarize(&bytes).map_err(|error| LogError::Summary {
        path: shown(),
        error,
    })
}

/// Summarises the bytes of a mission log.
pub fn summarize(bytes: &[u8]) -> Result<LogSummary, SummaryError> {
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(SummaryError::NoMagic);
    }
    let stream =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
            .map_err(SummaryError::Mcap)?;
    let mut out = LogSummary::default();
    let mut first_ns = None;
    for item in stream {
        let msg = match item {
            Ok(m) => m,
            Err(_) => {
                // A crash leaves a partial record at the end: stop there.
                out.truncated = true;
                break;
            }
        };
        let topic = msg.channel.topic.clone();
        *out.per_topic.entry(topic.clone()).or_insert(0) += 1;
        let t0 = *first_ns.get_or_insert(msg.log_time);
        let t_s = msg.log_time.saturating_sub(t0) as f64 * 1e-9;
        let parsed = || serde_json::from_slice::<Value>(&msg.data).ok();
        match topic.as_str() {
            "/executive/event" => {
                if let Some(v) = parsed() {
                    // The executive's mission clock, when the event carries it.
                    let t = v.get("t_s").and_then(Value::as_f64).unwrap_or(t_s);
                    out.events.push((t, v));
                }
            }
            "/executive/plan" => out.plans.extend(parsed()),
            "/executive/summary" => out.end = parsed(),
            _ => {}
        }
    }
    Ok(out)
}

impl LogSummary {
    /// The summary as text for a terminal.
    pub fn render(&self) -> String {
        let mut s = String::new();
        let total: u64 = self.per_topic.values().sum();
        let _ = writeln!(s, "{total} messages on {} topics", self.per_topic.len());
        if self.truncated {
            let _ = writeln!(
                s,
                "the log ends early (the mission did not shut down cleanly)"
            );
        }
        for (topic, n) in &self.per_topic {
            let _ = writeln!(s, "  {topic:<32} {n:>8}");
        }
        let _ = writeln!(s, "\n{} plans applied:", self.plans.len());
        for p in &self.plans {
            let _ = writeln!(
                s,
                "  {} tasks, makespan {:.1} s, planned in {:.0} ms",
                p["tasks_done"],
                p["makespan_s"].as_f64().unwrap_or(0.0),
                p["elapsed_ms"].as_f64().unwrap_or(0.0)
            );
        }
        let _ = writeln!(s, "\nevents:");
        for (t, e) in &self.events {
            let _ = writeln!(s, "  {t:>8.2} s  {}", render_event(e));
        }
        match &self.end {
            Some(end) => {
                let _ = writeln!(s, "\nend: {end}");
            }
            None => {
                let _ = writeln!(s, "\nno end-of-mission record");
            }
        }
        s
    }
}

/// `kind key=value ...` for one event object.
fn render_event(e: &Value) -> String {
    let Some(obj) = e.as_object() else {
        return e.to_string();
    };
    let mut s = obj
        .get("kind")
        .and_then(Value::as_str)
        .unwrap_or("?")
        .to_string();
    for (k, v) in obj {
        if k == "kind" || k == "t_s" {
            continue;
        }
        let v = match v {
            Value::String(x) => x.clone(),
            Value::Number(n) => n.as_f64().map_or(n.to_string(), |f| {
                format!("{f:.3}")
                    .trim_end_matches('0')
                    .trim_end_matches('.')
                    .to_string()
            }),
            other => other.to_string(),
        };
        let _ = write!(s, " {k}={v}");
    }
    s
}
