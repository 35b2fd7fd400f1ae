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
    #[serde(default)]
    collisions: Option<u64>,
    #[serde(default)]
    objects: Vec<ObjectLine>,
}

#[derive(Deserialize)]
struct ObjectLine {
    x: f64,
    y: f64,
    radius_m: f64,
    #[serde(default)]
    kind: Option<String>,
}

/// The simulator's world as the truth line gives it: the rover's pose, the
/// collisions counted since start and the objects on the ground.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldTruth {
    /// The rover's true pose, world frame.
    pub pose: Pose,
    /// Collisions of the rover with objects since the simulator started
    /// (`None` from a simulator that does not count them).
    pub collisions: Option<u64>,
    /// Objects on the ground: centre (world frame) and radius, metres.
    pub objects: Vec<(crate::nav::Point, f64)>,
    /// The beacon ball's centre (world frame), when the simulator has one.
    pub ball: Option<crate::nav::Point>,
}

impl WorldTruth {
    /// Distance from the rover's reference point to the nearest object's edge,
    /// metres; `None` without objects.
    pub fn clearance_m(&self) -> Option<f64> {
        let at = self.pose.position();
        self.objects
            .iter()
            .map(|&(centre, radius)| at.distance_to(centre) - radius)
            .reduce(f64::min)
    }
}

/// Asks the control socket at `path` for the rover's pose, its collisions and the
/// objects.
pub fn query_world_truth(path: &Path, timeout: Duration) -> Result<WorldTruth, TruthError> {
    let truth = query_line(path, timeout)?;
    Ok(WorldTruth {
        pose: Pose {
            x: truth.x,
            y: truth.y,
            heading: truth.heading,
        },
        collisions: truth.collisions,
        objects: truth
            .objects
            .iter()
            .filter(|o| o.x.is_finite() && o.y.is_finite() && o.radius_m.is_finite())
            .map(|o| (crate::nav::Point::new(o.x, o.y), o.radius_m))
            .collect(),
        ball: truth
            .objects
            .iter()
            .filter(|o| o.kind.as_deref() == Some("ball") && o.x.is_finite() && o.y.is_finite())
            .map(|o| crate::nav::Point::new(o.x, o.y))
            .next(),
    })
}

/// Asks the control socket at `path` for the rover's true pose.
pub fn query_truth(path: &Path, timeout: Duration) -> Result<Pose, TruthError> {
    let truth = query_line(path, timeout)?;
    Ok(Pose {
        x: truth.x,
        y: truth.y,
        heading: truth.heading,
    })
}

fn query_line(path: &Path, timeout: Duration) -> Result<TruthLine, TruthError> {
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
    serde_json::from_str(line.trim()).map_err(|source| TruthError::Parse {
        path: path.to_owned(),
        source,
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
