//! MAVLink device strings and the background thread that reads a link into a [`Receiver`].
//!
//! # Device strings
//! ```text
//! mavlink:serial:<path>:<baud>     e.g. mavlink:serial:/dev/ttyAMA0:921600
//! mavlink:udpin:<host>:<port>      listen, e.g. mavlink:udpin:0.0.0.0:14560 (port 0: a free
//!                                  port, bound once at start and named in the link string)
//! mavlink:udpout:<host>:<port>     send to (a heartbeat a second, so the peer learns us)
//! mavlink:tcpout:<host>:<port>     connect to, e.g. mavlink:tcpout:127.0.0.1:5760
//! ```
//! IPv6 hosts go in brackets (`[::1]:14550`). Every part is checked when parsed, and a bad one
//! is named in the [`LinkSpecError`].
//!
//! # The link thread
//! The thread opens the link with the `mavlink` crate's transports, reads frames (MAVLink 1
//! or 2, skipping garbage and bad CRCs), stamps each with the [`SampleClock`] and feeds the
//! shared [`Receiver`]. Reads time out every [`LinkOptions::read_timeout`] so the thread can
//! stop; a link that fails to open or is lost (end of stream, device gone) is reported as
//! [`LinkStatus::Down`] and reopened every [`LinkOptions::reconnect_delay`]; the samples it had
//! keep their old times meanwhile.

use std::fmt;
use std::io;
use std::net::UdpSocket;
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mavlink::dialects::common::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};
use mavlink::error::MessageReadError;
use mavlink::{
    Connectable, Connection, ConnectionAddress, MavConnection, MavHeader, SerialConfig, TcpConfig,
    TcpMode, UdpConfig, UdpMode,
};

use super::{LinkStatus, MessageParser, Receiver, SampleClock, SourceStats};
use crate::error::ErrorType;

/// A parsed MAVLink device string.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkSpec {
    /// A serial port (8N1, no flow control).
    Serial { path: String, baud: u32 },
    /// Listen for datagrams on a local address.
    UdpIn { host: String, port: u16 },
    /// Send datagrams to (and read the replies of) a remote address.
    UdpOut { host: String, port: u16 },
    /// A TCP client.
    TcpOut { host: String, port: u16 },
}

/// What is wrong with a device string.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum LinkProblem {
    /// It does not start with `mavlink:`.
    NotMavlink,
    /// No transport after `mavlink:`.
    MissingTransport,
    /// A transport this build does not know.
    UnknownTransport(String),
    /// A part is missing; the part's name and an example.
    Missing {
        part: &'static str,
        example: &'static str,
    },
    /// The baud rate is not a positive number.
    BadBaud(String),
    /// The port is not a number in 1..=65535 (0 is taken by `udpin` only).
    BadPort(String),
    /// The host cannot be an address, and why.
    BadHost { host: String, why: &'static str },
}

impl fmt::Display for LinkProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotMavlink => write!(
                f,
                "not a MAVLink device string (expected mavlink:<transport>:..., e.g. \
                 mavlink:udpin:0.0.0.0:14560)"
            ),
            Self::MissingTransport => write!(
                f,
                "no transport after 'mavlink:' (one of {})",
                TRANSPORTS.join(", ")
            ),
            Self::UnknownTransport(t) => {
                write!(f, "transport '{t}' is not one of {}", TRANSPORTS.join(", "))
            }
            Self::Missing { part, example } => write!(f, "missing the {part} (e.g. {example})"),
            Self::BadBaud(b) if b.parse::<u64>().is_ok() => {
                write!(f, "baud '{b}' is out of range (1 to {})", u32::MAX)
            }
            Self::BadBaud(b) => write!(f, "baud '{b}' is not a number"),
            Self::BadPort(p) if p.parse::<u64>().is_ok() => {
                write!(f, "port '{p}' is not within 1..=65535")
            }
            Self::BadPort(p) => write!(f, "port '{p}' is not a number"),
            Self::BadHost { host, why } => write!(f, "host '{host}' {why}"),
        }
    }
}

/// A device string that does not parse: the string and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("'{spec}': {problem}")]
pub struct LinkSpecError {
    pub spec: String,
    pub problem: LinkProblem,
}

impl LinkSpecError {
    /// The message for a command-line option, e.g. `--imu: 'mavlink:serial:/dev/ttyAMA0:92x':
    /// baud '92x' is not a number`.
    pub fn for_option(&self, option: &str) -> String {
        format!("{option}: {self}")
    }
}

const TRANSPORTS: [&str; 4] = ["serial", "udpin", "udpout", "tcpout"];
const SERIAL_EXAMPLE: &str = "mavlink:serial:/dev/ttyAMA0:921600";
const NET_EXAMPLE: &str = "mavlink:udpin:0.0.0.0:14560";

/// `host:port` of a network transport; port 0 only where `any_port` (a listener may ask the
/// system for a free port, a sender has nowhere to send to).
fn host_port(rest: &str, any_port: bool) -> Result<(String, u16), LinkProblem> {
    let Some((host, port)) = rest.rsplit_once(':') else {
        return Err(if rest.is_empty() {
            LinkProblem::Missing {
                part: "host and port",
                example: NET_EXAMPLE,
            }
        } else {
            LinkProblem::Missing {
                part: "port",
                example: NET_EXAMPLE,
            }
        });
    };
    if host.is_empty() {
        return Err(LinkProblem::Missing {
            part: "host",
            example: NET_EXAMPLE,
        });
    }
    if host.chars().any(char::is_whitespace) {
        return Err(LinkProblem::BadHost {
            host: host.into(),
            why: "contains white space",
        });
    }
    let bracketed = host.starts_with('[') && host.ends_with(']');
    if host.contains(':') && !bracketed {
        return Err(LinkProblem::BadHost {
            host: host.into(),
            why: "looks like an IPv6 address: put it in brackets, e.g. [::1]:14550",
        });
    }
    if port.is_empty() {
        return Err(LinkProblem::Missing {
            part: "port",
            example: NET_EXAMPLE,
        });
    }
    match port.parse::<u16>() {
        Ok(p) if p > 0 || any_port => Ok((host.into(), p)),
        _ => Err(LinkProblem::BadPort(port.into())),
    }
}

impl LinkSpec {
    /// The prefix of every MAVLink device string.
    pub const PREFIX: &'static str = "mavlink:";

    /// Whether `text` is meant as a MAVLink device string (to pick a backend by prefix).
    pub fn is_mavlink(text: &str) -> bool {
        text.starts_with(Self::PREFIX)
    }

    /// Parses a device string.
    pub fn parse(text: &str) -> Result<Self, LinkSpecError> {
        Self::parse_inner(text).map_err(|problem| LinkSpecError {
            spec: text.into(),
            problem,
        })
    }

    fn parse_inner(text: &str) -> Result<Self, LinkProblem> {
        let body = text
            .strip_prefix(Self::PREFIX)
            .ok_or(LinkProblem::NotMavlink)?;
        let (transport, rest) = body.split_once(':').unwrap_or((body, ""));
        match transport {
            "" => Err(LinkProblem::MissingTransport),
            "serial" => {
                let Some((path, baud)) = rest.rsplit_once(':') else {
                    return Err(LinkProblem::Missing {
                        part: if rest.is_empty() {
                            "device path and baud rate"
                        } else {
                            "baud rate"
                        },
                        example: SERIAL_EXAMPLE,
                    });
                };
                if path.is_empty() {
                    return Err(LinkProblem::Missing {
                        part: "device path",
                        example: SERIAL_EXAMPLE,
                    });
                }
                if baud.is_empty() {
                    return Err(LinkProblem::Missing {
                        part: "baud rate",
                        example: SERIAL_EXAMPLE,
                    });
                }
                match baud.parse::<u32>() {
                    Ok(b) if b > 0 => Ok(Self::Serial {
                        path: path.into(),
                        baud: b,
                    }),
                    _ => Err(LinkProblem::BadBaud(baud.into())),
                }
            }
            "udpin" => host_port(rest, true).map(|(host, port)| Self::UdpIn { host, port }),
            "udpout" => host_port(rest, false).map(|(host, port)| Self::UdpOut { host, port }),
            "tcpout" => host_port(rest, false).map(|(host, port)| Self::TcpOut { host, port }),
            other => Err(LinkProblem::UnknownTransport(other.into())),
        }
    }

    /// The `mavlink` crate's address of this link, reads timing out after `read_timeout`.
    fn address(&self, read_timeout: Duration) -> ConnectionAddress {
        match self {
            Self::Serial { path, baud } => SerialConfig::new(path.clone(), *baud)
                .timeout(read_timeout)
                .into(),
            Self::UdpIn { host, port } => UdpConfig::new(format!("{host}:{port}"), UdpMode::Udpin)
                .read_timeout(read_timeout)
                .into(),
            Self::UdpOut { host, port } => {
                UdpConfig::new(format!("{host}:{port}"), UdpMode::Udpout)
                    .read_timeout(read_timeout)
                    .into()
            }
            // The crate's TCP client reads with a 100 ms timeout of its own.
            Self::TcpOut { host, port } => {
                TcpConfig::new(format!("{host}:{port}"), TcpMode::TcpOut).into()
            }
        }
    }
}

impl FromStr for LinkSpec {
    type Err = LinkSpecError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

impl fmt::Display for LinkSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Serial { path, baud } => write!(f, "mavlink:serial:{path}:{baud}"),
            Self::UdpIn { host, port } => write!(f, "mavlink:udpin:{host}:{port}"),
            Self::UdpOut { host, port } => write!(f, "mavlink:udpout:{host}:{port}"),
            Self::TcpOut { host, port } => write!(f, "mavlink:tcpout:{host}:{port}"),
        }
    }
}

/// How a source's link thread behaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkOptions {
    /// Longest a read waits before the thread checks whether to stop.
    pub read_timeout: Duration,
    /// Wait before reopening a link that failed.
    pub reconnect_delay: Duration,
    /// The identity of the heartbeat sent once a second on `udpout` links (system, component),
    /// so that the peer (a router, a flight controller) learns where to send.
    pub heartbeat_id: (u8, u8),
}

impl Default for LinkOptions {
    fn default() -> Self {
        Self {
            read_timeout: Duration::from_millis(100),
            reconnect_delay: Duration::from_millis(500),
            // MAV_COMP_ID_ONBOARD_COMPUTER.
            heartbeat_id: (1, 191),
        }
    }
}

/// What the thread opens.
enum Opener {
    Spec(LinkSpec),
    /// A bound socket, usable once (tests bind port 0 and hand it over).
    Udp(Option<UdpSocket>),
}

impl Opener {
    /// Opens the link: the connection, whether to poll (`try_recv`: the crate's serial `recv`
    /// retries timeouts forever inside) and whether to send heartbeats.
    fn open(&mut self, options: &LinkOptions) -> io::Result<(Connection<MavMessage>, bool, bool)> {
        match self {
            Self::Spec(spec) => {
                let conn = spec.address(options.read_timeout).connect::<MavMessage>()?;
                let poll = matches!(spec, LinkSpec::Serial { .. });
                let heartbeat = matches!(spec, LinkSpec::UdpOut { .. });
                Ok((conn, poll, heartbeat))
            }
            Self::Udp(socket) => {
                let socket = socket.take().ok_or_else(|| {
                    io::Error::other("the UDP socket was lost and is not reopened")
                })?;
                let conn = UdpConfig::from_socket(socket, UdpMode::Udpin)?
                    .read_timeout(options.read_timeout)
                    .connect::<MavMessage>()?;
                Ok((conn, false, false))
            }
        }
    }

    fn reopens(&self) -> bool {
        matches!(self, Self::Spec(_))
    }
}

/// A [`Receiver`] fed by a link in a background thread; the device traits read its latest
/// sample without waiting on the link. Dropping it stops the thread.
pub struct MavlinkSource<P: MessageParser> {
    shared: Arc<Mutex<Receiver<P>>>,
    clock: Arc<dyn SampleClock>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    link: String,
}

impl<P: MessageParser> MavlinkSource<P> {
    /// Starts reading `spec` into `receiver`, stamping samples with `clock`. Returns at once:
    /// the link opens (and reopens) in the thread, see [`SourceStats::link`]. A `udpin` on
    /// port 0 is bound here, once, and [`Self::link`] names the port the system gave: a
    /// reopened one would be another port that the sender does not know.
    pub fn spawn(
        spec: &LinkSpec,
        receiver: Receiver<P>,
        clock: Arc<dyn SampleClock>,
        options: LinkOptions,
    ) -> io::Result<Self> {
        if let LinkSpec::UdpIn { host, port: 0 } = spec {
            let socket = UdpSocket::bind(format!("{host}:0"))?;
            return Self::from_udp_socket(socket, receiver, clock, options);
        }
        Self::start(
            Opener::Spec(spec.clone()),
            spec.to_string(),
            receiver,
            clock,
            options,
        )
    }

    /// Starts reading datagrams arriving at an already bound `socket`.
    pub fn from_udp_socket(
        socket: UdpSocket,
        receiver: Receiver<P>,
        clock: Arc<dyn SampleClock>,
        options: LinkOptions,
    ) -> io::Result<Self> {
        let link = format!("mavlink:udpin:{}", socket.local_addr()?);
        Self::start(Opener::Udp(Some(socket)), link, receiver, clock, options)
    }

    fn start(
        opener: Opener,
        link: String,
        mut receiver: Receiver<P>,
        clock: Arc<dyn SampleClock>,
        options: LinkOptions,
    ) -> io::Result<Self> {
        receiver.set_link(LinkStatus::Connecting);
        let shared = Arc::new(Mutex::new(receiver));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (shared, clock, stop, link) =
                (shared.clone(), clock.clone(), stop.clone(), link.clone());
            std::thread::Builder::new()
                .name(format!("mavlink-{}", P::KIND))
                .spawn(move || run(opener, &link, &shared, clock.as_ref(), &stop, options))?
        };
        Ok(Self {
            shared,
            clock,
            stop,
            thread: Some(thread),
            link,
        })
    }

    /// The link, as a device string.
    pub fn link(&self) -> &str {
        &self.link
    }

    /// The latest sample, with its receive time (however old).
    pub fn latest(&self) -> Option<P::Sample> {
        self.lock().latest()
    }

    /// Age of the latest sample now, s.
    pub fn age_s(&self) -> Option<f64> {
        let now = self.clock.now_s();
        self.lock().age_s(now)
    }

    /// The counters (a copy).
    pub fn stats(&self) -> SourceStats {
        self.lock().stats().clone()
    }

    /// The receiver, locked (briefly: the link thread waits meanwhile).
    pub fn lock(&self) -> MutexGuard<'_, Receiver<P>> {
        // A panic in the link thread cannot leave the receiver half-updated in a way that
        // matters (each field is written whole), so a poisoned lock is still read.
        self.shared.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

impl<P: MessageParser> ErrorType for MavlinkSource<P> {
    type Error = super::SourceError;
}

impl<P: MessageParser> Drop for MavlinkSource<P> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(thread) = self.thread.take() {
            // The thread notices within a read timeout; a connect stuck in the OS (a TCP
            // connect to a silent host) is left to finish on its own rather than block.
            let deadline = Instant::now() + Duration::from_secs(1);
            while !thread.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(5));
            }
            if thread.is_finished() {
                let _ = thread.join();
            }
        }
    }
}

fn lock<P: MessageParser>(shared: &Mutex<Receiver<P>>) -> MutexGuard<'_, Receiver<P>> {
    shared.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Sleeps `total`, waking early when told to stop; whether to go on.
fn nap(stop: &AtomicBool, total: Duration) -> bool {
    let end = Instant::now() + total;
    while !stop.load(Ordering::SeqCst) {
        let now = Instant::now();
        if now >= end {
            return true;
        }
        std::thread::sleep((end - now).min(Duration::from_millis(20)));
    }
    false
}

fn transient(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
    )
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// The link thread.
fn run<P: MessageParser>(
    mut opener: Opener,
    link: &str,
    shared: &Mutex<Receiver<P>>,
    clock: &dyn SampleClock,
    stop: &AtomicBool,
    options: LinkOptions,
) {
    let hb_header = MavHeader {
        system_id: u32::from(options.heartbeat_id.0),
        component_id: options.heartbeat_id.1,
        sequence: 0,
    };
    // The status stays Connecting (first attempt) or Down (why the last one failed) until
    // the link is up.
    while !stop.load(Ordering::SeqCst) {
        let (mut conn, poll, beat) = match opener.open(&options) {
            Ok(c) => c,
            Err(e) => {
                lock(shared).set_link(LinkStatus::Down(format!("cannot open {link}: {e}")));
                if opener.reopens() && nap(stop, options.reconnect_delay) {
                    continue;
                }
                return;
            }
        };
        conn.set_allow_recv_any_version(true);
        lock(shared).set_link(LinkStatus::Up);
        let mut last_beat: Option<Instant> = None;
        let lost = loop {
            if stop.load(Ordering::SeqCst) {
                return;
            }
            if beat && last_beat.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
                // A failed heartbeat is not a lost link: the reads say whether it is.
                let _ = conn.send(&hb_header, &heartbeat());
                last_beat = Some(Instant::now());
            }
            let frame = if poll { conn.try_recv() } else { conn.recv() };
            match frame {
                Ok((header, msg)) => {
                    let now = clock.now_s();
                    lock(shared).feed(&msg, &header, now);
                }
                Err(MessageReadError::Io(e)) if transient(&e) => {}
                Err(MessageReadError::Io(e)) => break format!("{link} lost: {e}"),
                Err(MessageReadError::Parse(e)) => lock(shared).undecodable(&e),
            }
        };
        lock(shared).set_link(LinkStatus::Down(lost));
        if !(opener.reopens() && nap(stop, options.reconnect_delay)) {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn problem(text: &str) -> LinkProblem {
        LinkSpec::parse(text).unwrap_err().problem
    }

    #[test]
    fn the_issue_examples_parse_and_print_back() {
        for (text, spec) in [
            (
                "mavlink:serial:/dev/ttyAMA0:921600",
                LinkSpec::Serial {
                    path: "/dev/ttyAMA0".into(),
                    baud: 921_600,
                },
            ),
            (
                "mavlink:udpin:0.0.0.0:14560",
                LinkSpec::UdpIn {
                    host: "0.0.0.0".into(),
                    port: 14560,
                },
            ),
            (
                "mavlink:udpout:gcs.local:14550",
                LinkSpec::UdpOut {
                    host: "gcs.local".into(),
                    port: 14550,
                },
            ),
            (
                "mavlink:tcpout:[::1]:5760",
                LinkSpec::TcpOut {
                    host: "[::1]".into(),
                    port: 5760,
                },
            ),
        ] {
            assert_eq!(LinkSpec::parse(text), Ok(spec.clone()), "{text}");
            assert_eq!(spec.to_string(), text);
            assert_eq!(text.parse::<LinkSpec>(), Ok(spec));
            assert!(LinkSpec::is_mavlink(text));
        }
        assert!(!LinkSpec::is_mavlink("dronecan:slcan:/dev/ttyACM0@1000000"));
    }

    #[test]
    fn a_bad_part_is_named() {
        let e = LinkSpec::parse("mavlink:serial:/dev/ttyAMA0:92x").unwrap_err();
        assert_eq!(
            e.for_option("--imu"),
            "--imu: 'mavlink:serial:/dev/ttyAMA0:92x': baud '92x' is not a number"
        );
        assert_eq!(
            problem("mavlink:serial:/dev/ttyAMA0:0"),
            LinkProblem::BadBaud("0".into())
        );
        assert_eq!(
            LinkSpec::parse("mavlink:serial:/dev/ttyAMA0:0")
                .unwrap_err()
                .to_string(),
            "'mavlink:serial:/dev/ttyAMA0:0': baud '0' is out of range (1 to 4294967295)"
        );
        assert_eq!(
            problem("mavlink:serial:/dev/ttyAMA0"),
            LinkProblem::Missing {
                part: "baud rate",
                example: SERIAL_EXAMPLE
            }
        );
        assert!(matches!(
            problem("mavlink:serial:"),
            LinkProblem::Missing {
                part: "device path and baud rate",
                ..
            }
        ));
        assert!(matches!(
            problem("mavlink:serial::115200"),
            LinkProblem::Missing {
                part: "device path",
                ..
            }
        ));
        assert!(matches!(
            problem("mavlink:serial:/dev/ttyS0:"),
            LinkProblem::Missing {
                part: "baud rate",
                ..
            }
        ));
        assert_eq!(problem("serial:/dev/ttyS0:57600"), LinkProblem::NotMavlink);
        assert_eq!(problem("mavlink:"), LinkProblem::MissingTransport);
        assert_eq!(
            problem("mavlink:udpbcast:0.0.0.0:14550"),
            LinkProblem::UnknownTransport("udpbcast".into())
        );
        let e = LinkSpec::parse("mavlink:usb:x").unwrap_err().to_string();
        assert!(
            e.contains("transport 'usb' is not one of serial, udpin, udpout, tcpout"),
            "{e}"
        );
        assert_eq!(
            problem("mavlink:udpin:0.0.0.0:70000"),
            LinkProblem::BadPort("70000".into())
        );
        assert_eq!(
            problem("mavlink:udpout:127.0.0.1:0"),
            LinkProblem::BadPort("0".into())
        );
        assert_eq!(
            problem("mavlink:tcpout:127.0.0.1:0"),
            LinkProblem::BadPort("0".into())
        );
        let e = LinkSpec::parse("mavlink:udpin:0.0.0.0:x1")
            .unwrap_err()
            .to_string();
        assert!(e.ends_with("port 'x1' is not a number"), "{e}");
        assert!(matches!(
            problem("mavlink:udpin:0.0.0.0"),
            LinkProblem::Missing { part: "port", .. }
        ));
        assert!(matches!(
            problem("mavlink:udpout:"),
            LinkProblem::Missing {
                part: "host and port",
                ..
            }
        ));
        assert!(matches!(
            problem("mavlink:tcpout::5760"),
            LinkProblem::Missing { part: "host", .. }
        ));
        assert!(matches!(
            problem("mavlink:tcpout:127.0.0.1:"),
            LinkProblem::Missing { part: "port", .. }
        ));
        assert!(matches!(
            problem("mavlink:tcpout:::1:5760"),
            LinkProblem::BadHost { .. }
        ));
        assert!(matches!(
            problem("mavlink:udpin:a b:5"),
            LinkProblem::BadHost { .. }
        ));
    }

    #[test]
    fn a_link_that_cannot_open_is_down_and_retried_without_panicking() {
        use super::super::{ImuParser, ManualClock};
        let spec = LinkSpec::parse("mavlink:serial:/nonexistent/tty-octoftc:57600").unwrap();
        let options = LinkOptions {
            reconnect_delay: Duration::from_millis(10),
            ..LinkOptions::default()
        };
        let source = MavlinkSource::spawn(
            &spec,
            Receiver::new(ImuParser::default()),
            Arc::new(ManualClock::new(0.0)),
            options,
        )
        .unwrap();
        let deadline = Instant::now() + Duration::from_secs(5);
        while source.stats().link_failures < 2 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        let stats = source.stats();
        assert!(stats.link_failures >= 2, "{stats:?}");
        let LinkStatus::Down(why) = &stats.link else {
            panic!("{stats:?}")
        };
        assert!(
            why.contains("cannot open mavlink:serial:/nonexistent/tty-octoftc:57600"),
            "{why}"
        );
        let mut source = source;
        let e = crate::Imu::read_imu(&mut source).unwrap_err();
        assert_eq!(crate::Error::kind(&e), crate::ErrorKind::Disconnected);
        assert_eq!(
            source.link(),
            "mavlink:serial:/nonexistent/tty-octoftc:57600"
        );
    }
}
