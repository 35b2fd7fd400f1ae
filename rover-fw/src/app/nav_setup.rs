//! Builds the navigation loop of a config for the commands that drive with it
//! (`run`, `navigate`): the obstacle model, both cameras, the pan-tilt servos on
//! the servo line, and the loop's thread on the stack's shared state.

use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;

use crate::agent::camera::Camera;
use crate::agent::camera::sim::SimCamera;
use crate::config::Config;
use crate::config::agent::{CameraBackend, CameraSide};
use crate::drivers::serial::{SerialError, SerialPort, StdDelay};
use crate::drivers::sv203::ServoPosition;
use crate::navigation::{CameraEyes, LoopParts, NavLoop, Navigator, PanTiltServos, settings_of};
use crate::perception::model::ObstacleModel;
use crate::runtime::clock::Clock;
use crate::runtime::servo_writer::ServoHandle;
use crate::runtime::shared::Shared;

/// The pan and tilt servos on the servo line's writer.
struct LinePanTilt {
    line: ServoHandle<SerialPort, StdDelay>,
    pan: (crate::drivers::sv203::ServoAddress, ServoPosition),
    tilt: (crate::drivers::sv203::ServoAddress, ServoPosition),
}

impl PanTiltServos for LinePanTilt {
    fn point_for_navigation(&mut self) -> Result<(), String> {
        let (pan, tilt) = (self.pan, self.tilt);
        self.line
            .set_targets(|s| {
                s.set_target::<SerialError>(pan.0, pan.1)?;
                s.set_target::<SerialError>(tilt.0, tilt.1)
            })
            .map_err(|e| e.to_string())
    }
}

/// The obstacle model `[navigation] model` names, or the built-in one.
pub fn obstacle_model(config: &Config) -> anyhow::Result<ObstacleModel> {
    match &config.navigation.model {
        Some(path) => ObstacleModel::load(path)
            .with_context(|| format!("navigation.model {}", path.display())),
        None => Ok(ObstacleModel::builtin()),
    }
}

/// Both cameras of the pair, as `[camera]` (and, for V4L2, the right camera's
/// `navigation.cameras.right_path`) names them; `None` when the config has none.
pub fn stereo_cameras(config: &Config) -> anyhow::Result<Option<[Box<dyn Camera>; 2]>> {
    let c = &config.camera;
    let timeout = Duration::from_millis(u64::from(c.timeout_ms));
    match c.backend {
        CameraBackend::None => Ok(None),
        CameraBackend::Sim => {
            let side =
                |side| Box::new(SimCamera::new(c.path.clone(), side, timeout)) as Box<dyn Camera>;
            Ok(Some([side(CameraSide::Left), side(CameraSide::Right)]))
        }
        CameraBackend::V4l2 => v4l2_pair(config, timeout),
    }
}

#[cfg(feature = "v4l2")]
fn v4l2_pair(config: &Config, timeout: Duration) -> anyhow::Result<Option<[Box<dyn Camera>; 2]>> {
    use crate::agent::camera::v4l2::V4l2Camera;
    use std::path::Path;
    let c = &config.camera;
    let Some(right) = &config.navigation.cameras.right_path else {
        anyhow::bail!(
            "navigation needs both cameras: set navigation.cameras.right_path to the right \
             camera's device (camera.path is the left one), or navigation.enabled = false"
        );
    };
    let open = |path: &Path| -> Box<dyn Camera> {
        Box::new(V4l2Camera::new(path.to_owned(), c.width, c.height, timeout))
    };
    Ok(Some([open(&c.path), open(right)]))
}

#[cfg(not(feature = "v4l2"))]
fn v4l2_pair(_: &Config, _: Duration) -> anyhow::Result<Option<[Box<dyn Camera>; 2]>> {
    anyhow::bail!("camera.backend = \"v4l2\" needs a rover-fw built with --features v4l2")
}

/// Starts the navigation loop of `config` on `shared`, the pan-tilt servos on
/// `line`; `None` when navigation is off or the rover has no cameras.
pub fn start_nav_loop(
    config: &Config,
    shared: Arc<Shared>,
    line: ServoHandle<SerialPort, StdDelay>,
    clock: Arc<dyn Clock>,
) -> anyhow::Result<Option<NavLoop>> {
    if !config.navigation.enabled {
        return Ok(None);
    }
    let Some([left, right]) = stereo_cameras(config)? else {
        return Ok(None);
    };
    let model = obstacle_model(config)?;
    let detector = model.detector().context("the obstacle model's cell size")?;
    let mut settings = settings_of(config);
    settings.map.obstacle_threshold = model.threshold;
    let navigator = Navigator::new(settings).context("the navigation map")?;
    let size = (config.camera.width, config.camera.height);
    let servo = |key: &str, at: [u8; 2], position: u8| {
        crate::config::devices::servo_address(at)
            .with_context(|| format!("sv203.servos.{key} is not a servo"))
            .map(|address| (address, ServoPosition(position)))
    };
    let n = &config.navigation;
    let servos = LinePanTilt {
        line,
        pan: servo("camera_pan", config.sv203.servos.camera_pan, n.pan_position)?,
        tilt: servo(
            "camera_tilt",
            config.sv203.servos.camera_tilt,
            n.tilt_position,
        )?,
    };
    let parts = LoopParts {
        navigator,
        eyes: Box::new(CameraEyes::new(left, right, detector, size)),
        servos: Some(Box::new(servos)),
        rate_hz: n.rate_hz,
    };
    let nav_loop =
        NavLoop::start(parts, shared, clock).context("cannot start the navigation loop")?;
    tracing::info!(rate_hz = n.rate_hz, "navigation loop running");
    Ok(Some(nav_loop))
}
