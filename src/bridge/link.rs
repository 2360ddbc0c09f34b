//! MAVLink links from rust-mavlink address strings: `udpout:HOST:PORT`, `udpin:HOST:PORT`,
//! `tcpin:HOST:PORT`, `tcpout:HOST:PORT`, `serial:PORT:BAUD`.
//!
//! TCP and serial links use the `mavlink` crate's tokio transport. UDP links use a tokio socket
//! of their own with the crate's frame decoder on each datagram, for two things the crate's
//! UDP transport does not do: answer *every* address that talks to us (PX4 SITL's behaviour:
//! a `udpout` link sends to its configured address and to whoever sent to it), and account for
//! the bytes of a datagram that were not a valid frame (logged, counted in SYS_STATUS).
//!
//! Each connected peer (a UDP link, a TCP client) registers an outbound queue with the bridge;
//! a full queue drops the frame (counted), so a slow client never blocks the bridge.

use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavlinkVersion, Message as _};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;
use tokio::sync::mpsc;

/// Outbound frames queued per peer.
pub const OUT_CAPACITY: usize = 2048;
/// A UDP peer that has not sent anything for this long is no longer answered (the configured
/// address of a `udpout` link always is), s.
pub const PEER_TIMEOUT_S: f64 = 10.0;
/// Most UDP peers answered by one link. When full, a new address takes the place of the
/// stranger heard from longest ago: a peer whose frames passed authorization (see
/// [`Trust`]) never makes room for one that has not, so strangers compete only among
/// themselves for the places the trusted peers leave.
pub const MAX_PEERS: usize = 64;

/// Set by the bridge once a frame of the peer passed authorization (signed where a key
/// requires it, from an allowed system id): the link then never evicts it for a stranger.
pub type Trust = Arc<AtomicBool>;

/// A parsed link address.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkAddress {
    UdpOut(String),
    UdpIn(String),
    TcpIn(String),
    TcpOut(String),
    Serial { port: String, baud: u32 },
}

impl std::str::FromStr for LinkAddress {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || {
            format!("bad MAVLink address '{s}': expected udpout:HOST:PORT, udpin:HOST:PORT, tcpin:HOST:PORT, tcpout:HOST:PORT or serial:PORT:BAUD")
        };
        let (proto, rest) = s.split_once(':').ok_or_else(bad)?;
        let host_port = |r: &str| -> Result<String, String> {
            let (h, p) = r.rsplit_once(':').ok_or_else(bad)?;
            p.parse::<u16>().map_err(|_| bad())?;
            if h.is_empty() {
                return Err(bad());
            }
            Ok(r.to_string())
        };
        match proto {
            "udpout" | "udp" => Ok(Self::UdpOut(host_port(rest)?)),
            "udpin" => Ok(Self::UdpIn(host_port(rest)?)),
            "tcpin" => Ok(Self::TcpIn(host_port(rest)?)),
            "tcpout" => Ok(Self::TcpOut(host_port(rest)?)),
            "serial" => {
                let (port, baud) = rest.rsplit_once(':').ok_or_else(bad)?;
                let baud = baud.parse::<u32>().map_err(|_| bad())?;
                if port.is_empty() || baud == 0 {
                    return Err(bad());
                }
                Ok(Self::Serial {
                    port: port.to_string(),
                    baud,
                })
            }
            _ => Err(bad()),
        }
    }
}

impl std::fmt::Display for LinkAddress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UdpOut(a) => write!(f, "udpout:{a}"),
            Self::UdpIn(a) => write!(f, "udpin:{a}"),
            Self::TcpIn(a) => write!(f, "tcpin:{a}"),
            Self::TcpOut(a) => write!(f, "tcpout:{a}"),
            Self::Serial { port, baud } => write!(f, "serial:{port}:{baud}"),
        }
    }
}

/// One outbound frame, shared by every peer it goes to.
pub type Frame = Arc<MAVLinkV2MessageRaw>;

/// One frame that arrived with a valid checksum.
#[derive(Debug)]
pub struct InFrame {
    pub peer: u32,
    pub version: MavlinkVersion,
    pub system_id: u8,
    pub component_id: u8,
    pub message_id: u32,
    /// The whole frame as received (for the tlog).
    pub bytes: Vec<u8>,
    /// The decoded message, or why it could not be decoded (e.g. an unknown command id).
    pub message: Result<MavMessage, String>,
    /// The payload (a command id of an undecodable COMMAND_LONG is read from it).
    pub payload: Vec<u8>,
}

/// What links tell the bridge.
#[derive(Debug)]
pub enum LinkEvent {
    Connected {
        peer: u32,
        name: String,
        out: mpsc::Sender<Frame>,
        /// A serial link (a cable: physical access, like PX4's USB link).
        serial: bool,
        /// Set by the bridge when the peer's frames pass authorization.
        trusted: Trust,
    },
    Disconnected {
        peer: u32,
    },
    /// Frames of a peer dropped because it sent more than its inbound budget.
    Throttled {
        peer: u32,
        frames: u64,
    },
    Frame(Box<InFrame>),
    /// Bytes that were not part of any valid frame.
    Garbage {
        peer: u32,
        bytes: usize,
    },
}

static NEXT_PEER: AtomicU64 = AtomicU64::new(1);

fn next_peer() -> u32 {
    NEXT_PEER.fetch_add(1, Ordering::Relaxed) as u32
}

fn in_frame(peer: u32, raw: &MAVLinkMessageRaw) -> InFrame {
    let (version, bytes, sysid) = match raw {
        MAVLinkMessageRaw::V1(r) => (
            MavlinkVersion::V1,
            r.raw_bytes().to_vec(),
            u32::from(r.system_id()),
        ),
        MAVLinkMessageRaw::V2(r) => (MavlinkVersion::V2, r.raw_bytes().to_vec(), r.system_id()),
    };
    let message =
        MavMessage::parse(version, raw.message_id(), raw.payload()).map_err(|e| e.to_string());
    InFrame {
        peer,
        version,
        system_id: sysid.min(255) as u8,
        component_id: raw.component_id(),
        message_id: raw.message_id(),
        bytes,
        message,
        payload: raw.payload().to_vec(),
    }
}

/// Splits one datagram into its valid frames; returns them and the count of other bytes.
pub fn decode_datagram(peer: u32, data: &[u8]) -> (Vec<InFrame>, usize) {
    let mut reader = mavlink::MavlinkReader::new(data);
    let mut frames = Vec::new();
    let mut used = 0;
    // A datagram of n bytes holds at most n / 8 frames (the smallest frame is 8 bytes).
    for _ in 0..=data.len() / 8 {
        match reader.read_any_raw_message::<MavMessage>() {
            Ok(raw) => {
                let f = in_frame(peer, &raw);
                used += f.bytes.len();
                frames.push(f);
            }
            Err(_) => break,
        }
    }
    (frames, data.len().saturating_sub(used))
}

/// Bounds of the links besides their peers' budgets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkLimits {
    /// TCP clients a `tcpin` link serves at once; more are accepted and closed at once.
    pub tcp_max_clients: usize,
}

/// TCP clients a `tcpin` link serves at once by default (`--tcp-max-clients`): a ground
/// station, an API client and a few monitors, each one descriptor.
pub const DEFAULT_TCP_MAX_CLIENTS: usize = 16;

impl Default for LinkLimits {
    fn default() -> Self {
        Self {
            tcp_max_clients: DEFAULT_TCP_MAX_CLIENTS,
        }
    }
}

/// Starts the tasks of one link. Returns the local address of UDP and TCP-server links.
pub async fn open(
    address: &LinkAddress,
    events: mpsc::Sender<LinkEvent>,
    limits: LinkLimits,
) -> std::io::Result<Option<SocketAddr>> {
    match address {
        LinkAddress::UdpOut(a) => udp(Some(a), None, events).await.map(Some),
        LinkAddress::UdpIn(a) => udp(None, Some(a), events).await.map(Some),
        LinkAddress::TcpIn(a) => super::tcp_server::serve(a, events, limits.tcp_max_clients)
            .await
            .map(Some),
        LinkAddress::TcpOut(a) => {
            let a = a.clone();
            tokio::spawn(tcp_client(a, events));
            Ok(None)
        }
        LinkAddress::Serial { port, baud } => {
            let addr = format!("serial:{port}:{baud}");
            let conn = mavlink::connect_async::<MavMessage>(&addr).await?;
            tokio::spawn(stream_peer(Arc::new(conn), addr, true, events));
            Ok(None)
        }
    }
}

/// Inbound frames a peer may send per second before the rest are dropped (counted): one
/// chatty or hostile peer cannot starve the others of the bridge. MAVSDK and QGroundControl
/// send well under 100 frames/s; a mission upload of 1000 items is one frame per request.
pub const INBOUND_RATE: f64 = 1000.0;
/// Frames a peer may send in a burst above [`INBOUND_RATE`].
pub const INBOUND_BURST: f64 = 2000.0;

/// A token bucket of inbound frames, in wall time.
#[derive(Debug)]
pub struct Budget {
    tokens: f64,
    at: Instant,
    /// Frames dropped and not yet reported.
    pub dropped: u64,
    reported: Instant,
}

impl Default for Budget {
    fn default() -> Self {
        let now = Instant::now();
        Self {
            tokens: INBOUND_BURST,
            at: now,
            dropped: 0,
            reported: now,
        }
    }
}

impl Budget {
    /// Takes one frame's token; false when the peer is over its budget.
    pub fn take(&mut self, now: Instant) -> bool {
        let dt = now.saturating_duration_since(self.at).as_secs_f64();
        self.at = now;
        self.tokens = (self.tokens + dt * INBOUND_RATE).min(INBOUND_BURST);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            self.dropped += 1;
            false
        }
    }

    /// Frames dropped since the last report, at most once a second.
    fn report(&mut self, now: Instant) -> Option<u64> {
        if self.dropped == 0
            || now.saturating_duration_since(self.reported) < Duration::from_secs(1)
        {
            return None;
        }
        self.reported = now;
        Some(std::mem::take(&mut self.dropped))
    }
}

/// One remote address of a UDP link, a peer of its own in the bridge.
struct UdpPeer {
    id: u32,
    heard: Instant,
    budget: Budget,
    trusted: Trust,
    writer: tokio::task::JoinHandle<()>,
}

/// Registers a remote address as a peer: its own outbound queue and writer task.
async fn udp_peer(
    socket: &Arc<UdpSocket>,
    addr: SocketAddr,
    link: &str,
    events: &mpsc::Sender<LinkEvent>,
) -> Option<UdpPeer> {
    let id = next_peer();
    let (out_tx, mut out_rx) = mpsc::channel::<Frame>(OUT_CAPACITY);
    let trusted = Trust::default();
    events
        .send(LinkEvent::Connected {
            peer: id,
            name: format!("udp {addr} on {link}"),
            out: out_tx,
            serial: false,
            trusted: trusted.clone(),
        })
        .await
        .ok()?;
    let ws = socket.clone();
    let writer = tokio::spawn(async move {
        while let Some(frame) = out_rx.recv().await {
            // A peer that went away (ICMP unreachable) must not stop the others.
            let _ = ws.send_to(frame.raw_bytes(), addr).await;
        }
    });
    Some(UdpPeer {
        id,
        heard: Instant::now(),
        budget: Budget::default(),
        trusted,
        writer,
    })
}

async fn udp(
    dest: Option<&String>,
    bind: Option<&String>,
    events: mpsc::Sender<LinkEvent>,
) -> std::io::Result<SocketAddr> {
    let fixed = match dest {
        Some(d) => Some(
            tokio::net::lookup_host(d.as_str())
                .await?
                .next()
                .ok_or_else(|| {
                    std::io::Error::new(
                        std::io::ErrorKind::AddrNotAvailable,
                        format!("{d}: no address"),
                    )
                })?,
        ),
        None => None,
    };
    let bind_addr = match (bind, fixed) {
        (Some(b), _) => b.clone(),
        (None, Some(f)) if f.ip().is_loopback() => if f.is_ipv4() {
            "127.0.0.1:0"
        } else {
            "[::1]:0"
        }
        .to_string(),
        (None, Some(f)) => if f.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" }.to_string(),
        (None, None) => "0.0.0.0:0".to_string(),
    };
    let socket = Arc::new(UdpSocket::bind(bind_addr.as_str()).await?);
    let local = socket.local_addr()?;
    let name = match fixed {
        Some(f) => format!("udpout:{f} (from {local})"),
        None => format!("udpin:{local}"),
    };
    let mut link = UdpLink {
        socket,
        fixed,
        name,
        events,
        peers: Default::default(),
        turned_away: 0,
    };
    // The configured address of a udpout link is always answered, whether it talks or not.
    if let Some(f) = fixed {
        if !link.add_peer(f).await {
            return Ok(local);
        }
    }
    tokio::spawn(link.run());
    Ok(local)
}

/// One UDP socket and the remote addresses it has heard (each a peer of its own).
struct UdpLink {
    socket: Arc<UdpSocket>,
    /// A udpout link's configured address (never dropped).
    fixed: Option<SocketAddr>,
    name: String,
    events: mpsc::Sender<LinkEvent>,
    peers: std::collections::HashMap<SocketAddr, UdpPeer>,
    /// Datagrams of new addresses not answered: the table was full of trusted peers.
    turned_away: u64,
}

impl UdpLink {
    /// Receives until the bridge is gone; idle peers are dropped once a second.
    async fn run(mut self) {
        let mut buf = vec![0u8; 65536];
        let mut sweep = tokio::time::interval(Duration::from_secs(1));
        loop {
            let (n, from) = tokio::select! {
                r = self.socket.recv_from(&mut buf) => match r {
                    Ok(x) => x,
                    Err(e) => {
                        // Connection-refused errors from an earlier send show up here on Linux.
                        tracing::trace!(error = %e, "udp receive error");
                        tokio::time::sleep(Duration::from_millis(1)).await;
                        continue;
                    }
                },
                _ = sweep.tick() => {
                    if !self.drop_idle().await {
                        return;
                    }
                    continue;
                }
            };
            if !self.on_datagram(from, &buf[..n]).await {
                return;
            }
        }
    }

    /// Forgets the peers not heard for [`PEER_TIMEOUT_S`] (never the configured one). False:
    /// the bridge is gone.
    async fn drop_idle(&mut self) -> bool {
        let now = Instant::now();
        let idle: Vec<SocketAddr> = self
            .peers
            .iter()
            .filter(|(a, p)| {
                Some(**a) != self.fixed
                    && now.duration_since(p.heard).as_secs_f64() >= PEER_TIMEOUT_S
            })
            .map(|(a, _)| *a)
            .collect();
        for a in idle {
            if !self.remove(a).await {
                return false;
            }
        }
        true
    }

    /// Drops the peer at `a` (if any) and tells the bridge. False: the bridge is gone.
    async fn remove(&mut self, a: SocketAddr) -> bool {
        let Some(p) = self.peers.remove(&a) else {
            return true;
        };
        p.writer.abort();
        self.events
            .send(LinkEvent::Disconnected { peer: p.id })
            .await
            .is_ok()
    }

    /// Registers `a` as a peer. False: the bridge is gone.
    async fn add_peer(&mut self, a: SocketAddr) -> bool {
        match udp_peer(&self.socket, a, &self.name, &self.events).await {
            Some(p) => {
                self.peers.insert(a, p);
                true
            }
            None => false,
        }
    }

    /// The peer to make room for a new address when the table is full: the stranger (not
    /// trusted, not the configured address) heard from longest ago; None if every place is
    /// held by a trusted peer.
    fn evictable(&self) -> Option<SocketAddr> {
        self.peers
            .iter()
            .filter(|(a, p)| Some(**a) != self.fixed && !p.trusted.load(Ordering::Relaxed))
            .min_by_key(|(_, p)| p.heard)
            .map(|(a, _)| *a)
    }

    /// One datagram from `from`: a new address becomes a peer (when full, the stranger heard
    /// from longest ago makes room, never a trusted peer or the configured one: a new ground
    /// station competes with strangers only until its first frame passes authorization); its
    /// frames go to the bridge within the peer's budget. False: the bridge is gone.
    async fn on_datagram(&mut self, from: SocketAddr, data: &[u8]) -> bool {
        let now = Instant::now();
        if !self.peers.contains_key(&from) {
            if self.peers.len() >= MAX_PEERS {
                let Some(a) = self.evictable() else {
                    self.turned_away += 1;
                    if self.turned_away.is_power_of_two() {
                        tracing::warn!(link = %self.name, count = self.turned_away, "datagrams of new addresses ignored: every place is held by a trusted peer");
                    }
                    return true;
                };
                if !self.remove(a).await {
                    return false;
                }
            }
            if !self.add_peer(from).await {
                return false;
            }
        }
        let Some(p) = self.peers.get_mut(&from) else {
            return true;
        };
        p.heard = now;
        let peer = p.id;
        let (frames, garbage) = decode_datagram(peer, data);
        let events = &self.events;
        if garbage > 0
            && events
                .send(LinkEvent::Garbage {
                    peer,
                    bytes: garbage,
                })
                .await
                .is_err()
        {
            return false;
        }
        for f in frames {
            if !p.budget.take(now) {
                continue;
            }
            if events.send(LinkEvent::Frame(Box::new(f))).await.is_err() {
                return false;
            }
        }
        if let Some(frames) = p.budget.report(now) {
            if events
                .send(LinkEvent::Throttled { peer, frames })
                .await
                .is_err()
            {
                return false;
            }
        }
        true
    }
}

async fn tcp_client(addr: String, events: mpsc::Sender<LinkEvent>) {
    let url = format!("tcpout:{addr}");
    while !events.is_closed() {
        match mavlink::connect_async::<MavMessage>(&url).await {
            Ok(c) => {
                tracing::info!(%addr, "MAVLink TCP link connected");
                stream_peer(Arc::new(c), url.clone(), false, events.clone()).await;
            }
            Err(e) => tracing::debug!(%addr, error = %e, "TCP connect failed, retrying in 1 s"),
        }
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
}

/// A byte-stream peer (TCP, serial) on the crate's tokio transport, until it disconnects.
pub(super) async fn stream_peer(
    conn: Arc<mavlink::AsyncConnection<MavMessage>>,
    name: String,
    serial: bool,
    events: mpsc::Sender<LinkEvent>,
) {
    use mavlink::AsyncMavConnection;
    let peer = next_peer();
    let (out_tx, mut out_rx) = mpsc::channel::<Frame>(OUT_CAPACITY);
    if events
        .send(LinkEvent::Connected {
            peer,
            name: name.clone(),
            out: out_tx,
            serial,
            trusted: Trust::default(),
        })
        .await
        .is_err()
    {
        return;
    }
    let writer = conn.clone();
    let write_task = tokio::spawn(async move {
        while let Some(frame) = out_rx.recv().await {
            if writer
                .send_raw(&MAVLinkMessageRaw::V2(*frame))
                .await
                .is_err()
            {
                break;
            }
        }
    });
    let mut budget = Budget::default();
    loop {
        match conn.recv_raw().await {
            Ok(raw) => {
                let now = Instant::now();
                if !budget.take(now) {
                    if let Some(frames) = budget.report(now) {
                        if events
                            .send(LinkEvent::Throttled { peer, frames })
                            .await
                            .is_err()
                        {
                            break;
                        }
                    }
                    continue;
                }
                if events
                    .send(LinkEvent::Frame(Box::new(in_frame(peer, &raw))))
                    .await
                    .is_err()
                {
                    break;
                }
            }
            Err(mavlink::error::MessageReadError::Io(e)) => {
                tracing::info!(%name, error = %e, "MAVLink link closed");
                break;
            }
            Err(e) => tracing::debug!(%name, error = %e, "MAVLink read error"),
        }
    }
    write_task.abort();
    let _ = events.send(LinkEvent::Disconnected { peer }).await;
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::MavHeader;

    #[test]
    fn addresses_parse_and_bad_ones_are_refused() {
        assert_eq!(
            "udpout:127.0.0.1:14550".parse(),
            Ok(LinkAddress::UdpOut("127.0.0.1:14550".into()))
        );
        assert_eq!(
            "udpin:0.0.0.0:14540".parse(),
            Ok(LinkAddress::UdpIn("0.0.0.0:14540".into()))
        );
        assert_eq!(
            "tcpin:127.0.0.1:5760".parse(),
            Ok(LinkAddress::TcpIn("127.0.0.1:5760".into()))
        );
        assert_eq!(
            "serial:/dev/ttyUSB0:57600".parse(),
            Ok(LinkAddress::Serial {
                port: "/dev/ttyUSB0".into(),
                baud: 57600
            })
        );
        for bad in [
            "udpout:127.0.0.1",
            "foo:1:2",
            "tcpin::5760",
            "serial:/dev/ttyS0:fast",
            "udpin:host:99999",
            "",
        ] {
            assert!(bad.parse::<LinkAddress>().is_err(), "{bad}");
        }
    }

    #[test]
    fn a_datagram_with_garbage_around_two_frames_yields_the_frames_and_counts_the_rest() {
        let mut raw = MAVLinkV2MessageRaw::new();
        let hb = MavMessage::HEARTBEAT(mavlink::dialects::common::HEARTBEAT_DATA::default());
        raw.serialize_message(
            MavHeader {
                system_id: 255,
                component_id: 0,
                sequence: 7,
            },
            &hb,
        );
        let mut data = vec![0xAAu8, 0xFD, 0x01, 0x02];
        data.extend_from_slice(raw.raw_bytes());
        data.extend_from_slice(&[0x55; 5]);
        data.extend_from_slice(raw.raw_bytes());
        let (frames, garbage) = decode_datagram(3, &data);
        assert_eq!(frames.len(), 2);
        assert_eq!(garbage, 9);
        assert_eq!(frames[0].system_id, 255);
        assert!(matches!(frames[0].message, Ok(MavMessage::HEARTBEAT(_))));
        let (frames, garbage) = decode_datagram(3, &[0xFD; 300]);
        assert!(frames.is_empty());
        assert_eq!(garbage, 300);
    }
}
