//! MAVLink FTP (FILE_TRANSFER_PROTOCOL, message 110): a read-only file server for the logs
//! directory and the parameter file, as PX4's `mavlink_ftp.cpp` serves its SD card.
//!
//! The pure part ([`Payload`], [`Ftp`]) decodes a request, answers it from the served roots and
//! keeps the sessions; the `impl Bridge` block at the end sends the replies and paces bursts.
//!
//! The namespace is virtual: `/` holds `logs/` (the state directory's logs, regular files only)
//! and `parameters.params`; nothing else of the state directory (the signing key!) is reachable.
//! Paths with `.`/`..` components, symlinks and anything resolving outside a root are refused.
//! Besides, ArduPilot's `@PARAM/param.pck` ([`super::param_pck`]) is served: a snapshot of the
//! parameters taken at open, held by the session (not listed, as ArduPilot's is not), and so are
//! the component metadata files `/metadata/general.json` and `/metadata/parameters.json`
//! ([`super::component_metadata`], what QGroundControl downloads at connect; not listed).
//! Where we differ from PX4: writes are refused (FileProtected; the opcodes are state-changing in
//! [`super::auth`] as well), a session id is the client's own (MAVProxy keeps using its number
//! whatever the ACK says: ArduPilot's behaviour), TerminateSession is always ACKed (idempotent for
//! retries), CalcFileCRC32 is not served (it would read a whole log in the bridge task), and
//! `@PARAM/param.pck` is served (PX4 has no such file: MAVProxy would fall back to
//! PARAM_REQUEST_LIST only at its next 1 Hz check).

use super::component_metadata;
use super::param_pck;
use super::*;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// FILE_TRANSFER_PROTOCOL payload length.
pub const PAYLOAD_LEN: usize = 251;
/// Header bytes before the data.
pub const HEADER_LEN: usize = 12;
/// Data bytes a payload carries at most.
pub const MAX_DATA: usize = PAYLOAD_LEN - HEADER_LEN;
/// Open files at once, all clients together (each holds a file descriptor).
pub const MAX_SESSIONS: usize = 4;
/// A session unused this long may be taken over by a new open (a client that vanished).
pub const SESSION_IDLE: Duration = Duration::from_secs(10);
/// Concurrent bursts (one per asker at most).
pub const MAX_BURSTS: usize = MAX_SESSIONS;
/// Directory entries looked at per listing request (a huge directory costs bounded time).
const MAX_DIR_ENTRIES: usize = 4096;

/// Opcodes (mavlink.io FTP "Opcodes").
pub mod op {
    pub const NONE: u8 = 0;
    pub const TERMINATE_SESSION: u8 = 1;
    pub const RESET_SESSIONS: u8 = 2;
    pub const LIST_DIRECTORY: u8 = 3;
    pub const OPEN_FILE_RO: u8 = 4;
    pub const READ_FILE: u8 = 5;
    pub const CREATE_FILE: u8 = 6;
    pub const WRITE_FILE: u8 = 7;
    pub const REMOVE_FILE: u8 = 8;
    pub const CREATE_DIRECTORY: u8 = 9;
    pub const REMOVE_DIRECTORY: u8 = 10;
    pub const OPEN_FILE_WO: u8 = 11;
    pub const TRUNCATE_FILE: u8 = 12;
    pub const RENAME: u8 = 13;
    pub const CALC_FILE_CRC32: u8 = 14;
    pub const BURST_READ_FILE: u8 = 15;
    pub const ACK: u8 = 128;
    pub const NAK: u8 = 129;
}

/// NAK error codes (data\[0\] of a NAK).
pub mod err {
    pub const NONE: u8 = 0;
    pub const FAIL: u8 = 1;
    pub const FAIL_ERRNO: u8 = 2;
    pub const INVALID_DATA_SIZE: u8 = 3;
    pub const INVALID_SESSION: u8 = 4;
    pub const NO_SESSIONS_AVAILABLE: u8 = 5;
    pub const EOF: u8 = 6;
    pub const UNKNOWN_COMMAND: u8 = 7;
    pub const FILE_EXISTS: u8 = 8;
    pub const FILE_PROTECTED: u8 = 9;
    pub const FILE_NOT_FOUND: u8 = 10;
}

/// Whether an opcode only reads (anyone admitted may send it); every other one writes.
pub fn is_read_only(opcode: u8) -> bool {
    matches!(
        opcode,
        op::NONE
            | op::TERMINATE_SESSION
            | op::RESET_SESSIONS
            | op::LIST_DIRECTORY
            | op::OPEN_FILE_RO
            | op::READ_FILE
            | op::CALC_FILE_CRC32
            | op::BURST_READ_FILE
    )
}

/// One FTP payload: the 12-byte little-endian header and its data.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Payload {
    pub seq: u16,
    pub session: u8,
    pub opcode: u8,
    /// The size field as sent (a request may claim more than it carries).
    pub size: u8,
    pub req_opcode: u8,
    pub burst_complete: u8,
    pub offset: u32,
    /// The data actually present: at most `size` bytes, at most [`MAX_DATA`].
    pub data: Vec<u8>,
}

impl Payload {
    /// Decodes a payload; None if shorter than the header (the crate always gives 251 bytes,
    /// zero-filled, but a truncated MAVLink 2 payload must still not panic).
    pub fn decode(p: &[u8]) -> Option<Self> {
        if p.len() < HEADER_LEN {
            return None;
        }
        let size = p[4];
        let end = (HEADER_LEN + usize::from(size))
            .min(p.len())
            .min(PAYLOAD_LEN);
        Some(Self {
            seq: u16::from_le_bytes([p[0], p[1]]),
            session: p[2],
            opcode: p[3],
            size,
            req_opcode: p[5],
            burst_complete: p[6],
            offset: u32::from_le_bytes([p[8], p[9], p[10], p[11]]),
            data: p[HEADER_LEN..end].to_vec(),
        })
    }

    /// The 251-byte payload (the size field is the data length; data beyond 239 is cut).
    pub fn encode(&self) -> [u8; PAYLOAD_LEN] {
        let mut p = [0u8; PAYLOAD_LEN];
        let n = self.data.len().min(MAX_DATA);
        p[0..2].copy_from_slice(&self.seq.to_le_bytes());
        p[2] = self.session;
        p[3] = self.opcode;
        p[4] = n as u8;
        p[5] = self.req_opcode;
        p[6] = self.burst_complete;
        p[8..12].copy_from_slice(&self.offset.to_le_bytes());
        p[HEADER_LEN..HEADER_LEN + n].copy_from_slice(&self.data[..n]);
        p
    }

    fn reply(req: &Payload, opcode: u8, data: Vec<u8>) -> Self {
        Self {
            seq: req.seq.wrapping_add(1),
            session: req.session,
            opcode,
            size: data.len().min(MAX_DATA) as u8,
            req_opcode: req.opcode,
            burst_complete: 0,
            offset: req.offset,
            data,
        }
    }

    fn ack(req: &Payload, data: Vec<u8>) -> Self {
        Self::reply(req, op::ACK, data)
    }

    fn nak(req: &Payload, code: u8) -> Self {
        Self::reply(req, op::NAK, vec![code])
    }
}

/// Who asked: link peer, system id, component id (sessions and bursts are per asker).
pub type Asker = (u32, u8, u8);

/// Where the served files are.
#[derive(Debug, Clone, Default)]
pub struct Roots {
    /// The logs directory, served as `/logs`.
    pub logs: Option<PathBuf>,
    /// The parameter file, served as `/parameters.params`.
    pub params: Option<PathBuf>,
}

/// What a path names.
#[derive(Debug, PartialEq, Eq)]
enum Node {
    Root,
    Logs,
    File(PathBuf),
    /// `@PARAM/param.pck` with its query.
    ParamPck(param_pck::Query),
    /// `/metadata/general.json` or `/metadata/parameters.json` ([`super::component_metadata`]).
    Metadata(component_metadata::File),
}

/// What a session reads.
enum Source {
    Disk(std::fs::File),
    /// Bytes made at open (param.pck): every read, a retried one too, sees the same file.
    Snapshot(Vec<u8>),
}

impl Source {
    fn read_at(&mut self, offset: u32, n: usize) -> Result<Vec<u8>, u8> {
        match self {
            Source::Disk(f) => read_at(f, offset, n),
            Source::Snapshot(b) => {
                let start = usize::try_from(offset).unwrap_or(usize::MAX).min(b.len());
                Ok(b[start..start.saturating_add(n).min(b.len())].to_vec())
            }
        }
    }
}

struct Session {
    asker: Asker,
    id: u8,
    source: Source,
    size: u64,
    used: Instant,
}

/// A burst read in progress: one ACK per call of [`Ftp::burst_packet`] until EOF.
#[derive(Debug, Clone)]
pub struct Burst {
    pub asker: Asker,
    session: u8,
    seq: u16,
    offset: u32,
    chunk: usize,
}

/// The FTP server state.
pub struct Ftp {
    roots: Roots,
    sessions: Vec<Session>,
    bursts: Vec<Burst>,
}

impl Ftp {
    pub fn new(roots: Roots) -> Self {
        Self {
            roots,
            sessions: Vec::new(),
            bursts: Vec::new(),
        }
    }

    /// Answers one request (`params`: what param.pck is made of). None: the answer is a burst,
    /// sent by [`Ftp::burst_packet`].
    pub fn handle(
        &mut self,
        asker: Asker,
        now: Instant,
        req: &Payload,
        params: &ParamStore,
    ) -> Option<Payload> {
        // Any new request of an asker ends its burst (a retry restarts it at its offset).
        self.bursts.retain(|b| b.asker != asker);
        if usize::from(req.size) > MAX_DATA {
            return Some(Payload::nak(req, err::INVALID_DATA_SIZE));
        }
        Some(match req.opcode {
            op::NONE => Payload::ack(req, Vec::new()),
            op::TERMINATE_SESSION => {
                self.sessions
                    .retain(|s| !(s.asker == asker && s.id == req.session));
                Payload::ack(req, Vec::new())
            }
            op::RESET_SESSIONS => {
                self.sessions.retain(|s| s.asker != asker);
                Payload::ack(req, Vec::new())
            }
            op::LIST_DIRECTORY => self.list(req),
            op::OPEN_FILE_RO => self.open(asker, now, req, params),
            op::READ_FILE => self.read(asker, now, req),
            op::BURST_READ_FILE => {
                let Some(s) = self.session(asker, req.session, now) else {
                    return Some(Payload::nak(req, err::INVALID_SESSION));
                };
                if u64::from(req.offset) >= s.size {
                    return Some(Payload::nak(req, err::EOF));
                }
                if self.bursts.len() >= MAX_BURSTS {
                    return Some(Payload::nak(req, err::FAIL));
                }
                self.bursts.push(Burst {
                    asker,
                    session: req.session,
                    seq: req.seq.wrapping_add(1),
                    offset: req.offset,
                    chunk: chunk_of(req.size),
                });
                return None;
            }
            op::CREATE_FILE..=op::RENAME => Payload::nak(req, err::FILE_PROTECTED),
            _ => Payload::nak(req, err::UNKNOWN_COMMAND),
        })
    }

    /// Whether a burst is waiting to send.
    pub fn bursting(&self) -> bool {
        !self.bursts.is_empty()
    }

    /// The next packet of the first burst whose asker `may_send` to, and the asker; the burst
    /// ends with a short packet marked burst_complete, or a NAK EOF exactly at the end.
    pub fn burst_packet(
        &mut self,
        now: Instant,
        may_send: impl Fn(&Asker) -> bool,
    ) -> Option<(Asker, Payload)> {
        let i = self.bursts.iter().position(|b| may_send(&b.asker))?;
        let b = self.bursts[i].clone();
        let req = Payload {
            seq: b.seq.wrapping_sub(1),
            session: b.session,
            opcode: op::BURST_READ_FILE,
            offset: b.offset,
            ..Default::default()
        };
        let read = match self.session(b.asker, b.session, now) {
            None => Err(err::INVALID_SESSION),
            Some(s) => s.source.read_at(b.offset, b.chunk),
        };
        let (reply, done) = match read {
            Err(code) => (Payload::nak(&req, code), true),
            Ok(data) if data.is_empty() => (Payload::nak(&req, err::EOF), true),
            Ok(data) => {
                let short = data.len() < b.chunk;
                let mut p = Payload::ack(&req, data);
                p.burst_complete = u8::from(short);
                (p, short)
            }
        };
        if done {
            self.bursts.remove(i);
        } else {
            let n = reply.data.len() as u32;
            let b = &mut self.bursts[i];
            b.seq = b.seq.wrapping_add(1);
            b.offset = b.offset.saturating_add(n);
        }
        Some((b.asker, reply))
    }

    /// Forgets a peer's sessions and bursts (it disconnected).
    pub fn forget_peer(&mut self, peer: u32) {
        self.sessions.retain(|s| s.asker.0 != peer);
        self.bursts.retain(|b| b.asker.0 != peer);
    }

    fn session(&mut self, asker: Asker, id: u8, now: Instant) -> Option<&mut Session> {
        let s = self
            .sessions
            .iter_mut()
            .find(|s| s.asker == asker && s.id == id)?;
        s.used = now;
        Some(s)
    }

    fn open(&mut self, asker: Asker, now: Instant, req: &Payload, params: &ParamStore) -> Payload {
        let (source, size) = match self.resolve(&req.data) {
            Ok(Node::File(path)) => match std::fs::File::open(&path) {
                Ok(f) => {
                    let size = f.metadata().map_or(0, |m| m.len());
                    (Source::Disk(f), size)
                }
                Err(_) => return Payload::nak(req, err::FILE_NOT_FOUND),
            },
            Ok(Node::ParamPck(q)) => match param_pck::snapshot(params, &q) {
                Ok(b) => {
                    let size = b.len() as u64;
                    (Source::Snapshot(b), size)
                }
                Err(e) => {
                    tracing::info!(error = %e, "param.pck refused");
                    return Payload::nak(req, err::FAIL);
                }
            },
            Ok(Node::Metadata(file)) => {
                let b = file.bytes(params);
                let size = b.len() as u64;
                (Source::Snapshot(b), size)
            }
            Ok(_) => return Payload::nak(req, err::FAIL),
            Err(code) => return Payload::nak(req, code),
        };
        // Reopening a session id replaces it (a client's retry of its own open).
        self.sessions
            .retain(|s| !(s.asker == asker && s.id == req.session));
        if self.sessions.len() >= MAX_SESSIONS {
            match self
                .sessions
                .iter()
                .position(|s| now.duration_since(s.used) >= SESSION_IDLE)
            {
                Some(i) => {
                    self.sessions.remove(i);
                }
                None => return Payload::nak(req, err::NO_SESSIONS_AVAILABLE),
            }
        }
        self.sessions.push(Session {
            asker,
            id: req.session,
            source,
            size,
            used: now,
        });
        let len = u32::try_from(size).unwrap_or(u32::MAX);
        let mut p = Payload::ack(req, len.to_le_bytes().to_vec());
        p.offset = 0;
        p
    }

    fn read(&mut self, asker: Asker, now: Instant, req: &Payload) -> Payload {
        let Some(s) = self.session(asker, req.session, now) else {
            return Payload::nak(req, err::INVALID_SESSION);
        };
        if u64::from(req.offset) >= s.size {
            return Payload::nak(req, err::EOF);
        }
        match s.source.read_at(req.offset, chunk_of(req.size)) {
            Ok(d) if d.is_empty() => Payload::nak(req, err::EOF),
            Ok(d) => Payload::ack(req, d),
            Err(code) => Payload::nak(req, code),
        }
    }

    /// ListDirectory: entries from index `offset`, NUL-separated `D<name>` / `F<name>\t<size>`,
    /// as many as fit; NAK EOF past the last.
    fn list(&self, req: &Payload) -> Payload {
        let entries: Vec<String> = match self.resolve(&req.data) {
            Ok(Node::Root) => {
                let mut v = Vec::new();
                if self.roots.logs.as_deref().is_some_and(Path::is_dir) {
                    v.push("Dlogs".to_string());
                }
                if let Some(size) = self.roots.params.as_deref().and_then(regular_size) {
                    v.push(format!("Fparameters.params\t{size}"));
                }
                v
            }
            Ok(Node::Logs) => match self.roots.logs.as_deref().map(std::fs::read_dir) {
                Some(Ok(dir)) => {
                    let mut files: Vec<(String, u64)> = dir
                        .take(MAX_DIR_ENTRIES)
                        .filter_map(Result::ok)
                        .filter_map(|e| {
                            let name = e.file_name().into_string().ok()?;
                            Some((name, regular_size(&e.path())?))
                        })
                        .collect();
                    files.sort();
                    files
                        .into_iter()
                        .map(|(n, s)| format!("F{n}\t{s}"))
                        .collect()
                }
                _ => return Payload::nak(req, err::FILE_NOT_FOUND),
            },
            Ok(Node::File(_) | Node::ParamPck(_) | Node::Metadata(_)) => {
                return Payload::nak(req, err::FAIL)
            }
            Err(code) => return Payload::nak(req, code),
        };
        let start = usize::try_from(req.offset).unwrap_or(usize::MAX);
        let mut data = Vec::new();
        for e in entries.iter().skip(start) {
            if data.len() + e.len() + 1 > MAX_DATA {
                break;
            }
            data.extend_from_slice(e.as_bytes());
            data.push(0);
        }
        if data.is_empty() {
            return Payload::nak(req, err::EOF);
        }
        Payload::ack(req, data)
    }

    /// Maps a requested path to a node; Err is the NAK code. Refuses `.`/`..`, unknown names,
    /// symlinks and anything whose real path leaves its root.
    fn resolve(&self, raw: &[u8]) -> Result<Node, u8> {
        let raw = raw.split(|b| *b == 0).next().unwrap_or_default();
        let path = std::str::from_utf8(raw).map_err(|_| err::FILE_NOT_FOUND)?;
        // ArduPilot's virtual files: param.pck only (a bad query: Fail, as ArduPilot's EINVAL).
        if path.starts_with('@') {
            return match param_pck::query_of(path) {
                Some(Ok(q)) => Ok(Node::ParamPck(q)),
                Some(Err(_)) => Err(err::FAIL),
                None => Err(err::FILE_NOT_FOUND),
            };
        }
        let parts: Vec<&str> = path.split('/').filter(|p| !p.is_empty()).collect();
        if parts
            .iter()
            .any(|p| *p == "." || *p == ".." || p.contains('\\'))
        {
            return Err(err::FILE_NOT_FOUND);
        }
        match parts.as_slice() {
            [] => Ok(Node::Root),
            ["logs"] if self.roots.logs.is_some() => Ok(Node::Logs),
            ["logs", name] => {
                let dir = self.roots.logs.as_deref().ok_or(err::FILE_NOT_FOUND)?;
                confined(dir, &dir.join(name)).map(Node::File)
            }
            [component_metadata::DIR, name] => component_metadata::File::named(name)
                .map(Node::Metadata)
                .ok_or(err::FILE_NOT_FOUND),
            ["parameters.params"] => {
                let p = self.roots.params.as_deref().ok_or(err::FILE_NOT_FOUND)?;
                let dir = p.parent().ok_or(err::FILE_NOT_FOUND)?;
                confined(dir, p).map(Node::File)
            }
            _ => Err(err::FILE_NOT_FOUND),
        }
    }
}

/// The data length a request asks for (0 or too much: the most a payload carries).
fn chunk_of(size: u8) -> usize {
    match usize::from(size) {
        0 => MAX_DATA,
        n => n.min(MAX_DATA),
    }
}

/// The size of a regular file that is not a symlink.
fn regular_size(p: &Path) -> Option<u64> {
    let m = std::fs::symlink_metadata(p).ok()?;
    m.file_type().is_file().then_some(m.len())
}

/// `path` if it is a regular file (not a symlink) whose real path is inside `dir`.
fn confined(dir: &Path, path: &Path) -> Result<PathBuf, u8> {
    regular_size(path).ok_or(err::FILE_NOT_FOUND)?;
    let real_dir = dir.canonicalize().map_err(|_| err::FILE_NOT_FOUND)?;
    let real = path.canonicalize().map_err(|_| err::FILE_NOT_FOUND)?;
    if real.parent() != Some(real_dir.as_path()) {
        return Err(err::FILE_NOT_FOUND);
    }
    Ok(real)
}

fn read_at(f: &mut std::fs::File, offset: u32, n: usize) -> Result<Vec<u8>, u8> {
    f.seek(SeekFrom::Start(u64::from(offset)))
        .map_err(|_| err::FAIL)?;
    let mut buf = vec![0u8; n];
    let mut got = 0;
    while got < n {
        match f.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(k) => got += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(_) => return Err(err::FAIL),
        }
    }
    buf.truncate(got);
    Ok(buf)
}

/// Burst packets a peer is sent per tick at most (2 ms tick: 1000 a second, ~80-240 kB/s on a
/// network link); a serial peer gets one every [`SERIAL_BULK_EVERY`] ticks.
pub const BULK_PER_TICK: usize = 2;
/// A serial link's share: one bulk packet every this many ticks (25 a second).
pub const SERIAL_BULK_EVERY: u32 = 20;
/// Bulk data waits while a peer's outbound queue holds more than this many frames, so that
/// telemetry is never queued behind a download.
pub const BULK_QUEUE_MAX: usize = 64;

impl Bridge {
    /// FILE_TRANSFER_PROTOCOL from `from`: the reply goes to the asking peer, addressed to it.
    pub(super) fn on_ftp(&mut self, m: &FILE_TRANSFER_PROTOCOL_DATA, from: Origin) {
        let Some(req) = Payload::decode(&m.payload) else {
            return;
        };
        let asker = (from.peer, from.sys, from.comp);
        if let Some(reply) = self.ftp.handle(asker, Instant::now(), &req, &self.store) {
            self.send_ftp(asker, &reply);
        }
    }

    /// A write from a sender whose state-changing messages are refused: NAK it at once.
    pub(super) fn ftp_refused(&mut self, m: &FILE_TRANSFER_PROTOCOL_DATA, from: Origin) {
        if let Some(req) = Payload::decode(&m.payload) {
            let nak = Payload::nak(&req, err::FILE_PROTECTED);
            self.send_ftp((from.peer, from.sys, from.comp), &nak);
        }
    }

    fn send_ftp(&mut self, (peer, sys, comp): Asker, p: &Payload) {
        self.send_to(
            peer,
            &MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
                target_network: 0,
                target_system: sys,
                target_component: comp,
                payload: p.encode(),
            }),
        );
    }

    /// Whether bulk data (bursts, LOG_DATA) may go to `peer` this tick.
    pub(super) fn bulk_room(&self, peer: u32, tick: u32) -> bool {
        self.peers.get(&peer).is_some_and(|p| {
            let queued = link::OUT_CAPACITY.saturating_sub(p.out.capacity());
            queued <= BULK_QUEUE_MAX && (!p.serial || tick.is_multiple_of(SERIAL_BULK_EVERY))
        })
    }

    /// Sends the due burst packets (called every tick).
    pub(super) fn pump_ftp(&mut self, tick: u32) {
        if !self.ftp.bursting() {
            return;
        }
        let now = Instant::now();
        let mut sent: HashMap<u32, usize> = HashMap::new();
        for _ in 0..BULK_PER_TICK * MAX_BURSTS {
            let room: Vec<u32> = self
                .peers
                .keys()
                .copied()
                .filter(|&p| {
                    let n = sent.get(&p).copied().unwrap_or(0);
                    let limit = if self.peers[&p].serial {
                        1
                    } else {
                        BULK_PER_TICK
                    };
                    n < limit && self.bulk_room(p, tick)
                })
                .collect();
            let Some((asker, p)) = self.ftp.burst_packet(now, |a| room.contains(&a.0)) else {
                break;
            };
            *sent.entry(asker.0).or_default() += 1;
            self.send_ftp(asker, &p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::params::Model;

    /// A scratch state directory: logs/ with two files, parameters.params, a secret beside.
    struct Dir(PathBuf);
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
    fn dir(name: &str) -> (Dir, Ftp) {
        let d = std::env::temp_dir().join(format!("octoftc-ftp-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("logs")).unwrap();
        let big: Vec<u8> = (0..1000u32).map(|i| (i % 251) as u8).collect();
        std::fs::write(d.join("logs/1-1.tlog"), &big).unwrap();
        std::fs::write(d.join("logs/2-2.tlog"), b"hello").unwrap();
        std::fs::write(
            d.join("parameters.params"),
            b"1\t1\tMPC_XY_VEL_MAX\t12\t9\n",
        )
        .unwrap();
        std::fs::write(d.join("signing.key"), b"secret").unwrap();
        let ftp = Ftp::new(Roots {
            logs: Some(d.join("logs")),
            params: Some(d.join("parameters.params")),
        });
        (Dir(d), ftp)
    }
    const A: Asker = (7, 255, 230);

    fn params() -> &'static ParamStore {
        static S: std::sync::OnceLock<ParamStore> = std::sync::OnceLock::new();
        S.get_or_init(|| {
            ParamStore::new(Model::of(&Config::paper(), crate::ftc::StrategyKind::Stsmc))
        })
    }

    fn req(seq: u16, session: u8, opcode: u8, offset: u32, data: &[u8]) -> Payload {
        Payload {
            seq,
            session,
            opcode,
            size: data.len() as u8,
            offset,
            data: data.to_vec(),
            ..Default::default()
        }
    }

    fn ask(ftp: &mut Ftp, r: &Payload) -> Payload {
        ftp.handle(A, Instant::now(), r, params())
            .expect("a direct reply")
    }

    fn nak_code(p: &Payload) -> Option<u8> {
        (p.opcode == op::NAK).then(|| p.data[0])
    }

    #[test]
    fn the_header_is_laid_out_as_the_mavlink_spec_says() {
        let p = Payload {
            seq: 0x1234,
            session: 5,
            opcode: op::READ_FILE,
            size: 3,
            req_opcode: 9,
            burst_complete: 1,
            offset: 0xA1B2_C3D4,
            data: vec![0xAA, 0xBB, 0xCC],
        };
        let b = p.encode();
        assert_eq!(
            &b[..15],
            &[0x34, 0x12, 5, 5, 3, 9, 1, 0, 0xD4, 0xC3, 0xB2, 0xA1, 0xAA, 0xBB, 0xCC]
        );
        assert!(b[15..].iter().all(|x| *x == 0));
        assert_eq!(Payload::decode(&b), Some(p));
        // Short or lying payloads decode without panicking; data is what is really there.
        assert_eq!(Payload::decode(&b[..11]), None);
        let mut lie = b;
        lie[4] = 255;
        assert_eq!(Payload::decode(&lie).unwrap().data.len(), MAX_DATA);
        assert_eq!(Payload::decode(&b[..13]).unwrap().data, vec![0xAA]);
        // Data over 239 bytes is cut at encode and the size field says so.
        let long = Payload {
            data: vec![1; 300],
            ..Default::default()
        };
        assert_eq!(long.encode()[4] as usize, MAX_DATA);
    }

    #[test]
    fn replies_echo_the_request_with_seq_plus_one() {
        let (_d, mut ftp) = dir("seq");
        let r = ask(&mut ftp, &req(0xFFFF, 3, op::NONE, 0, b""));
        assert_eq!(
            (r.seq, r.opcode, r.req_opcode, r.session),
            (0, op::ACK, 0, 3)
        );
        let r = ask(&mut ftp, &req(41, 3, 99, 0, b""));
        assert_eq!(
            (r.seq, nak_code(&r), r.req_opcode),
            (42, Some(err::UNKNOWN_COMMAND), 99)
        );
        let mut big = req(1, 0, op::READ_FILE, 0, b"");
        big.size = 240;
        assert_eq!(nak_code(&ask(&mut ftp, &big)), Some(err::INVALID_DATA_SIZE));
    }

    #[test]
    fn list_root_and_logs_then_eof() {
        let (_d, mut ftp) = dir("list");
        let r = ask(&mut ftp, &req(1, 0, op::LIST_DIRECTORY, 0, b"/"));
        assert_eq!(r.data, b"Dlogs\0Fparameters.params\t24\0");
        let r = ask(&mut ftp, &req(2, 0, op::LIST_DIRECTORY, 0, b"/logs/"));
        assert_eq!(r.data, b"F1-1.tlog\t1000\0F2-2.tlog\t5\0");
        let r = ask(&mut ftp, &req(3, 0, op::LIST_DIRECTORY, 1, b"logs"));
        assert_eq!(r.data, b"F2-2.tlog\t5\0");
        let r = ask(&mut ftp, &req(4, 0, op::LIST_DIRECTORY, 2, b"logs"));
        assert_eq!(nak_code(&r), Some(err::EOF));
        let r = ask(&mut ftp, &req(5, 0, op::LIST_DIRECTORY, u32::MAX, b"logs"));
        assert_eq!(nak_code(&r), Some(err::EOF));
    }

    #[test]
    fn open_read_to_eof_and_terminate() {
        let (_d, mut ftp) = dir("read");
        let r = ask(&mut ftp, &req(1, 2, op::OPEN_FILE_RO, 0, b"/logs/2-2.tlog"));
        assert_eq!(
            (r.opcode, r.session, r.data.clone()),
            (op::ACK, 2, 5u32.to_le_bytes().to_vec())
        );
        let mut rd = req(2, 2, op::READ_FILE, 1, b"");
        rd.size = 100;
        let r = ask(&mut ftp, &rd);
        assert_eq!(
            (r.opcode, r.offset, r.data.as_slice()),
            (op::ACK, 1, &b"ello"[..])
        );
        rd.offset = 5;
        assert_eq!(nak_code(&ask(&mut ftp, &rd)), Some(err::EOF));
        rd.offset = u32::MAX;
        assert_eq!(nak_code(&ask(&mut ftp, &rd)), Some(err::EOF));
        // Another asker cannot use this session.
        let other = ftp.handle(
            (8, 255, 230),
            Instant::now(),
            &req(3, 2, op::READ_FILE, 0, b""),
            params(),
        );
        assert_eq!(nak_code(&other.unwrap()), Some(err::INVALID_SESSION));
        let r = ask(&mut ftp, &req(4, 2, op::TERMINATE_SESSION, 0, b""));
        assert_eq!(r.opcode, op::ACK);
        assert_eq!(
            nak_code(&ask(&mut ftp, &req(5, 2, op::READ_FILE, 0, b""))),
            Some(err::INVALID_SESSION)
        );
        // Terminating again (a retry) is still ACKed.
        assert_eq!(
            ask(&mut ftp, &req(6, 2, op::TERMINATE_SESSION, 0, b"")).opcode,
            op::ACK
        );
    }

    #[test]
    fn a_burst_streams_the_file_in_requested_chunks_and_completes_at_eof() {
        let (_d, mut ftp) = dir("burst");
        ask(&mut ftp, &req(1, 1, op::OPEN_FILE_RO, 0, b"logs/1-1.tlog"));
        let mut b = req(10, 1, op::BURST_READ_FILE, 100, b"");
        b.size = 80;
        assert!(ftp.handle(A, Instant::now(), &b, params()).is_none());
        let mut got = Vec::new();
        let mut seqs = Vec::new();
        while let Some((asker, p)) = ftp.burst_packet(Instant::now(), |_| true) {
            assert_eq!(asker, A);
            assert_eq!(p.opcode, op::ACK);
            assert_eq!(p.offset as usize, 100 + got.len());
            seqs.push(p.seq);
            got.extend_from_slice(&p.data);
            if p.burst_complete == 1 {
                assert!(p.data.len() < 80);
            }
        }
        let want: Vec<u8> = (100..1000u32).map(|i| (i % 251) as u8).collect();
        assert_eq!(got, want);
        assert_eq!(seqs, (11..11 + seqs.len() as u16).collect::<Vec<_>>());
        // A file that ends on a chunk boundary ends the burst with NAK EOF.
        let mut b = req(20, 1, op::BURST_READ_FILE, 920, b"");
        b.size = 80;
        assert!(ftp.handle(A, Instant::now(), &b, params()).is_none());
        let (_, p) = ftp.burst_packet(Instant::now(), |_| true).unwrap();
        assert_eq!((p.data.len(), p.burst_complete), (80, 0));
        let (_, p) = ftp.burst_packet(Instant::now(), |_| true).unwrap();
        assert_eq!(nak_code(&p), Some(err::EOF));
        assert!(!ftp.bursting());
        // Past the end: NAK EOF at once.
        b.offset = 5000;
        assert_eq!(
            nak_code(&ftp.handle(A, Instant::now(), &b, params()).unwrap()),
            Some(err::EOF)
        );
    }

    #[test]
    fn sessions_are_bounded_and_idle_ones_are_reclaimed() {
        let (_d, mut ftp) = dir("sessions");
        let t0 = Instant::now();
        for s in 0..MAX_SESSIONS as u8 {
            let r = ftp
                .handle(
                    A,
                    t0,
                    &req(1, s, op::OPEN_FILE_RO, 0, b"logs/2-2.tlog"),
                    params(),
                )
                .unwrap();
            assert_eq!(r.opcode, op::ACK);
        }
        let r = ftp
            .handle(
                A,
                t0,
                &req(2, 9, op::OPEN_FILE_RO, 0, b"logs/2-2.tlog"),
                params(),
            )
            .unwrap();
        assert_eq!(nak_code(&r), Some(err::NO_SESSIONS_AVAILABLE));
        // Reopening an id in use replaces it.
        let r = ftp
            .handle(
                A,
                t0,
                &req(3, 0, op::OPEN_FILE_RO, 0, b"logs/1-1.tlog"),
                params(),
            )
            .unwrap();
        assert_eq!(r.data, 1000u32.to_le_bytes());
        let later = t0 + SESSION_IDLE;
        let r = ftp
            .handle(
                A,
                later,
                &req(4, 9, op::OPEN_FILE_RO, 0, b"logs/2-2.tlog"),
                params(),
            )
            .unwrap();
        assert_eq!(r.opcode, op::ACK);
        ask(&mut ftp, &req(5, 0, op::RESET_SESSIONS, 0, b""));
        assert!(ftp.sessions.is_empty());
    }

    #[test]
    fn escapes_and_unknown_paths_are_refused() {
        let (d, mut ftp) = dir("escape");
        std::os::unix::fs::symlink(d.0.join("signing.key"), d.0.join("logs/key.tlog")).unwrap();
        std::os::unix::fs::symlink("/etc/passwd", d.0.join("logs/passwd")).unwrap();
        for path in [
            &b"/logs/../signing.key"[..],
            b"logs/../../etc/passwd",
            b"/signing.key",
            b"/etc/passwd",
            b"logs/key.tlog",
            b"logs/passwd",
            b"./parameters.params",
            b"logs/./1-1.tlog",
            b"logs\\..\\signing.key",
            b"@SYS/threads.txt",
            b"@PARAM/param.pck?withdefaults=2",
            b"@PARAM/../parameters.params",
            b"\xff\xfe",
            b"logs/nonexistent.tlog",
            b"logs",
        ] {
            let r = ask(&mut ftp, &req(1, 0, op::OPEN_FILE_RO, 0, path));
            assert_eq!(r.opcode, op::NAK, "{}", String::from_utf8_lossy(path));
        }
        // Symlinks are not listed either.
        let r = ask(&mut ftp, &req(1, 0, op::LIST_DIRECTORY, 0, b"logs"));
        assert_eq!(r.data, b"F1-1.tlog\t1000\0F2-2.tlog\t5\0");
        let r = ask(&mut ftp, &req(1, 0, op::LIST_DIRECTORY, 0, b"/etc"));
        assert_eq!(nak_code(&r), Some(err::FILE_NOT_FOUND));
        // The parameter file is served, the NUL ends the path.
        let r = ask(
            &mut ftp,
            &req(1, 0, op::OPEN_FILE_RO, 0, b"/parameters.params\0junk"),
        );
        assert_eq!(r.opcode, op::ACK);
    }

    #[test]
    fn param_pck_is_a_snapshot_of_the_parameters_at_open() {
        let (_d, mut ftp) = dir("pck");
        let mut store = params().clone();
        let open = |ftp: &mut Ftp, store: &ParamStore, session: u8, path: &[u8]| {
            ftp.handle(
                A,
                Instant::now(),
                &req(1, session, op::OPEN_FILE_RO, 0, path),
                store,
            )
            .unwrap()
        };
        let r = open(&mut ftp, &store, 1, b"@PARAM/param.pck?withdefaults=1\0");
        assert_eq!(r.opcode, op::ACK);
        let size = u32::from_le_bytes(r.data[..4].try_into().unwrap()) as usize;
        let want = param_pck::snapshot(
            &store,
            &param_pck::Query {
                with_defaults: true,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(size, want.len());
        // A change after the open is not seen by this session: a retried read gets the same
        // bytes. A new open sees it.
        store.set("MIS_TAKEOFF_ALT", 3.5, None).unwrap();
        let mut b = req(2, 1, op::BURST_READ_FILE, 0, b"");
        b.size = 100;
        assert!(ftp.handle(A, Instant::now(), &b, &store).is_none());
        let mut got = Vec::new();
        while let Some((_, p)) = ftp.burst_packet(Instant::now(), |_| true) {
            if p.opcode == op::NAK {
                assert_eq!(nak_code(&p), Some(err::EOF));
                break;
            }
            got.extend_from_slice(&p.data);
        }
        assert_eq!(got, want);
        let mut rd = req(3, 1, op::READ_FILE, 6, b"");
        rd.size = 10;
        assert_eq!(
            ftp.handle(A, Instant::now(), &rd, &store).unwrap().data,
            want[6..16]
        );
        rd.offset = size as u32;
        assert_eq!(
            nak_code(&ftp.handle(A, Instant::now(), &rd, &store).unwrap()),
            Some(err::EOF)
        );
        let r = open(&mut ftp, &store, 2, b"@PARAM/param.pck");
        let now = param_pck::snapshot(&store, &Default::default()).unwrap();
        assert_eq!(r.data, (now.len() as u32).to_le_bytes());
        let mut rd = req(4, 2, op::READ_FILE, 0, b"");
        rd.size = 239;
        let head = ftp.handle(A, Instant::now(), &rd, &store).unwrap().data;
        assert_eq!(head[..2], param_pck::MAGIC.to_le_bytes());
        assert_ne!(now[..], want[..]);
        // A bad query fails; the file is not listed (ArduPilot lists no @PARAM either).
        let r = open(&mut ftp, &store, 3, b"@PARAM/param.pck?start=99999");
        assert_eq!(nak_code(&r), Some(err::FAIL));
        let r = ftp.handle(
            A,
            Instant::now(),
            &req(5, 0, op::LIST_DIRECTORY, 0, b"/"),
            &store,
        );
        assert_eq!(r.unwrap().data, b"Dlogs\0Fparameters.params\t24\0");
    }

    #[test]
    fn writes_are_refused_as_protected() {
        let (d, mut ftp) = dir("writes");
        for o in [
            op::CREATE_FILE,
            op::WRITE_FILE,
            op::REMOVE_FILE,
            op::CREATE_DIRECTORY,
            op::REMOVE_DIRECTORY,
            op::OPEN_FILE_WO,
            op::TRUNCATE_FILE,
            op::RENAME,
        ] {
            assert!(!is_read_only(o));
            let r = ask(&mut ftp, &req(1, 0, o, 0, b"logs/1-1.tlog"));
            assert_eq!(nak_code(&r), Some(err::FILE_PROTECTED));
        }
        assert!(d.0.join("logs/1-1.tlog").exists());
        assert!(is_read_only(op::BURST_READ_FILE) && is_read_only(op::LIST_DIRECTORY));
    }
}
