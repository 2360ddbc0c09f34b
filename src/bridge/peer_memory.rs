//! The telemetry rates of trusted peers that went away, kept for their return: a ground station
//! dropped (idle for the link's timeout, or its place taken) and heard again from the same
//! address and system id gets the rates it had set (SET_MESSAGE_INTERVAL)
//! back once its first frame passes authorization, instead of the defaults.
//!
//! Bounded: at most [`MAX_REMEMBERED`] peers, each for [`REMEMBER_FOR`] after it went away (the
//! oldest forgotten first). Only peers whose frames passed authorization are remembered, so
//! strangers cannot fill it.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Peers whose rates are remembered at most.
pub const MAX_REMEMBERED: usize = 16;
/// How long the rates of a peer that went away are kept.
pub const REMEMBER_FOR: Duration = Duration::from_secs(300);

/// One remembered peer: its link address (the peer's name) and system id, and its streams'
/// intervals by message id, us.
struct Remembered {
    name: String,
    sys: u8,
    gone: Instant,
    intervals: Vec<(u32, i64)>,
}

/// The remembered rates.
#[derive(Default)]
pub struct PeerMemory {
    peers: VecDeque<Remembered>,
}

impl PeerMemory {
    /// Keeps the intervals of the peer `name` (system `sys`) that went away at `now`.
    pub fn remember(&mut self, name: &str, sys: u8, intervals: Vec<(u32, i64)>, now: Instant) {
        self.expire(now);
        self.peers.retain(|r| !(r.name == name && r.sys == sys));
        if self.peers.len() >= MAX_REMEMBERED {
            self.peers.pop_front();
        }
        self.peers.push_back(Remembered {
            name: name.to_string(),
            sys,
            gone: now,
            intervals,
        });
    }

    /// The intervals of `name` and `sys` if remembered (and forgets them).
    pub fn recall(&mut self, name: &str, sys: u8, now: Instant) -> Option<Vec<(u32, i64)>> {
        self.expire(now);
        let k = self
            .peers
            .iter()
            .position(|r| r.name == name && r.sys == sys)?;
        self.peers.remove(k).map(|r| r.intervals)
    }

    fn expire(&mut self, now: Instant) {
        self.peers
            .retain(|r| now.saturating_duration_since(r.gone) < REMEMBER_FOR);
    }

    /// Peers remembered now.
    pub fn len(&self) -> usize {
        self.peers.len()
    }

    pub fn is_empty(&self) -> bool {
        self.peers.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_come_back_to_the_same_address_and_system_within_the_bound_only() {
        let mut m = PeerMemory::default();
        let t0 = Instant::now();
        m.remember("udp 127.0.0.1:5000", 255, vec![(30, 10_000)], t0);
        // Another system id at the same address does not get them.
        assert_eq!(m.recall("udp 127.0.0.1:5000", 99, t0), None);
        assert_eq!(
            m.recall("udp 127.0.0.1:5000", 255, t0 + Duration::from_secs(1)),
            Some(vec![(30, 10_000)])
        );
        // Recalled once.
        assert_eq!(m.recall("udp 127.0.0.1:5000", 255, t0), None);
        m.remember("a", 255, vec![(30, 5_000)], t0);
        assert_eq!(m.recall("a", 255, t0 + REMEMBER_FOR), None);
        for k in 0..(MAX_REMEMBERED + 5) {
            m.remember(&format!("p{k}"), 255, vec![], t0);
            assert!(m.len() <= MAX_REMEMBERED);
        }
        assert_eq!(m.recall("p0", 255, t0), None, "the oldest forgotten first");
        assert!(m
            .recall(&format!("p{}", MAX_REMEMBERED + 4), 255, t0)
            .is_some());
    }
}
