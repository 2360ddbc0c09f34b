//! ArduPilot's packed parameter list, `@PARAM/param.pck`, served read-only over MAVLink FTP: the
//! whole list in one download. MAVProxy asks for it first at connect (it falls back to
//! PARAM_REQUEST_LIST only a tick later); Mission Planner reads it too.
//!
//! The layout (ArduPilot's `libraries/AP_Filesystem/README.md`, decoded by MAVProxy's
//! `param_ftp.ftp_param_decode`), little-endian:
//! - header: u16 magic ([`MAGIC`], or [`MAGIC_WITH_DEFAULTS`] when entries may carry their
//!   default), u16 entries in the file, u16 parameters the vehicle has;
//! - one entry per parameter: a byte `type | flags << 4` (type 3 INT32, 4 FLOAT; flag bit 0: the
//!   default follows the value), a byte `common | (suffix_len - 1) << 4` (the name is the first
//!   `common` bytes of the previous entry's name, then `suffix_len` bytes that follow), the
//!   suffix, the value (an INT32 as an i32, not PX4's bytewise float), then the default if
//!   flagged.
//!
//! ArduPilot puts zero pad bytes before an entry whose value would cross a read block: it packs
//! every block afresh from the live values, and a lost block read again must not join halves of
//! two different values. Here the file is a snapshot taken at open and held by the FTP session,
//! so every read of it returns the same bytes and no padding is needed (decoders skip zeros
//! between entries anyway).

use crate::params::{ParamStore, ParamType};

/// The path under which FTP serves the file (a query string may follow after `?`).
pub const PATH: &str = "@PARAM/param.pck";
/// The header magic of a file without defaults.
pub const MAGIC: u16 = 0x671b;
/// The header magic of a file whose entries may carry their default.
pub const MAGIC_WITH_DEFAULTS: u16 = 0x671c;
/// Header bytes.
pub const HEADER_LEN: usize = 6;
/// Longest parameter name (MAVLink's param_id).
pub const MAX_NAME: usize = 16;
/// Type codes (ArduPilot's `ap_var_type`).
pub const TYPE_INT32: u8 = 3;
pub const TYPE_FLOAT: u8 = 4;
/// Flag bit: the default follows the value.
pub const FLAG_DEFAULT: u8 = 1;
/// The common prefix is a nibble: at most 15 bytes are taken from the previous name.
const MAX_COMMON: usize = 15;

/// Why a file cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PckError {
    #[error("bad param.pck query {0:?}")]
    BadQuery(String),
    #[error("parameter name {0:?} is not 1 to 16 bytes without NUL")]
    BadName(String),
    #[error("{0}: its default is of another type than its value")]
    DefaultType(String),
    #[error("{0} parameters: more than the header can count")]
    TooMany(usize),
    #[error("start {start} is past the last of the {total} parameters")]
    StartPastEnd { start: usize, total: usize },
}

/// A parameter value in its native type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    Int32(i32),
    Float(f32),
}

impl Value {
    fn type_code(self) -> u8 {
        match self {
            Value::Int32(_) => TYPE_INT32,
            Value::Float(_) => TYPE_FLOAT,
        }
    }

    fn bytes(self) -> [u8; 4] {
        match self {
            Value::Int32(v) => v.to_le_bytes(),
            Value::Float(v) => v.to_le_bytes(),
        }
    }
}

/// One parameter of the file.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry<'a> {
    pub name: &'a str,
    pub value: Value,
    /// Written only in a file with defaults, and only when it differs from the value (as
    /// ArduPilot: the decoder takes the value as the default of an entry without one).
    pub default: Option<Value>,
}

/// What the query string after `param.pck?` asks for (ArduPilot's keys).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Query {
    /// Index of the first parameter (`start=N`).
    pub start: usize,
    /// How many at most (`count=N`; 0: all).
    pub count: usize,
    /// `withdefaults=1`: MAGIC_WITH_DEFAULTS and the defaults that differ.
    pub with_defaults: bool,
}

impl Query {
    /// Parses `key=value&...` (without the `?`). Unknown keys are ignored, as ArduPilot does;
    /// a known key with a bad value is refused.
    pub fn parse(q: &str) -> Result<Self, PckError> {
        let bad = || PckError::BadQuery(q.to_string());
        let mut out = Query::default();
        for pair in q.split('&').filter(|p| !p.is_empty()) {
            let (key, value) = pair.split_once('=').unwrap_or((pair, ""));
            let number = || {
                value
                    .parse::<u16>()
                    .ok()
                    .filter(|n| *n < u16::MAX)
                    .map(usize::from)
                    .ok_or_else(bad)
            };
            match key {
                "start" => out.start = number()?,
                "count" => out.count = number()?,
                "withdefaults" => {
                    out.with_defaults = match value {
                        "0" => false,
                        "1" => true,
                        _ => return Err(bad()),
                    }
                }
                _ => {}
            }
        }
        Ok(out)
    }
}

/// The query of an FTP path if it names the file (`@PARAM/param.pck`, optionally `?query`);
/// None for any other path.
pub fn query_of(path: &str) -> Option<Result<Query, PckError>> {
    let rest = path.strip_prefix(PATH)?;
    match rest.strip_prefix('?') {
        Some(q) => Some(Query::parse(q)),
        None if rest.is_empty() => Some(Ok(Query::default())),
        None => None,
    }
}

/// Packs `entries` of a vehicle with `total` parameters. Defaults are written only when
/// `with_defaults` (the magic says so).
pub fn encode(entries: &[Entry], total: usize, with_defaults: bool) -> Result<Vec<u8>, PckError> {
    let count = |n: usize| u16::try_from(n).map_err(|_| PckError::TooMany(n));
    let magic = if with_defaults {
        MAGIC_WITH_DEFAULTS
    } else {
        MAGIC
    };
    let mut out = Vec::with_capacity(HEADER_LEN + entries.len() * 12);
    out.extend_from_slice(&magic.to_le_bytes());
    out.extend_from_slice(&count(entries.len())?.to_le_bytes());
    out.extend_from_slice(&count(total.max(entries.len()))?.to_le_bytes());
    let mut last: &[u8] = &[];
    for e in entries {
        let name = e.name.as_bytes();
        if name.is_empty() || name.len() > MAX_NAME || name.contains(&0) {
            return Err(PckError::BadName(e.name.to_string()));
        }
        // At least one byte of suffix: a name that is a prefix of the previous one still needs
        // its length said.
        let common = name
            .iter()
            .zip(last)
            .take_while(|(a, b)| a == b)
            .count()
            .min(MAX_COMMON)
            .min(name.len() - 1);
        let suffix = &name[common..];
        let default = match e.default {
            Some(d) if with_defaults && d.type_code() != e.value.type_code() => {
                return Err(PckError::DefaultType(e.name.to_string()))
            }
            Some(d) if with_defaults && d.bytes() != e.value.bytes() => Some(d),
            _ => None,
        };
        let flags = if default.is_some() { FLAG_DEFAULT } else { 0 };
        out.push(e.value.type_code() | (flags << 4));
        // common <= 15 and 1 <= suffix.len() <= 16: both fit their nibble.
        out.push(common as u8 | (((suffix.len() - 1) as u8) << 4));
        out.extend_from_slice(suffix);
        out.extend_from_slice(&e.value.bytes());
        if let Some(d) = default {
            out.extend_from_slice(&d.bytes());
        }
        last = name;
    }
    Ok(out)
}

/// A parameter's value as param.pck carries it: the value PARAM_VALUE sends, natively typed.
fn native(kind: ParamType, v: f32) -> Value {
    match kind {
        ParamType::Int32 => Value::Int32(v as i32),
        ParamType::Real32 => Value::Float(v),
    }
}

/// The file of `store` as it is now, in index order (the indices PARAM_VALUE gives), every
/// parameter PARAM_REQUEST_LIST sends (fixed and volatile ones too).
pub fn snapshot(store: &ParamStore, q: &Query) -> Result<Vec<u8>, PckError> {
    let total = store.len();
    if q.start >= total {
        return Err(PckError::StartPastEnd {
            start: q.start,
            total,
        });
    }
    let end = match q.count {
        0 => total,
        n => q.start.saturating_add(n).min(total),
    };
    let entries: Vec<Entry> = (q.start..end)
        .filter_map(|i| {
            let def = store.def(i)?;
            Some(Entry {
                name: def.name,
                value: native(def.kind, store.value(i)?),
                default: store.default_value(i).map(|d| native(def.kind, d)),
            })
        })
        .collect();
    encode(&entries, total, q.with_defaults)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::ftc::StrategyKind;
    use crate::params::Model;

    fn store() -> ParamStore {
        ParamStore::new(Model::of(&Config::paper(), StrategyKind::Stsmc))
    }

    /// (name, value, default) of one decoded entry.
    type Decoded = (String, Value, Option<Value>);

    /// A decoder written from the format description, as strict as MAVProxy's: the header's
    /// counts and the entries.
    fn decode(b: &[u8]) -> (u16, u16, u16, Vec<Decoded>) {
        let h = |i: usize| u16::from_le_bytes([b[i], b[i + 1]]);
        let (magic, num, total) = (h(0), h(2), h(4));
        assert!(magic == MAGIC || magic == MAGIC_WITH_DEFAULTS, "{magic:#x}");
        let mut at = HEADER_LEN;
        let mut last: Vec<u8> = Vec::new();
        let mut out = Vec::new();
        while at < b.len() {
            if b[at] == 0 {
                at += 1;
                continue;
            }
            let (kind, flags) = (b[at] & 0x0f, b[at] >> 4);
            let (common, len) = (
                usize::from(b[at + 1] & 0x0f),
                usize::from(b[at + 1] >> 4) + 1,
            );
            let mut name = last[..common].to_vec();
            name.extend_from_slice(&b[at + 2..at + 2 + len]);
            at += 2 + len;
            let mut read = || {
                let v = [b[at], b[at + 1], b[at + 2], b[at + 3]];
                at += 4;
                match kind {
                    TYPE_INT32 => Value::Int32(i32::from_le_bytes(v)),
                    TYPE_FLOAT => Value::Float(f32::from_le_bytes(v)),
                    k => panic!("type {k}"),
                }
            };
            let value = read();
            let default = (magic == MAGIC_WITH_DEFAULTS && flags & FLAG_DEFAULT != 0).then(read);
            out.push((String::from_utf8(name.clone()).unwrap(), value, default));
            last = name;
        }
        (magic, num, total, out)
    }

    #[test]
    fn entries_are_packed_byte_for_byte_as_the_format_says() {
        let e = |name, value, default| Entry {
            name,
            value,
            default,
        };
        let entries = [
            e("AB", Value::Int32(1), None),
            // Two bytes in common with AB, suffix "C".
            e("ABC", Value::Float(1.0), Some(Value::Float(2.0))),
            // Nothing in common: the second byte is all zero (and not a pad byte: it is not
            // at an entry's start).
            e("X", Value::Int32(-2), Some(Value::Int32(-2))),
        ];
        #[rustfmt::skip]
        let want = [
            0x1b, 0x67, 3, 0, 5, 0,
            0x03, 0x10, b'A', b'B', 1, 0, 0, 0,
            0x04, 0x02, b'C', 0x00, 0x00, 0x80, 0x3f,
            0x03, 0x00, b'X', 0xfe, 0xff, 0xff, 0xff,
        ];
        assert_eq!(encode(&entries, 5, false).unwrap(), want);
        // With defaults: the magic, and ABC's differing default after its value (flag bit 0 in
        // the high nibble); X's equal default is left out.
        #[rustfmt::skip]
        let want = [
            0x1c, 0x67, 3, 0, 5, 0,
            0x03, 0x10, b'A', b'B', 1, 0, 0, 0,
            0x14, 0x02, b'C', 0x00, 0x00, 0x80, 0x3f, 0x00, 0x00, 0x00, 0x40,
            0x03, 0x00, b'X', 0xfe, 0xff, 0xff, 0xff,
        ];
        assert_eq!(encode(&entries, 5, true).unwrap(), want);
    }

    #[test]
    fn name_compression_keeps_to_its_nibbles() {
        let f = |name| Entry {
            name,
            value: Value::Float(0.0),
            default: None,
        };
        let b = encode(
            &[
                f("MPC_XY_VEL_MAX"),
                // 16 bytes, 4 in common: suffix of 12, (12 - 1) << 4 | 4.
                f("MPC_Z_VEL_MAX_UP"),
                // 16 in common with the next but the nibble holds 15: suffix "P" then "Q".
                f("ABCDEFGHIJKLMNOP"),
                f("ABCDEFGHIJKLMNOQ"),
                // A prefix of the previous name: one byte less in common, suffix "O".
                f("ABCDEFGHIJKLMNO"),
                // 16 bytes, nothing in common: (16 - 1) << 4.
                f("ZZZZZZZZZZZZZZZZ"),
            ],
            6,
            false,
        )
        .unwrap();
        let second = HEADER_LEN + 2 + 14 + 4;
        assert_eq!(b[second + 1], 0xb4);
        assert_eq!(&b[second + 2..second + 14], b"Z_VEL_MAX_UP");
        let fourth = second + 2 + 12 + 4 + 2 + 16 + 4;
        assert_eq!(&b[fourth..fourth + 3], &[TYPE_FLOAT, 0x0f, b'Q']);
        let fifth = fourth + 2 + 1 + 4;
        assert_eq!(&b[fifth..fifth + 3], &[TYPE_FLOAT, 0x0e, b'O']);
        let sixth = fifth + 2 + 1 + 4;
        assert_eq!(b[sixth + 1], 0xf0);
        let (_, _, _, got) = decode(&b);
        let names: Vec<&str> = got.iter().map(|g| g.0.as_str()).collect();
        assert_eq!(
            names,
            [
                "MPC_XY_VEL_MAX",
                "MPC_Z_VEL_MAX_UP",
                "ABCDEFGHIJKLMNOP",
                "ABCDEFGHIJKLMNOQ",
                "ABCDEFGHIJKLMNO",
                "ZZZZZZZZZZZZZZZZ"
            ]
        );
    }

    #[test]
    fn bad_names_and_mixed_defaults_are_errors_not_panics() {
        let one = |name: &'static str, default| {
            encode(
                &[Entry {
                    name,
                    value: Value::Int32(0),
                    default,
                }],
                1,
                true,
            )
        };
        for name in ["", "SEVENTEEN_LETTERS", "A\0B"] {
            assert_eq!(one(name, None), Err(PckError::BadName(name.into())));
        }
        assert_eq!(
            one("A", Some(Value::Float(0.0))),
            Err(PckError::DefaultType("A".into()))
        );
        let many: Vec<Entry> = (0..70_000)
            .map(|_| Entry {
                name: "A",
                value: Value::Int32(0),
                default: None,
            })
            .collect();
        assert_eq!(encode(&many, 0, false), Err(PckError::TooMany(70_000)));
    }

    #[test]
    fn the_snapshot_holds_every_parameter_as_param_value_sends_it() {
        let mut s = store();
        s.set("MIS_TAKEOFF_ALT", 3.5, None).unwrap();
        s.set("COM_DL_LOSS_T", 12.0, None).unwrap();
        let (magic, num, total, got) = decode(&snapshot(&s, &Query::default()).unwrap());
        assert_eq!(
            (magic, usize::from(num), usize::from(total)),
            (MAGIC, s.len(), s.len())
        );
        assert_eq!(got.len(), s.len());
        for (i, (name, value, default)) in got.iter().enumerate() {
            let def = s.def(i).unwrap();
            assert_eq!(name, def.name);
            assert_eq!(*value, native(def.kind, s.value(i).unwrap()), "{name}");
            assert_eq!(*default, None);
        }
        let at = |name| got[s.index_of(name).unwrap()].1;
        assert_eq!(at("COM_DL_LOSS_T"), Value::Int32(12));
        assert_eq!(at("MIS_TAKEOFF_ALT"), Value::Float(3.5));
        assert_eq!(at("CAL_MAG0_ROT"), Value::Int32(-1), "fixed ones too");
        assert_eq!(at("SYS_FAILURE_EN"), Value::Int32(0), "volatile ones too");

        // With defaults: only the two changed parameters carry one, the defaults before.
        let q = Query {
            with_defaults: true,
            ..Default::default()
        };
        let (magic, _, _, got) = decode(&snapshot(&s, &q).unwrap());
        assert_eq!(magic, MAGIC_WITH_DEFAULTS);
        let with: Vec<(&str, Option<Value>)> = got
            .iter()
            .filter(|g| g.2.is_some())
            .map(|g| (g.0.as_str(), g.2))
            .collect();
        let fresh = store();
        let default_of = |name| {
            let i = fresh.index_of(name).unwrap();
            native(fresh.def(i).unwrap().kind, fresh.value(i).unwrap())
        };
        assert_eq!(
            with,
            [
                ("MIS_TAKEOFF_ALT", Some(default_of("MIS_TAKEOFF_ALT"))),
                ("COM_DL_LOSS_T", Some(default_of("COM_DL_LOSS_T"))),
            ]
        );
    }

    #[test]
    fn start_and_count_select_a_range_and_the_header_still_counts_all() {
        let s = store();
        let q = Query {
            start: 2,
            count: 3,
            with_defaults: false,
        };
        let (_, num, total, got) = decode(&snapshot(&s, &q).unwrap());
        assert_eq!((num, usize::from(total)), (3, s.len()));
        let names: Vec<&str> = got.iter().map(|g| g.0.as_str()).collect();
        let want: Vec<&str> = (2..5).map(|i| s.def(i).unwrap().name).collect();
        assert_eq!(names, want);
        // The first entry of a range has nothing to share a prefix with.
        assert_eq!(snapshot(&s, &q).unwrap()[HEADER_LEN + 1] & 0x0f, 0);
        let tail = Query {
            start: s.len() - 1,
            count: 100,
            with_defaults: false,
        };
        assert_eq!(decode(&snapshot(&s, &tail).unwrap()).1, 1);
        let past = Query {
            start: s.len(),
            ..Default::default()
        };
        assert!(matches!(
            snapshot(&s, &past),
            Err(PckError::StartPastEnd { .. })
        ));
    }

    #[test]
    fn paths_and_queries() {
        assert_eq!(query_of("@PARAM/param.pck"), Some(Ok(Query::default())));
        assert_eq!(
            query_of("@PARAM/param.pck?withdefaults=1"),
            Some(Ok(Query {
                with_defaults: true,
                ..Default::default()
            }))
        );
        assert_eq!(
            query_of("@PARAM/param.pck?start=5&count=10&withdefaults=0&future=x"),
            Some(Ok(Query {
                start: 5,
                count: 10,
                with_defaults: false
            }))
        );
        for bad in [
            "withdefaults=2",
            "withdefaults",
            "start=-1",
            "start=65535",
            "count=x",
        ] {
            assert!(
                matches!(
                    query_of(&format!("@PARAM/param.pck?{bad}")),
                    Some(Err(PckError::BadQuery(_)))
                ),
                "{bad}"
            );
        }
        for other in [
            "@PARAM/param.pckx",
            "@PARAM/other",
            "/@PARAM/param.pck",
            "@SYS/threads.txt",
        ] {
            assert_eq!(query_of(other), None, "{other}");
        }
    }
}
