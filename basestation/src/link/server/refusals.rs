//! How many refused links are told, per peer address (defect 11): a flood of bad
//! connections from one address must not fill the mission log and the terminal.
//!
//! In each [`REFUSAL_WINDOW`] the first [`REFUSALS_SHOWN_PER_WINDOW`] refusals from
//! an address are told in full; the rest are only counted, and when the window ends
//! one summary says how many there were ("N more refused from ADDR in the last
//! 10 s"). The table of addresses holds at most [`MAX_TRACKED_PEERS`]; a new address
//! in a full table first clears the windows that are over, then evicts the address
//! whose window opened first, telling its count at once so none is lost.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use serde::Serialize;
use tokio::sync::{mpsc, watch};
use tokio::time::Instant;

use super::LinkEvent;
use crate::mission_log::MissionLog;

/// How long a peer's window of counted refusals lasts.
pub const REFUSAL_WINDOW: Duration = Duration::from_secs(10);
/// Refusals from one address told in full per window; the rest go into its summary.
pub const REFUSALS_SHOWN_PER_WINDOW: u32 = 5;
/// Addresses whose windows are tracked at once; the oldest is evicted past this.
pub const MAX_TRACKED_PEERS: usize = 256;

/// Whether one refusal is told in full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Told: logged, printed and handed to the executive.
    Show,
    /// Only counted, for the address's summary.
    Quiet,
}

/// The refusals from one address that were counted but not told.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Suppressed {
    /// The address (a TCP peer's IP without its port, or a radio's name).
    pub peer: String,
    /// How many were not told.
    pub count: u64,
    /// The window they fell in.
    pub window: Duration,
    /// The reason of the last one.
    pub last_reason: String,
}

impl Suppressed {
    /// The summary line for the operator.
    pub fn line(&self) -> String {
        format!(
            "{} more refused from {} in the last {} s (last: {})",
            self.count,
            self.peer,
            self.window.as_secs(),
            self.last_reason
        )
    }
}

/// One address's current window.
#[derive(Debug)]
struct PeerWindow {
    opened: Instant,
    shown: u32,
    quiet: u64,
    last_reason: String,
}

/// Counts refusals per address and says which are told; time is passed in.
#[derive(Debug)]
pub struct RefusalLimiter {
    window: Duration,
    shown_per_window: u32,
    max_peers: usize,
    peers: HashMap<String, PeerWindow>,
}

impl Default for RefusalLimiter {
    fn default() -> Self {
        Self::new(REFUSAL_WINDOW, REFUSALS_SHOWN_PER_WINDOW, MAX_TRACKED_PEERS)
    }
}

/// The address a refusal is counted under: a TCP peer's IP (each connection has its
/// own port, so the port would make every one a new peer), else the name as given.
pub fn peer_address(peer: &str) -> String {
    peer.parse::<SocketAddr>()
        .map_or_else(|_| peer.to_string(), |a| a.ip().to_string())
}

impl RefusalLimiter {
    /// A limiter telling `shown_per_window` refusals per address per `window`, for
    /// at most `max_peers` addresses at once (at least one).
    pub fn new(window: Duration, shown_per_window: u32, max_peers: usize) -> Self {
        Self {
            window,
            shown_per_window,
            max_peers: max_peers.max(1),
            peers: HashMap::new(),
        }
    }

    /// Counts one refusal from `peer` (an address, see [`peer_address`]) at `now`.
    /// Gives whether to tell it, and the summaries that are due because of it (its
    /// address's previous window ended, or another address was evicted).
    pub fn refused(
        &mut self,
        peer: &str,
        reason: &str,
        now: Instant,
    ) -> (Verdict, Vec<Suppressed>) {
        let mut due = Vec::new();
        if let Some(w) = self.peers.get(peer)
            && now.saturating_duration_since(w.opened) >= self.window
            && let Some(w) = self.peers.remove(peer)
        {
            due.extend(self.summary(peer.to_string(), w));
        }
        if !self.peers.contains_key(peer) && self.peers.len() >= self.max_peers {
            due.extend(self.due(now));
            if self.peers.len() >= self.max_peers {
                due.extend(self.evict_oldest());
            }
        }
        let w = self.peers.entry(peer.to_string()).or_insert(PeerWindow {
            opened: now,
            shown: 0,
            quiet: 0,
            last_reason: String::new(),
        });
        let verdict = if w.shown < self.shown_per_window {
            w.shown += 1;
            Verdict::Show
        } else {
            w.quiet += 1;
            w.last_reason = reason.to_string();
            Verdict::Quiet
        };
        (verdict, due)
    }

    /// Ends every window that is over at `now`; gives the summaries of those that
    /// counted refusals they did not tell.
    pub fn due(&mut self, now: Instant) -> Vec<Suppressed> {
        let ended: Vec<String> = self
            .peers
            .iter()
            .filter(|(_, w)| now.saturating_duration_since(w.opened) >= self.window)
            .map(|(p, _)| p.clone())
            .collect();
        let mut out = Vec::new();
        for peer in ended {
            if let Some(w) = self.peers.remove(&peer) {
                out.extend(self.summary(peer, w));
            }
        }
        out
    }

    /// Ends every window now (the mission is over); gives their summaries.
    pub fn drain(&mut self) -> Vec<Suppressed> {
        let peers = std::mem::take(&mut self.peers);
        peers
            .into_iter()
            .filter_map(|(peer, w)| self.summary(peer, w))
            .collect()
    }

    /// When the first window holding untold refusals ends.
    pub fn next_due(&self) -> Option<Instant> {
        self.peers
            .values()
            .filter(|w| w.quiet > 0)
            .map(|w| w.opened + self.window)
            .min()
    }

    /// Addresses tracked now.
    #[cfg(test)]
    pub fn tracked(&self) -> usize {
        self.peers.len()
    }

    fn evict_oldest(&mut self) -> Option<Suppressed> {
        let oldest = self
            .peers
            .iter()
            .min_by_key(|(_, w)| w.opened)
            .map(|(p, _)| p.clone())?;
        let w = self.peers.remove(&oldest)?;
        self.summary(oldest, w)
    }

    fn summary(&self, peer: String, w: PeerWindow) -> Option<Suppressed> {
        (w.quiet > 0).then_some(Suppressed {
            peer,
            count: w.quiet,
            window: self.window,
            last_reason: w.last_reason,
        })
    }
}

/// A summary of untold refusals as the mission log records it.
#[derive(Debug, Serialize)]
struct RefusalSummary<'a> {
    kind: &'static str,
    peer: &'a str,
    count: u64,
    window_s: u64,
    last_reason: &'a str,
}

/// The limiter of one link server, with where its summaries go; a task started on
/// the first untold refusal tells each summary when its window ends.
pub(super) struct RefusalGate {
    limiter: Mutex<GateState>,
    log: MissionLog,
    events: mpsc::Sender<LinkEvent>,
}

struct GateState {
    limiter: RefusalLimiter,
    /// Whether the task that tells due summaries runs.
    timer_running: bool,
}

impl RefusalGate {
    pub(super) fn new(log: MissionLog, events: mpsc::Sender<LinkEvent>) -> Arc<Self> {
        Arc::new(Self {
            limiter: Mutex::new(GateState {
                limiter: RefusalLimiter::default(),
                timer_running: false,
            }),
            log,
            events,
        })
    }

    /// Counts a refusal from `peer`; tells the summaries it makes due and gives
    /// whether the refusal itself is to be told. `stop` ends the summary task.
    pub(super) async fn admit(
        self: &Arc<Self>,
        peer: &str,
        reason: &str,
        stop: watch::Receiver<bool>,
    ) -> Verdict {
        let (verdict, due, start_timer) = {
            let mut state = self.limiter.lock().unwrap_or_else(PoisonError::into_inner);
            let (verdict, due) = state
                .limiter
                .refused(&peer_address(peer), reason, Instant::now());
            let start = verdict == Verdict::Quiet && !state.timer_running;
            state.timer_running |= start;
            (verdict, due, start)
        };
        for s in due {
            self.tell(&s).await;
        }
        if start_timer {
            tokio::spawn(Arc::clone(self).tell_when_due(stop));
        }
        verdict
    }

    /// Tells each summary when its window ends, until none is pending; at the end of
    /// the mission tells what is left at once.
    async fn tell_when_due(self: Arc<Self>, mut stop: watch::Receiver<bool>) {
        loop {
            let next = {
                let mut state = self.limiter.lock().unwrap_or_else(PoisonError::into_inner);
                let next = state.limiter.next_due();
                state.timer_running = next.is_some();
                next
            };
            let Some(at) = next else { return };
            let stopped = *stop.borrow_and_update()
                || tokio::select! {
                    () = tokio::time::sleep_until(at) => false,
                    _ = stop.changed() => true,
                };
            let due = {
                let mut state = self.limiter.lock().unwrap_or_else(PoisonError::into_inner);
                if stopped {
                    state.timer_running = false;
                    state.limiter.drain()
                } else {
                    state.limiter.due(Instant::now())
                }
            };
            for s in &due {
                self.tell(s).await;
            }
            if stopped {
                return;
            }
        }
    }

    /// One summary: printed, logged and handed to the executive as a refusal.
    async fn tell(&self, s: &Suppressed) {
        let line = s.line();
        tracing::warn!("{line}");
        self.log.record(
            "/executive/event",
            &RefusalSummary {
                kind: "link_refusals_summarised",
                peer: &s.peer,
                count: s.count,
                window_s: s.window.as_secs(),
                last_reason: &s.last_reason,
            },
        );
        let _ = self
            .events
            .send(LinkEvent::Refused {
                peer: s.peer.clone(),
                reason: line,
            })
            .await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const WINDOW: Duration = Duration::from_secs(10);

    fn limiter(max_peers: usize) -> RefusalLimiter {
        RefusalLimiter::new(WINDOW, 3, max_peers)
    }

    #[test]
    fn tells_the_first_refusals_of_a_window_and_counts_the_rest() {
        let mut l = limiter(8);
        let t0 = Instant::now();
        let verdicts: Vec<Verdict> = (0..10)
            .map(|i| {
                let (v, due) = l.refused("127.0.0.1", &format!("r{i}"), t0);
                assert!(due.is_empty());
                v
            })
            .collect();
        assert_eq!(&verdicts[..3], [Verdict::Show; 3]);
        assert_eq!(&verdicts[3..], [Verdict::Quiet; 7]);
        assert_eq!(l.next_due(), Some(t0 + WINDOW));
        assert!(l.due(t0 + WINDOW - Duration::from_millis(1)).is_empty());
        assert_eq!(
            l.due(t0 + WINDOW),
            vec![Suppressed {
                peer: "127.0.0.1".into(),
                count: 7,
                window: WINDOW,
                last_reason: "r9".into(),
            }]
        );
        assert_eq!(l.tracked(), 0);
        assert_eq!(l.next_due(), None);
    }

    #[test]
    fn a_window_that_told_everything_ends_without_a_summary() {
        let mut l = limiter(8);
        let t0 = Instant::now();
        for _ in 0..3 {
            assert_eq!(l.refused("radio", "x", t0).0, Verdict::Show);
        }
        assert_eq!(l.next_due(), None);
        assert!(l.due(t0 + WINDOW).is_empty());
    }

    #[test]
    fn a_refusal_after_the_window_tells_the_old_count_and_opens_a_new_window() {
        let mut l = limiter(8);
        let t0 = Instant::now();
        for _ in 0..5 {
            l.refused("127.0.0.1", "old", t0);
        }
        let (verdict, due) = l.refused("127.0.0.1", "new", t0 + WINDOW);
        assert_eq!(verdict, Verdict::Show);
        assert_eq!(due.len(), 1);
        assert_eq!(due[0].count, 2);
        assert_eq!(
            due[0].line(),
            "2 more refused from 127.0.0.1 in the last 10 s (last: old)"
        );
    }

    #[test]
    fn a_tcp_peer_is_counted_by_address_not_by_port() {
        assert_eq!(peer_address("127.0.0.1:40001"), "127.0.0.1");
        assert_eq!(peer_address("[::1]:40001"), "::1");
        assert_eq!(peer_address("serial /dev/ttyS1"), "serial /dev/ttyS1");
        let mut l = limiter(8);
        let t0 = Instant::now();
        let shown = (40_000..40_010)
            .filter(|port| {
                let peer = peer_address(&format!("127.0.0.1:{port}"));
                l.refused(&peer, "x", t0).0 == Verdict::Show
            })
            .count();
        assert_eq!(shown, 3);
        assert_eq!(l.tracked(), 1);
    }

    #[test]
    fn a_full_table_evicts_the_oldest_address_and_tells_its_count() {
        let mut l = limiter(4);
        let t0 = Instant::now();
        for (i, peer) in ["a", "b", "c", "d"].into_iter().enumerate() {
            for _ in 0..4 {
                l.refused(peer, "x", t0 + Duration::from_millis(i as u64));
            }
        }
        assert_eq!(l.tracked(), 4);
        let (verdict, due) = l.refused("e", "x", t0 + Duration::from_millis(5));
        assert_eq!(verdict, Verdict::Show);
        assert_eq!(l.tracked(), 4);
        assert_eq!(due.len(), 1);
        assert_eq!((due[0].peer.as_str(), due[0].count), ("a", 1));
        // A thousand new addresses later the table is still its size.
        for i in 0..1000 {
            l.refused(&format!("p{i}"), "x", t0 + Duration::from_millis(6));
        }
        assert_eq!(l.tracked(), 4);
    }

    #[test]
    fn a_full_table_first_clears_windows_that_are_over() {
        let mut l = limiter(2);
        let t0 = Instant::now();
        for _ in 0..4 {
            l.refused("a", "x", t0);
        }
        l.refused("b", "x", t0 + Duration::from_secs(9));
        let (_, due) = l.refused("c", "x", t0 + WINDOW);
        // "a"'s window is over, so "b" (younger) stays.
        assert_eq!(due.len(), 1);
        assert_eq!(due[0].peer, "a");
        assert_eq!(l.tracked(), 2);
        assert_eq!(l.drain().len(), 0);
        assert_eq!(l.tracked(), 0);
    }

    /// Everything a tracing subscriber printed, as a terminal would show it.
    #[derive(Clone, Default)]
    struct Terminal(Arc<Mutex<Vec<u8>>>);

    impl std::io::Write for Terminal {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// Defect 11: 20,000 refused connections in 13 s wrote 40,000 terminal lines and
    /// grew the mission log from 0.7 to 8.4 MB.
    #[tokio::test(start_paused = true)]
    async fn a_flood_of_bad_connections_is_told_a_bounded_number_of_times_and_summed_up() {
        use crate::link::LinkServer;
        use crate::mission::Mission;
        use tokio::io::AsyncWriteExt;

        const FLOOD: u64 = 3_000;
        let shown = u64::from(REFUSALS_SHOWN_PER_WINDOW);
        let dir = std::env::temp_dir().join(format!("refusal-flood-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("mission.mcap");
        let (log, writer) = MissionLog::create(&path).unwrap();
        let terminal = Terminal::default();
        let printer = terminal.clone();
        let subscriber = tracing_subscriber::fmt()
            .with_ansi(false)
            .with_writer(move || printer.clone())
            .finish();
        let _printing = tracing::subscriber::set_default(subscriber);

        let mission = Mission::loopback(
            crate::planner::builtin::scenario("thesis-base").unwrap(),
            1.0,
        );
        // Room for every refusal, so a server that told each one fails the counts
        // below instead of blocking on a full channel.
        let (tx, mut rx) = mpsc::channel(FLOOD as usize + 16);
        let server = LinkServer::new(&mission, tx, log);
        let mut links = Vec::new();
        // Every connection from one address, each from its own port; one from another
        // address is told on its own.
        let peers = (0..FLOOD)
            .map(|i| format!("127.0.0.1:{}", 20_000 + i))
            .chain(["127.0.0.2:40000".to_string()]);
        for peer in peers {
            let (mut client, base) = tokio::io::duplex(64);
            let s = Arc::clone(&server);
            links.push(tokio::spawn(async move { s.handle(base, peer).await }));
            client.write_all(b"GET / HTTP/1.0\r\n\r\n").await.unwrap();
        }
        for link in links {
            link.await.unwrap();
        }
        let mut told = Vec::new();
        while let Ok(event) = rx.try_recv() {
            let LinkEvent::Refused { peer, reason } = event else {
                panic!("only refusals expected, got {event:?}")
            };
            told.push((peer, reason));
        }
        assert_eq!(told.len() as u64, shown + 1, "{told:?}");
        assert!(
            told.iter()
                .all(|(_, r)| r.contains("neither a binary frame"))
        );
        assert_eq!(
            told.iter().filter(|(p, _)| p == "127.0.0.2:40000").count(),
            1
        );

        // The window ends: one line says how many were not told.
        let summary = tokio::time::timeout(REFUSAL_WINDOW * 2, rx.recv())
            .await
            .expect("a summary when the window ends")
            .expect("the server is running");
        let LinkEvent::Refused { peer, reason } = summary else {
            panic!("a summary expected, got {summary:?}")
        };
        assert_eq!(peer, "127.0.0.1");
        let want = format!(
            "{} more refused from 127.0.0.1 in the last 10 s",
            FLOOD - shown
        );
        assert!(reason.starts_with(&want), "{reason}");
        tokio::time::sleep(REFUSAL_WINDOW * 3).await;
        assert!(rx.try_recv().is_err(), "nothing more after the summary");

        server.shutdown(Duration::from_secs(1)).await;
        drop(rx);
        writer.finish().unwrap();
        let logged = crate::mission_log::summarize_file(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        let kinds: Vec<&str> = logged
            .events
            .iter()
            .filter_map(|(_, e)| e.get("kind").and_then(|k| k.as_str()))
            .collect();
        assert_eq!(
            kinds.iter().filter(|k| **k == "link_refused").count() as u64,
            shown + 1
        );
        assert_eq!(
            kinds
                .iter()
                .filter(|k| **k == "link_refusals_summarised")
                .count(),
            1
        );
        let summed = logged
            .events
            .iter()
            .find_map(|(_, e)| e.get("count").and_then(serde_json::Value::as_u64));
        assert_eq!(summed, Some(FLOOD - shown));

        let printed = String::from_utf8(terminal.0.lock().unwrap().clone()).unwrap();
        let lines = printed.lines().filter(|l| l.contains("refused")).count() as u64;
        assert_eq!(lines, shown + 2, "{printed}");
    }
}
