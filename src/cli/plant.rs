//! `octoftc plant`: the simulated vehicle in real time behind the real protocols, for the flight
//! stack's real backends (see `octoftc::plant`).

use super::{load_config_in_world, parse_world, Usage};
use octoftc::flight::parse_failures_within;
use octoftc::plant::pty::check_link_path;
use octoftc::plant::{
    esc, mavlink_out, FailureClock, Plant, PlantEvent, PlantOptions, PlantReport,
};
use octoftc_hal::mavlink_source::LinkSpec;
use octoftc_sim::{Fault, World};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// The AHRS's link by default (the stack listens with `--imu mavlink:udpin:127.0.0.1:14561`).
pub const DEFAULT_IMU: &str = "mavlink:udpout:127.0.0.1:14561";
/// The motion-capture bridge's link by default (the issue's `--position` example port).
pub const DEFAULT_POSITION: &str = "mavlink:udpout:127.0.0.1:14560";
/// Where the ESC bus's pseudo-terminal is linked by default.
pub const DEFAULT_ESC_PTY: &str = "out/plant/esc";

#[derive(clap::Args, Debug, Clone)]
pub struct PlantArgs {
    /// The simulated world: realistic (plant uncertainty drawn from the seed, realistic sensors,
    /// gusts) or paper (the plant is the controller's model).
    #[arg(long, default_value = "realistic", value_parser = parse_world)]
    world: World,
    /// Configuration file (TOML; the airframe and the [sim] tables are used), applied on top of
    /// the world.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Seed of the plant draw, the sensor noise and the gusts.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Plant seconds per wall second. The flight stack paces its loop by its own wall clock:
    /// with `octoftc fly` only 1 is meaningful.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Stop after this much plant time, s (default: run until Ctrl-C or SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
    /// Motor failures, injected in the simulator only (the stack is never told): none, paper,
    /// or MOTOR@TIME[:CLASS],... with CLASS stop (default), brake, seize, prop_loss, desync or
    /// an effectiveness in (0, 1), e.g. "6@18.28,2@25.8:brake".
    #[arg(long, default_value = "none")]
    failures: String,
    /// What the failure times count from: start (plant time) or liftoff (the first time the
    /// vehicle leaves the ground).
    #[arg(long, default_value = "start")]
    failures_from: String,
    /// Where to link the ESC bus's pseudo-terminal (the stack opens
    /// dronecan:slcan:PATH). A symbolic link there is replaced, anything else refused; the
    /// link is removed at exit.
    #[arg(long, default_value = DEFAULT_ESC_PTY)]
    esc_pty: PathBuf,
    /// The AHRS's MAVLink link (HIGHRES_IMU + ATTITUDE_QUATERNION): mavlink:udpout:HOST:PORT
    /// (to the stack's udpin), mavlink:udpin:HOST:PORT (answers the stack's udpout; port 0
    /// takes a free port, named in the printed `fly with:` line), mavlink:tcpout:HOST:PORT or
    /// mavlink:serial:PATH:BAUD.
    #[arg(long, default_value = DEFAULT_IMU)]
    imu: String,
    /// The motion-capture bridge's MAVLink link (ODOMETRY); the same forms as --imu.
    #[arg(long, default_value = DEFAULT_POSITION)]
    position: String,
}

pub fn run(args: PlantArgs) -> Result<Result<(), anyhow::Error>, Usage> {
    let config = load_config_in_world(&args.config, args.world)?;
    if !(args.speed.is_finite() && (0.01..=1000.0).contains(&args.speed)) {
        return Err(Usage(format!(
            "--speed must be in [0.01, 1000], got {}",
            args.speed
        )));
    }
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(Usage(format!(
                "--duration must be a positive number of seconds, got {d}"
            )));
        }
    }
    let failures =
        // With --duration a failure at or after its end is refused (times counted from liftoff
        // come later still); without, only times beyond MAX_FAILURE_TIME_S.
        parse_failures_within(&args.failures, &config, args.duration)
            .map_err(|e| Usage(format!("--failures: {e}")))?;
    let failures_from: FailureClock = args
        .failures_from
        .parse()
        .map_err(|e| Usage(format!("--failures-from: {e}")))?;
    let imu = LinkSpec::parse(&args.imu).map_err(|e| Usage(e.for_option("--imu")))?;
    let position =
        LinkSpec::parse(&args.position).map_err(|e| Usage(e.for_option("--position")))?;
    // Two listeners on port 0 get two free ports: not the same link.
    let any_port = matches!(imu, LinkSpec::UdpIn { port: 0, .. });
    if imu == position && !any_port {
        return Err(Usage(format!(
            "--imu and --position are both {imu}: give each device its own link (the stack reads \
             each from its own --imu / --position link)"
        )));
    }
    if args.esc_pty.as_os_str().is_empty() {
        return Err(Usage("--esc-pty: empty path".into()));
    }
    let esc_pty = if args.esc_pty.is_absolute() {
        args.esc_pty.clone()
    } else {
        match std::env::current_dir() {
            Ok(d) => d.join(&args.esc_pty),
            Err(e) => return Err(Usage(format!("--esc-pty: {e}"))),
        }
    };
    if esc_pty.to_str().is_none_or(|p| p.contains(',')) {
        return Err(Usage(format!(
            "--esc-pty {}: the path must be UTF-8 without ',' (it goes into the device string \
             dronecan:slcan:PATH)",
            esc_pty.display()
        )));
    }
    check_link_path(&esc_pty).map_err(|e| Usage(format!("--esc-pty {e}")))?;
    let options = PlantOptions {
        airframe: config.airframe.clone(),
        sim: config.sim.clone(),
        seed: args.seed,
        speed: args.speed,
        duration_s: args.duration,
        failures,
        failures_from,
        esc_pty,
        imu,
        position,
    };
    Ok(serve(args, options))
}

fn serve(args: PlantArgs, options: PlantOptions) -> anyhow::Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    spawn_signal_watcher(stop.clone())?;
    let failures = options.failures.clone();
    let failures_from = options.failures_from;
    let speed = options.speed;
    let mut plant = Plant::new(options)?;
    let imu_rate = plant.simulator().config().imu.rate_hz;
    let mocap_rate = plant.simulator().config().mocap.rate_hz;
    let esc_rate = plant.simulator().config().esc.rate_hz;
    let link = plant.esc_link().display().to_string();
    println!(
        "octoftc plant: coaxial octorotor, world {}, seed {}, speed x{}, resting on the ground \
         at the origin; hover speed {:.1} rad/s (the plant's truth, not told to the stack)",
        args.world,
        args.seed,
        speed,
        plant.hover_speed_rad_s()
    );
    println!(
        "  ESC bus: SLCAN adapter + 8 DroneCAN ESCs (nodes {}..{}) on {} -> {}; RawCommand 8191 = \
         {:.1} rad/s; Status {} Hz per ESC, NodeStatus 1 Hz; command timeout {} ms",
        esc::FIRST_ESC_NODE,
        esc::FIRST_ESC_NODE + 7,
        link,
        plant.esc_slave().display(),
        plant.full_command_speed_rad_s(),
        esc_rate,
        esc::COMMAND_TIMEOUT_S * 1e3
    );
    println!(
        "  IMU: HIGHRES_IMU + ATTITUDE_QUATERNION at {imu_rate} Hz on {} (system {}, component {})",
        plant.imu_link(),
        mavlink_out::SYSTEM_ID,
        mavlink_out::IMU_COMPONENT_ID
    );
    println!(
        "  position: ODOMETRY (motion capture) at {mocap_rate} Hz on {} (system {}, component {})",
        plant.position_link(),
        mavlink_out::SYSTEM_ID,
        mavlink_out::MOCAP_COMPONENT_ID
    );
    println!("  battery: none (the simulator has no battery model)");
    if failures.is_empty() {
        println!("  failures: none");
    } else {
        let list: Vec<String> = failures
            .iter()
            .map(|f| format!("motor {} {} at {} s", f.motor, f.failure, f.time_s))
            .collect();
        let from = match failures_from {
            FailureClock::Start => "plant time",
            FailureClock::Liftoff => "after liftoff",
        };
        println!(
            "  failures ({from}, never told to the stack): {}",
            list.join(", ")
        );
    }
    if speed != 1.0 {
        println!(
            "  note: --speed {speed}: the flight stack paces its loop by its own wall clock; only \
             --speed 1 is meaningful with `octoftc fly`"
        );
    }
    println!(
        "  fly with: octoftc fly --esc dronecan:slcan:{link} --imu {} --position {}",
        stack_side(plant.imu_link()),
        stack_side(plant.position_link())
    );
    println!("  Ctrl-C stops");
    println!("plant ready");
    use std::io::Write;
    let _ = std::io::stdout().flush();

    let report = plant.run(&stop, &mut |e| {
        print_event(e);
        let _ = std::io::stdout().flush();
    })?;
    print_report(&report);
    Ok(())
}

/// The stack's device string for a plant link (the other end of it).
fn stack_side(plant_link: &str) -> String {
    match LinkSpec::parse(plant_link) {
        Ok(LinkSpec::UdpOut { host, port }) => format!("mavlink:udpin:{host}:{port}"),
        Ok(LinkSpec::UdpIn { host, port }) => format!("mavlink:udpout:{host}:{port}"),
        Ok(LinkSpec::Serial { .. }) => "mavlink:serial:<the other end of the line>:<baud>".into(),
        Ok(LinkSpec::TcpOut { .. }) | Err(_) => "<the peer of ".to_string() + plant_link + ">",
    }
}

fn print_event(e: &PlantEvent) {
    match e {
        PlantEvent::EscBusOpened { time_s } => {
            println!("t={time_s:.3} s: ESC bus: the stack opened the adapter")
        }
        PlantEvent::EscLineClosed { time_s } => {
            println!("t={time_s:.3} s: ESC bus: the stack closed the serial device")
        }
        PlantEvent::EscsTimedOut { time_s } => println!(
            "t={time_s:.3} s: ESCs: no RawCommand for {} ms, motors stopped",
            esc::COMMAND_TIMEOUT_S * 1e3
        ),
        PlantEvent::Liftoff { time_s } => println!("t={time_s:.3} s: liftoff"),
        PlantEvent::Failure { time_s, fault } => match fault {
            Fault::MotorFailure { motor, failure } => {
                println!("t={time_s:.3} s: motor {motor} failed ({failure})")
            }
            other => println!("t={time_s:.3} s: fault {other:?}"),
        },
        PlantEvent::Crashed { time_s } => println!("t={time_s:.3} s: CRASHED"),
        PlantEvent::Stalled { time_s, lost_s } => eprintln!(
            "t={time_s:.3} s: the plant fell behind the wall clock and gave up {:.0} ms",
            lost_s * 1e3
        ),
    }
}

fn print_report(r: &PlantReport) {
    println!(
        "plant stopped at t={:.3} s: {} steps; step lateness p50 {:.0} us p99 {:.0} us max {:.0} us; \
         {} stalls ({:.3} s given up)",
        r.time_s,
        r.steps,
        r.step_late_p50_s * 1e6,
        r.step_late_p99_s * 1e6,
        r.step_late_max_s * 1e6,
        r.stalls,
        r.lost_s
    );
    println!(
        "  ESC bus: {} RawCommand, {} stack heartbeats, {} Status and {} NodeStatus sent, {} ESC \
         timeouts, {} bytes dropped (stack not reading)",
        r.esc.raw_commands,
        r.esc.stack_heartbeats,
        r.esc.status_sent,
        r.esc.node_status_sent,
        r.esc.timeouts,
        r.esc_bytes_dropped
    );
    println!(
        "  IMU: {} samples ({} messages sent, {} without a peer, {} errors); position: {} fixes \
         ({} sent, {} without a peer, {} errors)",
        r.imu_samples,
        r.imu.sent,
        r.imu.no_peer,
        r.imu.errors,
        r.position_fixes,
        r.position.sent,
        r.position.no_peer,
        r.position.errors
    );
}

/// Sets `stop` on SIGINT or SIGTERM (the handlers are in place when this returns). The loop
/// never blocks for more than a few milliseconds, so it stops within one of them, and the ESC
/// link is removed on the way out.
fn spawn_signal_watcher(stop: Arc<AtomicBool>) -> std::io::Result<()> {
    use tokio::signal::unix::{signal, SignalKind};
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let (mut interrupt, mut terminate) = {
        let _context = rt.enter();
        (
            signal(SignalKind::interrupt())?,
            signal(SignalKind::terminate())?,
        )
    };
    std::thread::Builder::new()
        .name("plant-signals".into())
        .spawn(move || {
            rt.block_on(async move {
                tokio::select! {
                    _ = interrupt.recv() => {}
                    _ = terminate.recv() => {}
                }
                stop.store(true, Ordering::Relaxed);
            })
        })?;
    Ok(())
}
