//! Reading a signing key: `--signing-key FILE` (32 bytes, or 64 hex digits) or
//! `--signing-passphrase-file FILE` (a passphrase, hashed with SHA-256 as MAVProxy's `signing
//! setup` and QGroundControl derive their key from one). A file that others may read is
//! refused, as ssh refuses such a private key. No error says anything of the file's content.

use super::signing::SigningKey;
use sha2::{Digest, Sha256};
use std::path::Path;

/// Where a key comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum KeySource {
    /// 32 raw bytes or 64 hex digits.
    KeyFile(std::path::PathBuf),
    /// A passphrase (its first line); the key is its SHA-256.
    PassphraseFile(std::path::PathBuf),
}

impl KeySource {
    pub fn path(&self) -> &Path {
        match self {
            KeySource::KeyFile(p) | KeySource::PassphraseFile(p) => p,
        }
    }

    /// `key file keys/sim.key`: for messages and run.json (the path, never the key).
    pub fn describe(&self) -> String {
        match self {
            KeySource::KeyFile(p) => format!("key file {}", p.display()),
            KeySource::PassphraseFile(p) => format!("passphrase file {}", p.display()),
        }
    }

    /// Reads the key; refuses a file others can read, and one that holds no key.
    pub fn load(&self) -> Result<SigningKey, String> {
        let path = self.path();
        let text = read_private(path)?;
        match self {
            KeySource::KeyFile(_) => key_from_bytes(&text).ok_or_else(|| {
                format!(
                    "{}: not a MAVLink signing key ({} bytes): expected 32 bytes, or 64 hex digits; a passphrase goes in --signing-passphrase-file",
                    path.display(),
                    text.len()
                )
            }),
            KeySource::PassphraseFile(_) => {
                let passphrase = first_line(&text);
                if passphrase.is_empty() {
                    return Err(format!("{}: the passphrase is empty", path.display()));
                }
                Ok(key_from_passphrase(passphrase))
            }
        }
    }
}

/// The key MAVProxy (`signing setup PASSPHRASE`) and QGroundControl make of a passphrase.
pub fn key_from_passphrase(passphrase: &[u8]) -> SigningKey {
    SigningKey::new(Sha256::digest(passphrase).into())
}

/// 32 bytes as they are, or 64 hex digits (whitespace around them allowed).
fn key_from_bytes(bytes: &[u8]) -> Option<SigningKey> {
    if let Ok(raw) = <[u8; 32]>::try_from(bytes) {
        return Some(SigningKey::new(raw));
    }
    let hex = bytes.trim_ascii();
    if hex.len() != 64 {
        return None;
    }
    let mut key = [0u8; 32];
    for (byte, pair) in key.iter_mut().zip(hex.chunks_exact(2)) {
        let digits = std::str::from_utf8(pair).ok()?;
        *byte = u8::from_str_radix(digits, 16).ok()?;
    }
    Some(SigningKey::new(key))
}

/// The passphrase: the file's first line, without its line end.
fn first_line(text: &[u8]) -> &[u8] {
    let line = text.split(|&b| b == b'\n').next().unwrap_or(&[]);
    line.strip_suffix(b"\r").unwrap_or(line)
}

/// The file's bytes, if nobody but its owner may read or write it (ssh's rule: no group or
/// other permission bits).
fn read_private(path: &Path) -> Result<Vec<u8>, String> {
    use std::os::unix::fs::PermissionsExt;
    let meta = std::fs::metadata(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(format!(
            "{}: permissions {mode:04o} are too open: a signing key must be readable by its owner only (chmod 600 {})",
            path.display(),
            path.display()
        ));
    }
    std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_passphrase_makes_mavproxys_key() {
        // Python: hashlib.sha256(b"marine").hexdigest(), as MAVProxy hashes a passphrase.
        let key = key_from_passphrase(b"marine");
        let hex: String = key.bytes().iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(
            hex,
            "8fe26efbd6c39984f6538ba14968a881925d02fc3ca58fd5b3caa63a4c310f17"
        );
    }

    #[test]
    fn hex_and_raw_keys_read_alike() {
        let raw: [u8; 32] = std::array::from_fn(|i| i as u8 * 7);
        let hex: String = raw.iter().map(|b| format!("{b:02X}")).collect();
        assert_eq!(key_from_bytes(&raw), Some(SigningKey::new(raw)));
        assert_eq!(
            key_from_bytes(format!("{hex}\n").as_bytes()),
            Some(SigningKey::new(raw))
        );
        assert_eq!(key_from_bytes(b"short"), None);
        assert_eq!(key_from_bytes(&[b'z'; 64]), None);
        assert_eq!(first_line(b"pass word\r\nsecond"), b"pass word");
    }
}
