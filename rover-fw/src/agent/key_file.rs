//! The link's signing key file (spec/protocol.md, "Link safety": keys come from a
//! file with owner-only permissions, never from the command line or a log line).
//! The same rules as the base station's key files: a regular file (a FIFO or a
//! device named by mistake would block the start or feed it endless bytes), checked
//! before and after a non-blocking open, at most [`MAX_KEY_FILE_BYTES`] read, 32
//! raw bytes or 64 hex digits.

use std::io::Read;
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use protocol::Key;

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
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The path names a FIFO, a device, a directory or a socket.
    #[error(
        "key file {path} is not a regular file (it is a {kind}) - point link.key_file at a file holding the key"
    )]
    NotAFile {
        /// The file.
        path: PathBuf,
        /// What it is instead.
        kind: &'static str,
    },
    /// Group or others may read it.
    #[error("key file {path} is readable by others (mode {mode:o}) - run `chmod 600` on it")]
    ReadableByOthers {
        /// The file.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// It is far larger than a key.
    #[error(
        "key file {path} is larger than {MAX_KEY_FILE_BYTES} bytes - it must hold only the key"
    )]
    TooLarge {
        /// The file.
        path: PathBuf,
    },
    /// It holds something else than a key.
    #[error(
        "key file {path} must hold 32 raw bytes or 64 hex digits - generate one with `head -c 32 /dev/urandom > FILE`"
    )]
    Malformed {
        /// The file.
        path: PathBuf,
    },
}

/// Reads the key at `path`.
pub fn load_key(path: &Path) -> Result<Key, KeyFileError> {
    let read_error = |source| KeyFileError::Read {
        path: path.to_owned(),
        source,
    };
    check_file(&std::fs::metadata(path).map_err(read_error)?, path)?;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(nix::fcntl::OFlag::O_NONBLOCK.bits())
        .open(path)
        .map_err(read_error)?;
    check_file(&file.metadata().map_err(read_error)?, path)?;
    let mut bytes = Vec::new();
    file.take(MAX_KEY_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(read_error)?;
    if bytes.len() as u64 > MAX_KEY_FILE_BYTES {
        return Err(KeyFileError::TooLarge {
            path: path.to_owned(),
        });
    }
    parse_key(&bytes).ok_or_else(|| KeyFileError::Malformed {
        path: path.to_owned(),
    })
}

/// A regular file with owner-only permissions.
fn check_file(meta: &std::fs::Metadata, path: &Path) -> Result<(), KeyFileError> {
    let t = meta.file_type();
    if !t.is_file() {
        let kind = match () {
            () if t.is_dir() => "directory",
            () if t.is_fifo() => "FIFO",
            () if t.is_socket() => "socket",
            () if t.is_char_device() => "character device",
            () if t.is_block_device() => "block device",
            () => "special file",
        };
        return Err(KeyFileError::NotAFile {
            path: path.to_owned(),
            kind,
        });
    }
    let mode = meta.permissions().mode();
    if mode & 0o077 != 0 {
        return Err(KeyFileError::ReadableByOthers {
            path: path.to_owned(),
            mode: mode & 0o777,
        });
    }
    Ok(())
}

/// The key in `bytes`: exactly 32 raw bytes, or 64 hex digits.
pub fn parse_key(bytes: &[u8]) -> Option<Key> {
    let mut key = [0u8; 32];
    if bytes.len() == 32 {
        key.copy_from_slice(bytes);
        return Some(Key::new(key));
    }
    let text = std::str::from_utf8(bytes).ok()?.trim();
    if text.len() != 64 {
        return None;
    }
    for (i, k) in key.iter_mut().enumerate() {
        *k = u8::from_str_radix(text.get(2 * i..2 * i + 2)?, 16).ok()?;
    }
    Some(Key::new(key))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("rover-key-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("scratch dir");
        dir
    }

    #[test]
    fn an_owner_only_hex_key_loads_and_a_readable_one_is_refused() {
        let dir = scratch("modes");
        let path = dir.join("rover1.key");
        std::fs::write(&path, format!("{}\n", "ab".repeat(32))).expect("write");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).expect("chmod");
        assert_eq!(load_key(&path).expect("loads"), Key::new([0xab; 32]));
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).expect("chmod");
        let err = load_key(&path).expect_err("readable by others");
        assert!(err.to_string().contains("chmod 600"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_fifo_a_directory_an_oversized_or_a_malformed_file_is_refused_at_once() {
        let dir = scratch("kinds");
        let fifo = dir.join("fifo.key");
        nix::unistd::mkfifo(&fifo, nix::sys::stat::Mode::from_bits_truncate(0o600))
            .expect("mkfifo");
        let err = load_key(&fifo).expect_err("fifo");
        assert!(
            matches!(err, KeyFileError::NotAFile { kind: "FIFO", .. }),
            "{err}"
        );
        let big = dir.join("big.key");
        std::fs::write(&big, vec![b'a'; 5000]).expect("write");
        std::fs::set_permissions(&big, std::fs::Permissions::from_mode(0o600)).expect("chmod");
        assert!(matches!(load_key(&big), Err(KeyFileError::TooLarge { .. })));
        let short = dir.join("short.key");
        std::fs::write(&short, b"abcd").expect("write");
        std::fs::set_permissions(&short, std::fs::Permissions::from_mode(0o600)).expect("chmod");
        assert!(matches!(
            load_key(&short),
            Err(KeyFileError::Malformed { .. })
        ));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
