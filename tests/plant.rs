//! `octoftc plant` against the flight stack's own backends, as `octoftc fly` will use them: the
//! DroneCAN ESC backend opens the plant's pseudo-terminal by its path (`open_esc`), the MAVLink
//! IMU and position sources listen on UDP ports this test binds (port 0) and the plant sends to.
//! The vehicle rests on the ground, its ESCs follow commands, it lifts off above the hover
//! speed, a failure injected by `--failures` shows in that motor's telemetry (and only there),
//! the ESCs stop on their command timeout, the stack can reopen the bus, and SIGTERM stops the
//! plant cleanly. Every wait is on a condition with a deadline; the plant is seeded.
#![cfg(unix)]

use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};

use octoftc_hal::can::{open_esc, EscConfig, EscDevice};
use octoftc_hal::mavlink_source::{
    ImuParser, LinkOptions, MavlinkSource, MonotonicClock, PositionParser, Receiver, SampleClock,
    SenderFilter,
};
use octoftc_hal::{
    Airframe, EscSample, EscTelemetry, Imu, MotorCommand, MotorOutputs, PositionSource, MOTORS,
};

struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        let d = std::env::temp_dir().join(format!("octoftc-plant-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Self(d)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The plant process and the lines it prints.
struct PlantProcess {
    child: Child,
    lines: mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl PlantProcess {
    fn start(args: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_octoftc"))
            .arg("plant")
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("the binary starts");
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Self {
            child,
            lines,
            seen: Vec::new(),
        }
    }

    /// Waits for a line containing `text`; returns it.
    fn wait_line(&mut self, text: &str, within: Duration) -> String {
        let deadline = Instant::now() + within;
        if let Some(l) = self.seen.iter().find(|l| l.contains(text)) {
            return l.clone();
        }
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(l) => {
                    println!("plant| {l}");
                    self.seen.push(l.clone());
                    if l.contains(text) {
                        return l;
                    }
                }
                Err(_) => panic!(
                    "no line with {text:?} within {within:?}; saw {:?}",
                    self.seen
                ),
            }
        }
    }

    fn terminate(&mut self) -> std::process::ExitStatus {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                // Drain what it printed last.
                while let Ok(l) = self.lines.recv_timeout(Duration::from_millis(200)) {
                    println!("plant| {l}");
                    self.seen.push(l);
                }
                return s;
            }
            assert!(
                Instant::now() < deadline,
                "the plant did not stop on SIGTERM"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for PlantProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The number after `key` in `line`.
fn number_after(line: &str, key: &str) -> f64 {
    let rest = &line[line
        .find(key)
        .unwrap_or_else(|| panic!("{key:?} in {line:?}"))
        + key.len()..];
    rest.trim_start()
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("a number after {key:?} in {line:?}"))
}

/// Polls `until` with the stack's 250 Hz rhythm (command, then read), up to `within`.
fn fly_until<E: MotorOutputs + EscTelemetry>(
    esc: &mut E,
    command: Option<&MotorCommand>,
    within: Duration,
    what: &str,
    mut until: impl FnMut(&[EscSample; MOTORS], &mut E) -> bool,
) -> Duration
where
    E::Error: std::fmt::Debug,
{
    let start = Instant::now();
    loop {
        if let Some(c) = command {
            esc.set_speeds(c).unwrap();
        }
        let s = esc.read_esc().unwrap();
        if until(&s, esc) {
            return start.elapsed();
        }
        assert!(
            start.elapsed() < within,
            "{what}: not within {within:?}: {s:?}"
        );
        std::thread::sleep(Duration::from_millis(4));
    }
}

fn udp_port() -> UdpSocket {
    UdpSocket::bind("127.0.0.1:0").unwrap()
}

#[test]
fn the_stack_backends_fly_the_plant_over_its_wires() {
    let dir = TempDir::new("wires");
    let link = dir.0.join("esc");
    let imu_socket = udp_port();
    let position_socket = udp_port();
    let imu_port = imu_socket.local_addr().unwrap().port();
    let position_port = position_socket.local_addr().unwrap().port();
    let imu_dev = format!("mavlink:udpout:127.0.0.1:{imu_port}");
    let position_dev = format!("mavlink:udpout:127.0.0.1:{position_port}");
    let mut plant = PlantProcess::start(&[
        "--seed",
        "7",
        "--esc-pty",
        link.to_str().unwrap(),
        "--imu",
        &imu_dev,
        "--position",
        &position_dev,
        "--failures",
        "3@0.5",
        "--failures-from",
        "liftoff",
        "--duration",
        "120",
    ]);
    let banner = plant.wait_line("hover speed", Duration::from_secs(30));
    let hover = number_after(&banner, "hover speed");
    plant.wait_line("plant ready", Duration::from_secs(30));
    let fly_line = plant.wait_line("fly with:", Duration::from_secs(1));
    assert!(
        fly_line.contains(&format!("--esc dronecan:slcan:{}", link.display()))
            && fly_line.contains(&format!("--imu mavlink:udpin:127.0.0.1:{imu_port}"))
            && fly_line.contains(&format!(
                "--position mavlink:udpin:127.0.0.1:{position_port}"
            )),
        "{fly_line}"
    );
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());

    // The stack's side: its clock, its sources (filtered on the plant's documented ids), its
    // ESC backend on the plant's pseudo-terminal.
    let start = Instant::now();
    let clock = MonotonicClock::starting_at(start);
    let shared: Arc<dyn SampleClock> = Arc::new(clock);
    let mut imu = MavlinkSource::from_udp_socket(
        imu_socket,
        Receiver::new(ImuParser::default()).with_filter(SenderFilter {
            system_id: Some(1),
            component_id: Some(200),
        }),
        shared.clone(),
        LinkOptions::default(),
    )
    .unwrap();
    let mut position = MavlinkSource::from_udp_socket(
        position_socket,
        Receiver::new(PositionParser::default()).with_filter(SenderFilter {
            system_id: Some(1),
            component_id: Some(197),
        }),
        shared.clone(),
        LinkOptions::default(),
    )
    .unwrap();
    let device: EscDevice = format!("dronecan:slcan:{}@1000000", link.display())
        .parse()
        .unwrap();
    let config = EscConfig::for_airframe(&Airframe::paper());
    let max = config.max_speed_rad_s;
    let c = clock;
    let mut esc = open_esc(&device, config.clone(), move || c.now_s())
        .expect("the plant's adapter answers the setup");
    plant.wait_line("the stack opened the adapter", Duration::from_secs(5));

    // At rest on the ground: the IMU and the motion capture say so, the rotors are still.
    let deadline = Instant::now() + Duration::from_secs(10);
    let (att, fix) = loop {
        esc.read_esc().unwrap();
        if let (Ok(a), Ok(Some(p))) = (imu.read_imu(), position.read_position()) {
            break (a, p);
        }
        assert!(Instant::now() < deadline, "no IMU or position sample");
        std::thread::sleep(Duration::from_millis(10));
    };
    println!("at rest: {att:?} {fix:?}");
    assert!(fix.position_m.iter().all(|c| c.abs() < 0.02), "{fix:?}");
    assert!(
        att.attitude_rad[..2]
            .iter()
            .all(|a| a.abs() < 5f64.to_radians()),
        "{att:?}"
    );
    assert!(att.gyro_rad_s.iter().all(|g| g.abs() < 0.1), "{att:?}");
    let rest = fly_until(
        &mut esc,
        None,
        Duration::from_secs(5),
        "ESC telemetry at rest",
        |s, _| s.iter().all(|m| m.time_s.is_finite()),
    );
    println!("all eight ESCs heard after {rest:?}");
    let s = esc.read_esc().unwrap();
    assert!(
        s.iter().all(|m| m.speed_rad_s < 10.0),
        "still rotors: {s:?}"
    );
    for m in 0..MOTORS {
        let r = esc.latest(m).unwrap();
        assert_eq!(r.source_node, 20 + m as u8);
        assert!(r.status.voltage_v.is_nan() && r.status.temperature_k.is_nan());
    }

    // Rates as they arrive at the stack, over 2 s of wall time.
    let (imu0, pos0) = (imu.stats(), position.stats());
    let esc0 = esc.stats().status_received;
    let t0 = Instant::now();
    fly_until(
        &mut esc,
        None,
        Duration::from_secs(3),
        "rate window",
        |_, _| t0.elapsed() >= Duration::from_secs(2),
    );
    let window = t0.elapsed().as_secs_f64();
    let (imu1, pos1) = (imu.stats(), position.stats());
    let imu_hz = (imu1.used - imu0.used) as f64 / 2.0 / window;
    let pos_hz = (pos1.used - pos0.used) as f64 / window;
    let esc_hz = (esc.stats().status_received - esc0) as f64 / MOTORS as f64 / window;
    println!(
        "rates at the stack: IMU {imu_hz:.1} Hz, position {pos_hz:.1} Hz, ESC Status {esc_hz:.1} Hz per ESC; \
         lost by sequence: IMU {} position {}; rejected IMU {} position {}",
        imu1.lost, pos1.lost, imu1.rejected.total(), pos1.rejected.total()
    );
    assert!((400.0..=600.0).contains(&imu_hz), "IMU {imu_hz} Hz");
    assert!((80.0..=120.0).contains(&pos_hz), "position {pos_hz} Hz");
    // Realistic world: 1 % of ESC frames dropped.
    assert!((75.0..=120.0).contains(&esc_hz), "ESC {esc_hz} Hz");
    assert_eq!(imu1.rejected.total(), 0, "{imu1:?}");
    assert_eq!(pos1.rejected.total(), 0, "{pos1:?}");

    // Below the hover speed: the rotors follow the command, the vehicle stays down.
    let below = MotorCommand {
        speed_rad_s: [0.8 * hover; MOTORS],
    };
    let pct = (0.8 * hover / max * 100.0).round() as u8;
    let echo = fly_until(
        &mut esc,
        Some(&below),
        Duration::from_secs(5),
        "demand echoed",
        |_, e| {
            (0..MOTORS).all(|m| {
                e.latest(m)
                    .is_some_and(|r| r.status.power_rating_pct == pct)
            })
        },
    );
    println!(
        "command -> every ESC's Status carries its demand: {:.1} ms",
        echo.as_secs_f64() * 1e3
    );
    let settle = fly_until(
        &mut esc,
        Some(&below),
        Duration::from_secs(5),
        "speeds follow",
        |s, _| {
            s.iter()
                .all(|m| (m.speed_rad_s - 0.8 * hover).abs() < 0.03 * hover)
        },
    );
    println!("speeds within 3 % of the command after {settle:?}");
    let s = esc.read_esc().unwrap();
    assert!(
        s.iter().all(|m| m.current_a > 0.5),
        "loaded motors draw current: {s:?}"
    );
    let held = Instant::now();
    fly_until(
        &mut esc,
        Some(&below),
        Duration::from_secs(2),
        "0.5 s below hover",
        |_, _| held.elapsed() >= Duration::from_millis(500),
    );
    let fix = position.read_position().unwrap().unwrap();
    assert!(
        fix.position_m[2] < 0.02,
        "still on the ground at 80 % of hover: {fix:?}"
    );

    // Above it: it lifts, and 0.5 s after liftoff motor 3 fails in the plant.
    let above = MotorCommand {
        speed_rad_s: [1.25 * hover; MOTORS],
    };
    let lift = fly_until(
        &mut esc,
        Some(&above),
        Duration::from_secs(5),
        "lift",
        |_, _| position.read_position().unwrap().unwrap().position_m[2] > 0.1,
    );
    println!("up 0.1 m after {lift:?} at 125 % of hover");
    plant.wait_line("liftoff", Duration::from_secs(2));
    let failed = fly_until(
        &mut esc,
        Some(&above),
        Duration::from_secs(5),
        "motor 3's telemetry",
        |s, _| {
            let others = s.iter().enumerate().filter(|(m, _)| *m != 2);
            s[2].speed_rad_s < 0.5 * 1.25 * hover
                && others
                    .clone()
                    .all(|(_, x)| (x.speed_rad_s - 1.25 * hover).abs() < 0.1 * hover)
        },
    );
    println!("motor 3's speed below half its command {failed:?} after the climb began");
    plant.wait_line("motor 3 failed (stop)", Duration::from_secs(2));
    let s = esc.read_esc().unwrap();
    let median_other = {
        let mut c: Vec<f64> = (0..MOTORS)
            .filter(|&m| m != 2)
            .map(|m| s[m].current_a)
            .collect();
        c.sort_by(f64::total_cmp);
        c[3]
    };
    fly_until(
        &mut esc,
        Some(&above),
        Duration::from_secs(5),
        "motor 3's current",
        |s, _| s[2].current_a < 0.5 * median_other,
    );
    // The stack was told nothing: the ESC still reports health and demand as commanded.
    let r = esc.latest(2).unwrap();
    assert_eq!(r.status.error_count, 0);
    assert_eq!(
        r.status.power_rating_pct,
        (1.25 * hover / max * 100.0).round() as u8
    );

    // The commands stop: within the ESCs' 200 ms timeout (not before) they stop the motors.
    let last_command = shared.now_s();
    let stopped_at = {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            esc.read_esc().unwrap();
            let zero = (0..MOTORS).all(|m| {
                esc.latest(m)
                    .is_some_and(|r| r.status.power_rating_pct == 0 && r.time_s > last_command)
            });
            if zero {
                break (0..MOTORS)
                    .map(|m| esc.latest(m).unwrap().time_s)
                    .fold(0.0, f64::max);
            }
            assert!(Instant::now() < deadline, "no timeout");
            std::thread::sleep(Duration::from_millis(2));
        }
    };
    let timeout = stopped_at - last_command;
    println!(
        "ESC command timeout seen by the stack after {:.0} ms",
        timeout * 1e3
    );
    assert!((0.15..1.5).contains(&timeout), "timeout after {timeout} s");
    plant.wait_line("motors stopped", Duration::from_secs(2));
    // The seven driven rotors are braked to a stop by their speed loops; motor 3, failed
    // `stop`, freewheels down on its own (seconds: its drag falls with its speed).
    let down = fly_until(
        &mut esc,
        None,
        Duration::from_secs(3),
        "rotors spun down",
        |s, _| (0..MOTORS).all(|m| m == 2 || s[m].speed_rad_s < 0.05 * hover),
    );
    println!(
        "after the stop was seen: the driven rotors below 5 % of hover within {:.0} ms",
        down.as_secs_f64() * 1e3
    );

    // The stack goes away and comes back: the bus opens again and telemetry flows.
    drop(esc);
    plant.wait_line("closed the serial device", Duration::from_secs(5));
    let c = clock;
    let mut esc = open_esc(&device, config, move || c.now_s()).expect("reopened");
    let reopened = shared.now_s();
    fly_until(
        &mut esc,
        None,
        Duration::from_secs(5),
        "telemetry after reopening",
        |s, _| s.iter().all(|m| m.time_s > reopened),
    );
    drop(esc);

    // SIGTERM: a clean stop, the report, the link removed.
    let status = plant.terminate();
    assert!(status.success(), "{status:?}");
    plant.wait_line("plant stopped at", Duration::from_secs(1));
    plant.wait_line("RawCommand", Duration::from_secs(1));
    assert!(
        std::fs::symlink_metadata(&link).is_err(),
        "the link is removed at exit"
    );
}

fn run_plant(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_octoftc"))
        .arg("plant")
        .args(args)
        .output()
        .expect("the binary runs")
}

fn refused(args: &[&str], needles: &[&str]) {
    let out = run_plant(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: {n:?} not in {err}");
    }
}

#[test]
fn bad_arguments_exit_2_and_name_what_is_wrong() {
    let dir = TempDir::new("bad");
    let file = dir.0.join("not-a-link");
    std::fs::write(&file, b"keep me").unwrap();
    let esc = dir.0.join("esc");
    let e = esc.to_str().unwrap();
    refused(
        &["--esc-pty", file.to_str().unwrap()],
        &["--esc-pty", "not a symbolic link"],
    );
    assert_eq!(std::fs::read(&file).unwrap(), b"keep me");
    refused(
        &["--esc-pty", e, "--imu", "mavlink:udpout:127.0.0.1:99999"],
        &["--imu", "port '99999'"],
    );
    refused(
        &["--esc-pty", e, "--position", "udp:1.2.3.4:5"],
        &["--position", "not a MAVLink device string"],
    );
    refused(
        &[
            "--esc-pty",
            e,
            "--imu",
            "mavlink:udpout:127.0.0.1:5000",
            "--position",
            "mavlink:udpout:127.0.0.1:5000",
        ],
        &["--imu and --position"],
    );
    refused(
        &["--esc-pty", e, "--failures", "9@1"],
        &["--failures", "motor 9"],
    );
    refused(
        &["--esc-pty", e, "--failures", "3@10,3@10,3@10"],
        &["--failures", "motor 3 is listed twice"],
    );
    refused(
        &["--esc-pty", e, "--failures", "3@1e308"],
        &["--failures", "'3@1e308'", "[0, 1e6]"],
    );
    refused(
        &["--esc-pty", e, "--duration", "30", "--failures", "3@40"],
        &["--failures", "'3@40'", "after the flight's end at 30 s"],
    );
    refused(
        &["--esc-pty", e, "--failures-from", "takeoff"],
        &["--failures-from", "takeoff"],
    );
    refused(&["--esc-pty", e, "--speed", "0"], &["--speed"]);
    refused(&["--esc-pty", e, "--duration=-1"], &["--duration"]);
    refused(&["--esc-pty", e, "--world", "moon"], &["moon"]);
    assert!(!Path::new(&esc).exists(), "nothing was linked");
}

#[test]
fn a_udpin_plant_answers_the_stack_that_speaks_first() {
    // The other direction: the plant listens, the stack's source sends to it (a heartbeat a
    // second) and gets the samples back. The port is picked free by binding port 0.
    let (a, b) = (udp_port(), udp_port());
    let (imu_port, position_port) = (
        a.local_addr().unwrap().port(),
        b.local_addr().unwrap().port(),
    );
    drop((a, b));
    let dir = TempDir::new("udpin");
    let link = dir.0.join("esc");
    let mut plant = PlantProcess::start(&[
        "--world",
        "paper",
        "--esc-pty",
        link.to_str().unwrap(),
        "--imu",
        &format!("mavlink:udpin:127.0.0.1:{imu_port}"),
        "--position",
        &format!("mavlink:udpin:127.0.0.1:{position_port}"),
        "--duration",
        "60",
    ]);
    plant.wait_line("plant ready", Duration::from_secs(30));
    let fly = plant.wait_line("fly with:", Duration::from_secs(1));
    let imu_dev = format!("mavlink:udpout:127.0.0.1:{imu_port}");
    let position_dev = format!("mavlink:udpout:127.0.0.1:{position_port}");
    assert!(
        fly.contains(&format!("--imu {imu_dev}"))
            && fly.contains(&format!("--position {position_dev}")),
        "{fly}"
    );
    let clock: Arc<dyn SampleClock> = Arc::new(MonotonicClock::new());
    let mut imu = MavlinkSource::spawn(
        &imu_dev.parse().unwrap(),
        Receiver::new(ImuParser::default()),
        clock.clone(),
        LinkOptions::default(),
    )
    .unwrap();
    let mut position = MavlinkSource::spawn(
        &position_dev.parse().unwrap(),
        Receiver::new(PositionParser::default()),
        clock,
        LinkOptions::default(),
    )
    .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while !(imu.read_imu().is_ok() && position.read_position().is_ok_and(|p| p.is_some())) {
        assert!(
            Instant::now() < deadline,
            "no samples: {:?} {:?}",
            imu.stats(),
            position.stats()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let status = plant.terminate();
    assert!(status.success(), "{status:?}");
    plant.wait_line("without a peer", Duration::from_secs(1));
}
