//! hal-sim on ptys in a directory of its own, removed when the test ends, and the
//! example sim config pointed at it: what the navigation tests start from.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};

use hal_sim::{Simulator, StartOptions, World};
use rover_fw::config::{CameraBackend, Config};

/// The example config for hal-sim, with the device paths relative to its directory.
pub const SIM_CONFIG: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../rover-fw/examples/sim.toml"
));

/// A running simulator and its directory.
pub struct Rig {
    pub sim: Simulator,
    pub dir: PathBuf,
}

impl Drop for Rig {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Starts hal-sim on `world` with noise `seed` in a fresh directory named after
/// `name`.
pub fn start(name: &str, world: World, seed: u64) -> Rig {
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("{name}-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("test directory can be created");
    let sim = Simulator::start(StartOptions {
        dir: dir.clone(),
        world,
        seed,
    })
    .expect("simulator starts");
    Rig { sim, dir }
}

impl Rig {
    /// The example sim config with its devices in this rig's directory.
    pub fn config(&self) -> Config {
        let mut config = Config::parse(SIM_CONFIG).expect("the example sim config is valid");
        config.relocate_devices(&self.dir);
        config
    }

    /// [`Rig::config`] with the cameras served by hal-sim's control socket.
    pub fn config_with_cameras(&self) -> Config {
        let mut config = self.config();
        config.camera.backend = CameraBackend::Sim;
        config.camera.path = self.dir.join("control.sock");
        config
    }
}
