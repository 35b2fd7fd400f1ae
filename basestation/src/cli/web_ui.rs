//! The `--ui` side of `run` and `demo`: bind the web UI before the mission starts
//! (a busy port is an error naming the flag), print where it is, serve the mission's
//! observers, and keep the final state on screen until Ctrl-C.

use std::net::SocketAddr;

use basestation::demo::DemoOptions;
use basestation::demo::DemoSummary;
use basestation::executive::Observers;
use basestation::mission::Mission;
use basestation::ui::{self, PanelAuth, UiArgs, UiContext, UiListener};

/// The web UI of `run`, bound and waiting for the mission's observers.
pub(super) struct RunUi {
    listener: UiListener,
    ctx: (basestation::Scenario, f64, PanelAuth),
}

impl RunUi {
    /// Binds the UI `args` and the mission file ask for (default 127.0.0.1:8080)
    /// and prints its addresses; `None` with `--ui off`.
    pub(super) async fn bind(mission: &Mission, args: &UiArgs) -> anyhow::Result<Option<Self>> {
        let Some(addr) = args.resolve(mission.ui, true) else {
            return Ok(None);
        };
        let keys = ui::astronaut_keys(mission)?;
        let listener = UiListener::bind(addr).await?;
        for line in ui::addresses(listener.local_addr(), &mission.scenario, &keys) {
            println!("{line}");
        }
        let auth = PanelAuth::new(&mission.scenario, &keys);
        Ok(Some(Self {
            listener,
            ctx: (mission.scenario.clone(), mission.speedup, auth),
        }))
    }

    /// The address bound.
    pub(super) fn addr(&self) -> SocketAddr {
        self.listener.local_addr()
    }

    /// Serves `observers` until the process ends.
    pub(super) fn serve(self, observers: Observers) {
        let (scenario, speedup, auth) = self.ctx;
        let ctx = UiContext {
            scenario,
            speedup,
            auth,
            observers,
        };
        self.listener.serve(ctx, std::future::pending());
    }
}

/// The demo with its web UI on `addr`; the addresses go to stdout before the mission
/// starts (stderr with `--json`, whose stdout is the summary). Returns the summary
/// and the address bound.
pub(super) async fn demo(
    opts: &DemoOptions,
    addr: SocketAddr,
    json: bool,
    out: impl FnMut(&str),
) -> anyhow::Result<(DemoSummary, SocketAddr)> {
    let listener = UiListener::bind(addr).await?;
    let bound = listener.local_addr();
    let announce = |lines: &[String]| {
        for line in lines {
            if json {
                eprintln!("{line}");
            } else {
                println!("{line}");
            }
        }
    };
    let summary = ui::demo_with_ui(opts, listener, std::future::pending(), announce, out).await?;
    Ok((summary, bound))
}

/// Says the UI stays up, then waits for Ctrl-C (or SIGTERM).
pub(super) async fn hold(addr: SocketAddr) {
    let signal = super::mission::interrupted();
    println!(
        "mission over: the UI at http://{addr}/ keeps showing its final state - press Ctrl-C to exit"
    );
    signal.await;
}
