//! MAVLink 2 message signing (used on the ground link): the key file, the check of every frame
//! received, and signing what we send. The mavlink crate's own signed reader drops bad frames
//! silently; here each one is classified so it can be logged and counted.

use mavlink::MavHeader;
use mavlink_core::{MAVLinkMessageRaw, MAVLinkV2MessageRaw, SigningConfig, SigningData};
use sarpilot_core::report::Rejection;
use std::path::{Path, PathBuf};

/// IFLAG_SIGNED of the MAVLink 2 incompatibility flags.
const SIGNED: u8 = 0x01;
/// A signed frame's timestamp may run this far ahead of our clock (10 µs units: 60 s). The
/// crate moves a link's timestamp up to the newest one accepted, so a single frame from a
/// laptop whose clock is a year ahead would otherwise lock every correct stream out.
const MAX_AHEAD: u64 = 60 * 100_000;

/// Now as a MAVLink signing timestamp: 10 µs units since 2015-01-01 UTC.
fn signing_now() -> u64 {
    const EPOCH_2015_S: u64 = 1_420_070_400;
    crate::clock::utc_now_us().saturating_sub(EPOCH_2015_S * 1_000_000) / 10
}

#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    #[error("{path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: mode {mode:o} lets others read the signing key; it must be 0600 (chmod 600)")]
    Permissions { path: PathBuf, mode: u32 },
    #[error("{path}: a signing key is 32 bytes, raw or as 64 hex digits ({found} bytes found)")]
    Length { path: PathBuf, found: usize },
}

/// Reads a 32-byte key: raw, or 64 hex digits (`openssl rand -hex 32`). Refuses a file that
/// group or others can read or write.
pub fn load_key(path: &Path) -> Result<[u8; 32], KeyError> {
    use std::os::unix::fs::PermissionsExt;
    let read = |source| KeyError::Read {
        path: path.to_owned(),
        source,
    };
    let mode = std::fs::metadata(path).map_err(read)?.permissions().mode();
    if mode & 0o077 != 0 {
        return Err(KeyError::Permissions {
            path: path.to_owned(),
            mode: mode & 0o777,
        });
    }
    let bytes = std::fs::read(path).map_err(read)?;
    let text = std::str::from_utf8(&bytes).map(str::trim).unwrap_or("");
    let key: Option<[u8; 32]> = if text.len() == 64 && text.bytes().all(|b| b.is_ascii_hexdigit()) {
        let mut key = [0u8; 32];
        for (slot, pair) in key.iter_mut().zip(text.as_bytes().chunks(2)) {
            let digits = std::str::from_utf8(pair).unwrap_or("00");
            *slot = u8::from_str_radix(digits, 16).unwrap_or(0);
        }
        Some(key)
    } else {
        bytes.as_slice().try_into().ok()
    };
    key.ok_or(KeyError::Length {
        path: path.to_owned(),
        found: bytes.len(),
    })
}

/// How frames on one link are checked and how ours are sent.
pub struct Signing {
    key: Option<([u8; 32], SigningData)>,
    require: bool,
}

impl Signing {
    /// No key: nothing is signed and nothing is required.
    pub fn none() -> Self {
        Self {
            key: None,
            require: false,
        }
    }

    /// With a key we sign what we send; with `require`, unsigned frames are rejected.
    pub fn new(key: [u8; 32], link_id: u8, require: bool) -> Self {
        let data = SigningData::from_config(SigningConfig::new(key, link_id, true, !require));
        Self {
            key: Some((key, data)),
            require,
        }
    }

    pub fn required(&self) -> bool {
        self.require
    }

    /// Accepts or rejects one received frame. A valid signature moves the sender's stream
    /// timestamp on, so the same frame a second time is a replay.
    pub fn check(&self, raw: &MAVLinkMessageRaw) -> Result<(), Rejection> {
        let signed = match raw {
            MAVLinkMessageRaw::V1(_) => None,
            MAVLinkMessageRaw::V2(v2) => (v2.incompatibility_flags() & SIGNED != 0).then_some(v2),
        };
        match (signed, &self.key) {
            (None, _) if self.require => Err(Rejection::Unsigned),
            (None, _) | (Some(_), None) => Ok(()),
            (Some(v2), Some((key, data))) => {
                let mut expected = [0u8; 6];
                v2.calculate_signature(key, &mut expected);
                if expected != v2.signature_value() {
                    Err(Rejection::BadSignature)
                } else if v2.signature_timestamp() > signing_now().saturating_add(MAX_AHEAD) {
                    Err(Rejection::FutureSignature)
                } else if !data.verify_signature(v2) {
                    // The signature is right, so the crate refused its timestamp.
                    Err(Rejection::StaleSignature)
                } else {
                    Ok(())
                }
            }
        }
    }

    /// Serialises `message` as MAVLink 2, signed when we have a key.
    pub fn frame(&self, header: MavHeader, message: &crate::vehicle::Message) -> MAVLinkMessageRaw {
        let mut raw = MAVLinkV2MessageRaw::new();
        match &self.key {
            Some((_, data)) => {
                raw.serialize_message_for_signing(header, message);
                data.sign_message(&mut raw);
            }
            None => raw.serialize_message(header, message),
        }
        MAVLinkMessageRaw::V2(raw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    fn key_file(contents: &[u8], mode: u32) -> (tempdir::Dir, PathBuf) {
        let dir = tempdir::Dir::new();
        let path = dir.path().join("key");
        std::fs::write(&path, contents).expect("write key");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).expect("chmod");
        (dir, path)
    }

    mod tempdir {
        pub struct Dir(std::path::PathBuf);
        impl Dir {
            pub fn new() -> Self {
                static NEXT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
                let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let path = std::env::temp_dir()
                    .join(format!("sarpilot-signing-{}-{n}", std::process::id()));
                std::fs::create_dir_all(&path).expect("temp dir");
                Self(path)
            }
            pub fn path(&self) -> &std::path::Path {
                &self.0
            }
        }
        impl Drop for Dir {
            fn drop(&mut self) {
                let _ = std::fs::remove_dir_all(&self.0);
            }
        }
    }

    #[test]
    fn keys_load_raw_or_hex_and_only_when_private() {
        let (_d, raw) = key_file(&[7u8; 32], 0o600);
        assert_eq!(load_key(&raw).expect("raw key"), [7u8; 32]);
        let hex = format!("{}\n", "0a".repeat(32));
        let (_d, hex) = key_file(hex.as_bytes(), 0o400);
        assert_eq!(load_key(&hex).expect("hex key"), [10u8; 32]);
        let (_d, open) = key_file(&[7u8; 32], 0o644);
        assert!(matches!(
            load_key(&open),
            Err(KeyError::Permissions { mode: 0o644, .. })
        ));
        let (_d, short) = key_file(b"secret", 0o600);
        assert!(matches!(
            load_key(&short),
            Err(KeyError::Length { found: 6, .. })
        ));
        assert!(matches!(
            load_key(Path::new("/nonexistent/key")),
            Err(KeyError::Read { .. })
        ));
    }

    fn heartbeat() -> crate::vehicle::Message {
        crate::vehicle::Message::HEARTBEAT(crate::dialect::HEARTBEAT_DATA::default())
    }

    fn header() -> MavHeader {
        MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        }
    }

    #[test]
    fn signed_frames_pass_once_and_others_are_told_apart() {
        let sender = Signing::new([1u8; 32], 0, true);
        let receiver = Signing::new([1u8; 32], 0, true);
        let signed = sender.frame(header(), &heartbeat());
        assert_eq!(receiver.check(&signed), Ok(()));
        assert_eq!(receiver.check(&signed), Err(Rejection::StaleSignature));
        let newer = sender.frame(header(), &heartbeat());
        assert_eq!(receiver.check(&newer), Ok(()));

        let stranger = Signing::new([2u8; 32], 0, true);
        let wrong = stranger.frame(header(), &heartbeat());
        assert_eq!(receiver.check(&wrong), Err(Rejection::BadSignature));

        let unsigned = Signing::none().frame(header(), &heartbeat());
        assert_eq!(receiver.check(&unsigned), Err(Rejection::Unsigned));
        let lenient = Signing::new([1u8; 32], 0, false);
        assert_eq!(lenient.check(&unsigned), Ok(()));
        assert_eq!(Signing::none().check(&unsigned), Ok(()));
    }

    #[test]
    fn a_frame_from_a_clock_a_year_ahead_is_refused_and_locks_nobody_out() {
        let key = [1u8; 32];
        let sender = Signing::new(key, 0, true);
        let receiver = Signing::new(key, 0, true);
        let MAVLinkMessageRaw::V2(mut raw) = sender.frame(header(), &heartbeat()) else {
            panic!("MAVLink 2 frame expected");
        };
        let year_ahead = signing_now() + 365 * 24 * 3600 * 100_000;
        raw.signature_timestamp_bytes_mut()
            .copy_from_slice(&year_ahead.to_le_bytes()[..6]);
        let mut signature = [0u8; 6];
        raw.calculate_signature(&key, &mut signature);
        raw.signature_value_mut().copy_from_slice(&signature);
        assert_eq!(
            receiver.check(&MAVLinkMessageRaw::V2(raw)),
            Err(Rejection::FutureSignature)
        );
        // The real ground station, with a right clock, still gets through.
        let honest = sender.frame(header(), &heartbeat());
        assert_eq!(receiver.check(&honest), Ok(()));
    }

    #[test]
    fn a_tampered_payload_fails_the_signature() {
        let sender = Signing::new([1u8; 32], 0, true);
        let receiver = Signing::new([1u8; 32], 0, true);
        let MAVLinkMessageRaw::V2(mut raw) = sender.frame(header(), &heartbeat()) else {
            panic!("MAVLink 2 frame expected");
        };
        // The first payload byte: custom_mode of the heartbeat.
        raw.as_mut_slice()[10] ^= 0xff;
        assert_eq!(
            receiver.check(&MAVLinkMessageRaw::V2(raw)),
            Err(Rejection::BadSignature)
        );
    }
}
