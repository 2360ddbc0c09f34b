//! Rate-limited warnings: the first line of a kind (a peer and a reason) is logged, then at
//! most one per [`LOG_INTERVAL`] carrying the count of those suppressed since the last, so a
//! flood of refused messages or of new source ports writes a bounded log.

use std::collections::HashMap;
use std::hash::Hash;
use std::time::{Duration, Instant};

/// A kind of line is logged at most once per this interval after its first.
pub const LOG_INTERVAL: Duration = Duration::from_secs(5);
/// Kinds remembered at most; when full, those whose interval is over are forgotten first
/// (their suppressed count is then reported by [`LogLimit::drain`] or lost with the kind).
pub const MAX_KINDS: usize = 1024;

struct Kind {
    logged: Instant,
    suppressed: u64,
}

/// Which lines of each kind `K` to log.
pub struct LogLimit<K> {
    kinds: HashMap<K, Kind>,
    /// Lines suppressed in all (reported at shutdown, counted by tests).
    pub suppressed: u64,
    /// Lines of kinds forgotten with a count not yet reported (the table was full).
    pub forgotten: u64,
}

impl<K> Default for LogLimit<K> {
    fn default() -> Self {
        Self {
            kinds: HashMap::new(),
            suppressed: 0,
            forgotten: 0,
        }
    }
}

impl<K: Hash + Eq + Clone> LogLimit<K> {
    /// Whether to log a line of kind `key` now: `Some(n)`, with `n` the lines of that kind
    /// suppressed since the last one logged; `None`: suppress it (counted).
    pub fn allow(&mut self, key: &K, now: Instant) -> Option<u64> {
        if let Some(k) = self.kinds.get_mut(key) {
            if now.saturating_duration_since(k.logged) < LOG_INTERVAL {
                k.suppressed += 1;
                self.suppressed += 1;
                return None;
            }
            k.logged = now;
            return Some(std::mem::take(&mut k.suppressed));
        }
        if self.kinds.len() >= MAX_KINDS {
            self.forget(now);
        }
        self.kinds.insert(
            key.clone(),
            Kind {
                logged: now,
                suppressed: 0,
            },
        );
        Some(0)
    }

    /// Makes room: drops the kinds whose interval is over (nothing to suppress any more), or
    /// all of them if none is; their unreported counts go to `forgotten`.
    fn forget(&mut self, now: Instant) {
        let before = self.kinds.len();
        let mut lost = 0;
        self.kinds.retain(|_, k| {
            let keep = now.saturating_duration_since(k.logged) < LOG_INTERVAL;
            if !keep {
                lost += k.suppressed;
            }
            keep
        });
        if self.kinds.len() == before {
            lost += self.kinds.values().map(|k| k.suppressed).sum::<u64>();
            self.kinds.clear();
        }
        self.forgotten += lost;
    }

    /// The kinds with lines suppressed and not yet reported, with their counts (for a last
    /// report at shutdown); they are reset.
    pub fn drain(&mut self) -> Vec<(K, u64)> {
        self.kinds
            .iter_mut()
            .filter(|(_, k)| k.suppressed > 0)
            .map(|(key, k)| (key.clone(), std::mem::take(&mut k.suppressed)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_line_is_logged_then_one_per_interval_with_the_suppressed_count() {
        let mut l = LogLimit::default();
        let t0 = Instant::now();
        assert_eq!(l.allow(&("peer 1", "refused"), t0), Some(0));
        for i in 1..=100 {
            assert_eq!(
                l.allow(&("peer 1", "refused"), t0 + Duration::from_millis(i * 10)),
                None
            );
        }
        // Another kind is not held back by the first.
        assert_eq!(l.allow(&("peer 2", "refused"), t0), Some(0));
        assert_eq!(
            l.allow(&("peer 1", "refused"), t0 + LOG_INTERVAL),
            Some(100)
        );
        assert_eq!(l.suppressed, 100);
        assert_eq!(l.allow(&("peer 1", "refused"), t0 + LOG_INTERVAL), None);
        assert_eq!(l.drain(), vec![(("peer 1", "refused"), 1)]);
        assert!(l.drain().is_empty());
    }

    #[test]
    fn the_table_of_kinds_stays_bounded_and_forgotten_counts_are_kept() {
        let mut l = LogLimit::default();
        let t0 = Instant::now();
        for k in 0..(MAX_KINDS as u32 * 3) {
            assert!(l.allow(&k, t0).is_some());
            assert!(l.allow(&k, t0).is_none());
            assert!(l.kinds.len() <= MAX_KINDS);
        }
        assert_eq!(l.suppressed, MAX_KINDS as u64 * 3);
        let reported: u64 = l.drain().iter().map(|(_, n)| n).sum();
        assert_eq!(reported + l.forgotten, l.suppressed);
    }
}
