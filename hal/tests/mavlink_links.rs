//! The MAVLink sources over real links: UDP on 127.0.0.1 (port 0), a TCP client, and a
//! serial port on a pseudo-terminal. Frames are serialised with the `mavlink` crate; the
//! sample clock is a [`ManualClock`] so the times are exact.

use std::io::Write;
use std::net::{TcpListener, UdpSocket};
use std::sync::Arc;
use std::time::{Duration, Instant};

use mavlink::dialects::common::*;
use mavlink::{MAVLinkV2MessageRaw, MavHeader};
use octoftc_hal::mavlink_source::{
    BatteryParser, ImuParser, LinkOptions, LinkSpec, LinkStatus, ManualClock, MavlinkSource,
    MessageParser, PositionParser, Receiver, SenderFilter,
};
use octoftc_hal::{Battery, Imu, PositionSource};

fn frame(system_id: u32, seq: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(
        MavHeader {
            system_id,
            component_id: 1,
            sequence: seq,
        },
        msg,
    );
    raw.raw_bytes().to_vec()
}

fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while !done() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn quick() -> LinkOptions {
    LinkOptions {
        read_timeout: Duration::from_millis(20),
        reconnect_delay: Duration::from_millis(20),
        ..LinkOptions::default()
    }
}

/// A source reading the link `link` (as `--imu` and the others take it) with `parser`, its
/// samples stamped by `clock`, with the [`quick`] options.
fn spawn<P: MessageParser>(link: &str, parser: P, clock: &ManualClock) -> MavlinkSource<P> {
    let spec = LinkSpec::parse(link).unwrap();
    MavlinkSource::spawn(
        &spec,
        Receiver::new(parser),
        Arc::new(clock.clone()),
        quick(),
    )
    .unwrap()
}

fn attitude_east() -> MavMessage {
    let h = std::f32::consts::FRAC_1_SQRT_2;
    MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
        q1: h,
        q4: h,
        rollspeed: 0.1,
        ..ATTITUDE_QUATERNION_DATA::DEFAULT
    })
}

fn gyro() -> MavMessage {
    MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
        xgyro: 0.5,
        ygyro: 0.25,
        zgyro: -1.0,
        fields_updated: HighresImuUpdatedFlags::all(),
        ..HIGHRES_IMU_DATA::DEFAULT
    })
}

fn odometry(x: f32) -> MavMessage {
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        x,
        y: 1.0,
        z: -2.0,
        q: [1.0, 0.0, 0.0, 0.0],
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        ..ODOMETRY_DATA::DEFAULT
    })
}

#[test]
fn a_udpin_link_on_port_0_listens_on_the_free_port_its_name_gives() {
    let clock = ManualClock::new(3.0);
    let imu = spawn("mavlink:udpin:127.0.0.1:0", ImuParser::default(), &clock);
    // The name is the sender's only way to the port: it must be the bound one, not ':0'.
    let (_, port) = imu.link().rsplit_once(':').unwrap();
    let port: u16 = port.parse().unwrap();
    assert_ne!(port, 0, "{}", imu.link());
    assert!(imu.link().starts_with("mavlink:udpin:127.0.0.1:"));
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    tx.send_to(&frame(1, 0, &gyro()), ("127.0.0.1", port))
        .unwrap();
    wait_for("the gyro used", || imu.stats().used == 1);
    assert_eq!(imu.stats().link, LinkStatus::Up);
}

#[test]
fn udp_datagrams_reach_the_imu_trait_and_silence_only_ages_the_sample() {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let to = socket.local_addr().unwrap();
    let clock = ManualClock::new(10.0);
    let mut imu = MavlinkSource::from_udp_socket(
        socket,
        Receiver::new(ImuParser::default()).with_filter(SenderFilter {
            system_id: Some(1),
            component_id: None,
        }),
        Arc::new(clock.clone()),
        quick(),
    )
    .unwrap();
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    // A datagram of garbage, another sender's frame, then the AHRS's two messages.
    tx.send_to(&[0xFD, 0x05, 0x00, 0x13, 0x37], to).unwrap();
    tx.send_to(&frame(7, 0, &gyro()), to).unwrap();
    tx.send_to(&frame(1, 0, &gyro()), to).unwrap();
    tx.send_to(&frame(1, 1, &attitude_east()), to).unwrap();
    wait_for("two messages used", || imu.stats().used == 2);
    let s = imu.read_imu().unwrap();
    assert_eq!(s.time_s, 10.0);
    assert_eq!(s.gyro_rad_s, [0.5, -0.25, 1.0]);
    assert!((s.attitude_rad[2] + std::f64::consts::FRAC_PI_2).abs() < 1e-6);
    let stats = imu.stats();
    assert_eq!(stats.link, LinkStatus::Up);
    assert_eq!(stats.rejected.sender, 1, "{stats:?}");
    assert!(imu.link().starts_with("mavlink:udpin:127.0.0.1:"));
    // The AHRS goes silent: the same sample, older and older, never a panic.
    for dt in [0.5, 1.0, 30.0] {
        clock.advance(dt);
        std::thread::sleep(Duration::from_millis(30));
        assert_eq!(imu.read_imu().unwrap(), s);
    }
    assert!((imu.age_s().unwrap() - 31.5).abs() < 1e-9);
    assert_eq!(
        imu.stats().link,
        LinkStatus::Up,
        "a quiet UDP link is not a lost one"
    );
}

#[test]
fn udpout_sends_heartbeats_and_reads_the_replies() {
    let peer = UdpSocket::bind("127.0.0.1:0").unwrap();
    peer.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let port = peer.local_addr().unwrap().port();
    let clock = ManualClock::new(1.0);
    let link = format!("mavlink:udpout:127.0.0.1:{port}");
    let mut position = spawn(&link, PositionParser::default(), &clock);
    let mut buf = [0u8; 300];
    let (n, from) = peer.recv_from(&mut buf).unwrap();
    // A MAVLink 2 HEARTBEAT (id 0) from system 1, component 191.
    assert_eq!(buf[0], 0xFD);
    assert_eq!((buf[5], buf[6]), (1, 191));
    assert_eq!(&buf[7..10], &[0, 0, 0]);
    assert!(n >= 12);
    peer.send_to(&frame(1, 0, &odometry(3.0)), from).unwrap();
    wait_for("a fix", || position.stats().used == 1);
    let fix = position.read_position().unwrap().unwrap();
    assert_eq!(fix.position_m, [3.0, -1.0, 2.0]);
    assert_eq!(fix.time_s, 1.0);
}

#[test]
fn tcp_client_reads_and_reconnects_when_the_server_drops_it() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let clock = ManualClock::new(0.0);
    let link = format!("mavlink:tcpout:127.0.0.1:{port}");
    let mut battery = spawn(&link, BatteryParser::new(), &clock);
    let sys = |mv: u16| {
        MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            voltage_battery: mv,
            current_battery: -1,
            battery_remaining: -1,
            ..SYS_STATUS_DATA::DEFAULT
        })
    };
    let (mut stream, _) = listener.accept().unwrap();
    stream.write_all(&frame(1, 0, &sys(16_000))).unwrap();
    wait_for("a reading", || battery.stats().used == 1);
    assert_eq!(battery.read_battery().unwrap().unwrap().voltage_v, 16.0);
    drop(stream);
    // The client reconnects at once (the listener's backlog takes it): count the loss.
    wait_for("the link to drop", || battery.stats().link_failures == 1);
    clock.set(5.0);
    let (mut stream, _) = listener.accept().unwrap();
    wait_for("the link to come back", || battery.stats().link_opens == 2);
    // The old reading is still there, with its old time, until a new one comes.
    assert_eq!(battery.read_battery().unwrap().unwrap().time_s, 0.0);
    stream.write_all(&frame(1, 1, &sys(15_500))).unwrap();
    wait_for("a new reading", || battery.stats().used == 2);
    let s = battery.read_battery().unwrap().unwrap();
    assert_eq!((s.voltage_v, s.time_s, s.current_a), (15.5, 5.0, None));
}

#[cfg(unix)]
#[test]
fn serial_over_a_pseudo_terminal_resyncs_and_survives_the_device_going_away() {
    use serialport::{SerialPort, TTYPort};
    let (mut master, slave) = TTYPort::pair().expect("a pseudo-terminal");
    let path = slave.name().expect("the pty has a path");
    let clock = ManualClock::new(2.0);
    let link = format!("mavlink:serial:{path}:921600");
    let mut position = spawn(&link, PositionParser::default(), &clock);
    wait_for("the port to open", || {
        position.stats().link == LinkStatus::Up
    });
    // Garbage, a frame with a broken checksum, a frame cut short, then good frames.
    let mut bytes = vec![0x42, 0xFE, 0x00, 0xFD, 0x99];
    let mut broken = frame(1, 0, &odometry(9.0));
    let n = broken.len();
    broken[n - 2] ^= 0xFF;
    bytes.extend(broken);
    bytes.extend(&frame(1, 1, &odometry(9.0))[..50]);
    for seq in 2..5 {
        bytes.extend(frame(1, seq, &odometry(f32::from(seq))));
    }
    master.write_all(&bytes).unwrap();
    master.flush().unwrap();
    wait_for("three fixes", || position.stats().used == 3);
    let fix = position.read_position().unwrap().unwrap();
    assert_eq!((fix.position_m[0], fix.time_s), (4.0, 2.0));
    // The device goes away: the link is reported down, the fix stays with its old time.
    drop(master);
    drop(slave);
    wait_for("the link to drop", || position.stats().link_failures >= 1);
    let LinkStatus::Down(why) = position.stats().link else {
        panic!("{:?}", position.stats())
    };
    assert!(why.contains(&path), "{why}");
    clock.advance(3.0);
    let again = position.read_position().unwrap().unwrap();
    assert_eq!(again, fix);
    assert!((position.age_s().unwrap() - 3.0).abs() < 1e-12);
}
