//! Signing key files (`spec/protocol.md`, "Link safety": keys come from a file with
//! owner-only permissions, never from the command line or a log line).

use std::path::Path;

/// Reads a 32-byte key: the raw bytes, or 64 hex digits (surrounding whitespace
/// ignored). The file must not be readable by group or others.
pub fn load_key(path: &Path) -> Result<protocol::Key, String> {
    load_key_bytes(path).map(protocol::Key::new)
}

/// [`load_key`]'s bytes, for what else a key keys (the astronaut panel's token).
pub fn load_key_bytes(path: &Path) -> Result<[u8; 32], String> {
    let shown = path.display();
    let meta = std::fs::metadata(path).map_err(|e| format!("cannot read key file {shown}: {e}"))?;
    check_mode(&meta).map_err(|m| format!("key file {shown} {m}"))?;
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read key file {shown}: {e}"))?;
    parse_key(&bytes).ok_or_else(|| {
        format!("key file {shown} must hold 32 raw bytes or 64 hex digits - generate one with `head -c 32 /dev/urandom > FILE`")
    })
}

#[cfg(unix)]
fn check_mode(meta: &std::fs::Metadata) -> Result<(), String> {
    use std::os::unix::fs::PermissionsExt;
    let mode = meta.permissions().mode();
    if mode & 0o077 != 0 {
        return Err(format!(
            "is readable by others (mode {:o}) - run `chmod 600` on it",
            mode & 0o777
        ));
    }
    Ok(())
}

#[cfg(not(unix))]
fn check_mode(_meta: &std::fs::Metadata) -> Result<(), String> {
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
