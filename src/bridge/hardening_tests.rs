//! The bridge's side of issue 20's hardening, without sockets: a trusted peer's rates survive
//! its return (and a stranger at the same address does not get them), trust is marked only for
//! authorized frames, and PARAM_SETs within the commit window are saved and echoed together.

use super::*;
use crate::config::Config;
use crate::fdi::FdiMode;
use crate::flight::FlightController;
use crate::ftc::StrategyKind;
use crate::params::Model;
use std::sync::atomic::Ordering;

struct Rig {
    bridge: Bridge,
    links: mpsc::Sender<LinkEvent>,
    _requests: mpsc::Receiver<Request>,
    _telemetry: watch::Sender<Telemetry>,
    _events: mpsc::Sender<Event>,
}

fn rig(params_path: Option<PathBuf>) -> Rig {
    let config = Config::paper();
    let store = ParamStore::new(Model::of(&config, StrategyKind::Stsmc));
    let ctl = FlightController::new(&config, StrategyKind::Stsmc, FdiMode::default(), Vec::new());
    let t = crate::runtime::Vehicle::<octoftc_sim::Simulator>::initial_telemetry(&ctl);
    let (req_tx, req_rx) = mpsc::channel(64);
    let (tel_tx, tel_rx) = watch::channel(t);
    let (ev_tx, ev_rx) = mpsc::channel(16);
    let (link_tx, link_rx) = mpsc::channel(LINK_EVENT_CAPACITY);
    let cfg = BridgeConfig {
        origin: GeoOrigin::default(),
        params_path,
        log_dir: None,
        current_logs: Vec::new(),
        max_speed_rad_s: 1000.0,
        hover_speed_rad_s: 500.0,
        simulation: true,
        gcs_sysids: Some(vec![255]),
        signing_key: None,
        signing_key_path: None,
        startup_texts: Vec::new(),
        require_signing: false,
        warn_unsigned: false,
    };
    let ch = BridgeChannels {
        requests: req_tx,
        telemetry: tel_rx,
        events: ev_rx,
        links: link_rx,
    };
    Rig {
        bridge: Bridge::new(cfg, store, ch, None),
        links: link_tx,
        _requests: req_rx,
        _telemetry: tel_tx,
        _events: ev_tx,
    }
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()
        .expect("tokio runtime")
}

fn bytes(msg: &MavMessage, sysid: u8) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    let h = MavHeader {
        system_id: u32::from(sysid),
        component_id: 190,
        sequence: 0,
    };
    raw.serialize_message(h, msg);
    raw.raw_bytes().to_vec()
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        ..Default::default()
    })
}

fn set_interval(id: f32, us: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        param1: id,
        param2: us,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

/// Connects `peer` under `name`; returns its trust flag and the far end of its queue.
fn connect(r: &Rig, peer: u32, name: &str) -> (Trust, mpsc::Receiver<Frame>) {
    let (out, rx) = mpsc::channel(4096);
    let trusted = Trust::default();
    r.links
        .try_send(LinkEvent::Connected {
            peer,
            name: name.into(),
            out,
            serial: false,
            trusted: trusted.clone(),
        })
        .expect("room");
    (trusted, rx)
}

fn attitude_us(b: &Bridge, peer: u32) -> Option<i64> {
    let p = b.peers.get(&peer)?;
    p.streams
        .iter()
        .find(|s| s.id == telemetry::MSG_ATTITUDE)
        .map(|s| s.interval_us)
}

#[test]
fn a_trusted_peers_rates_come_back_with_it_and_a_stranger_is_neither_trusted_nor_given_them() {
    let rt = runtime();
    let _guard = rt.enter();
    let mut r = rig(None);
    let name = "udp 127.0.0.1:5000 on udpin:127.0.0.1:14540";
    let (trusted, _rx) = connect(&r, 1, name);
    let default_us = {
        r.bridge.feed_datagram(1, &[]);
        attitude_us(&r.bridge, 1).expect("attitude stream")
    };
    assert!(!trusted.load(Ordering::Relaxed));
    r.bridge.feed_datagram(1, &bytes(&heartbeat(), 255));
    assert!(trusted.load(Ordering::Relaxed), "an allowed GCS is trusted");
    r.bridge
        .feed_datagram(1, &bytes(&set_interval(30.0, 20_000.0), 255));
    assert_eq!(attitude_us(&r.bridge, 1), Some(20_000));
    r.links
        .try_send(LinkEvent::Disconnected { peer: 1 })
        .unwrap();
    // A stranger from the same address: not trusted, defaults.
    let (stranger, _rx2) = connect(&r, 2, name);
    r.bridge.feed_datagram(2, &bytes(&heartbeat(), 99));
    assert!(!stranger.load(Ordering::Relaxed));
    assert_eq!(attitude_us(&r.bridge, 2), Some(default_us));
    r.links
        .try_send(LinkEvent::Disconnected { peer: 2 })
        .unwrap();
    // The GCS back at its address: its 50 Hz again, before it asks.
    let (back, _rx3) = connect(&r, 3, name);
    r.bridge.feed_datagram(3, &[]);
    assert_eq!(attitude_us(&r.bridge, 3), Some(default_us));
    r.bridge.feed_datagram(3, &bytes(&heartbeat(), 255));
    assert!(back.load(Ordering::Relaxed));
    assert_eq!(attitude_us(&r.bridge, 3), Some(20_000));
}

fn param_set(value: f32) -> MavMessage {
    let mut id = [0u8; 16];
    id[..15].copy_from_slice(b"MIS_TAKEOFF_ALT");
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: id.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// The MIS_TAKEOFF_ALT values echoed in `rx` so far.
fn echoes(rx: &mut mpsc::Receiver<Frame>) -> Vec<f32> {
    let mut out = Vec::new();
    while let Ok(f) = rx.try_recv() {
        if let Ok(MavMessage::PARAM_VALUE(p)) =
            MavMessage::parse(mavlink::MavlinkVersion::V2, f.message_id(), f.payload())
        {
            if name_from_bytes(&p.param_id[..]) == "MIS_TAKEOFF_ALT" {
                out.push(p.param_value);
            }
        }
    }
    out
}

#[test]
fn sets_within_the_window_are_saved_once_and_echoed_after_the_save() {
    let rt = runtime();
    let _guard = rt.enter();
    let dir = std::env::temp_dir().join(format!("octoftc-commit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("parameters.params");
    let mut r = rig(Some(path.clone()));
    let (_t, mut rx) = connect(&r, 1, "gcs");
    r.bridge.feed_datagram(1, &bytes(&heartbeat(), 255));
    // The first set after a quiet spell is saved and echoed at once.
    r.bridge.feed_datagram(1, &bytes(&param_set(3.0), 255));
    assert_eq!(r.bridge.params.saves, 1);
    assert_eq!(echoes(&mut rx), vec![3.0]);
    // Sets within the window wait for one save; no echo, the committed value in force.
    for v in [3.5, 4.0, 4.5] {
        r.bridge.feed_datagram(1, &bytes(&param_set(v), 255));
    }
    assert_eq!(r.bridge.params.saves, 1);
    assert!(echoes(&mut rx).is_empty());
    let i = r.bridge.store.index_of("MIS_TAKEOFF_ALT").unwrap();
    assert_eq!(r.bridge.store.value(i), Some(3.0));
    std::thread::sleep(param_commit::COMMIT_WINDOW);
    r.bridge.feed_datagram(1, &[]);
    assert_eq!(r.bridge.params.saves, 2, "one save for the three");
    // The three echoes, then the first set's change notification (due 100 ms after its echo).
    assert_eq!(echoes(&mut rx), vec![4.5; 4]);
    assert_eq!(r.bridge.store.value(i), Some(4.5));
    assert!(std::fs::read_to_string(&path)
        .unwrap()
        .contains("MIS_TAKEOFF_ALT\t4.5"));
    let _ = std::fs::remove_dir_all(dir);
}
