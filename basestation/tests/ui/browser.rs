//! The pages in headless Chromium over WebDriver, against a running `basestation demo`:
//! agents move on the map, the panel's Yes completes an approval, its Help brings an
//! emergency re-plan and a rescuer, and a stopped server shows as a lost connection.
//! Screenshots go to `CARGO_TARGET_TMPDIR/screenshots/`, so a test run leaves the
//! tree as it was; `ROVER_UPDATE_SCREENSHOTS=1` writes them over the ones in `docs/`.
//!
//! Needs Debian's `chromium` and `chromium-driver` (`/usr/bin/chromium`,
//! `/usr/bin/chromedriver`). Without them the test fails, unless
//! `ROVER_SKIP_BROWSER_TESTS=1` says to skip it.

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use fantoccini::{Client, ClientBuilder};
use serde_json::{Value, json};

/// Ends a child process when dropped, so a failing test leaves nothing running.
struct Reaped(Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn find_program(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// The browser and its driver, or `None` when the test is told to skip without them.
fn browser_programs() -> Option<(PathBuf, PathBuf)> {
    let found = (find_program("chromium"), find_program("chromedriver"));
    if let (Some(c), Some(d)) = found {
        return Some((c, d));
    }
    let skip = std::env::var("ROVER_SKIP_BROWSER_TESTS").is_ok_and(|v| v == "1");
    let message = "BROWSER TEST: chromium and chromedriver are needed (Debian: apt-get install \
                   chromium chromium-driver)";
    if skip {
        eprintln!("\n*** {message}; SKIPPED because ROVER_SKIP_BROWSER_TESTS=1 ***\n");
        return None;
    }
    panic!("\n*** {message}; set ROVER_SKIP_BROWSER_TESTS=1 to skip this test ***\n");
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// Starts the demo with its UI on a free port; returns it and its printed lines.
fn start_demo() -> (Reaped, mpsc::Receiver<String>) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_basestation"))
        .args([
            "demo",
            "--sim-only",
            "--ui",
            "127.0.0.1:0",
            "--speedup",
            "2",
            "--emergency-at",
            "none",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("the basestation binary runs");
    let stdout = child.stdout.take().expect("stdout");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    (Reaped(child), rx)
}

fn line_with(lines: &mpsc::Receiver<String>, prefix: &str) -> String {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let line = lines
            .recv_timeout(left)
            .unwrap_or_else(|_| panic!("the demo printed no line starting {prefix:?}"));
        if let Some(rest) = line.strip_prefix(prefix) {
            return rest.trim().to_string();
        }
    }
}

async fn session(driver: &str, chromium: &Path, phone: bool) -> Client {
    let profile = std::env::temp_dir().join(format!("ui-chromium-{}-{phone}", std::process::id()));
    let _ = std::fs::remove_dir_all(&profile);
    let mut args = vec![
        "--headless".to_string(),
        "--no-sandbox".into(),
        "--disable-gpu".into(),
        "--disable-quic".into(),
        "--no-first-run".into(),
        "--disable-background-networking".into(),
        "--disable-component-update".into(),
        "--disable-sync".into(),
        format!("--user-data-dir={}", profile.display()),
    ];
    let mut options = json!({"binary": chromium, "args": []});
    if phone {
        options["mobileEmulation"] =
            json!({"deviceMetrics": {"width": 390, "height": 844, "pixelRatio": 1.0}});
    } else {
        args.push("--window-size=1400,1500".into());
    }
    options["args"] = json!(args);
    let mut caps = serde_json::Map::new();
    caps.insert("goog:chromeOptions".into(), options);
    ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(driver)
        .await
        .expect("a Chromium session")
}

/// Polls `script` (which returns a value) until it is truthy; returns it.
async fn until(c: &Client, secs: u64, what: &str, script: &str) -> Value {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        let v = c.execute(script, vec![]).await.expect("the script runs");
        let truthy = !matches!(&v, Value::Null | Value::Bool(false))
            && v.as_str() != Some("")
            && v.as_array().is_none_or(|a| !a.is_empty());
        if truthy {
            return v;
        }
        assert!(
            Instant::now() < deadline,
            "no {what} within {secs} s (last: {v})"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Where the screenshots go: `docs/` when asked to update them, else scratch space.
fn screenshots() -> PathBuf {
    if std::env::var_os("ROVER_UPDATE_SCREENSHOTS").is_some_and(|v| v == "1") {
        return Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs");
    }
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("screenshots");
    std::fs::create_dir_all(&dir).expect("a folder for the screenshots");
    dir
}

async fn screenshot(c: &Client, name: &str) {
    let png = c.screenshot().await.expect("a screenshot");
    assert!(png.starts_with(b"\x89PNG"), "a PNG");
    let path = screenshots().join(name);
    std::fs::write(&path, png).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

const AGENT_POSES: &str = "return [...document.querySelectorAll('#map .agent')]\
    .map(g => [g.id, g.dataset.x, g.dataset.y]);";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_pages_work_in_a_real_browser_against_a_running_demo() {
    let Some((chromium, chromedriver)) = browser_programs() else {
        return;
    };
    let started = Instant::now();
    let (mut demo, lines) = start_demo();
    let ui = line_with(&lines, "UI:");
    let panel = line_with(&lines, "astronaut panel (astronaut0):");
    assert!(
        ui.starts_with("http://127.0.0.1:") && ui.ends_with('/'),
        "{ui}"
    );
    assert!(panel.contains("/astronaut/astronaut0?token="), "{panel}");
    let port = free_port();
    let _driver = Reaped(
        Command::new(&chromedriver)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromedriver runs"),
    );
    let driver = format!("http://127.0.0.1:{port}");
    let deadline = Instant::now() + Duration::from_secs(15);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < deadline, "chromedriver did not listen");
        std::thread::sleep(Duration::from_millis(100));
    }
    let view = session(&driver, &chromium, false).await;
    let phone = session(&driver, &chromium, true).await;

    // The mission view: agents on the map, and they move.
    view.goto(&ui).await.expect("the mission view loads");
    until(
        &view,
        15,
        "agents on the map",
        "return document.querySelectorAll('#map .agent').length === 4;",
    )
    .await;
    until(
        &view,
        15,
        "a plan",
        "return !!document.querySelector('#map .planned');",
    )
    .await;
    let before = view.execute(AGENT_POSES, vec![]).await.expect("poses");
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let after = view.execute(AGENT_POSES, vec![]).await.expect("poses");
    assert_ne!(
        before, after,
        "two pictures of the map a moment apart differ"
    );

    // The panel on a phone, then its approval dialog: Yes completes the task.
    phone.goto(&panel).await.expect("the panel loads");
    until(
        &phone,
        15,
        "planned actions",
        "return document.querySelectorAll('#actions li .t').length > 0;",
    )
    .await;
    let task = until(
        &phone,
        25,
        "an approval dialog with a picture",
        "const d = document.getElementById('approval'); const img = document.getElementById('approval-image');\
         return !d.classList.contains('hidden') && img.complete && img.naturalWidth > 0\
           && document.getElementById('approval-title').textContent.split(' ')[1];",
    )
    .await;
    let task = task.as_str().expect("a task id").to_string();
    screenshot(&phone, "ui-astronaut-approval.png").await;
    phone
        .find(fantoccini::Locator::Id("approve-yes"))
        .await
        .expect("the Yes button")
        .click()
        .await
        .expect("clicked");
    until(
        &view,
        10,
        "the approved task done",
        &format!("const t = document.getElementById('task-{task}'); return t && t.dataset.status === 'done';"),
    )
    .await;
    until(
        &view,
        5,
        "the answer in the event log",
        &format!("return [...document.querySelectorAll('#events li')].some(li => li.textContent.includes('{task} approved'));"),
    )
    .await;

    // Help: an emergency re-plan in the log, and a rescuer heading to the astronaut.
    // Pressed while the astronaut walks away from every rover, so the rescue takes a
    // while to watch.
    until(
        &phone,
        5,
        "the dialog closed",
        "return document.getElementById('approval').classList.contains('hidden');",
    )
    .await;
    screenshot(&phone, "ui-astronaut-phone.png").await;
    until(
        &phone,
        20,
        "the astronaut walking away from the rovers",
        "const v = window.panelView(); if (!v) return false;\
         const me = v.agents.find(a => a.id === 'astronaut0');\
         return me.state === 'moving' && v.agents.filter(a => a.kind === 'rover' && a.life_support)\
           .every(a => Math.hypot(a.position[0] - me.position[0], a.position[1] - me.position[1]) > 6);",
    )
    .await;
    phone
        .find(fantoccini::Locator::Id("help"))
        .await
        .expect("the Help button")
        .click()
        .await
        .expect("clicked");
    until(
        &view,
        10,
        "an emergency re-plan in the event log",
        "const t = [...document.querySelectorAll('#events li')].map(li => li.textContent);\
         return t.some(s => s.includes('astronaut0 calls for EMERGENCY help'))\
           && t.some(s => s.includes('re-planning: emergency'))\
           && t.some(s => s.includes('plan (emergency)'));",
    )
    .await;
    let rescuer = until(
        &view,
        10,
        "a rescuer heading to the astronaut",
        "const r = [...document.querySelectorAll('#agents tbody tr')]\
           .find(tr => tr.dataset.state === 'rescuing' && tr.textContent.includes('rescue astronaut0'));\
         return r && r.id.replace('row-', '');",
    )
    .await;
    let rescuer = rescuer.as_str().expect("an agent id").to_string();
    until(
        &phone,
        5,
        "the panel naming its rescuer",
        &format!(
            "const s = document.getElementById('state').textContent;\
             return s.includes('{rescuer} is on its way') || s.includes('Help is with you');"
        ),
    )
    .await;
    screenshot(&view, "ui-mission.png").await;
    screenshot(&phone, "ui-astronaut-emergency.png").await;

    // A stopped server: the page says the connection is lost instead of looking live.
    until(
        &view,
        1,
        "no banner while live",
        "return document.getElementById('link-banner').classList.contains('hidden');",
    )
    .await;
    let _ = demo.0.kill();
    let _ = demo.0.wait();
    until(
        &view,
        10,
        "the lost-connection banner",
        "const b = document.getElementById('link-banner');\
         return !b.classList.contains('hidden') && document.body.classList.contains('stale')\
           && b.textContent.includes('lost');",
    )
    .await;
    until(
        &phone,
        10,
        "the banner on the panel",
        "return !document.getElementById('link-banner').classList.contains('hidden');",
    )
    .await;
    screenshot(&view, "ui-connection-lost.png").await;
    let _ = view.close().await;
    let _ = phone.close().await;
    eprintln!("browser test took {:.1} s", started.elapsed().as_secs_f64());
}
