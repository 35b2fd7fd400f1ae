//! The web UI end to end: the JSON API and the WebSocket against a real server on
//! loopback, the pages in headless Chromium against a running `basestation demo`, and
//! the Foxglove topics of the mission log read back.

mod api;
mod browser;
mod cli;
mod foxglove_log;

use std::net::SocketAddr;
use std::time::Duration;

use basestation::demo::DemoOptions;
use basestation::executive::MissionSummary;
use basestation::ui::{self, UiListener};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::oneshot;

/// One HTTP/1.1 request over a fresh connection; returns the status and the body.
pub async fn http(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> (u16, String) {
    let mut s = tokio::net::TcpStream::connect(addr).await.expect("connect");
    let mut req = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    req.push_str("\r\n");
    s.write_all(req.as_bytes()).await.expect("write");
    s.write_all(body).await.expect("write body");
    let mut raw = Vec::new();
    tokio::time::timeout(Duration::from_secs(10), s.read_to_end(&mut raw))
        .await
        .expect("a response within 10 s")
        .expect("read");
    let text = String::from_utf8_lossy(&raw).into_owned();
    let (head, rest) = text.split_once("\r\n\r\n").expect("a header block");
    let status: u16 = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .expect("a status code");
    let chunked = head
        .to_ascii_lowercase()
        .contains("transfer-encoding: chunked");
    (
        status,
        if chunked {
            dechunk(rest)
        } else {
            rest.to_string()
        },
    )
}

fn dechunk(mut s: &str) -> String {
    let mut out = String::new();
    while let Some((size, rest)) = s.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
        if n == 0 || rest.len() < n {
            break;
        }
        out.push_str(&rest[..n]);
        s = rest[n..].trim_start_matches("\r\n");
    }
    out
}

/// A demo with its web UI on a free loopback port, run in the background.
pub struct Demo {
    /// Where the UI is.
    pub addr: SocketAddr,
    /// The lines the demo printed for people: the UI, then each astronaut's panel.
    pub addresses: Vec<String>,
    stop: Option<oneshot::Sender<()>>,
    /// The mission, until it ends.
    pub mission: tokio::task::JoinHandle<MissionSummary>,
}

impl Demo {
    /// Starts the demo of `thesis-base` at `speedup`, no scripted emergency.
    pub async fn start(speedup: f64) -> Self {
        let listener = UiListener::bind("127.0.0.1:0".parse().expect("an address"))
            .await
            .expect("a free port");
        let addr = listener.local_addr();
        let (stop, stopped) = oneshot::channel::<()>();
        let (lines_tx, lines_rx) = oneshot::channel();
        let opts = DemoOptions {
            speedup,
            emergency_at_s: None,
            verbose: false,
            wall_limit: Duration::from_secs(120),
            ..DemoOptions::default()
        };
        let mission = tokio::spawn(async move {
            let stop_ui = async move {
                let _ = stopped.await;
            };
            let announce = |lines: &[String]| {
                let _ = lines_tx.send(lines.to_vec());
            };
            ui::demo_with_ui(&opts, listener, stop_ui, announce, |_| {})
                .await
                .expect("the demo runs")
                .mission
        });
        let addresses = lines_rx.await.expect("the addresses are announced");
        Self {
            addr,
            addresses,
            stop: Some(stop),
            mission,
        }
    }

    /// The token in astronaut0's panel address.
    pub fn token(&self) -> String {
        self.addresses
            .iter()
            .find_map(|l| l.split("?token=").nth(1))
            .expect("a panel address with a token")
            .to_string()
    }

    /// The current `/api/snapshot`, parsed.
    pub async fn snapshot(&self) -> serde_json::Value {
        let (status, body) = http(self.addr, "GET", "/api/snapshot", &[], b"").await;
        assert_eq!(status, 200, "{body}");
        serde_json::from_str(&body).expect("the snapshot is JSON")
    }

    /// Waits up to `secs` for `test` to hold of the snapshot.
    pub async fn wait_for(&self, secs: u64, what: &str, test: impl Fn(&serde_json::Value) -> bool) {
        let deadline = tokio::time::Instant::now() + Duration::from_secs(secs);
        loop {
            let s = self.snapshot().await;
            if test(&s) {
                return;
            }
            assert!(
                tokio::time::Instant::now() < deadline,
                "no {what} within {secs} s: {s}"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    /// Stops the UI server.
    pub fn stop_ui(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
    }
}
