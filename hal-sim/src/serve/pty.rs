//! Raw pseudo-terminals and the stable links that name them.

use std::fs::File;
use std::io;
use std::os::fd::{AsFd, BorrowedFd, OwnedFd};
use std::path::{Path, PathBuf};

use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::pty::openpty;
use nix::sys::inotify::{AddWatchFlags, InitFlags, Inotify};
use nix::sys::termios::{FlushArg, SetArg, cfmakeraw, tcflush, tcgetattr, tcsetattr};

use crate::error::SimError;

/// A pty pair: the emulator talks on the master; the host opens the slave by path.
#[derive(Debug)]
pub(crate) struct Pty {
    /// Non-blocking master side.
    pub master: File,
    /// Held open by the emulator so the master never sees EIO when the host closes
    /// and reopens the port. Because of it the kernel keeps what the device sends
    /// while no host has the port open; [`Pty::follow_hosts`] throws that away.
    slave: OwnedFd,
    /// `/dev/pts/N`.
    pub slave_path: PathBuf,
    /// Opens and closes of the slave's device node by hosts; `None` if the watch
    /// could not be set up (then a host is taken to have the port open always).
    host_watch: Option<Inotify>,
    /// Hosts that have the slave open now.
    hosts: u32,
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
        // Set up before the link names the slave, so no host can open it unseen; our
        // own descriptor was opened before the watch and is not counted.
        let host_watch = Inotify::init(InitFlags::IN_NONBLOCK | InitFlags::IN_CLOEXEC)
            .and_then(|w| {
                w.add_watch(
                    &slave_path,
                    AddWatchFlags::IN_OPEN | AddWatchFlags::IN_CLOSE,
                )
                .map(|_| w)
            })
            .inspect_err(|e| {
                eprintln!(
                    "hal-sim: cannot watch the {device} port for opens and closes ({e}): \
                     a host that reopens it will read what was sent while it was closed"
                )
            })
            .ok();
        Ok(Pty {
            master: File::from(pair.master),
            slave: pair.slave,
            slave_path,
            host_watch,
            hosts: 0,
        })
    }

    /// Whether a host has the port open, so that what the device sends reaches it.
    pub fn host_open(&self) -> bool {
        self.host_watch.is_none() || self.hosts > 0
    }

    /// The descriptor that turns readable when a host opens or closes the port.
    pub fn host_watch_fd(&self) -> Option<BorrowedFd<'_>> {
        self.host_watch.as_ref().map(AsFd::as_fd)
    }

    /// Takes in the opens and closes since the last call. Whenever the last host
    /// closes the port or the first one opens it, what the device sent that no host
    /// read is thrown away: a real UART loses what arrives while the port is closed,
    /// and a restarted driver must not read seconds-old replies.
    pub fn follow_hosts(&mut self) {
        let Some(watch) = &self.host_watch else {
            return;
        };
        // Non-blocking: EAGAIN (nothing new) and any other error leave the count.
        let events = watch.read_events().unwrap_or_default();
        for event in events {
            let was_open = self.hosts > 0;
            if event.mask.contains(AddWatchFlags::IN_OPEN) {
                self.hosts += 1;
            } else if event.mask.intersects(AddWatchFlags::IN_CLOSE) {
                self.hosts = self.hosts.saturating_sub(1);
            }
            if was_open != (self.hosts > 0) {
                self.discard_unread();
            }
        }
    }

    /// Drops the bytes waiting in the slave's input queue (sent, not yet read).
    fn discard_unread(&self) {
        if let Err(e) = tcflush(&self.slave, FlushArg::TCIFLUSH) {
            eprintln!("hal-sim: cannot flush {}: {e}", self.slave_path.display());
        }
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
    std::fs::rename(&tmp, link).inspect_err(|_| remove_if_present(&tmp))
}

/// Removes a link or socket file if it is there.
pub(crate) fn remove_if_present(path: &Path) {
    if let Err(e) = std::fs::remove_file(path)
        && e.kind() != io::ErrorKind::NotFound
    {
        eprintln!("hal-sim: cannot remove {}: {e}", path.display());
    }
}
