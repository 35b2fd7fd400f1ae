//! The thesis's picture task (section 7.2: "1) tilt the camera pair to the
//! horizon, 2) take a picture, and 3) tilt the camera back to its default
//! configuration"); the image is sent by the agent, and the task is done once it
//! has gone out.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::camera::Camera;
use crate::drivers::sv203::ServoPosition;

/// The camera's tilt servo.
pub trait TiltServo: Send {
    /// Sets the tilt servo's target.
    fn tilt_to(&mut self, position: ServoPosition) -> Result<(), String>;
}

/// The routine's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PictureSettings {
    /// Tilt position that levels the pair with the horizon.
    pub horizon: ServoPosition,
    /// Tilt position of the default configuration.
    pub rest: ServoPosition,
    /// Time the servo is given to get to a position.
    pub settle: Duration,
    /// Each side of the image sent is divided by this.
    pub downscale: u32,
}

/// Why the routine failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PictureError {
    /// The tilt servo could not be moved.
    #[error("camera tilt: {0}")]
    Tilt(String),
    /// The camera gave no frame.
    #[error("{0}")]
    Camera(#[from] super::camera::CameraError),
    /// A Stop or a new command came first.
    #[error("cancelled before the picture was taken")]
    Cancelled,
}

/// The picture routine over a camera and its tilt servo.
pub struct PictureRoutine {
    camera: Box<dyn Camera>,
    tilt: Box<dyn TiltServo>,
    settings: PictureSettings,
}

impl PictureRoutine {
    /// The routine with `camera` on the pan-tilt unit moved by `tilt`.
    pub fn new(
        camera: Box<dyn Camera>,
        tilt: Box<dyn TiltServo>,
        settings: PictureSettings,
    ) -> Self {
        Self {
            camera,
            tilt,
            settings,
        }
    }

    /// Tilts to the horizon, captures, tilts back (whatever happened) and returns
    /// the picture as a PPM.
    pub fn run(&mut self, cancel: &AtomicBool) -> Result<Vec<u8>, PictureError> {
        tracing::info!(
            position = self.settings.horizon.0,
            "picture: tilting the cameras to the horizon"
        );
        let taken = self
            .tilt
            .tilt_to(self.settings.horizon)
            .map_err(PictureError::Tilt)
            .and_then(|()| wait(self.settings.settle, cancel))
            .and_then(|()| Ok(self.camera.capture()?));
        tracing::info!(
            position = self.settings.rest.0,
            "picture: tilting the cameras back"
        );
        let back = self
            .tilt
            .tilt_to(self.settings.rest)
            .map_err(PictureError::Tilt);
        let frame = taken?;
        back?;
        let frame = frame.downscaled(self.settings.downscale);
        tracing::info!(width = frame.width, height = frame.height, "picture: taken");
        Ok(frame.to_ppm())
    }
}

/// Waits `time`, or less when cancelled.
fn wait(time: Duration, cancel: &AtomicBool) -> Result<(), PictureError> {
    let end = Instant::now() + time;
    loop {
        if cancel.load(Ordering::Acquire) {
            return Err(PictureError::Cancelled);
        }
        let now = Instant::now();
        if now >= end {
            return Ok(());
        }
        std::thread::sleep((end - now).min(Duration::from_millis(20)));
    }
}

#[cfg(test)]
mod tests {
    use std::sync::{Arc, Mutex};

    use super::*;
    use crate::agent::camera::{CameraError, Frame};

    #[derive(Clone, Default)]
    struct Log(Arc<Mutex<Vec<String>>>);

    impl Log {
        fn push(&self, entry: String) {
            self.0.lock().unwrap().push(entry);
        }
        fn entries(&self) -> Vec<String> {
            self.0.lock().unwrap().clone()
        }
    }

    struct LoggedTilt(Log);

    impl TiltServo for LoggedTilt {
        fn tilt_to(&mut self, position: ServoPosition) -> Result<(), String> {
            self.0.push(format!("tilt {}", position.0));
            Ok(())
        }
    }

    struct LoggedCamera(Log, bool);

    impl Camera for LoggedCamera {
        fn capture(&mut self) -> Result<Frame, CameraError> {
            self.0.push("capture".into());
            if self.1 {
                Frame::new(4, 4, vec![9; 48])
            } else {
                Err(CameraError::Timeout(5))
            }
        }
    }

    fn routine(log: &Log, works: bool) -> PictureRoutine {
        PictureRoutine::new(
            Box::new(LoggedCamera(log.clone(), works)),
            Box::new(LoggedTilt(log.clone())),
            PictureSettings {
                horizon: ServoPosition(156),
                rest: ServoPosition(128),
                settle: Duration::from_millis(1),
                downscale: 2,
            },
        )
    }

    #[test]
    fn the_cameras_go_to_the_horizon_take_the_picture_and_come_back() {
        let log = Log::default();
        let ppm = routine(&log, true)
            .run(&AtomicBool::new(false))
            .expect("picture");
        assert_eq!(log.entries(), ["tilt 156", "capture", "tilt 128"]);
        assert_eq!(Frame::from_ppm(&ppm).expect("ppm").width, 2);
    }

    #[test]
    fn the_cameras_come_back_when_the_capture_fails_or_is_cancelled() {
        let log = Log::default();
        let err = routine(&log, false)
            .run(&AtomicBool::new(false))
            .expect_err("fails");
        assert!(err.to_string().contains("no frame"), "{err}");
        assert_eq!(log.entries(), ["tilt 156", "capture", "tilt 128"]);
        let log = Log::default();
        let err = routine(&log, true)
            .run(&AtomicBool::new(true))
            .expect_err("cancelled");
        assert_eq!(err, PictureError::Cancelled);
        assert_eq!(log.entries(), ["tilt 156", "tilt 128"]);
    }
}
