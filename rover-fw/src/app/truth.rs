//! Ground truth from the simulator's control socket, when driving on hal-sim: one
//! text line per request (`truth\n`), one JSON line per response.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Deserialize;

use crate::nav::pose::Pose;

/// Why the truth could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TruthError {
    /// The socket could not be reached or did not answer.
    #[error("cannot query ground truth on {path}: {source} - is the simulator running?")]
    Io {
        /// Socket path.
        path: PathBuf,
        /// The I/O failure.
        source: std::io::Error,
    },
    /// The answer was not the expected JSON.
    #[error("ground truth from {path} is not valid: {source}")]
    Parse {
        /// Socket path.
        path: PathBuf,
        /// The JSON failure.
        source: serde_json::Error,
    },
}

#[derive(Deserialize)]
struct TruthLine {
    x: f64,
    y: f64,
    heading: f64,
}

/// Asks the control socket at `path` for the rover's true pose.
pub fn query_truth(path: &Path, timeout: Duration) -> Result<Pose, TruthError> {
    let io = |source| TruthError::Io {
        path: path.to_owned(),
        source,
    };
    let mut stream = UnixStream::connect(path).map_err(io)?;
    stream.set_read_timeout(Some(timeout)).map_err(io)?;
    stream.set_write_timeout(Some(timeout)).map_err(io)?;
    stream.write_all(b"truth\n").map_err(io)?;
    let mut line = String::new();
    // Bounded read: a misbehaving peer cannot make us buffer without limit.
    let mut reader = BufReader::new(Read::take(stream, 1 << 20));
    reader.read_line(&mut line).map_err(io)?;
    let truth: TruthLine =
        serde_json::from_str(line.trim()).map_err(|source| TruthError::Parse {
            path: path.to_owned(),
            source,
        })?;
    Ok(Pose {
        x: truth.x,
        y: truth.y,
        heading: truth.heading,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::net::UnixListener;

    #[test]
    fn the_truth_line_is_read_from_the_control_socket() {
        let dir = std::env::temp_dir().join(format!("nav-truth-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("control.sock");
        let _ = std::fs::remove_file(&path);
        let listener = UnixListener::bind(&path).expect("bind");
        let server = std::thread::spawn(move || {
            let (mut stream, _) = listener.accept().expect("accept");
            let mut request = String::new();
            BufReader::new(stream.try_clone().expect("clone"))
                .read_line(&mut request)
                .expect("request");
            assert_eq!(request, "truth\n");
            stream
                .write_all(b"{\"t_s\":1.5,\"x\":0.25,\"y\":-1.0,\"heading\":3.0,\"wheels\":[]}\n")
                .expect("reply");
        });
        let pose = query_truth(&path, Duration::from_secs(2)).expect("truth");
        server.join().expect("server");
        assert_eq!(
            pose,
            Pose {
                x: 0.25,
                y: -1.0,
                heading: 3.0
            }
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_missing_socket_is_a_clear_error() {
        let err = query_truth(
            Path::new("/nonexistent/control.sock"),
            Duration::from_millis(100),
        )
        .expect_err("missing");
        assert!(
            err.to_string().contains("is the simulator running"),
            "{err}"
        );
    }
}
