//! hal-sim's cameras: `camera left|right PATH` on its control socket renders the
//! camera's frame from the true pose (and the pan-tilt servos' true positions) and
//! writes it to PATH as a PPM (hal-sim CONTROL.md); this backend asks for it, reads
//! the file back (size-bounded) and removes it.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use super::{Camera, CameraError, Frame, MAX_SIDE};
use crate::config::agent::CameraSide;

/// Largest frame file read: a PPM of the largest frame side squared.
const MAX_FILE_BYTES: u64 = 64 + 3 * (MAX_SIDE as u64) * (MAX_SIDE as u64);
/// Longest answer line read from the control socket.
const MAX_ANSWER_BYTES: u64 = 4096;

/// One of hal-sim's cameras.
#[derive(Debug, Clone)]
pub struct SimCamera {
    socket: PathBuf,
    side: CameraSide,
    timeout: Duration,
    scratch: PathBuf,
}

impl SimCamera {
    /// The camera on `side`, asked through the control socket at `socket`.
    pub fn new(socket: PathBuf, side: CameraSide, timeout: Duration) -> Self {
        Self {
            socket,
            side,
            timeout,
            scratch: std::env::temp_dir(),
        }
    }

    fn unreachable(&self, reason: impl std::fmt::Display) -> CameraError {
        CameraError::Unreachable {
            path: self.socket.display().to_string(),
            reason: reason.to_string(),
        }
    }

    /// Asks for a frame to be written to `file`.
    fn request(&self, file: &Path) -> Result<(), CameraError> {
        let side = match self.side {
            CameraSide::Left => "left",
            CameraSide::Right => "right",
        };
        let mut stream = UnixStream::connect(&self.socket)
            .map_err(|e| self.unreachable(format!("{e} - is hal-sim running?")))?;
        stream
            .set_read_timeout(Some(self.timeout))
            .and_then(|()| stream.set_write_timeout(Some(self.timeout)))
            .map_err(|e| self.unreachable(e))?;
        writeln!(stream, "camera {side} {}", file.display()).map_err(|e| self.unreachable(e))?;
        let mut answer = String::new();
        BufReader::new(Read::take(stream, MAX_ANSWER_BYTES))
            .read_line(&mut answer)
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut => {
                    CameraError::Timeout(self.timeout.as_millis() as u32)
                }
                _ => self.unreachable(e),
            })?;
        let answer: serde_json::Value = serde_json::from_str(answer.trim())
            .map_err(|e| CameraError::BadFrame(format!("control socket answer: {e}")))?;
        if let Some(error) = answer.get("error") {
            return Err(CameraError::BadFrame(format!("hal-sim says {error}")));
        }
        Ok(())
    }
}

impl Camera for SimCamera {
    fn capture(&mut self) -> Result<Frame, CameraError> {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let file = self
            .scratch
            .join(format!("rover-fw-camera-{}-{n}.ppm", std::process::id()));
        let result = self.request(&file).and_then(|()| read_frame(&file));
        let _ = std::fs::remove_file(&file);
        result
    }
}

fn read_frame(file: &Path) -> Result<Frame, CameraError> {
    let bad = |e: std::io::Error| CameraError::BadFrame(format!("{}: {e}", file.display()));
    let mut bytes = Vec::new();
    std::fs::File::open(file)
        .map_err(bad)?
        .take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(bad)?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(CameraError::BadFrame(format!(
            "{} is larger than any frame",
            file.display()
        )));
    }
    Frame::from_ppm(&bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::net::UnixListener;

    #[test]
    fn a_frame_is_asked_for_read_back_and_the_file_removed() {
        let dir = std::env::temp_dir().join(format!("sim-camera-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let socket = dir.join("control.sock");
        let _ = std::fs::remove_file(&socket);
        let listener = UnixListener::bind(&socket).expect("bind");
        let server = std::thread::spawn(move || {
            let (stream, _) = listener.accept().expect("accept");
            let mut line = String::new();
            BufReader::new(stream.try_clone().expect("clone"))
                .read_line(&mut line)
                .expect("request");
            let path = line
                .trim()
                .strip_prefix("camera right ")
                .expect("right camera");
            let frame = Frame::new(2, 1, vec![1, 2, 3, 4, 5, 6]).expect("frame");
            std::fs::write(path, frame.to_ppm()).expect("write frame");
            let mut stream = stream;
            writeln!(stream, "{{\"path\":\"{path}\",\"width\":2,\"height\":1}}").expect("answer");
            path.to_owned()
        });
        let mut camera = SimCamera::new(socket, CameraSide::Right, Duration::from_secs(2));
        let frame = camera.capture().expect("captured");
        assert_eq!(frame.rgb, vec![1, 2, 3, 4, 5, 6]);
        let written = server.join().expect("server");
        assert!(!Path::new(&written).exists(), "the frame file is removed");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn no_simulator_is_a_clear_error() {
        let mut camera = SimCamera::new(
            PathBuf::from("/nonexistent/control.sock"),
            CameraSide::Left,
            Duration::from_millis(100),
        );
        let err = camera.capture().expect_err("no socket");
        assert!(err.to_string().contains("hal-sim running"), "{err}");
    }
}
