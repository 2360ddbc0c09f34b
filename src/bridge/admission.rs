//! What a sender may do, as the bridge answers it: the refusals of [`auth`]'s admission (a
//! command denied, a parameter echoed as in force, an upload denied, the reason said once per
//! sender and logged at most once per [`log_limit::LOG_INTERVAL`]), the trust a peer earns
//! when its frames pass (its place on the link, its rates remembered) and SETUP_SIGNING,
//! which changes the key [`auth`] checks with.

use super::*;

impl Bridge {
    /// Answers a message the sender may not send: commands are denied, parameter writes get
    /// the value in force, mission uploads are denied; the reason is said once per sender.
    pub(super) fn refuse(&mut self, msg: &MavMessage, from: Origin, why: auth::Refusal) {
        let reason = match why {
            auth::Refusal::BadSignature => "refused: bad signature",
            auth::Refusal::Unsigned => "refused: unsigned",
            auth::Refusal::NotAllowed(_) => "refused: not allowed",
        };
        if let Some(suppressed) = self.log_allowed(from.peer, reason) {
            tracing::info!(name = msg.message_name(), from = from.sys, %why, suppressed, "message refused");
        }
        match msg {
            MavMessage::COMMAND_LONG(c) => self.ack(c.command, MavResult::MAV_RESULT_DENIED, from),
            MavMessage::COMMAND_INT(c) => self.ack(c.command, MavResult::MAV_RESULT_DENIED, from),
            MavMessage::PARAM_SET(p) => {
                if let Some(i) = self.store.index_of(&name_from_bytes(&p.param_id[..])) {
                    self.send_param(i, Some(from.peer));
                }
            }
            MavMessage::MISSION_COUNT(_)
            | MavMessage::MISSION_ITEM_INT(_)
            | MavMessage::MISSION_ITEM(_)
            | MavMessage::MISSION_CLEAR_ALL(_) => self.mission_ack(
                from,
                MavMissionType::MAV_MISSION_TYPE_MISSION,
                MavMissionResult::MAV_MISSION_DENIED,
            ),
            MavMessage::FILE_TRANSFER_PROTOCOL(m) => self.ftp_refused(m, from),
            _ => {}
        }
        if self
            .said_refusals
            .insert((from.sys, std::mem::discriminant(&why)))
        {
            self.text_to(
                from.peer,
                Severity::Warning,
                &format!("{} refused: {why}", msg.message_name()),
            );
        }
    }

    /// A frame of `from` passed authorization: the first time, the link is told to keep the
    /// peer's place, and rates it had set before it went away (same address and system id)
    /// are restored.
    pub(super) fn on_authorized(&mut self, from: Origin) {
        let Some(p) = self.peers.get_mut(&from.peer) else {
            return;
        };
        if p.trusted_sys.is_some() {
            return;
        }
        p.trusted_sys = Some(from.sys);
        p.trusted.store(true, std::sync::atomic::Ordering::Relaxed);
        let Some(intervals) = self.peer_memory.recall(&p.name, from.sys, Instant::now()) else {
            return;
        };
        for (id, us) in intervals {
            if let Some(s) = p.streams.iter_mut().find(|s| s.id == id) {
                s.interval_us = us;
                s.next_s = 0.0;
            }
        }
        tracing::info!(name = %p.name, "telemetry rates of a returning ground station restored");
    }

    /// A peer went away: a trusted one's rates, if it had changed any, are remembered.
    pub(super) fn on_disconnected(&mut self, peer: u32) {
        self.ftp.forget_peer(peer);
        let Some(p) = self.peers.remove(&peer) else {
            return;
        };
        if let Some(suppressed) = self.log_allowed(0, "peer gone") {
            tracing::info!(name = %p.name, suppressed, "MAVLink peer gone");
        }
        let Some(sys) = p.trusted_sys else {
            return;
        };
        if p.streams.iter().any(|s| s.interval_us != s.default_us) {
            let intervals = p.streams.iter().map(|s| (s.id, s.interval_us)).collect();
            self.peer_memory
                .remember(&p.name, sys, intervals, Instant::now());
        }
    }

    /// SETUP_SIGNING: a new key (or none) on a serial link or signed with the key in force;
    /// every ground station hears of a change, only the asker of a refusal.
    pub(super) fn on_setup_signing(&mut self, s: &SETUP_SIGNING_DATA, f: &InFrame, from: Origin) {
        let serial = self.peers.get(&f.peer).is_some_and(|p| p.serial);
        match self.auth.setup(f, s.secret_key, serial) {
            Ok(said) => {
                tracing::info!(from = from.sys, "{said}");
                self.text(Severity::Notice, &said);
            }
            Err(why) => self.text_to(from.peer, Severity::Warning, &why),
        }
    }
}
