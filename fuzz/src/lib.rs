//! Shared pieces of the fuzz targets: the byte layout of an `inbound_frames` input (also written
//! by `gen_corpus`) and the bridge fixture, built from the stack's public API only.

use octoftc::bridge::frames::GeoOrigin;
use octoftc::bridge::link::{self, Frame, LinkEvent};
use octoftc::bridge::{Bridge, BridgeChannels, BridgeConfig, LINK_EVENT_CAPACITY};
use octoftc::config::Config;
use octoftc::fdi::FdiMode;
use octoftc::flight::FlightController;
use octoftc::ftc::StrategyKind;
use octoftc::params::{Model, ParamStore};
use octoftc::runtime::{Event, Reply, Request, Telemetry, Vehicle};
use octoftc_sim::Simulator;
use std::sync::OnceLock;
use tokio::sync::{mpsc, watch};

/// Datagrams one input may carry: enough for an upload of a few items, few enough that no
/// input is slow.
pub const MAX_DATAGRAMS: usize = 64;

/// What the first byte of an `inbound_frames` input selects.
#[derive(Debug, Clone, Copy)]
pub struct Control {
    /// How the fake control loop answers requests.
    pub reply: ReplyPolicy,
    /// The vehicle claims to be armed (some commands and parameters behave differently).
    pub armed: bool,
    /// The link the datagrams arrive on (bits 3-4): 1 and 2 are connected peers, 3 is not.
    pub peer: u32,
    /// The bridge starts with [`SIGNING_KEY`]: unsigned state-changing messages are refused.
    pub signing: bool,
    /// Peer 1 is a serial link (signing not required by default, SETUP_SIGNING taken).
    pub serial: bool,
    /// Only system 255 may change state (`--gcs-sysids 255`).
    pub allowlist: bool,
}

/// The key of a bridge started with signing; `gen_corpus` signs seeds with it.
pub const SIGNING_KEY: [u8; 32] = [0x5A; 32];

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReplyPolicy {
    Accept,
    Deny,
    /// The loop drops the request unanswered (its reply channel closes).
    Drop,
    /// The loop's channel stays full: every request is refused as busy.
    Busy,
}

impl Control {
    pub fn from_byte(b: u8) -> Self {
        Self {
            reply: match b & 3 {
                0 => ReplyPolicy::Accept,
                1 => ReplyPolicy::Deny,
                2 => ReplyPolicy::Drop,
                _ => ReplyPolicy::Busy,
            },
            armed: b & 4 != 0,
            peer: 1 + u32::from(((b >> 3) & 3).min(2)),
            signing: b & 0x20 != 0,
            serial: b & 0x40 != 0,
            allowlist: b & 0x80 != 0,
        }
    }
}

/// Splits an input into its control byte and datagrams: each datagram is a little-endian u16
/// length and that many bytes (fewer at the end of the input).
pub fn split_datagrams(data: &[u8]) -> Option<(Control, Vec<&[u8]>)> {
    let (&first, mut rest) = data.split_first()?;
    let mut out = Vec::new();
    while rest.len() >= 2 && out.len() < MAX_DATAGRAMS {
        let n = usize::from(u16::from_le_bytes([rest[0], rest[1]]));
        let body = &rest[2..];
        let n = n.min(body.len());
        out.push(&body[..n]);
        rest = &body[n..];
    }
    Some((Control::from_byte(first), out))
}

/// The inverse of [`split_datagrams`].
pub fn join_datagrams(control: u8, datagrams: &[Vec<u8>]) -> Vec<u8> {
    let mut v = vec![control];
    for d in datagrams {
        v.extend_from_slice(&(d.len() as u16).to_le_bytes());
        v.extend_from_slice(d);
    }
    v
}

/// The runtime of one input. A current-thread runtime: spawned request waits run only when the
/// harness drives it, so an input is handled the same way every time. One per input, not per
/// process: parameter changes start controller rebuilds (a few ms each) on the blocking pool,
/// and with one runtime for the process they queued without bound (280 MB after 30,000
/// inputs). Dropping it cancels the queued rebuilds and waits for the one running (one thread).
pub fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .max_blocking_threads(1)
        .build()
        .expect("tokio runtime")
}

/// What every input starts from; built once per process (a flight controller is not cheap).
pub struct Fixture {
    pub store: ParamStore,
    pub telemetry: Telemetry,
    pub cfg: BridgeConfig,
}

pub fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let config = Config::paper();
        let store = ParamStore::new(Model::of(&config, StrategyKind::Stsmc));
        let ctl =
            FlightController::new(&config, StrategyKind::Stsmc, FdiMode::default(), Vec::new());
        let telemetry = Vehicle::<Simulator>::initial_telemetry(&ctl);
        let sim =
            Simulator::new(config.airframe.clone(), config.sim.clone(), 1).expect("simulator");
        let cfg = BridgeConfig {
            origin: GeoOrigin::default(),
            // No files: a parameter save or SETUP_SIGNING key stays in memory.
            params_path: None,
            log_dir: None,
            current_logs: Vec::new(),
            max_speed_rad_s: config.airframe.max_motor_speed_rad_s(),
            hover_speed_rad_s: sim.hover_speed_rad_s(),
            simulation: true,
            gcs_sysids: None,
            signing_key: None,
            signing_key_path: None,
            startup_texts: Vec::new(),
            require_signing: false,
            warn_unsigned: false,
        };
        Fixture {
            store,
            telemetry,
            cfg,
        }
    })
}

/// A bridge with two connected peers and the far ends of its channels.
pub struct Harness {
    pub bridge: Bridge,
    pub requests: mpsc::Receiver<Request>,
    pub telemetry: watch::Sender<Telemetry>,
    pub outs: Vec<mpsc::Receiver<Frame>>,
    // Held so the bridge's channels stay open.
    _events: mpsc::Sender<Event>,
    _links: mpsc::Sender<LinkEvent>,
}

impl Harness {
    /// Must be called inside the fixture's runtime.
    pub fn new(fx: &Fixture, control: Control) -> Self {
        let (req_tx, requests) = mpsc::channel(64);
        let mut t = fx.telemetry;
        t.armed = control.armed;
        let (telemetry, tel_rx) = watch::channel(t);
        let (events, ev_rx) = mpsc::channel(16);
        let (links, link_rx) = mpsc::channel(LINK_EVENT_CAPACITY);
        let mut outs = Vec::new();
        for peer in [1, 2] {
            let (out, rx) = mpsc::channel(256);
            outs.push(rx);
            links
                .try_send(LinkEvent::Connected {
                    peer,
                    name: format!("fuzz peer {peer}"),
                    out,
                    serial: control.serial && peer == 1,
                    trusted: Default::default(),
                })
                .expect("link channel has room");
        }
        if control.reply == ReplyPolicy::Busy {
            while req_tx
                .try_send(Request::new(octoftc::runtime::Command::Land).0)
                .is_ok()
            {}
        }
        let mut cfg = fx.cfg.clone();
        cfg.signing_key = control.signing.then_some(SIGNING_KEY);
        cfg.gcs_sysids = control.allowlist.then(|| vec![255]);
        let bridge = Bridge::new(
            cfg,
            fx.store.clone(),
            BridgeChannels {
                requests: req_tx,
                telemetry: tel_rx,
                events: ev_rx,
                links: link_rx,
            },
            None,
        );
        Self {
            bridge,
            requests,
            telemetry,
            outs,
            _events: events,
            _links: links,
        }
    }

    /// One datagram, then what the loop and the links would do before the next one.
    pub fn step(&mut self, rt: &tokio::runtime::Runtime, control: Control, datagram: &[u8]) {
        self.bridge.feed_datagram(control.peer, datagram);
        if control.reply != ReplyPolicy::Busy {
            while let Ok(mut r) = self.requests.try_recv() {
                let reply = match control.reply {
                    ReplyPolicy::Accept => Some(Reply::Accepted),
                    ReplyPolicy::Deny => Some(Reply::Denied("denied by the fuzz harness".into())),
                    _ => None,
                };
                if let (Some(tx), Some(reply)) = (r.reply.take(), reply) {
                    let _ = tx.send(reply);
                }
            }
        }
        // Lets the spawned request waits see their replies (they finish at once: every reply
        // channel is answered or closed by now).
        rt.block_on(async {
            for _ in 0..4 {
                tokio::task::yield_now().await;
            }
        });
        for rx in &mut self.outs {
            while let Ok(frame) = rx.try_recv() {
                check_outgoing(frame.raw_bytes());
            }
        }
        // Vehicle time moves on so that telemetry streams fall due.
        self.telemetry.send_modify(|t| {
            t.time_s += 0.05;
            t.step += 50;
        });
    }
}

/// Everything the bridge sends must be one valid MAVLink 2 frame that a client decodes; the one
/// exception is the COMMAND_ACK of a command id the dialect does not know, which echoes that id
/// as the protocol asks (a typed decoder such as the `mavlink` crate's cannot name it).
fn check_outgoing(bytes: &[u8]) {
    const COMMAND_ACK: u32 = 77;
    let (frames, garbage) = link::decode_datagram(0, bytes);
    assert_eq!(garbage, 0, "the bridge sent bytes that are not a frame");
    assert_eq!(
        frames.len(),
        1,
        "the bridge sent {} frames in one",
        frames.len()
    );
    let f = &frames[0];
    if let Err(e) = &f.message {
        assert!(
            f.message_id == COMMAND_ACK && e.contains("MavCmd"),
            "the bridge sent a frame clients cannot decode: {e}"
        );
    }
}
