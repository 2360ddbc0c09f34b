//! Who may change the vehicle: MAVLink 2 message signing (the `mavlink` crate's
//! `mav2-message-signing`) and a ground-station allowlist of system ids.
//!
//! Every inbound message is either read-only (heartbeats, parameter, mission and log downloads,
//! FTP reads, message requests, telemetry rates of the asking link) or state-changing (everything else:
//! arming, modes, commands, parameter writes, mission uploads, setpoints, failure injection,
//! SETUP_SIGNING). A state-changing message is taken only from an allowed system id and, when
//! a key is set and the link's policy asks for it, only with a valid signature. A signed frame
//! whose signature does not verify (forged, replayed, an old timestamp) is refused whatever it
//! carries.
//!
//! The key comes from a file readable by its owner only (0600, like an ssh key) or from
//! SETUP_SIGNING on a trusted link: a serial cable (PX4 takes it on USB only) or a frame signed
//! with the key in force (rotation). An all-zero key switches signing off (MAVLink's rule).
//! Policy parameters, PX4's where PX4 has one: MAV_SIGN_CFG (0 off, 1 required except on serial
//! links, 2 always; PX4 exempts USB where we exempt serial) and MAV_SIGN_RO (ours: 1 lets
//! unsigned read-only requests through). `--require-signing` requires signing on every network
//! link whatever MAV_SIGN_CFG says, and even before a key is set (then nothing that changes
//! the vehicle is taken over the network until one is set on a cable). As PX4's signing
//! control, a few messages are taken unsigned whatever the policy: RADIO_STATUS, ADSB_VEHICLE,
//! COLLISION (PX4's list) and HEARTBEAT (PX4 1.18's; an unsigned one is a reader's and does not
//! hold off the datalink failsafe).

use super::link::InFrame;
use crate::params::LinkPolicy;
use mavlink::dialects::common::{MavCmd, MavMessage};
use mavlink::{MAVLinkV2MessageRaw, MavlinkVersion, SigningConfig, SigningData};
use std::path::{Path, PathBuf};

/// MAVLink 2 incompatibility flag of a signed frame.
const IFLAG_SIGNED: u8 = 0x01;

/// Why a message was not taken.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// Signed, but the signature (or its timestamp) does not verify.
    BadSignature,
    /// Unsigned where the link's policy requires a signature.
    Unsigned,
    /// From a system id that is not an allowed ground station.
    NotAllowed(u8),
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::BadSignature => write!(f, "bad MAVLink signature"),
            Refusal::Unsigned => write!(f, "unsigned, and signing is required"),
            Refusal::NotAllowed(s) => write!(f, "system {s} is not an allowed ground station"),
        }
    }
}

/// Whether a message changes the vehicle (and so needs an allowed, signed sender).
pub fn is_state_changing(msg: &MavMessage) -> bool {
    use MavMessage as M;
    match msg {
        M::HEARTBEAT(_)
        | M::RADIO_STATUS(_)
        | M::ADSB_VEHICLE(_)
        | M::COLLISION(_)
        | M::PARAM_REQUEST_LIST(_)
        | M::PARAM_REQUEST_READ(_)
        | M::MISSION_REQUEST_LIST(_)
        | M::MISSION_REQUEST_INT(_)
        | M::MISSION_REQUEST(_)
        | M::MISSION_ACK(_)
        | M::LOG_REQUEST_LIST(_)
        | M::LOG_REQUEST_DATA(_)
        | M::LOG_REQUEST_END(_) => false,
        M::FILE_TRANSFER_PROTOCOL(f) => !super::ftp::is_read_only(f.payload[3]),
        M::COMMAND_LONG(c) => !read_only_command(c.command),
        M::COMMAND_INT(c) => !read_only_command(c.command),
        _ => true,
    }
}

/// Messages taken unsigned whatever the signing policy (PX4's exceptions: link and traffic
/// information, and the heartbeat).
fn accepted_unsigned(msg: &MavMessage) -> bool {
    use MavMessage as M;
    matches!(
        msg,
        M::HEARTBEAT(_) | M::RADIO_STATUS(_) | M::ADSB_VEHICLE(_) | M::COLLISION(_)
    )
}

/// Commands that only ask for information (or change the asking link's own telemetry).
fn read_only_command(c: MavCmd) -> bool {
    use MavCmd as C;
    matches!(
        c,
        C::MAV_CMD_REQUEST_MESSAGE
            | C::MAV_CMD_SET_MESSAGE_INTERVAL
            | C::MAV_CMD_GET_MESSAGE_INTERVAL
            | C::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
            | C::MAV_CMD_REQUEST_PROTOCOL_VERSION
            | C::MAV_CMD_GET_HOME_POSITION
    )
}

/// Errors of the key file.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    #[error("signing key {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("signing key {path} is readable by others (mode {mode:o}): chmod 600 it")]
    Permissions { path: PathBuf, mode: u32 },
    #[error("signing key {path}: expected 64 hexadecimal digits (32 bytes)")]
    Format { path: PathBuf },
}

/// Reads a key file: 64 hex digits, owner-only permissions.
pub fn read_key(path: &Path) -> Result<[u8; 32], KeyError> {
    use std::os::unix::fs::PermissionsExt;
    let io = |source| KeyError::Io {
        path: path.to_path_buf(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(KeyError::Permissions {
            path: path.to_path_buf(),
            mode,
        });
    }
    if meta.len() > 1024 {
        return Err(KeyError::Format {
            path: path.to_path_buf(),
        });
    }
    let text = std::fs::read_to_string(path).map_err(io)?;
    parse_key(text.trim()).ok_or_else(|| KeyError::Format {
        path: path.to_path_buf(),
    })
}

/// Parses 64 hex digits.
pub fn parse_key(hex: &str) -> Option<[u8; 32]> {
    if hex.len() != 64 || !hex.is_ascii() {
        return None;
    }
    let mut key = [0u8; 32];
    for (i, b) in key.iter_mut().enumerate() {
        *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(key)
}

/// Writes a key file with owner-only permissions, atomically.
pub fn write_key(path: &Path, key: &[u8; 32]) -> std::io::Result<()> {
    let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    let how = crate::atomic_file::Replace {
        owner_only: true,
        ..Default::default()
    };
    crate::atomic_file::replace(path, format!("{hex}\n").as_bytes(), how)
}

/// Who sent an admitted message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sender {
    /// Allowed, and signed where signing is required: its commands would be taken.
    Commanding,
    /// Only its read-only requests are taken (not allowed, or unsigned under MAV_SIGN_RO).
    Reader,
}

/// The bridge's authorization state.
pub struct Auth {
    /// Allowed ground-station system ids; None: any.
    allowed: Option<Vec<u8>>,
    signing: Option<SigningData>,
    key: Option<[u8; 32]>,
    /// Where SETUP_SIGNING stores a new key (None: kept in memory only).
    key_path: Option<PathBuf>,
    pub policy: LinkPolicy,
    /// `--require-signing`: signing required on every network link, with or without a key.
    pub require_signing: bool,
    /// Messages refused, by reason (reported in the shutdown log and counted by tests).
    pub refused: u64,
}

impl Auth {
    pub fn new(allowed: Option<Vec<u8>>, key: Option<[u8; 32]>, key_path: Option<PathBuf>) -> Self {
        let mut a = Self {
            allowed,
            signing: None,
            key: None,
            key_path,
            policy: LinkPolicy::default(),
            require_signing: false,
            refused: 0,
        };
        a.set_key(key);
        a
    }

    fn set_key(&mut self, key: Option<[u8; 32]>) {
        let key = key.filter(|k| k.iter().any(|b| *b != 0));
        self.key = key;
        // allow_unsigned is decided here per message, not by the crate.
        self.signing = key.map(|k| SigningData::from_config(SigningConfig::new(k, 0, true, false)));
    }

    /// Whether outgoing frames are signed (a key is set).
    pub fn signs(&self) -> bool {
        self.signing.is_some()
    }

    /// Signs an outgoing frame serialized with the signed flag.
    pub fn sign(&self, raw: &mut MAVLinkV2MessageRaw) {
        if let Some(s) = &self.signing {
            s.sign_message(raw);
        }
    }

    /// Whether `f` was signed with the key in force (verified, timestamp newer than the last).
    fn verified(&self, f: &InFrame) -> Option<bool> {
        if f.version != MavlinkVersion::V2 || f.bytes.len() < 3 || f.bytes[2] & IFLAG_SIGNED == 0 {
            return None;
        }
        let signing = self.signing.as_ref()?;
        let mut raw = MAVLinkV2MessageRaw::new();
        let buf = raw.as_mut_slice();
        if f.bytes.len() > buf.len() {
            return Some(false);
        }
        buf[..f.bytes.len()].copy_from_slice(&f.bytes);
        let ok = signing.verify_signature(&raw);
        if !ok {
            if let Some(k) = &self.key {
                let mut sig = [0u8; 6];
                raw.calculate_signature(k, &mut sig);
                tracing::debug!(
                    from = f.system_id,
                    link_id = raw.signature_link_id(),
                    timestamp = raw.signature_timestamp(),
                    signature_matches = sig == raw.signature_value(),
                    "signed frame refused"
                );
            }
        }
        Some(ok)
    }

    /// Decides on one inbound message from a link (`serial`: a cable).
    pub fn check(&mut self, f: &InFrame, msg: &MavMessage, serial: bool) -> Result<(), Refusal> {
        self.admit(f, msg, serial).map(|_| ())
    }

    /// As [`check`](Self::check), and says whether the sender could also command the
    /// vehicle. Decided in one pass: a signature verifies only once (its timestamp is then
    /// no longer new).
    pub fn admit(
        &mut self,
        f: &InFrame,
        msg: &MavMessage,
        serial: bool,
    ) -> Result<Sender, Refusal> {
        let r = self.decide(f, msg, serial);
        if r.is_err() {
            self.refused += 1;
        }
        r
    }

    fn decide(&self, f: &InFrame, msg: &MavMessage, serial: bool) -> Result<Sender, Refusal> {
        let signed = self.verified(f);
        if signed == Some(false) {
            return Err(Refusal::BadSignature);
        }
        let allowed = self
            .allowed
            .as_ref()
            .is_none_or(|a| a.contains(&f.system_id));
        let signed_enough = !self.required(serial) || signed.is_some();
        if !is_state_changing(msg) {
            let required =
                self.required(serial) && !self.policy.unsigned_read_only && !accepted_unsigned(msg);
            return if required && signed.is_none() {
                Err(Refusal::Unsigned)
            } else if allowed && signed_enough {
                Ok(Sender::Commanding)
            } else {
                Ok(Sender::Reader)
            };
        }
        if !allowed {
            return Err(Refusal::NotAllowed(f.system_id));
        }
        if !signed_enough {
            return Err(Refusal::Unsigned);
        }
        Ok(Sender::Commanding)
    }

    fn required(&self, serial: bool) -> bool {
        let by_policy = self.signing.is_some()
            && match self.policy.mode {
                0 => false,
                1 => !serial,
                _ => true,
            };
        by_policy || (self.require_signing && !serial)
    }

    /// SETUP_SIGNING: taken on a serial link or when signed with the key in force. Returns
    /// what to tell the ground station.
    pub fn setup(&mut self, f: &InFrame, key: [u8; 32], serial: bool) -> Result<String, String> {
        let signed = self.verified(f) == Some(true);
        if !(serial || signed) {
            return Err(
                "SETUP_SIGNING refused: only on a serial link or signed with the current key"
                    .into(),
            );
        }
        self.set_key(Some(key));
        let what = if self.key.is_some() {
            "MAVLink signing key set"
        } else {
            "MAVLink signing off (all-zero key)"
        };
        if let Some(p) = &self.key_path {
            let stored = match self.key {
                Some(k) => write_key(p, &k),
                None => std::fs::remove_file(p).or_else(|e| {
                    if e.kind() == std::io::ErrorKind::NotFound {
                        Ok(())
                    } else {
                        Err(e)
                    }
                }),
            };
            if let Err(e) = stored {
                return Ok(format!(
                    "{what}, but not saved ({}: {e}): lost at restart",
                    p.display()
                ));
            }
        }
        Ok(what.into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::*;
    use mavlink::{MavHeader, Message};

    const KEY: [u8; 32] = [7u8; 32];

    fn frame(msg: &MavMessage, sysid: u8, key: Option<&SigningData>) -> InFrame {
        let mut raw = MAVLinkV2MessageRaw::new();
        let h = MavHeader {
            system_id: u32::from(sysid),
            component_id: 190,
            sequence: 0,
        };
        match key {
            Some(k) => {
                raw.serialize_message_for_signing(h, msg);
                k.sign_message(&mut raw);
            }
            None => raw.serialize_message(h, msg),
        }
        InFrame {
            peer: 1,
            version: MavlinkVersion::V2,
            system_id: sysid,
            component_id: 190,
            message_id: msg.message_id(),
            bytes: raw.raw_bytes().to_vec(),
            message: Ok(msg.clone()),
            payload: raw.payload().to_vec(),
        }
    }

    fn arm() -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: 1.0,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    }

    fn signer(key: [u8; 32]) -> SigningData {
        SigningData::from_config(SigningConfig::new(key, 3, true, false))
    }

    #[test]
    fn only_a_sender_that_may_command_counts_as_commanding() {
        let gcs = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_GCS,
            ..Default::default()
        });
        let mut a = Auth::new(Some(vec![255]), None, None);
        assert_eq!(
            a.admit(&frame(&gcs, 255, None), &gcs, false),
            Ok(Sender::Commanding)
        );
        assert_eq!(
            a.admit(&frame(&gcs, 99, None), &gcs, false),
            Ok(Sender::Reader)
        );
        // With a key and MAV_SIGN_RO: an unsigned heartbeat is read, not trusted.
        let mut a = Auth::new(None, Some(KEY), None);
        assert_eq!(
            a.admit(&frame(&gcs, 255, None), &gcs, false),
            Ok(Sender::Reader)
        );
        let signed = frame(&gcs, 255, Some(&signer(KEY)));
        assert_eq!(a.admit(&signed, &gcs, false), Ok(Sender::Commanding));
        assert_eq!(a.refused, 0);
    }

    #[test]
    fn a_stranger_may_read_but_not_command() {
        let mut a = Auth::new(Some(vec![255, 245]), None, None);
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        assert_eq!(a.check(&frame(&hb, 99, None), &hb, false), Ok(()));
        assert_eq!(
            a.check(&frame(&arm(), 99, None), &arm(), false),
            Err(Refusal::NotAllowed(99))
        );
        assert_eq!(a.check(&frame(&arm(), 255, None), &arm(), false), Ok(()));
        assert_eq!(a.refused, 1);
    }

    #[test]
    fn with_a_key_unsigned_forged_and_replayed_commands_are_refused_and_signed_ones_taken() {
        let mut a = Auth::new(None, Some(KEY), None);
        let good = signer(KEY);
        let forged = signer([8u8; 32]);
        assert_eq!(
            a.check(&frame(&arm(), 255, None), &arm(), false),
            Err(Refusal::Unsigned)
        );
        assert_eq!(
            a.check(&frame(&arm(), 255, Some(&forged)), &arm(), false),
            Err(Refusal::BadSignature)
        );
        let signed = frame(&arm(), 255, Some(&good));
        assert_eq!(a.check(&signed, &arm(), false), Ok(()));
        // The same frame again: its timestamp is not newer.
        assert_eq!(a.check(&signed, &arm(), false), Err(Refusal::BadSignature));
        // A tampered payload breaks the signature.
        let mut tampered = frame(&arm(), 255, Some(&good));
        tampered.bytes[14] ^= 1;
        assert_eq!(
            a.check(&tampered, &arm(), false),
            Err(Refusal::BadSignature)
        );
        // Read-only requests pass unsigned (MAV_SIGN_RO = 1), not when the policy says no.
        let req = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA::default());
        assert_eq!(a.check(&frame(&req, 255, None), &req, false), Ok(()));
        a.policy.unsigned_read_only = false;
        assert_eq!(
            a.check(&frame(&req, 255, None), &req, false),
            Err(Refusal::Unsigned)
        );
        // MAV_SIGN_CFG 1 exempts serial links, 2 does not.
        assert_eq!(a.check(&frame(&arm(), 255, None), &arm(), true), Ok(()));
        a.policy.mode = 2;
        assert_eq!(
            a.check(&frame(&arm(), 255, None), &arm(), true),
            Err(Refusal::Unsigned)
        );
    }

    #[test]
    fn require_signing_refuses_unsigned_changes_on_the_network_even_without_a_key() {
        let mut a = Auth::new(Some(vec![255]), None, None);
        a.require_signing = true;
        assert_eq!(
            a.check(&frame(&arm(), 255, None), &arm(), false),
            Err(Refusal::Unsigned)
        );
        // A frame signed with some key cannot be verified without one: still refused.
        assert_eq!(
            a.check(&frame(&arm(), 255, Some(&signer(KEY))), &arm(), false),
            Err(Refusal::Unsigned)
        );
        // A cable is exempt, as with MAV_SIGN_CFG 1.
        assert_eq!(a.check(&frame(&arm(), 255, None), &arm(), true), Ok(()));
        // Read-only requests are answered (MAV_SIGN_RO 1); without it only PX4's exceptions.
        let req = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA::default());
        assert_eq!(
            a.admit(&frame(&req, 255, None), &req, false),
            Ok(Sender::Reader)
        );
        a.policy.unsigned_read_only = false;
        assert_eq!(
            a.check(&frame(&req, 255, None), &req, false),
            Err(Refusal::Unsigned)
        );
        let radio = MavMessage::RADIO_STATUS(RADIO_STATUS_DATA::default());
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        assert_eq!(
            a.admit(&frame(&radio, 255, None), &radio, false),
            Ok(Sender::Reader)
        );
        assert_eq!(
            a.admit(&frame(&hb, 255, None), &hb, false),
            Ok(Sender::Reader)
        );
        // With a key, a signed change is taken.
        let mut a = Auth::new(Some(vec![255]), Some(KEY), None);
        a.require_signing = true;
        a.policy.mode = 0;
        assert_eq!(
            a.check(&frame(&arm(), 255, None), &arm(), false),
            Err(Refusal::Unsigned)
        );
        assert_eq!(
            a.check(&frame(&arm(), 255, Some(&signer(KEY))), &arm(), false),
            Ok(())
        );
    }

    #[test]
    fn setup_signing_is_taken_on_a_cable_or_signed_with_the_current_key_only() {
        let dir = std::env::temp_dir().join(format!("octoftc-key-{}", std::process::id()));
        let path = dir.join("signing.key");
        let mut a = Auth::new(None, None, Some(path.clone()));
        let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        assert!(a.setup(&frame(&msg, 255, None), KEY, false).is_err());
        assert!(!a.signs());
        assert!(a.setup(&frame(&msg, 255, None), KEY, true).is_ok());
        assert!(a.signs());
        assert_eq!(read_key(&path).unwrap(), KEY);
        // Rotation over the air: signed with the old key.
        let new = [9u8; 32];
        assert!(a
            .setup(&frame(&msg, 255, Some(&signer(KEY))), new, false)
            .is_ok());
        assert_eq!(read_key(&path).unwrap(), new);
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_key_file_readable_by_others_or_malformed_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("octoftc-keyperm-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("k");
        write_key(&path, &KEY).unwrap();
        assert_eq!(read_key(&path).unwrap(), KEY);
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        assert!(matches!(read_key(&path), Err(KeyError::Permissions { .. })));
        std::fs::write(&path, "xyz\n").unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert!(matches!(read_key(&path), Err(KeyError::Format { .. })));
        let _ = std::fs::remove_dir_all(dir);
    }
}
