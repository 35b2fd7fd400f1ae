//! Raw pseudo-terminals and the stable links that name them.

use std::fs::File;
use std::io;
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};

use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::pty::openpty;
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};

use crate::error::SimError;

/// A pty pair: the emulator talks on the master; the host opens the slave by path.
#[derive(Debug)]
pub(crate) struct Pty {
    /// Non-blocking master side.
    pub master: File,
    /// Held open by the emulator so the master never sees EIO when the host closes
    /// and reopens the port.
    _slave: OwnedFd,
    /// `/dev/pts/N`.
    pub slave_path: PathBuf,
}

impl Pty {
    /// Opens a pty in raw mode (no echo, no CR/LF translation, 8 bits).
    pub fn open_raw(device: &'static str) -> Result<Pty, SimError> {
        let err = |source| SimError::Pty { device, source };
        let pair = openpty(None, None).map_err(err)?;
        let mut t = tcgetattr(&pair.slave).map_err(err)?;
        cfmakeraw(&mut t);
        tcsetattr(&pair.slave, SetArg::TCSANOW, &t).map_err(err)?;
        fcntl(&pair.master, FcntlArg::F_SETFL(OFlag::O_NONBLOCK)).map_err(err)?;
        let slave_path = nix::unistd::ttyname(&pair.slave).map_err(err)?;
        Ok(Pty {
            master: File::from(pair.master),
            _slave: pair.slave,
            slave_path,
        })
    }
}

/// Makes `link` a symlink to `target`, replacing a stale link atomically.
pub(crate) fn replace_symlink(target: &Path, link: &Path) -> io::Result<()> {
    if let Ok(meta) = std::fs::symlink_metadata(link)
        && !meta.file_type().is_symlink()
    {
        return Err(io::Error::new(
            io::ErrorKind::AlreadyExists,
            "a file that is not a link is in the way - remove it or choose another --dir",
        ));
    }
    let tmp = link.with_extension("new-link");
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp)?;
    std::fs::rename(&tmp, link)
}

/// Removes a link or socket file if it is there.
pub(crate) fn remove_if_present(path: &Path) {
    if let Err(e) = std::fs::remove_file(path)
        && e.kind() != io::ErrorKind::NotFound
    {
        eprintln!("hal-sim: cannot remove {}: {e}", path.display());
    }
}
