//! Telemetry logs: every MAVLink frame in and out, in the `.tlog` layout that pymavlink and
//! QGroundControl read (each frame preceded by its time of arrival or departure, microseconds
//! since the Unix epoch, as a big-endian u64). Written by a task of its own through a bounded
//! channel: a full channel drops the record (counted) rather than slow the bridge.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use tokio::sync::mpsc;

/// Records queued for the writer.
pub const TLOG_CAPACITY: usize = 16384;

/// The sending side of a tlog.
#[derive(Clone)]
pub struct Tlog {
    tx: mpsc::Sender<(u64, Vec<u8>)>,
    dropped: Arc<AtomicU64>,
}

/// Microseconds since the Unix epoch.
pub fn now_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

impl Tlog {
    /// Creates the file and starts the writer task (which ends, flushing, when every sender
    /// is dropped).
    pub fn create(path: &Path) -> std::io::Result<(Self, tokio::task::JoinHandle<()>)> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let file = std::fs::File::create(path)?;
        let (tx, mut rx) = mpsc::channel::<(u64, Vec<u8>)>(TLOG_CAPACITY);
        let task = tokio::task::spawn_blocking(move || {
            let mut w = std::io::BufWriter::with_capacity(1 << 16, file);
            let mut last_flush = std::time::Instant::now();
            while let Some((t, bytes)) = rx.blocking_recv() {
                if w.write_all(&t.to_be_bytes())
                    .and_then(|_| w.write_all(&bytes))
                    .is_err()
                {
                    tracing::error!("tlog write failed; logging stops");
                    return;
                }
                if last_flush.elapsed().as_secs_f64() > 1.0 {
                    let _ = w.flush();
                    last_flush = std::time::Instant::now();
                }
            }
            let _ = w.flush();
        });
        Ok((
            Self {
                tx,
                dropped: Arc::new(AtomicU64::new(0)),
            },
            task,
        ))
    }

    /// Queues one frame.
    pub fn record(&self, bytes: &[u8]) {
        if self.tx.try_send((now_us(), bytes.to_vec())).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Records dropped because the writer fell behind.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}
