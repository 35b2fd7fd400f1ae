//! The device directory: the checks made before anything is created in it, the
//! lock that keeps a second simulator out of it, and the record of what a simulator
//! created there, removed again on every way out - a start that fails half-way as
//! well as a stop.
//!
//! A link left behind by a failed start is worse than none: it names a pty number
//! that the next simulator (in any directory) may be given, so a driver opening the
//! stale link would talk to another instance's device. A second simulator in the
//! same directory would replace the first one's links and sockets, leave it running
//! with no devices, and empty the directory under it when stopped.
//!
//! The lock is an exclusive `flock(2)` on [`LOCK_FILE`], which holds the owner's
//! pid for the error message. The kernel releases it when the owner dies, however
//! it dies, so a lock file left by a killed simulator does not block the next one.

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

use nix::errno::Errno;
use nix::fcntl::{Flock, FlockArg};

use crate::error::SimError;
use crate::serve::pty::remove_if_present;

/// The lock file in the device directory; holds the owner's pid.
pub(crate) const LOCK_FILE: &str = "hal-sim.lock";
/// Times the lock is tried again after its file was replaced under us (the owner
/// removed it as it stopped, and another simulator may have made a new one).
const LOCK_ATTEMPTS: usize = 5;

/// Longest path a Unix socket can be bound to, bytes: `sun_path` holds 108 bytes
/// including the terminating NUL (Linux `unix(7)`).
pub(crate) const SOCKET_PATH_MAX: usize = 107;

/// A device directory held by this simulator, and what it created there. Dropping
/// it removes every created path, newest first, then the lock file, and only then
/// releases the lock.
#[derive(Debug)]
pub(crate) struct DeviceDir {
    created: Vec<PathBuf>,
    lock_path: PathBuf,
    /// Dropped after [`Drop::drop`] has removed the paths: nobody else can start in
    /// the directory before they are gone.
    _lock: Flock<File>,
}

impl DeviceDir {
    /// Checks that `dir` is a directory and that each of `sockets` (paths in it)
    /// fits a Unix socket address, then takes the directory's lock; refuses if
    /// another simulator holds it.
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
        let lock_path = dir.join(LOCK_FILE);
        let lock = lock(dir, &lock_path)?;
        Ok(DeviceDir {
            created: Vec::new(),
            lock_path,
            _lock: lock,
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
        remove_if_present(&self.lock_path);
    }
}

/// Takes the exclusive lock on `path` in `dir` and writes this process's pid in it.
fn lock(dir: &Path, path: &Path) -> Result<Flock<File>, SimError> {
    let dir_err = |source: std::io::Error| SimError::Dir {
        dir: dir.to_path_buf(),
        source,
    };
    for _ in 0..LOCK_ATTEMPTS {
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(dir_err)?;
        let mut held = match Flock::lock(file, FlockArg::LockExclusiveNonblock) {
            Ok(held) => held,
            Err((mut file, Errno::EWOULDBLOCK)) => {
                return Err(SimError::DirInUse {
                    dir: dir.to_path_buf(),
                    lock: path.to_path_buf(),
                    pid: owner_pid(&mut file),
                });
            }
            Err((_, e)) => return Err(dir_err(e.into())),
        };
        // The owner removes the file as it stops: a lock taken on a file that is no
        // longer at `path` keeps nobody out, so open the one there now and try again.
        let ours = held.metadata().map_err(dir_err)?;
        if !std::fs::metadata(path).is_ok_and(|m| (m.dev(), m.ino()) == (ours.dev(), ours.ino())) {
            continue;
        }
        held.set_len(0)
            .and_then(|()| writeln!(&mut *held, "{}", std::process::id()))
            .map_err(dir_err)?;
        return Ok(held);
    }
    Err(dir_err(std::io::Error::other(format!(
        "{} kept being replaced while taking the lock",
        path.display()
    ))))
}

/// The pid the lock's owner wrote in it; `None` before it wrote one.
fn owner_pid(file: &mut File) -> Option<u32> {
    let mut text = String::new();
    file.rewind().ok()?;
    // A pid is a few digits; read no more than a line's worth of anything else.
    file.take(64).read_to_string(&mut text).ok()?;
    text.trim().parse().ok()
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
    fn a_held_lock_refuses_and_a_lock_nobody_holds_is_taken_over() {
        let dir = dir_of_length("lock", 60);
        let lock_path = dir.join(LOCK_FILE);
        // Held by someone who has not written a pid yet.
        let file = File::create(&lock_path).expect("lock file");
        let held = Flock::lock(file, FlockArg::LockExclusive).expect("flock");
        let err = DeviceDir::open(&dir, &[])
            .expect_err("refused while held")
            .to_string();
        assert!(
            err.contains("pid unknown") && err.contains(LOCK_FILE),
            "{err}"
        );
        drop(held);
        // Left by an owner that is gone: the file remains, nobody holds it.
        std::fs::write(&lock_path, "4000000000\n").expect("stale pid");
        let claim = DeviceDir::open(&dir, &[]).expect("a lock nobody holds is free");
        let pid = std::fs::read_to_string(&lock_path).expect("lock file");
        assert_eq!(pid, format!("{}\n", std::process::id()));
        drop(claim);
        assert!(!lock_path.exists(), "the lock file is left behind");
        let _ = std::fs::remove_dir_all(dir);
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
