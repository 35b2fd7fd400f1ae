//! The device directory: the checks made before anything is created in it, and the
//! record of what a simulator created there, removed again on every way out - a
//! start that fails half-way as well as a stop.
//!
//! A link left behind by a failed start is worse than none: it names a pty number
//! that the next simulator (in any directory) may be given, so a driver opening the
//! stale link would talk to another instance's device.

use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};

use crate::error::SimError;
use crate::serve::pty::remove_if_present;

/// Longest path a Unix socket can be bound to, bytes: `sun_path` holds 108 bytes
/// including the terminating NUL (Linux `unix(7)`).
pub(crate) const SOCKET_PATH_MAX: usize = 107;

/// A device directory in use, and what this simulator created in it. Dropping it
/// removes every created path, newest first.
#[derive(Debug)]
pub(crate) struct DeviceDir {
    created: Vec<PathBuf>,
}

impl DeviceDir {
    /// Checks that `dir` is a directory and that each of `sockets` (paths in it)
    /// fits a Unix socket address, before anything is created.
    pub fn open(dir: &Path, sockets: &[&Path]) -> Result<DeviceDir, SimError> {
        let meta = std::fs::metadata(dir).map_err(|source| SimError::Dir {
            dir: dir.to_path_buf(),
            source,
        })?;
        if !meta.is_dir() {
            let source = std::io::Error::new(std::io::ErrorKind::NotADirectory, "not a directory");
            return Err(SimError::Dir {
                dir: dir.to_path_buf(),
                source,
            });
        }
        if let Some(long) = sockets
            .iter()
            .find(|s| s.as_os_str().as_bytes().len() > SOCKET_PATH_MAX)
        {
            return Err(SimError::DirTooLong {
                dir: dir.to_path_buf(),
                socket: long.to_path_buf(),
                bytes: long.as_os_str().as_bytes().len(),
            });
        }
        Ok(DeviceDir {
            created: Vec::new(),
        })
    }

    /// Records that `path` now exists because of this simulator, so that it is
    /// removed when the directory is given up. Call it right after the creation
    /// succeeded: a path recorded before could be a user's file that was in the way.
    pub fn created(&mut self, path: &Path) {
        if !self.created.iter().any(|p| p == path) {
            self.created.push(path.to_path_buf());
        }
    }

    /// Removes every created path that is still there, newest first.
    pub fn remove_created(&mut self) {
        for p in self.created.drain(..).rev() {
            remove_if_present(&p);
        }
    }
}

impl Drop for DeviceDir {
    fn drop(&mut self) {
        self.remove_created();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An existing directory whose path is exactly `len` bytes long.
    fn dir_of_length(name: &str, len: usize) -> PathBuf {
        let base = std::env::temp_dir().join(format!("hsdd-{}-{name}-", std::process::id()));
        let pad = len.saturating_sub(base.as_os_str().len());
        let dir = PathBuf::from(format!("{}{}", base.display(), "d".repeat(pad)));
        assert_eq!(dir.as_os_str().len(), len, "temp dir too long for the test");
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir
    }

    #[test]
    fn a_socket_path_of_107_bytes_fits_and_one_of_108_is_refused_naming_it() {
        // "/control.sock" is 13 bytes.
        let fits = dir_of_length("fit", SOCKET_PATH_MAX - 13);
        let socket = fits.join("control.sock");
        assert_eq!(socket.as_os_str().len(), 107);
        DeviceDir::open(&fits, &[&socket]).expect("107 bytes fit");
        std::os::unix::net::UnixListener::bind(&socket).expect("and the OS agrees");
        let too_long = dir_of_length("long", SOCKET_PATH_MAX - 12);
        let socket = too_long.join("control.sock");
        let err = DeviceDir::open(&too_long, &[&socket])
            .expect_err("108 bytes do not fit")
            .to_string();
        assert!(err.contains(&socket.display().to_string()), "{err}");
        assert!(err.contains("108 bytes") && err.contains("--dir"), "{err}");
        assert!(std::os::unix::net::UnixListener::bind(&socket).is_err());
        for d in [fits, too_long] {
            let _ = std::fs::remove_dir_all(d);
        }
    }

    #[test]
    fn giving_up_the_directory_removes_what_was_created_and_nothing_else() {
        let dir = dir_of_length("guard", 60);
        let (made, theirs) = (dir.join("made"), dir.join("theirs"));
        for p in [&made, &theirs] {
            std::fs::write(p, b"x").expect("write");
        }
        let mut claim = DeviceDir::open(&dir, &[]).expect("open");
        claim.created(&made);
        drop(claim);
        assert!(!made.exists(), "the created file is left");
        assert!(theirs.exists(), "a file it did not create was removed");
        let _ = std::fs::remove_dir_all(dir);
    }
}
