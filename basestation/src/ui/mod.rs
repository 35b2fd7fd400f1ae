//! The web UI (thesis 4.3 and 7.1): a live mission view and the astronaut's panel,
//! served by `basestation run` and `basestation demo` on `--ui ADDR`.
//!
//! - [`server`]: the axum server: pages, `GET /api/snapshot`, the pictures of pending
//!   approvals, `POST /api/astronaut/NAME/command`.
//! - `ws`: the WebSocket `GET /api/events` (snapshots, events, heartbeats).
//! - [`view`]: the JSON the pages draw; [`history`]: paths, steps and energy so far.
//! - [`panel`]: the astronaut's commands and their tokens.
//! - [`image`]: the rover's picture in a form a browser shows.
//! - `assets`: the pages, hand-written HTML, CSS and JavaScript compiled into the
//!   binary (no build step, nothing fetched from elsewhere).
//!
//! The README's "Web UI" section documents the endpoints.

mod assets;
pub mod history;
pub mod image;
pub mod panel;
pub mod server;
pub mod view;
mod ws;

use std::net::{Ipv4Addr, SocketAddr};
use std::str::FromStr;

use rand::Rng;

pub use panel::{PanelAuth, panel_token};
pub use server::{UiContext, UiListener};

use crate::demo::{self, DemoError, DemoOptions};
use crate::mission::Mission;
use crate::planner::scenario::{AgentKind, Scenario};

/// Where the UI listens unless told otherwise.
pub const DEFAULT_ADDR: SocketAddr =
    SocketAddr::new(std::net::IpAddr::V4(Ipv4Addr::LOCALHOST), 8080);

/// Mission seconds a simulated astronaut of the demo waits before it answers an
/// approval itself, so a person has time to answer on the panel first.
pub const PANEL_ANSWER_DELAY_S: f64 = 30.0;

/// `--ui ADDR|off`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UiAddr {
    /// No UI.
    Off,
    /// Serve here.
    At(SocketAddr),
}

impl FromStr for UiAddr {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.eq_ignore_ascii_case("off") {
            return Ok(Self::Off);
        }
        s.parse()
            .map(Self::At)
            .map_err(|_| format!("\"{s}\" is not an address such as 127.0.0.1:8080, nor \"off\""))
    }
}

/// The UI flag of `run` and `demo`, flattened into each.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct UiArgs {
    /// Serve the web UI on ADDR (port 0: any free port), or `off` [default:
    /// 127.0.0.1:8080; `run` takes the mission file's `ui` first; `demo --json` is off]
    #[arg(long = "ui", value_name = "ADDR|off")]
    pub ui: Option<UiAddr>,
}

impl UiArgs {
    /// The address to serve on: the flag, else `configured`, else
    /// [`DEFAULT_ADDR`] (when `default_on`); `None` for no UI.
    pub fn resolve(&self, configured: Option<SocketAddr>, default_on: bool) -> Option<SocketAddr> {
        match self.ui {
            Some(UiAddr::Off) => None,
            Some(UiAddr::At(a)) => Some(a),
            None => configured.or(default_on.then_some(DEFAULT_ADDR)),
        }
    }
}

/// Why the UI could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum UiError {
    /// The address cannot be listened on.
    #[error(
        "--ui {addr}: cannot serve the web UI there: {source} - pick another address with --ui ADDR, or --ui off"
    )]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// What the OS said.
        source: std::io::Error,
    },
    /// An astronaut's key file cannot be read for its panel token.
    #[error("astronaut panel token: {0}")]
    Key(#[from] crate::mission::KeyFileError),
}

/// The lines that tell a person where the UI is: the mission view, then each
/// astronaut's panel (with its token when its link has a key).
pub fn addresses(
    addr: SocketAddr,
    scenario: &Scenario,
    keys: &[(String, [u8; 32])],
) -> Vec<String> {
    let mut lines = vec![format!("UI: http://{addr}/")];
    for a in scenario
        .agents
        .iter()
        .filter(|a| a.kind == AgentKind::Astronaut)
    {
        let token = keys
            .iter()
            .find(|(id, _)| *id == a.id)
            .map_or_else(String::new, |(_, k)| {
                format!("?token={}", panel_token(k, &a.id))
            });
        lines.push(format!(
            "astronaut panel ({0}): http://{addr}/astronaut/{0}{token}",
            a.id
        ));
    }
    lines
}

/// The astronauts' link keys of `mission`, read from their key files.
pub fn astronaut_keys(mission: &Mission) -> Result<Vec<(String, [u8; 32])>, UiError> {
    let mut keys = Vec::new();
    for a in mission
        .scenario
        .agents
        .iter()
        .filter(|a| a.kind == AgentKind::Astronaut)
    {
        if let Some(file) = mission.agent(&a.id).and_then(|l| l.key_file.as_ref()) {
            let k = crate::mission::load_key_bytes(file)?;
            keys.push((a.id.clone(), k));
        }
    }
    Ok(keys)
}

/// Gives every astronaut of `mission` a fresh random link key (its simulated agent
/// signs with it, and its panel then needs the token); returns the keys.
pub fn key_astronauts(mission: &mut Mission) -> Vec<(String, [u8; 32])> {
    let astronauts: Vec<String> = mission
        .scenario
        .agents
        .iter()
        .filter(|a| a.kind == AgentKind::Astronaut)
        .map(|a| a.id.clone())
        .collect();
    let mut rng = rand::rng();
    let mut keys = Vec::new();
    for link in mission
        .agents
        .iter_mut()
        .filter(|l| astronauts.contains(&l.id))
    {
        let mut k = [0u8; 32];
        rng.fill(&mut k);
        link.key = Some(protocol::Key::new(k));
        keys.push((link.id.clone(), k));
    }
    keys
}

/// The demo with its web UI on `listener`: the astronauts get keys (their panels
/// then need the printed tokens), the simulated astronauts leave approvals to the
/// panel for [`PANEL_ANSWER_DELAY_S`], `announce` gets the [`addresses`] before the
/// mission starts, progress goes to `out` as in [`demo::run_demo`], and the UI serves
/// until `stop_ui` completes, after the mission too.
pub async fn demo_with_ui(
    opts: &DemoOptions,
    listener: UiListener,
    stop_ui: impl std::future::Future<Output = ()> + Send + 'static,
    announce: impl FnOnce(&[String]),
    mut out: impl FnMut(&str),
) -> Result<demo::DemoSummary, DemoError> {
    let mut mission = demo::prepare_mission(opts, &mut out)?;
    let keys = key_astronauts(&mut mission);
    mission.sim.answer_delay_s = PANEL_ANSWER_DELAY_S;
    announce(&addresses(listener.local_addr(), &mission.scenario, &keys));
    let (scenario, speedup) = (mission.scenario.clone(), mission.speedup);
    let auth = PanelAuth::new(&mission.scenario, &keys);
    let serve = move |observers| {
        let ctx = UiContext {
            scenario,
            speedup,
            auth,
            observers,
        };
        listener.serve(ctx, stop_ui);
    };
    demo::run_demo_mission(opts, &mission, serve, out).await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ui_flag_takes_an_address_or_off_and_says_what_it_wanted() {
        assert_eq!("off".parse::<UiAddr>(), Ok(UiAddr::Off));
        assert_eq!("OFF".parse::<UiAddr>(), Ok(UiAddr::Off));
        assert_eq!(
            "127.0.0.1:0".parse::<UiAddr>(),
            Ok(UiAddr::At("127.0.0.1:0".parse().unwrap()))
        );
        let e = "8080".parse::<UiAddr>().unwrap_err();
        assert!(e.contains("127.0.0.1:8080") && e.contains("off"), "{e}");
    }

    #[test]
    fn the_flag_wins_over_the_mission_file_which_wins_over_the_default() {
        let file: SocketAddr = "0.0.0.0:9000".parse().unwrap();
        let none = UiArgs { ui: None };
        assert_eq!(none.resolve(Some(file), true), Some(file));
        assert_eq!(none.resolve(None, true), Some(DEFAULT_ADDR));
        assert_eq!(none.resolve(None, false), None);
        let off = UiArgs {
            ui: Some(UiAddr::Off),
        };
        assert_eq!(off.resolve(Some(file), true), None);
        let at = UiArgs {
            ui: Some(UiAddr::At("127.0.0.1:1".parse().unwrap())),
        };
        assert_eq!(
            at.resolve(Some(file), false),
            Some("127.0.0.1:1".parse().unwrap())
        );
    }

    #[tokio::test]
    async fn a_port_in_use_is_an_error_that_names_the_flag() {
        let taken = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = taken.local_addr().unwrap();
        let Err(e) = UiListener::bind(addr).await else {
            panic!("bound a port in use");
        };
        let text = e.to_string();
        assert!(text.starts_with(&format!("--ui {addr}")), "{text}");
        assert!(text.contains("--ui off"), "{text}");
    }

    #[test]
    fn the_addresses_carry_each_keyed_astronauts_token() {
        let mut m = Mission::loopback(
            crate::planner::builtin::scenario("thesis-base").unwrap(),
            1.0,
        );
        let keys = key_astronauts(&mut m);
        assert_eq!(keys.len(), 1);
        assert!(m.agent("astronaut0").and_then(|l| l.key.as_ref()).is_some());
        assert!(m.agent("rover1").and_then(|l| l.key.as_ref()).is_none());
        let addr: SocketAddr = "127.0.0.1:8080".parse().unwrap();
        let lines = addresses(addr, &m.scenario, &keys);
        assert_eq!(lines[0], "UI: http://127.0.0.1:8080/");
        let token = panel_token(&keys[0].1, "astronaut0");
        assert_eq!(
            lines[1],
            format!(
                "astronaut panel (astronaut0): http://127.0.0.1:8080/astronaut/astronaut0?token={token}"
            )
        );
    }
}
