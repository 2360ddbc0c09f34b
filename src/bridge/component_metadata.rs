//! Component metadata (MAVLink's component information protocol), as QGroundControl reads it:
//! REQUEST_MESSAGE(COMPONENT_METADATA) answers with the CRC and the MAVLink FTP URI of the
//! "general" metadata file, which lists the other metadata files; here one, the parameter
//! metadata, generated from the parameter table (`params::table`), so that QGroundControl
//! shows our descriptions, units, ranges and enum names instead of its bundled PX4 metadata.
//!
//! Both files are JSON, uncompressed (QGroundControl inflates only names ending in `.xz` /
//! `.lzma`; a `.json` is read as it is), made from the parameter store on each request (the
//! same bytes every time: the order is the table's, the keys fixed), and served by
//! [`super::ftp`] under `/metadata/` (not listed). The CRC is PX4's (`crc32part` from 0 over the
//! file's bytes: the checksums PX4 generates for its own metadata); QGroundControl does not
//! check it but files its cache under it, so it changes whenever the file does (a new parameter,
//! a description, a default from the configuration file).
//!
//! The parameter file follows MAVLink's `parameter.schema.json` with PX4's and QGroundControl's
//! `version` 1 (QGC 4.4's `CompInfoParam` refuses any other): per parameter `name`, `type`
//! (`Int32` / `Float`), `group`, `category`, `shortDesc`, `longDesc`, `units`, `default`,
//! `decimalPlaces`, `min`, `max`, `values` (enum labels), `bitmask` (bit names), `rebootRequired`
//! where true and `volatile` where QGroundControl's own PX4 metadata says so (it leaves those out
//! of `_HASH_CHECK`, and so does [`ParamStore::qgc_hash`]). Fixed parameters (a fact of this
//! vehicle) have their one value as both `min` and `max`.

use crate::params::{crc32_part, ParamStore, ParamType, QGC_VOLATILE};
use mavlink::dialects::common::{MavMessage, COMPONENT_INFORMATION_DATA, COMPONENT_METADATA_DATA};
use mavlink::types::CharArray;
use serde_json::{json, Value};

/// Where [`super::ftp`] serves the files (the path after `/`).
pub const DIR: &str = "metadata";
pub const GENERAL_NAME: &str = "general.json";
pub const PARAMETERS_NAME: &str = "parameters.json";
/// The URIs as QGroundControl's FTP manager reads them: `mftp://` then the path (it keeps the
/// slash, asking for `/metadata/...`).
pub const GENERAL_URI: &str = "mftp://metadata/general.json";
pub const PARAMETERS_URI: &str = "mftp://metadata/parameters.json";
/// COMP_METADATA_TYPE_PARAMETER.
const TYPE_PARAMETER: u32 = 1;

/// A served metadata file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum File {
    General,
    Parameters,
}

impl File {
    /// The file a name under [`DIR`] names.
    pub fn named(name: &str) -> Option<File> {
        match name {
            GENERAL_NAME => Some(File::General),
            PARAMETERS_NAME => Some(File::Parameters),
            _ => None,
        }
    }

    /// Its bytes, made from `store`.
    pub fn bytes(self, store: &ParamStore) -> Vec<u8> {
        match self {
            File::General => general_file(store),
            File::Parameters => parameter_file(store),
        }
    }
}

/// The CRC a metadata file is announced with (PX4's: CRC-32 without inversions, from 0).
pub fn crc(bytes: &[u8]) -> u32 {
    crc32_part(0, bytes)
}

/// A value as JSON: an INT32 as an integer, a REAL32 as the shortest decimal of its f32 (0.3,
/// not 0.30000001192092896).
fn number(kind: ParamType, v: f64) -> Value {
    match kind {
        ParamType::Int32 => json!(v.round() as i64),
        ParamType::Real32 => {
            let shortest = format!("{}", v as f32).parse::<f64>().unwrap_or(v);
            json!(shortest)
        }
    }
}

/// The parameter metadata file: every parameter the store serves, in its order.
pub fn parameter_file(store: &ParamStore) -> Vec<u8> {
    let mut parameters = Vec::with_capacity(store.len());
    for i in 0..store.len() {
        let Some(p) = store.def(i) else { continue };
        let default = store.default_value(i).map_or(p.default, f64::from);
        let mut o = serde_json::Map::new();
        o.insert("name".into(), json!(p.name));
        let kind = match p.kind {
            ParamType::Int32 => "Int32",
            ParamType::Real32 => "Float",
        };
        o.insert("type".into(), json!(kind));
        o.insert("group".into(), json!(p.group.label()));
        o.insert("category".into(), json!("Standard"));
        o.insert("shortDesc".into(), json!(p.short));
        if !p.long.is_empty() {
            o.insert("longDesc".into(), json!(p.long));
        }
        if !p.unit.is_empty() {
            o.insert("units".into(), json!(p.unit));
        }
        o.insert("default".into(), number(p.kind, default));
        o.insert("decimalPlaces".into(), json!(p.decimals));
        o.insert("min".into(), number(p.kind, p.min));
        o.insert("max".into(), number(p.kind, p.max));
        if !p.values.is_empty() {
            let values: Vec<Value> = p
                .values
                .iter()
                .map(|(v, label)| json!({ "value": v, "description": label }))
                .collect();
            o.insert("values".into(), Value::Array(values));
        }
        if !p.bits.is_empty() {
            let bits: Vec<Value> = p
                .bits
                .iter()
                .map(|(bit, label)| json!({ "index": bit, "description": label }))
                .collect();
            o.insert("bitmask".into(), Value::Array(bits));
        }
        if p.reboot_required() {
            o.insert("rebootRequired".into(), json!(true));
        }
        if QGC_VOLATILE.contains(&p.name) {
            o.insert("volatile".into(), json!(true));
        }
        parameters.push(Value::Object(o));
    }
    let file = json!({ "version": 1, "parameters": parameters });
    serde_json::to_vec(&file).unwrap_or_default()
}

/// The general metadata file: who we are and where the parameter metadata is, with its CRC.
pub fn general_file(store: &ParamStore) -> Vec<u8> {
    let parameters = parameter_file(store);
    let file = json!({
        "version": 1,
        "vendorName": "octoftc",
        "modelName": "coaxial octorotor (octoftc)",
        "firmwareVersion": env!("CARGO_PKG_VERSION"),
        "metadataTypes": [{
            "type": TYPE_PARAMETER,
            "uri": PARAMETERS_URI,
            "fileCrc": crc(&parameters),
        }],
    });
    serde_json::to_vec(&file).unwrap_or_default()
}

/// COMPONENT_METADATA: the general file's CRC and URI.
pub fn component_metadata(store: &ParamStore, time_boot_ms: u32) -> MavMessage {
    MavMessage::COMPONENT_METADATA(COMPONENT_METADATA_DATA {
        time_boot_ms,
        file_crc: crc(&general_file(store)),
        uri: uri_field(GENERAL_URI),
    })
}

/// COMPONENT_INFORMATION (deprecated; what older clients ask for): the same general file, no
/// peripherals.
pub fn component_information(store: &ParamStore, time_boot_ms: u32) -> MavMessage {
    MavMessage::COMPONENT_INFORMATION(COMPONENT_INFORMATION_DATA {
        time_boot_ms,
        general_metadata_file_crc: crc(&general_file(store)),
        peripherals_metadata_file_crc: 0,
        general_metadata_uri: uri_field(GENERAL_URI),
        peripherals_metadata_uri: uri_field(""),
    })
}

/// A NUL-padded 100-byte URI field.
fn uri_field(uri: &str) -> CharArray<100> {
    let mut a = [0u8; 100];
    let n = uri.len().min(99);
    a[..n].copy_from_slice(&uri.as_bytes()[..n]);
    CharArray::from(a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Model;

    fn store() -> ParamStore {
        ParamStore::new(Model::default())
    }

    fn parsed(bytes: &[u8]) -> Value {
        serde_json::from_slice(bytes).expect("valid JSON")
    }

    #[test]
    fn the_parameter_file_covers_every_parameter_served_with_its_metadata() {
        let s = store();
        let f = parsed(&parameter_file(&s));
        assert_eq!(f["version"], 1);
        let params = f["parameters"].as_array().unwrap();
        assert_eq!(params.len(), s.len());
        for (i, p) in params.iter().enumerate() {
            assert_eq!(p["name"], s.def(i).unwrap().name);
            assert!(matches!(p["type"].as_str(), Some("Int32" | "Float")), "{p}");
            assert!(!p["shortDesc"].as_str().unwrap_or("").is_empty(), "{p}");
        }
        let by_name = |n: &str| params.iter().find(|p| p["name"] == n).unwrap().clone();
        let ftc = by_name("FTC_MODE");
        assert_eq!(ftc["type"], "Int32");
        assert_eq!(ftc["default"], 0);
        assert_eq!(
            ftc["values"][0],
            json!({"value": 0, "description": "STSMC"})
        );
        assert_eq!(ftc["values"][2]["description"], "Adaptive (ASMCA)");
        assert!(ftc["longDesc"].as_str().unwrap().contains("fault-tolerant"));
        let vel = by_name("TRJ_MAX_VEL");
        assert_eq!(vel["units"], "m/s");
        assert_eq!(vel["type"], "Float");
        // The shortest decimal of the f32, not its f64 expansion.
        assert_eq!(vel["default"], json!(0.3));
        assert_eq!(by_name("CTL_RATE_HZ")["rebootRequired"], true);
        assert!(by_name("FTC_MODE").get("rebootRequired").is_none());
        assert_eq!(by_name("SENS_DPRES_OFF")["volatile"], true);
    }

    #[test]
    fn the_general_file_points_at_the_parameter_file_with_its_crc_and_the_message_at_the_general_file(
    ) {
        let s = store();
        let g = parsed(&general_file(&s));
        assert_eq!(g["version"], 1);
        let t = &g["metadataTypes"][0];
        assert_eq!(t["type"], 1);
        assert_eq!(t["uri"], PARAMETERS_URI);
        assert_eq!(t["fileCrc"], crc(&parameter_file(&s)));
        // The same bytes every time (the CRC QGC caches under stays valid).
        assert_eq!(general_file(&s), general_file(&s));
        let MavMessage::COMPONENT_METADATA(m) = component_metadata(&s, 5) else {
            panic!("not COMPONENT_METADATA")
        };
        assert_eq!(m.file_crc, crc(&general_file(&s)));
        assert_eq!(m.uri.to_str().unwrap(), GENERAL_URI);
        // A changed default (a configuration file's) changes the file and its CRC.
        let mut model = Model::default();
        model.settings.trajectory.max_speed_m_s = 0.5;
        let other = ParamStore::new(model);
        assert_ne!(crc(&parameter_file(&other)), crc(&parameter_file(&s)));
    }

    #[test]
    fn ftp_serves_both_files_as_qgc_asks_for_them_and_nothing_else_under_metadata() {
        use crate::bridge::ftp::{err, op, Ftp, Payload, Roots};
        let s = store();
        let mut ftp = Ftp::new(Roots::default());
        let now = std::time::Instant::now();
        let mut ask = |opcode: u8, session: u8, offset: u32, path: &[u8]| {
            let r = Payload {
                seq: 1,
                session,
                opcode,
                size: if path.is_empty() {
                    239
                } else {
                    path.len() as u8
                },
                offset,
                data: path.to_vec(),
                ..Default::default()
            };
            ftp.handle((1, 255, 190), now, &r, &s)
                .expect("a direct reply")
        };
        // QGC's FTP manager keeps the slash of "mftp://": it opens "/metadata/general.json".
        for (session, uri, want) in [
            (0, GENERAL_URI, general_file(&s)),
            (1, PARAMETERS_URI, parameter_file(&s)),
        ] {
            let path = &uri["mftp:/".len()..];
            let r = ask(op::OPEN_FILE_RO, session, 0, path.as_bytes());
            assert_eq!(r.opcode, op::ACK, "{path}");
            assert_eq!(r.data, (want.len() as u32).to_le_bytes(), "{path}");
            let mut got = Vec::new();
            loop {
                let r = ask(op::READ_FILE, session, got.len() as u32, b"");
                if r.opcode == op::NAK {
                    assert_eq!(r.data[0], err::EOF);
                    break;
                }
                got.extend_from_slice(&r.data);
            }
            assert_eq!(got, want, "{path}");
        }
        for bad in [
            &b"/metadata/secret.json"[..],
            b"/metadata/../parameters.params",
        ] {
            let r = ask(op::OPEN_FILE_RO, 2, 0, bad);
            assert_eq!((r.opcode, r.data[0]), (op::NAK, err::FILE_NOT_FOUND));
        }
    }

    #[test]
    fn the_crc_is_px4s_crc32_part_from_zero() {
        // 0xCBF43926 is the standard (inverted) CRC-32 of "123456789"; without the inversions
        // from 0 it is this one (PX4's generated checksums).
        assert_eq!(crc(b"123456789"), 0x2DFD_2D88);
        assert_eq!(File::named("general.json"), Some(File::General));
        assert_eq!(File::named("secret"), None);
    }
}
