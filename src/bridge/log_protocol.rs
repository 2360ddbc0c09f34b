//! The log protocol: LOG_REQUEST_LIST / LOG_ENTRY, LOG_REQUEST_DATA / LOG_DATA,
//! LOG_REQUEST_END and LOG_ERASE, serving the `.tlog` files of the logs directory (what
//! QGroundControl and MAVProxy can read; PX4 serves its .ulg files the same way).
//!
//! Ids are 0-based in file-name order (the names start with the start time), as PX4's are.
//! A download is paced by the tick like an FTP burst ([`super::ftp::BULK_PER_TICK`]) so that
//! telemetry is never starved, and it ends at the size the last LOG_ENTRY gave (the current
//! log grows while it is read). LOG_ERASE removes the logs but the ones being written, and only
//! while disarmed.

use super::*;
use std::collections::VecDeque;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// LOG_DATA carries this many bytes at most.
pub const LOG_CHUNK: usize = 90;
/// Logs listed at most (ids are u16).
const MAX_LOGS: usize = 1000;

/// One log file as listed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogFile {
    pub path: PathBuf,
    pub size: u32,
    /// Start time, seconds since the Unix epoch (from the name, else the modification time).
    pub time_utc: u32,
}

/// The `.tlog` files of `dir` (regular files, no symlinks), oldest first.
pub fn list_logs(dir: &Path) -> Vec<LogFile> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<(String, LogFile)> = rd
        .take(10 * MAX_LOGS)
        .filter_map(Result::ok)
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            if !name.ends_with(".tlog") {
                return None;
            }
            let m = std::fs::symlink_metadata(e.path()).ok()?;
            if !m.file_type().is_file() {
                return None;
            }
            let mtime = m
                .modified()
                .ok()
                .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                .map_or(0, |d| d.as_secs());
            let stamp = name
                .split(['-', '.'])
                .next()
                .and_then(|s| s.parse::<u64>().ok())
                .unwrap_or(mtime);
            let file = LogFile {
                path: e.path(),
                size: u32::try_from(m.len()).unwrap_or(u32::MAX),
                time_utc: u32::try_from(stamp).unwrap_or(0),
            };
            Some((name, file))
        })
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v.truncate(MAX_LOGS);
    v.into_iter().map(|(_, f)| f).collect()
}

/// A download in progress.
pub(super) struct LogStream {
    pub(super) to: Origin,
    pub id: u16,
    file: std::fs::File,
    ofs: u32,
    end: u32,
    size: u32,
    /// Whether the last LOG_DATA sent was a full chunk (or none was sent yet).
    last_full: bool,
    /// Ranges (offset, end) asked for while this one streams, served in order after it.
    pending: VecDeque<(u32, u32)>,
}

/// Ranges a download queues at most. MAVProxy asks for up to 20 gaps at once each time its
/// stream goes quiet for 0.7 s; served one after another, a lossy link's gaps all come back in
/// one round instead of one gap a round.
const MAX_PENDING: usize = 32;

impl LogStream {
    /// A stream of `count` bytes from `ofs` (0xFFFFFFFF: to the end), within `size`.
    pub(super) fn new(
        to: Origin,
        id: u16,
        file: std::fs::File,
        size: u32,
        ofs: u32,
        count: u32,
    ) -> Self {
        let end = ofs.saturating_add(count).min(size);
        Self {
            to,
            id,
            file,
            ofs,
            end,
            size,
            last_full: true,
            pending: VecDeque::new(),
        }
    }

    /// Queues `count` bytes from `ofs` (0xFFFFFFFF: to the end) after what is streaming; a
    /// request beyond [`MAX_PENDING`] waiting is dropped (the client asks again).
    pub(super) fn queue(&mut self, ofs: u32, count: u32) {
        if self.pending.len() < MAX_PENDING {
            self.pending.push_back((ofs, ofs.saturating_add(count)));
        }
    }

    /// The next LOG_DATA; None when done. At the end of the file a final LOG_DATA with count 0
    /// follows a full chunk (MAVProxy's end-of-log sign when the size is a multiple of 90); a
    /// range inside the file (a gap request) ends without one.
    pub fn next_chunk(&mut self) -> Option<LOG_DATA_DATA> {
        while self.ofs >= self.end {
            if self.last_full && self.ofs >= self.size {
                self.last_full = false;
                return Some(LOG_DATA_DATA {
                    ofs: self.ofs,
                    id: self.id,
                    count: 0,
                    data: [0; LOG_CHUNK],
                });
            }
            // This range is done: the next one asked for, if any.
            let (ofs, end) = self.pending.pop_front()?;
            self.ofs = ofs;
            self.end = end.min(self.size);
            self.last_full = true;
        }
        let n = ((self.end - self.ofs) as usize).min(LOG_CHUNK);
        let mut data = [0u8; LOG_CHUNK];
        let mut got = 0;
        if self.file.seek(SeekFrom::Start(u64::from(self.ofs))).is_ok() {
            while got < n {
                match self.file.read(&mut data[got..n]) {
                    Ok(0) | Err(_) => break,
                    Ok(k) => got += k,
                }
            }
        }
        if got == 0 {
            // The file shrank (erased, truncated): end here as at EOF.
            self.end = self.ofs;
            self.size = self.ofs;
            return self.next_chunk();
        }
        let d = LOG_DATA_DATA {
            ofs: self.ofs,
            id: self.id,
            count: got as u8,
            data,
        };
        self.ofs += got as u32;
        self.last_full = got == LOG_CHUNK;
        Some(d)
    }
}

impl Bridge {
    pub(super) fn on_log_request_list(&mut self, r: &LOG_REQUEST_LIST_DATA, from: Origin) {
        self.logs.listed = self
            .cfg
            .log_dir
            .as_deref()
            .map(list_logs)
            .unwrap_or_default();
        let n = self.logs.listed.len() as u16;
        if n == 0 {
            // PX4's answer to "no logs": one entry saying so.
            self.send_to(
                from.peer,
                &MavMessage::LOG_ENTRY(LOG_ENTRY_DATA {
                    time_utc: 0,
                    size: 0,
                    id: 0,
                    num_logs: 0,
                    last_log_num: 0,
                }),
            );
            return;
        }
        let last = r.end.min(n - 1);
        for id in r.start..=last {
            let f = self.logs.listed[usize::from(id)].clone();
            self.send_to(
                from.peer,
                &MavMessage::LOG_ENTRY(LOG_ENTRY_DATA {
                    time_utc: f.time_utc,
                    size: f.size,
                    id,
                    num_logs: n,
                    last_log_num: n - 1,
                }),
            );
        }
    }

    pub(super) fn on_log_request_data(&mut self, r: &LOG_REQUEST_DATA_DATA, from: Origin) {
        if self.logs.listed.is_empty() {
            self.logs.listed = self
                .cfg
                .log_dir
                .as_deref()
                .map(list_logs)
                .unwrap_or_default();
        }
        let Some(f) = self.logs.listed.get(usize::from(r.id)).cloned() else {
            if let Some(suppressed) = self.log_allowed(from.peer, "no such log") {
                tracing::info!(
                    id = r.id,
                    suppressed,
                    "LOG_REQUEST_DATA for a log that does not exist"
                );
            }
            return;
        };
        let file = match std::fs::File::open(&f.path) {
            Ok(file) => file,
            Err(e) => {
                tracing::warn!(path = %f.path.display(), "log not readable: {e}");
                return;
            }
        };
        // One download at a time, as PX4: a request for another log, or from another peer,
        // replaces it. A range of the same log from the same peer (a gap a client asks for
        // again) is served after the ranges asked before it, not instead of them.
        if let Some(s) = self.logs.stream.as_mut() {
            if s.to.peer == from.peer && s.id == r.id {
                s.queue(r.ofs, r.count);
                return;
            }
        }
        self.logs.stream = Some(LogStream::new(from, r.id, file, f.size, r.ofs, r.count));
    }

    pub(super) fn on_log_request_end(&mut self) {
        self.logs.stream = None;
    }

    /// LOG_ERASE (state-changing, admitted by auth): refused while armed; the logs being
    /// written stay.
    pub(super) fn on_log_erase(&mut self, from: Origin) {
        if self.telemetry.borrow().armed {
            self.text_to(from.peer, Severity::Warning, "LOG_ERASE refused: armed");
            return;
        }
        let Some(dir) = self.cfg.log_dir.clone() else {
            return;
        };
        self.logs.stream = None;
        self.logs.listed.clear();
        let mut removed = 0;
        if let Ok(rd) = std::fs::read_dir(&dir) {
            for e in rd.filter_map(Result::ok) {
                let p = e.path();
                let ours = matches!(p.extension().and_then(|x| x.to_str()), Some("tlog" | "csv"));
                let regular = e.file_type().is_ok_and(|t| t.is_file());
                if ours && regular && !self.cfg.current_logs.contains(&p) {
                    match std::fs::remove_file(&p) {
                        Ok(()) => removed += 1,
                        Err(e) => tracing::warn!(path = %p.display(), "log not erased: {e}"),
                    }
                }
            }
        }
        tracing::info!(removed, from = from.sys, "logs erased");
        self.text_to(
            from.peer,
            Severity::Info,
            &format!("{removed} log files erased (the current ones kept)"),
        );
    }

    /// Sends the due LOG_DATA (called every tick).
    pub(super) fn pump_logs(&mut self, tick: u32) {
        let Some(peer) = self.logs.stream.as_ref().map(|s| s.to.peer) else {
            return;
        };
        if !self.peers.contains_key(&peer) {
            self.logs.stream = None;
            return;
        }
        let per_tick = if self.peers[&peer].serial {
            1
        } else {
            ftp::BULK_PER_TICK
        };
        for _ in 0..per_tick {
            if !self.bulk_room(peer, tick) {
                return;
            }
            match self.logs.stream.as_mut().and_then(LogStream::next_chunk) {
                Some(d) => self.send_to(peer, &MavMessage::LOG_DATA(d)),
                None => {
                    self.logs.stream = None;
                    return;
                }
            }
        }
    }
}

/// The log protocol's state in the bridge.
#[derive(Default)]
pub(super) struct Logs {
    /// The list the last LOG_REQUEST_LIST gave (ids index it).
    pub(super) listed: Vec<LogFile>,
    pub(super) stream: Option<LogStream>,
}

#[cfg(test)]
mod tests {
    use super::*;

    const TO: Origin = Origin {
        peer: 1,
        sys: 255,
        comp: 230,
    };

    fn file_of(name: &str, len: usize) -> (PathBuf, Vec<u8>) {
        let dir = std::env::temp_dir().join(format!("octoftc-logs-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let bytes: Vec<u8> = (0..len).map(|i| (i * 7 % 256) as u8).collect();
        std::fs::write(dir.join("1700000000-42.tlog"), &bytes).unwrap();
        (dir, bytes)
    }

    fn drain(s: &mut LogStream) -> Vec<LOG_DATA_DATA> {
        std::iter::from_fn(|| s.next_chunk())
            .take(100_000)
            .collect()
    }

    #[test]
    fn logs_are_listed_oldest_first_with_their_start_time() {
        let (dir, _) = file_of("list", 10);
        std::fs::write(dir.join("1600000000-1.tlog"), b"abc").unwrap();
        std::fs::write(dir.join("1600000000-1.csv"), b"not a tlog").unwrap();
        std::os::unix::fs::symlink("/etc/passwd", dir.join("1500000000-1.tlog")).unwrap();
        let l = list_logs(&dir);
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(l.len(), 2);
        assert_eq!((l[0].size, l[0].time_utc), (3, 1_600_000_000));
        assert_eq!((l[1].size, l[1].time_utc), (10, 1_700_000_000));
    }

    #[test]
    fn a_whole_log_streams_in_90_byte_chunks_with_a_final_empty_one_on_a_multiple_of_90() {
        for len in [0usize, 1, 89, 90, 91, 180, 1000] {
            let (dir, bytes) = file_of(&format!("all{len}"), len);
            let f = std::fs::File::open(dir.join("1700000000-42.tlog")).unwrap();
            let mut s = LogStream::new(TO, 3, f, len as u32, 0, u32::MAX);
            let v = drain(&mut s);
            std::fs::remove_dir_all(&dir).ok();
            let got: Vec<u8> = v
                .iter()
                .flat_map(|d| d.data[..usize::from(d.count)].to_vec())
                .collect();
            assert_eq!(got, bytes, "{len}");
            for (i, d) in v.iter().enumerate() {
                assert_eq!((d.id, d.ofs as usize), (3, (i * 90).min(len)));
            }
            let last = v.last().unwrap();
            assert_eq!(last.count == 0, len % 90 == 0, "{len}");
            assert!(v.iter().rev().skip(1).all(|d| d.count == 90));
        }
    }

    #[test]
    fn ranges_asked_while_one_streams_follow_it_in_order_up_to_the_queue_bound() {
        let (dir, bytes) = file_of("queue", 1000);
        let path = dir.join("1700000000-42.tlog");
        let mut s = LogStream::new(TO, 0, std::fs::File::open(&path).unwrap(), 1000, 0, 180);
        s.queue(450, 90);
        s.queue(900, u32::MAX);
        s.queue(5000, 90);
        let v = drain(&mut s);
        let at: Vec<(u32, u8)> = v.iter().map(|d| (d.ofs, d.count)).collect();
        // The last range is past the end: one empty LOG_DATA, as a request past the end gets.
        assert_eq!(
            at,
            [
                (0, 90),
                (90, 90),
                (450, 90),
                (900, 90),
                (990, 10),
                (5000, 0)
            ]
        );
        assert_eq!(&v[2].data[..90], &bytes[450..540]);
        assert_eq!(&v[4].data[..10], &bytes[990..1000]);
        // Beyond the bound, a request is dropped (the client asks again).
        let mut s = LogStream::new(TO, 0, std::fs::File::open(&path).unwrap(), 1000, 0, 0);
        for k in 0..MAX_PENDING as u32 + 5 {
            s.queue(k * 10, 10);
        }
        let v = drain(&mut s);
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(v.len(), MAX_PENDING);
        assert_eq!(v.last().unwrap().ofs, (MAX_PENDING as u32 - 1) * 10);
    }

    #[test]
    fn a_range_inside_the_log_ends_without_an_empty_chunk_and_huge_offsets_are_harmless() {
        let (dir, bytes) = file_of("range", 1000);
        let path = dir.join("1700000000-42.tlog");
        let mut s = LogStream::new(TO, 0, std::fs::File::open(&path).unwrap(), 1000, 180, 90);
        let v = drain(&mut s);
        assert_eq!(v.len(), 1);
        assert_eq!((v[0].ofs, v[0].count), (180, 90));
        assert_eq!(&v[0].data[..], &bytes[180..270]);
        // Past the end: one empty LOG_DATA (PX4 answers so), no panic on overflow.
        let mut s = LogStream::new(
            TO,
            0,
            std::fs::File::open(&path).unwrap(),
            1000,
            u32::MAX,
            u32::MAX,
        );
        let v = drain(&mut s);
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].count, 0);
        // The size of the listing bounds the stream even if the file grew since.
        let mut s = LogStream::new(
            TO,
            0,
            std::fs::File::open(&path).unwrap(),
            500,
            450,
            u32::MAX,
        );
        let v = drain(&mut s);
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(v.iter().map(|d| u32::from(d.count)).sum::<u32>(), 50);
    }
}
