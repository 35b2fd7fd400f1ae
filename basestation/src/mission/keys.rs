//! Signing key files (`spec/protocol.md`, "Link safety": keys come from a file with
//! owner-only permissions, never from the command line or a log line).
//!
//! A key file must be a regular file: a FIFO or a device named by mistake would block
//! the mission at load (opening a FIFO for reading waits for a writer) or feed it
//! endless bytes. The type is checked before the file is opened, the file is opened
//! non-blocking and checked again (so a path swapped in between cannot block either),
//! and at most [`MAX_KEY_FILE_BYTES`] are read.

use std::io::Read;
use std::path::Path;

/// Largest key file read: a key is 32 raw bytes or 64 hex digits and some white space.
pub const MAX_KEY_FILE_BYTES: u64 = 4096;

/// Why a key file cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum KeyFileError {
    /// The file cannot be found, opened or read.
    #[error("cannot read key file {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The path names a FIFO, a device, a directory or a socket.
    #[error(
        "key file {path} is not a regular file (it is a {kind}) - point key_file at a file holding the key"
    )]
    NotAFile {
        /// The file.
        path: String,
        /// What it is instead.
        kind: &'static str,
    },
    /// Group or others may read it.
    #[error("key file {path} is readable by others (mode {mode:o}) - run `chmod 600` on it")]
    ReadableByOthers {
        /// The file.
        path: String,
        /// Its permission bits.
        mode: u32,
    },
    /// It is far larger than a key.
    #[error(
        "key file {path} is larger than {MAX_KEY_FILE_BYTES} bytes - it must hold only the key"
    )]
    TooLarge {
        /// The file.
        path: String,
    },
    /// It holds something else than a key.
    #[error(
        "key file {path} must hold 32 raw bytes or 64 hex digits - generate one with `head -c 32 /dev/urandom > FILE`"
    )]
    Malformed {
        /// The file.
        path: String,
    },
}

/// Reads a 32-byte key: the raw bytes, or 64 hex digits (surrounding whitespace
/// ignored). The file must be a regular file not readable by group or others.
pub fn load_key(path: &Path) -> Result<protocol::Key, KeyFileError> {
    load_key_bytes(path).map(protocol::Key::new)
}

/// [`load_key`]'s bytes, for what else a key keys (the astronaut panel's token).
pub fn load_key_bytes(path: &Path) -> Result<[u8; 32], KeyFileError> {
    let shown = path.display().to_string();
    let read_error = |source| KeyFileError::Read {
        path: shown.clone(),
        source,
    };
    check_file(&std::fs::metadata(path).map_err(read_error)?, &shown)?;
    let file = open_nonblocking(path).map_err(read_error)?;
    check_file(&file.metadata().map_err(read_error)?, &shown)?;
    let mut bytes = Vec::new();
    file.take(MAX_KEY_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(read_error)?;
    if bytes.len() as u64 > MAX_KEY_FILE_BYTES {
        return Err(KeyFileError::TooLarge { path: shown });
    }
    parse_key(&bytes).ok_or(KeyFileError::Malformed { path: shown })
}

/// A regular file with owner-only permissions.
fn check_file(meta: &std::fs::Metadata, shown: &str) -> Result<(), KeyFileError> {
    if !meta.is_file() {
        return Err(KeyFileError::NotAFile {
            path: shown.into(),
            kind: file_kind(meta),
        });
    }
    check_mode(meta, shown)
}

#[cfg(unix)]
fn file_kind(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    match () {
        () if t.is_dir() => "directory",
        () if t.is_fifo() => "FIFO",
        () if t.is_socket() => "socket",
        () if t.is_char_device() => "character device",
        () if t.is_block_device() => "block device",
        () => "special file",
    }
}

#[cfg(not(unix))]
fn file_kind(meta: &std::fs::Metadata) -> &'static str {
    if meta.is_dir() {
        "directory"
    } else {
        "special file"
    }
}

#[cfg(unix)]
fn open_nonblocking(path: &Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(nix::fcntl::OFlag::O_NONBLOCK.bits())
        .open(path)
}

#[cfg(not(unix))]
fn open_nonblocking(path: &Path) -> std::io::Result<std::fs::File> {
    std::fs::File::open(path)
}

#[cfg(unix)]
fn check_mode(meta: &std::fs::Metadata, shown: &str) -> Result<(), KeyFileError> {
    use std::os::unix::fs::PermissionsExt;
    let mode = meta.permissions().mode();
    if mode & 0o077 != 0 {
        return Err(KeyFileError::ReadableByOthers {
            path: shown.into(),
            mode: mode & 0o777,
        });
    }
    Ok(())
}

#[cfg(not(unix))]
fn check_mode(_meta: &std::fs::Metadata, _shown: &str) -> Result<(), KeyFileError> {
    Ok(())
}

/// The key in `bytes`: exactly 32 raw bytes, or 64 hex digits.
pub fn parse_key(bytes: &[u8]) -> Option<[u8; 32]> {
    let mut key = [0u8; 32];
    if bytes.len() == 32 {
        key.copy_from_slice(bytes);
        return Some(key);
    }
    let text = std::str::from_utf8(bytes).ok()?.trim();
    if text.len() != 64 {
        return None;
    }
    for (i, k) in key.iter_mut().enumerate() {
        *k = u8::from_str_radix(text.get(2 * i..2 * i + 2)?, 16).ok()?;
    }
    Some(key)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;
    use std::time::Duration;

    fn scratch(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("key-file-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Loads `path` on a thread of its own, so a load that blocks fails the test
    /// instead of hanging it.
    fn load_within(path: &Path, limit: Duration) -> Result<protocol::Key, KeyFileError> {
        let (tx, rx) = std::sync::mpsc::channel();
        let path = path.to_path_buf();
        std::thread::spawn(move || {
            let _ = tx.send(load_key(&path));
        });
        rx.recv_timeout(limit)
            .unwrap_or_else(|_| panic!("loading the key file blocked for {limit:?}"))
    }

    #[test]
    fn a_fifo_named_as_the_key_file_is_refused_at_once_instead_of_blocking() {
        let dir = scratch("fifo");
        let fifo = dir.join("rover1.key");
        let mode = nix::sys::stat::Mode::from_bits_truncate(0o600);
        nix::unistd::mkfifo(&fifo, mode).unwrap();
        let err = load_within(&fifo, Duration::from_secs(5)).unwrap_err();
        assert!(
            matches!(err, KeyFileError::NotAFile { kind: "FIFO", .. }),
            "{err}"
        );
        assert!(err.to_string().contains("not a regular file"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_directory_or_an_endless_device_is_not_a_key_file() {
        let dir = scratch("dir");
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).unwrap();
        let err = load_within(&dir, Duration::from_secs(5)).unwrap_err();
        assert!(
            matches!(
                err,
                KeyFileError::NotAFile {
                    kind: "directory",
                    ..
                }
            ),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
        let err = load_within(Path::new("/dev/zero"), Duration::from_secs(5)).unwrap_err();
        assert!(matches!(err, KeyFileError::NotAFile { .. }), "{err}");
    }

    #[test]
    fn a_key_file_larger_than_the_limit_is_refused() {
        let dir = scratch("large");
        let big = dir.join("big.key");
        std::fs::write(&big, vec![b' '; MAX_KEY_FILE_BYTES as usize + 1]).unwrap();
        std::fs::set_permissions(&big, std::fs::Permissions::from_mode(0o600)).unwrap();
        let err = load_key(&big).unwrap_err();
        assert!(matches!(err, KeyFileError::TooLarge { .. }), "{err}");
        // Within the limit, white space around 64 hex digits is fine.
        let hex = format!("  {}\n", "ab".repeat(32));
        std::fs::write(&big, hex).unwrap();
        assert_eq!(load_key(&big).unwrap(), protocol::Key::new([0xab; 32]));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
