//! Errors of the world file and of the simulator.

use std::path::{Path, PathBuf};

/// A world file that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum WorldError {
    /// The file could not be read.
    #[error("cannot read world file {path}: {reason}")]
    Read {
        /// The file.
        path: String,
        /// What the OS said.
        reason: String,
    },
    /// The text is not valid TOML for a world.
    #[error("world file is not valid: {0}")]
    Parse(String),
    /// A value is out of range.
    #[error("world key `{key}` {why}")]
    Invalid {
        /// The key, dotted.
        key: String,
        /// What is wrong and what is allowed.
        why: String,
    },
    /// Any of the above, in a named file.
    #[error("{path}: {inner}")]
    InFile {
        /// The file.
        path: String,
        /// What is wrong.
        inner: Box<WorldError>,
    },
}

impl WorldError {
    pub(crate) fn in_file(self, path: &Path) -> WorldError {
        WorldError::InFile {
            path: path.display().to_string(),
            inner: Box::new(self),
        }
    }
}

/// The simulator could not start or serve a device.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// The world is invalid.
    #[error(transparent)]
    World(#[from] WorldError),
    /// The device directory cannot be used.
    #[error("cannot use device directory {}: {source} - create it and make it writable", dir.display())]
    Dir {
        /// The directory.
        dir: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A socket in the device directory would not fit a Unix socket address.
    #[error(
        "device directory {} is too long: {} would be {bytes} bytes and a Unix socket path may have at most 107 (108 bytes with its NUL) - choose a shorter --dir",
        dir.display(),
        socket.display()
    )]
    DirTooLong {
        /// The directory.
        dir: PathBuf,
        /// The longest socket path in it.
        socket: PathBuf,
        /// Its length, bytes.
        bytes: usize,
    },
    /// Another simulator holds the device directory.
    #[error(
        "device directory {} is in use by another hal-sim ({}; it holds {}) - stop it or choose another --dir",
        dir.display(),
        pid.map_or_else(|| "pid unknown".to_string(), |p| format!("pid {p}")),
        lock.display()
    )]
    DirInUse {
        /// The directory.
        dir: PathBuf,
        /// Its lock file.
        lock: PathBuf,
        /// The pid written in the lock file, if it could be read.
        pid: Option<u32>,
    },
    /// A pseudo-terminal could not be created or configured.
    #[error("cannot create the pseudo-terminal for {device}: {source}")]
    Pty {
        /// Which device.
        device: &'static str,
        /// What the OS said.
        source: nix::Error,
    },
    /// A link or socket could not be created.
    #[error("cannot create {}: {source}", path.display())]
    Link {
        /// The path.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A background thread could not be started.
    #[error("cannot start the {what} thread: {source}")]
    Thread {
        /// Which thread.
        what: &'static str,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A background thread panicked; the device it served no longer answers.
    #[error(
        "simulator thread {thread} died: {message} - its device no longer answers; this is a bug in hal-sim"
    )]
    ThreadDied {
        /// The thread's name.
        thread: String,
        /// Its panic message.
        message: String,
    },
}

/// A dataset that cannot be generated.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DatasetError {
    /// The number of frames is out of range.
    #[error("--frames {got} is out of range: use 1 to 100000")]
    Frames {
        /// What was asked for.
        got: u64,
    },
    /// The cell size does not divide the image.
    #[error(
        "--cell-px {got} does not divide the {width}x{height} image into whole cells: use one of {}",
        common_divisors(*width, *height)
    )]
    CellPx {
        /// What was asked for.
        got: u32,
        /// Image width, pixels.
        width: u32,
        /// Image height, pixels.
        height: u32,
    },
    /// The base world is invalid.
    #[error(transparent)]
    World(#[from] WorldError),
    /// The output directory cannot be created or read.
    #[error("cannot use --out {}: {source}", path.display())]
    Out {
        /// The directory.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The output directory already holds frames.
    #[error("--out already holds a dataset ({}) - choose an empty directory or remove it", path.display())]
    NotEmpty {
        /// The first frame file found.
        path: PathBuf,
    },
    /// A frame or its labels could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
}

/// The cell sizes that divide a `width` x `height` image, for an error message.
fn common_divisors(width: u32, height: u32) -> String {
    let sizes: Vec<String> = (1..=width.min(height))
        .filter(|&c| width.is_multiple_of(c) && height.is_multiple_of(c))
        .map(|c| c.to_string())
        .collect();
    sizes.join(", ")
}
