//! The MAVLink bridge: links, telemetry, commands, parameters, missions and the tlog. The only
//! part of the stack that touches MAVLink types; it maps them to the runtime's [`Command`]s and
//! reads the loop's [`Telemetry`]. It runs as one tokio task that owns all protocol state (so
//! the protocol logic is sequential and easy to follow), fed by link tasks through a bounded
//! channel, and talks to the control loop only through the loop's bounded channels: a request
//! the loop has no room for is refused with MAV_RESULT_TEMPORARILY_REJECTED, never queued
//! without bound and never waited for.
//!
//! # Layout
//! This file holds the task: peers, the link loop, the one dispatch of inbound messages by
//! message (`Bridge::dispatch`: each to one handler of the module that owns it) and the tick (a
//! sequence of each module's due work). Each MAVLink microservice has a module of its own
//! (`impl Bridge` blocks):
//! - `admission`: the answers to what [`auth`] refuses, SETUP_SIGNING;
//! - `commands`: COMMAND_LONG / COMMAND_INT, SET_MODE and the loop's replies;
//! - `guided`: the PX4 guidance and service commands (reposition, orbit, home, pause,
//!   motor test, reboot);
//! - `param_protocol`: PARAM_REQUEST_* / PARAM_SET; `param_commit`: their saves, in groups;
//! - `mission_protocol`: mission, fence and rally upload and download;
//! - `offboard`: SET_POSITION_TARGET_* and SET_ATTITUDE_TARGET;
//! - `streams`: per-peer telemetry rates and requested messages;
//! - `ftp`: MAVLink FTP, read-only (logs, the parameter file and ArduPilot's param.pck);
//! - `log_protocol`: LOG_REQUEST_* / LOG_ERASE over the .tlog files.
//!
//! And the pure parts: [`auth`] (signing, allowlist), [`frames`] (z-up <-> NED/FRD and the
//! geodetic origin, the one place), [`modes`] (PX4 custom modes), [`link`] (UDP/TCP/serial
//! peers; `tcp_server`, the capped TCP server), [`telemetry`] (message builders), [`mission`]
//! (item conversion and checks), [`param_pck`] (ArduPilot's packed parameter list), [`tlog`],
//! [`log_limit`] (rate-limited log lines), [`peer_memory`] (returning peers' rates).
//!
//! Identity: system 1, component 1 (MAV_COMP_ID_AUTOPILOT1), MAV_TYPE_OCTOROTOR,
//! MAV_AUTOPILOT_PX4 (so that MAVSDK, QGroundControl and pymavlink decode the PX4 modes).
//! Accepts MAVLink 1 and 2, sends MAVLink 2.
// Clients still speak messages and commands the dialect marks deprecated (SET_MODE from
// QGroundControl, MISSION_ITEM, MISSION_REQUEST, PROTOCOL_VERSION requests): they must be served.
#![allow(deprecated)]

mod admission;
pub mod auth;
mod commands;
pub mod component_metadata;
// The stack's frames and MAVLink's, and the geodetic origin: the HAL's one frames module.
pub use octoftc_hal::frames;
pub mod ftp;
mod guided;
#[cfg(all(test, feature = "sim"))]
mod hardening_tests;
pub mod link;
pub mod log_limit;
pub mod log_protocol;
pub mod mission;
mod mission_protocol;
pub mod modes;
mod offboard;
mod param_commit;
pub mod param_pck;
mod param_protocol;
pub mod peer_memory;
mod streams;
mod tcp_server;
pub mod telemetry;
pub mod tlog;

use crate::params::{name_from_bytes, Effect, ParamStore, ParamType};
use crate::runtime::{
    Command, Event, Motors, Rebuild, Reply, Request, Setpoint, Severity, Telemetry,
};
use commands::Cmd;
use frames::{ned_to_earth, yaw_from_ned, GeoOrigin};
use link::{Frame, InFrame, LinkEvent, Trust};
use mavlink::dialects::common::*;
use mavlink::{MAVLinkV2MessageRaw, MavHeader, Message};
use mission_protocol::Upload;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use streams::Stream;
use telemetry::{Builder, LinkStats};
use tokio::sync::{mpsc, watch};

/// Our system id.
pub const SYSTEM_ID: u8 = 1;
/// Our component id (MAV_COMP_ID_AUTOPILOT1: MAVSDK reads the armed state only from it).
pub const COMPONENT_ID: u8 = 1;
/// A command is acknowledged within this time at the latest (MAVSDK retries after 0.5 s).
pub const ACK_TIMEOUT: Duration = Duration::from_millis(400);
/// Telemetry scheduling tick (wall time).
pub const TICK: Duration = Duration::from_millis(2);
/// Mission items a mission may have.
pub const MAX_MISSION_ITEMS: u16 = 1000;
/// Upload: an item not received within this time is requested again.
pub const MISSION_RETRY: Duration = Duration::from_millis(500);
/// Upload: give up after this many requests of the same item.
pub const MISSION_RETRIES: u32 = 5;
/// Capacity of the link-event channel.
pub const LINK_EVENT_CAPACITY: usize = 4096;

/// What the bridge needs besides its channels.
#[derive(Debug, Clone)]
pub struct BridgeConfig {
    pub origin: GeoOrigin,
    /// Where accepted parameter changes are persisted (QGroundControl `.params`); None: not.
    pub params_path: Option<PathBuf>,
    /// The logs directory, served by FTP and the log protocol; None: no logs served.
    pub log_dir: Option<PathBuf>,
    /// The logs this run writes (LOG_ERASE keeps them).
    pub current_logs: Vec<PathBuf>,
    /// Largest rotor speed, rad/s (SERVO_OUTPUT_RAW scaling).
    pub max_speed_rad_s: f64,
    /// Hover rotor speed, rad/s (VFR_HUD throttle).
    pub hover_speed_rad_s: f64,
    /// The HAL is the simulator: failure injection may exist (never on a real vehicle).
    pub simulation: bool,
    /// System ids whose state-changing messages are taken; None: any.
    pub gcs_sysids: Option<Vec<u8>>,
    /// The MAVLink 2 signing key in force at start (from the key file).
    pub signing_key: Option<[u8; 32]>,
    /// Where SETUP_SIGNING stores a new key.
    pub signing_key_path: Option<PathBuf>,
    /// Said to every ground station that connects (e.g. a parameter file kept aside at start).
    pub startup_texts: Vec<(Severity, String)>,
    /// `--require-signing`: unsigned state changes refused on network links, key or not.
    pub require_signing: bool,
    /// A network link anyone may reach: while no key is set, each network peer is told at
    /// connect (STATUSTEXT WARNING) that the link is unsigned.
    pub warn_unsigned: bool,
}

/// Said to each network peer at connect while no signing key is set (`warn_unsigned`).
pub const UNSIGNED_WARNING: &str =
    "MAVLink link unsigned: anyone who can send on it as an allowed GCS can command the vehicle; set a signing key (docs/safety.md)";

/// Most messages a second a link may ask the streams for (SET_MESSAGE_INTERVAL refuses more).
pub const LINK_STREAM_BUDGET_HZ: f64 = 1000.0;
/// A peer is sent the whole parameter list at most this often.
pub const PARAM_LIST_INTERVAL: Duration = Duration::from_secs(1);
/// The shortest interval SET_MESSAGE_INTERVAL grants one message, us (200 Hz).
pub const MIN_STREAM_INTERVAL_US: i64 = 5_000;

/// Who sent a message: the peer (link and address) and its system and component ids.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Origin {
    peer: u32,
    sys: u8,
    comp: u8,
}

/// One connected peer: its outbound queue and its own telemetry rates.
struct Peer {
    name: String,
    out: mpsc::Sender<Frame>,
    serial: bool,
    streams: Vec<Stream>,
    /// When this peer was last sent the whole parameter list.
    listed: Option<Instant>,
    /// Set once a frame of the peer passed authorization (the link then keeps its place).
    trusted: Trust,
    /// The system id of its first authorized frame (its rates are remembered under it).
    trusted_sys: Option<u8>,
}

/// What to do with the vehicle's reply to a request.
enum Then {
    CommandAck {
        command: MavCmd,
        target: Origin,
    },
    MissionAck {
        target: Origin,
        items: Vec<MISSION_ITEM_INT_DATA>,
    },
    /// A fence or rally upload (or clear): stored and acknowledged once the vehicle took it.
    PlanAck {
        target: Origin,
        mission_type: MavMissionType,
        items: Vec<MISSION_ITEM_INT_DATA>,
        fence: Option<crate::runtime::Geofence>,
    },
    TextOnDenial,
}

/// The vehicle's reply to a request (None: none in time), and what to do with it.
struct Done(Then, Option<Reply>);

/// The bridge task's state.
pub struct Bridge {
    cfg: BridgeConfig,
    store: ParamStore,
    requests: mpsc::Sender<Request>,
    telemetry: watch::Receiver<Telemetry>,
    events: mpsc::Receiver<Event>,
    links: mpsc::Receiver<LinkEvent>,
    peers: HashMap<u32, Peer>,
    tlog: Option<tlog::Tlog>,
    auth: auth::Auth,
    /// (system id, reason) of refusals already said (each said once, not per message).
    said_refusals: std::collections::HashSet<(u8, std::mem::Discriminant<auth::Refusal>)>,
    /// Repeated log lines per peer (or link) and reason, rate-limited.
    log_limit: log_limit::LogLimit<(u32, &'static str)>,
    /// The rates of trusted peers that went away, for their return.
    peer_memory: peer_memory::PeerMemory,
    seq: u8,
    builder: Builder,
    mission: Vec<MISSION_ITEM_INT_DATA>,
    /// The FENCE and RALLY items as uploaded (for download), and the fence they make (for
    /// the mission upload's check).
    fence_items: Vec<MISSION_ITEM_INT_DATA>,
    rally_items: Vec<MISSION_ITEM_INT_DATA>,
    geofence: crate::runtime::Geofence,
    upload: Option<Upload>,
    stats: LinkStats,
    text_id: u16,
    done_tx: mpsc::Sender<Done>,
    done_rx: mpsc::Receiver<Done>,
    deferred: std::collections::VecDeque<Command>,
    setpoint: offboard::Offboard,
    /// A GCS heartbeat arrived since the last tick (coalesced: one `GcsHeard` per tick).
    gcs_heard: bool,
    ignored: u64,
    /// Parameters to announce again (a change notification after the echo, as PX4 sends one:
    /// clients such as MAVSDK's Failure plugin watch for it).
    announce: Vec<(Instant, usize)>,
    /// PARAM_SETs gathered for one save (group commit).
    params: param_commit::ParamCommit,
    ftp: ftp::Ftp,
    logs: log_protocol::Logs,
    /// Ticks so far (paces bulk data on serial links).
    ticks: u32,
}

fn mav_severity(s: Severity) -> MavSeverity {
    match s {
        Severity::Emergency => MavSeverity::MAV_SEVERITY_EMERGENCY,
        Severity::Alert => MavSeverity::MAV_SEVERITY_ALERT,
        Severity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
        Severity::Error => MavSeverity::MAV_SEVERITY_ERROR,
        Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
        Severity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
        Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
    }
}

/// The channels the bridge is built from.
pub struct BridgeChannels {
    pub requests: mpsc::Sender<Request>,
    pub telemetry: watch::Receiver<Telemetry>,
    pub events: mpsc::Receiver<Event>,
    pub links: mpsc::Receiver<LinkEvent>,
}

impl Bridge {
    pub fn new(
        cfg: BridgeConfig,
        store: ParamStore,
        ch: BridgeChannels,
        tlog: Option<tlog::Tlog>,
    ) -> Self {
        let (done_tx, done_rx) = mpsc::channel(1024);
        let mut auth = auth::Auth::new(
            cfg.gcs_sysids.clone(),
            cfg.signing_key,
            cfg.signing_key_path.clone(),
        );
        auth.policy = store.model().link;
        auth.require_signing = cfg.require_signing;
        let roots = ftp::Roots {
            logs: cfg.log_dir.clone(),
            params: cfg.params_path.clone(),
        };
        Self {
            ftp: ftp::Ftp::new(roots),
            logs: Default::default(),
            ticks: 0,
            builder: Builder::new(cfg.origin, SYSTEM_ID),
            cfg,
            store,
            requests: ch.requests,
            telemetry: ch.telemetry,
            events: ch.events,
            links: ch.links,
            peers: HashMap::new(),
            tlog,
            auth,
            said_refusals: Default::default(),
            log_limit: Default::default(),
            peer_memory: Default::default(),
            seq: 0,
            mission: Vec::new(),
            fence_items: Vec::new(),
            rally_items: Vec::new(),
            geofence: Default::default(),
            upload: None,
            stats: LinkStats::default(),
            text_id: 0,
            done_tx,
            done_rx,
            deferred: Default::default(),
            setpoint: Default::default(),
            gcs_heard: false,
            ignored: 0,
            announce: Vec::new(),
            params: Default::default(),
        }
    }

    /// Runs until `shutdown` resolves or the loop goes away.
    pub async fn run(mut self, mut shutdown: watch::Receiver<bool>) {
        let mut tick = tokio::time::interval(TICK);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            tokio::select! {
                _ = shutdown.changed() => break,
                ev = self.links.recv() => match ev {
                    Some(e) => self.on_link(e),
                    None => break,
                },
                ev = self.events.recv() => match ev {
                    Some(e) => self.on_event(e),
                    None => break,
                },
                d = self.done_rx.recv() => if let Some(d) = d { self.on_done(d) },
                _ = tick.tick() => self.on_tick(),
            }
        }
        // Sets still gathering are saved (and echoed) before the bridge goes.
        self.commit_params();
        self.report_suppressed();
        tracing::info!(
            parameter_saves = self.params.saves,
            sent = self.stats.sent,
            dropped = self.stats.dropped_out,
            garbage = self.stats.garbage_frames,
            ignored = self.ignored,
            refused = self.auth.refused,
            log_lines_suppressed = self.log_limit.suppressed,
            "MAVLink bridge stopped"
        );
    }

    /// Whether to log a line of `reason` about `peer` (0: not about one peer) now; `Some(n)`
    /// with the lines of that kind suppressed since the last (see [`log_limit`]).
    fn log_allowed(&mut self, peer: u32, reason: &'static str) -> Option<u64> {
        self.log_limit.allow(&(peer, reason), Instant::now())
    }

    /// At shutdown: the counts of rate-limited lines not yet reported, one line per kind.
    fn report_suppressed(&mut self) {
        for ((peer, reason), suppressed) in self.log_limit.drain() {
            tracing::warn!(
                peer,
                reason,
                suppressed,
                "log lines suppressed (rate limit)"
            );
        }
        if self.log_limit.forgotten > 0 {
            tracing::warn!(
                suppressed = self.log_limit.forgotten,
                "log lines suppressed (rate limit) of kinds no longer tracked"
            );
        }
    }

    /// One outbound frame (signed when a key is set), recorded in the tlog.
    fn frame(&mut self, msg: &MavMessage) -> Frame {
        let raw = self.serialized(msg);
        self.finished(raw)
    }

    /// `msg` under the next sequence number, laid out for signing when a key is set, not yet
    /// signed (a caller may still patch it: the signature covers the checksum).
    fn serialized(&mut self, msg: &MavMessage) -> MAVLinkV2MessageRaw {
        let mut raw = MAVLinkV2MessageRaw::new();
        let header = MavHeader {
            system_id: u32::from(SYSTEM_ID),
            component_id: COMPONENT_ID,
            sequence: self.seq,
        };
        if self.auth.signs() {
            raw.serialize_message_for_signing(header, msg);
        } else {
            raw.serialize_message(header, msg);
        }
        self.seq = self.seq.wrapping_add(1);
        raw
    }

    /// A serialized frame signed (when a key is set), recorded in the tlog and counted.
    fn finished(&mut self, mut raw: MAVLinkV2MessageRaw) -> Frame {
        self.auth.sign(&mut raw);
        if let Some(t) = &self.tlog {
            t.record(raw.raw_bytes());
        }
        self.stats.sent += 1;
        Arc::new(raw)
    }

    /// Sends to every peer (telemetry, STATUSTEXT, changes every ground station must see).
    fn send(&mut self, msg: &MavMessage) {
        let frame = self.frame(msg);
        for p in self.peers.values() {
            if p.out.try_send(frame.clone()).is_err() {
                self.stats.dropped_out += 1;
            }
        }
    }

    /// Sends to one peer only (the answer to what it asked).
    fn send_to(&mut self, peer: u32, msg: &MavMessage) {
        if !self.peers.contains_key(&peer) {
            return;
        }
        let frame = self.frame(msg);
        if let Some(p) = self.peers.get(&peer) {
            if p.out.try_send(frame).is_err() {
                self.stats.dropped_out += 1;
            }
        }
    }

    fn text(&mut self, severity: Severity, text: &str) {
        self.text_id = self.text_id.wrapping_add(1).max(1);
        for m in telemetry::statustext(mav_severity(severity), text, self.text_id) {
            self.send(&m);
        }
    }

    fn text_to(&mut self, peer: u32, severity: Severity, text: &str) {
        self.text_id = self.text_id.wrapping_add(1).max(1);
        for m in telemetry::statustext(mav_severity(severity), text, self.text_id) {
            self.send_to(peer, &m);
        }
    }

    fn on_link(&mut self, e: LinkEvent) {
        match e {
            LinkEvent::Connected {
                peer,
                name,
                out,
                serial,
                trusted,
            } => self.on_connected(peer, name, out, serial, trusted),
            LinkEvent::Disconnected { peer } => self.on_disconnected(peer),
            LinkEvent::Throttled { peer, frames } => {
                self.stats.throttled += frames;
                let name = self.peers.get(&peer).map(|p| p.name.clone());
                if let Some(suppressed) = self.log_allowed(peer, "throttled") {
                    tracing::warn!(
                        ?name,
                        frames,
                        suppressed,
                        "inbound frames over the peer's budget dropped"
                    );
                }
            }
            LinkEvent::Garbage { peer, bytes } => {
                self.stats.garbage_frames += 1;
                tracing::debug!(
                    peer,
                    bytes,
                    "ignored bytes that were not a valid MAVLink frame"
                );
                if self.stats.garbage_frames.is_power_of_two() {
                    tracing::warn!(
                        count = self.stats.garbage_frames,
                        "malformed MAVLink data ignored"
                    );
                }
            }
            LinkEvent::Frame(f) => self.on_frame(*f),
        }
    }

    /// A new peer: the default telemetry rates, and a greeting at once (a heartbeat, so a
    /// client need not wait for the next one, and the startup texts).
    fn on_connected(
        &mut self,
        peer: u32,
        name: String,
        out: mpsc::Sender<Frame>,
        serial: bool,
        trusted: Trust,
    ) {
        if let Some(suppressed) = self.log_allowed(0, "peer up") {
            tracing::info!(%name, suppressed, "MAVLink peer up");
        }
        let streams = telemetry::DEFAULT_STREAMS
            .iter()
            .map(|&(id, us)| Stream {
                id,
                interval_us: us,
                default_us: us,
                next_s: 0.0,
            })
            .collect();
        self.peers.insert(
            peer,
            Peer {
                name,
                out,
                serial,
                streams,
                listed: None,
                trusted,
                trusted_sys: None,
            },
        );
        let t = *self.telemetry.borrow();
        let hb = self.builder.heartbeat(&t);
        self.send_to(peer, &hb);
        for (sev, text) in self.cfg.startup_texts.clone() {
            self.text_to(peer, sev, &text);
        }
        if self.cfg.warn_unsigned && !serial && !self.auth.signs() {
            self.text_to(peer, Severity::Warning, UNSIGNED_WARNING);
        }
    }

    /// One inbound frame: recorded; then, decoded, for us and admitted, dispatched.
    fn on_frame(&mut self, mut f: InFrame) {
        if let Some(t) = &self.tlog {
            t.record_inbound(&f.bytes);
        }
        if f.system_id == SYSTEM_ID && f.component_id == COMPONENT_ID {
            return;
        }
        let msg = match std::mem::replace(&mut f.message, Err(String::new())) {
            Ok(m) => m,
            Err(e) => return self.on_undecoded(&f, &e),
        };
        if !self.addressed_to_us(&msg) {
            return;
        }
        let from = Origin {
            peer: f.peer,
            sys: f.system_id,
            comp: f.component_id,
        };
        let serial = self.peers.get(&f.peer).is_some_and(|p| p.serial);
        match self.auth.admit(&f, &msg, serial) {
            Ok(sender) => {
                if sender == auth::Sender::Commanding {
                    self.on_authorized(from);
                }
                self.dispatch(msg, &f, from, sender)
            }
            Err(why) => self.refuse(&msg, from, why),
        }
    }

    /// A message with a target system or component: ours (or a broadcast), else ignored.
    fn addressed_to_us(&mut self, msg: &MavMessage) -> bool {
        let ts = msg.target_system_id();
        let tc = msg.target_component_id();
        if ts.is_some_and(|t| t != 0 && t != SYSTEM_ID)
            || tc.is_some_and(|c| c != 0 && c != COMPONENT_ID)
        {
            self.ignored += 1;
            tracing::debug!(name = msg.message_name(), target = ?ts, component = ?tc, "message for another system or component ignored");
            return false;
        }
        true
    }

    /// The one dispatch: each message to the handler of the microservice that owns it.
    fn dispatch(&mut self, msg: MavMessage, f: &InFrame, from: Origin, sender: auth::Sender) {
        use MavMessage as M;
        match msg {
            M::HEARTBEAT(h) => self.on_heartbeat(&h, from, sender),
            M::COMMAND_LONG(c) => self.on_command_long(&c, from),
            M::COMMAND_INT(c) => self.on_command_int(&c, from),
            M::SET_MODE(m) => self.on_set_mode(&m),
            M::PARAM_REQUEST_LIST(_) => self.on_param_list(from),
            M::PARAM_REQUEST_READ(r) => self.on_param_read(&r, from),
            M::PARAM_SET(s) => self.on_param_set(&s, from),
            M::SETUP_SIGNING(s) => self.on_setup_signing(&s, f, from),
            M::MISSION_COUNT(c) => self.on_mission_count(&c, from),
            M::MISSION_ITEM_INT(item) => self.on_mission_item(item, from),
            M::MISSION_ITEM(item) => self.on_legacy_mission_item(&item, from),
            M::MISSION_REQUEST_LIST(r) => self.on_mission_request_list(&r, from),
            M::MISSION_REQUEST_INT(r) => self.send_mission_item(r.seq, r.mission_type, from, true),
            M::MISSION_REQUEST(r) => self.send_mission_item(r.seq, r.mission_type, from, false),
            // The end of a download: nothing waits for it.
            M::MISSION_ACK(_) => {}
            M::MISSION_CLEAR_ALL(c) => self.on_mission_clear(c.mission_type, from),
            M::MISSION_SET_CURRENT(s) => self.on_mission_set_current(&s),
            M::SET_POSITION_TARGET_LOCAL_NED(sp) => self.on_setpoint(&sp),
            M::SET_POSITION_TARGET_GLOBAL_INT(sp) => self.on_global_setpoint(&sp),
            M::SET_ATTITUDE_TARGET(a) => self.on_attitude_target(&a),
            M::FILE_TRANSFER_PROTOCOL(m) => self.on_ftp(&m, from),
            M::LOG_REQUEST_LIST(r) => self.on_log_request_list(&r, from),
            M::LOG_REQUEST_DATA(r) => self.on_log_request_data(&r, from),
            M::LOG_REQUEST_END(_) => self.on_log_request_end(),
            M::LOG_ERASE(_) => self.on_log_erase(from),
            other => not_handled(other.message_name()),
        }
    }

    /// The datalink failsafe counts GCS heartbeats only, as PX4 does, and (where we differ:
    /// PX4 has no allowlist) only from a GCS whose commands would be taken: a stranger's or an
    /// unsigned monitor's heartbeat must not hold off the failsafe when the operator's link is
    /// gone.
    fn on_heartbeat(&mut self, h: &HEARTBEAT_DATA, from: Origin, sender: auth::Sender) {
        if h.mavtype != MavType::MAV_TYPE_GCS {
            return not_handled("HEARTBEAT");
        }
        if sender == auth::Sender::Commanding {
            self.gcs_heard = true;
        } else {
            tracing::trace!(from = from.sys, "GCS heartbeat of a reader not counted");
        }
    }

    /// Tells the loop a GCS was heard (at most once a tick); a full channel keeps the flag
    /// for the next tick.
    fn send_gcs_heard(&mut self) {
        if !self.gcs_heard {
            return;
        }
        let req = Request {
            command: Command::GcsHeard,
            reply: None,
        };
        if self.requests.try_send(req).is_ok() {
            self.gcs_heard = false;
        }
    }

    /// Every [`TICK`]: what each microservice has due, in this order.
    fn on_tick(&mut self) {
        self.commit_due_params();
        self.announce_due_params();
        self.send_deferred();
        self.flush_setpoint();
        self.ticks = self.ticks.wrapping_add(1);
        self.pump_ftp(self.ticks);
        self.pump_logs(self.ticks);
        self.send_gcs_heard();
        self.retry_upload();
        self.send_due_streams();
    }

    fn on_event(&mut self, e: Event) {
        match e {
            Event::Text(sev, text) => self.text(sev, &text),
            Event::ItemReached(seq) => self.send(&MavMessage::MISSION_ITEM_REACHED(
                MISSION_ITEM_REACHED_DATA { seq: seq as u16 },
            )),
            Event::CurrentItem(seq) => {
                let mut t = *self.telemetry.borrow();
                t.mission_seq = seq;
                let m = self.builder.mission_current(&t);
                self.send(&m);
            }
            Event::Health(_) => {
                let t = *self.telemetry.borrow();
                for m in self.builder.named_values(&t) {
                    self.send(&m);
                }
            }
            Event::HomeChanged => {
                let t = *self.telemetry.borrow();
                let m = self.builder.home_position(&t);
                self.send(&m);
            }
        }
    }

    /// Fuzzing and regression-test hook (not an API): what `run` does with one datagram from
    /// `peer`, without sockets or timers: pending link events first (so a harness can connect
    /// a peer through the links channel), then the datagram's frames, the replies that are
    /// ready, one tick. Must be called inside a tokio runtime (requests spawn their waits).
    #[doc(hidden)]
    pub fn feed_datagram(&mut self, peer: u32, data: &[u8]) {
        while let Ok(e) = self.links.try_recv() {
            self.on_link(e);
        }
        let (frames, garbage) = link::decode_datagram(peer, data);
        if garbage > 0 {
            self.on_link(LinkEvent::Garbage {
                peer,
                bytes: garbage,
            });
        }
        for f in frames {
            self.on_link(LinkEvent::Frame(Box::new(f)));
        }
        while let Ok(d) = self.done_rx.try_recv() {
            self.on_done(d);
        }
        self.on_tick();
    }
}

fn not_handled(name: &str) {
    tracing::trace!(name, "message not handled");
}
