//! What `octoftc sitl` and `octoftc fly` share: the parameters (restored, imported, exported),
//! the signing key, the MAVLink links and bridge, the logs, the control-loop thread at
//! real-time priority, signals and the shutdown. The HAL is the caller's.

use super::{parse_strategy, Usage};
use anyhow::Context;
use octoftc::bridge::frames::GeoOrigin;
use octoftc::bridge::link::{self, LinkAddress, LinkEvent};
use octoftc::bridge::{self, tlog::Tlog, Bridge, BridgeChannels, BridgeConfig};
use octoftc::ftc::StrategyKind;
use octoftc::params::{Model, ParamStore};
use octoftc::runtime::{
    self, FlightHal, LogSample, PacedClock, TimingSummary, Vehicle, VehicleLinks,
};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// The links PX4 SITL opens: the ground station on 14550, the API (MAVSDK) on 14540.
pub const DEFAULT_LINKS: [&str; 2] = ["udpout:127.0.0.1:14550", "udpout:127.0.0.1:14540"];

/// What `sitl` and `fly` share: the ground-station side, parameters, logs, authorization.
#[derive(clap::Args, Debug, Clone)]
pub struct StackArgs {
    /// FTC strategy: stsmc, multiplexing or adaptive (default: the FTC_MODE parameter, STSMC).
    #[arg(long, value_parser = parse_strategy)]
    pub strategy: Option<StrategyKind>,
    /// Configuration file (TOML; tables of reference/paper-setup.toml plus ours).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// MAVLink link (repeatable): udpout:HOST:PORT, udpin:HOST:PORT, tcpin:HOST:PORT,
    /// tcpout:HOST:PORT, serial:PORT:BAUD. Default: udpout:127.0.0.1:14550 and
    /// udpout:127.0.0.1:14540 (answering whoever talks to us).
    #[arg(long = "mavlink")]
    pub mavlink: Vec<String>,
    /// Geodetic origin of the earth frame: LAT,LON,ALT (deg, deg, m AMSL). Default: PX4 SITL's
    /// home, 47.397742,8.545594,488.
    #[arg(long)]
    pub origin: Option<String>,
    /// Where the parameters persist (parameters.params) and the logs go (logs/).
    #[arg(long, default_value = "out/sitl")]
    pub state_dir: PathBuf,
    /// Import a QGroundControl .params file (validated, persisted) before starting.
    #[arg(long)]
    pub import_params: Option<PathBuf>,
    /// Write the parameters as a QGroundControl .params file and exit.
    #[arg(long)]
    pub export_params: Option<PathBuf>,
    /// Stop after this much vehicle time, s (default: run until Ctrl-C).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Do not write the .tlog and flight CSV.
    #[arg(long)]
    pub no_logs: bool,
    /// System ids of the ground stations whose state-changing messages are taken (commands,
    /// parameter writes, missions, setpoints), comma-separated, or `any`. Default: 255
    /// (QGroundControl, MAVProxy, pymavlink) and 245 (MAVSDK). Read-only requests are
    /// answered from anyone.
    #[arg(long, default_value = "255,245", value_parser = parse_sysids)]
    pub gcs_sysids: Sysids,
    /// MAVLink 2 signing key file: 64 hexadecimal digits, readable by its owner only (chmod
    /// 600). Default: STATE_DIR/signing.key if it exists (SETUP_SIGNING writes it).
    #[arg(long)]
    pub signing_key: Option<PathBuf>,
    /// TCP clients a tcpin link serves at once; a connection beyond it is closed at once
    /// (keeping descriptors for the parameter file and the logs).
    #[arg(long, default_value_t = link::DEFAULT_TCP_MAX_CLIENTS, value_parser = parse_tcp_max_clients)]
    pub tcp_max_clients: usize,
    /// Refuse unsigned state-changing messages (commands, parameter writes, missions, modes,
    /// setpoints) on every network link, whatever MAV_SIGN_CFG says and even before a key is
    /// set; read-only requests are still answered (MAV_SIGN_RO).
    #[arg(long)]
    pub require_signing: bool,
}

fn parse_tcp_max_clients(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if (1..=1000).contains(&n) => Ok(n),
        _ => Err(format!("'{s}' is not a number of TCP clients 1..1000")),
    }
}

/// `--gcs-sysids`: None is any.
#[derive(Debug, Clone)]
pub struct Sysids(pub Option<Vec<u8>>);

fn parse_sysids(s: &str) -> Result<Sysids, String> {
    if s.trim() == "any" {
        return Ok(Sysids(None));
    }
    let ids = s
        .split(',')
        .map(|p| match p.trim().parse::<u8>() {
            Ok(0) | Err(_) => Err(format!(
                "'{p}' is not a system id 1..255 (give a comma-separated list, or 'any')"
            )),
            Ok(v) => Ok(v),
        })
        .collect::<Result<Vec<u8>, String>>()?;
    Ok(Sysids(Some(ids)))
}

/// The links and origin of `args`, checked (bad ones are usage errors, exit code 2).
pub fn check(args: &StackArgs) -> Result<(GeoOrigin, Vec<LinkAddress>), Usage> {
    let origin = match &args.origin {
        Some(o) => GeoOrigin::parse(o).map_err(Usage)?,
        None => GeoOrigin::default(),
    };
    let links: Vec<String> = if args.mavlink.is_empty() {
        DEFAULT_LINKS.iter().map(|s| s.to_string()).collect()
    } else {
        args.mavlink.clone()
    };
    let addresses: Vec<LinkAddress> = links
        .iter()
        .map(|l| l.parse())
        .collect::<Result<_, _>>()
        .map_err(Usage)?;
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(Usage(format!(
                "--duration must be a positive number of seconds, got {d}"
            )));
        }
    }
    Ok((origin, addresses))
}

/// The parameters in force and what the bridge needs to keep them.
pub struct Prepared {
    pub store: ParamStore,
    params_path: PathBuf,
    startup_texts: Vec<(runtime::Severity, String)>,
    key_path: PathBuf,
    signing_key: Option<[u8; 32]>,
}

/// Restores (and imports) the parameters and reads the signing key; `None` when
/// `--export-params` was done and the command should exit.
pub fn prepare(
    args: &StackArgs,
    config: &octoftc::config::Config,
) -> anyhow::Result<Option<Prepared>> {
    let params_path = args.state_dir.join("parameters.params");
    let mut store = ParamStore::new(octoftc::params::Model::of(config, StrategyKind::Stsmc));
    let mut startup_texts = Vec::new();
    let restored = octoftc::params::restore(&mut store, &params_path)
        .with_context(|| format!("restoring {}", params_path.display()))?;
    tracing::info!(applied = restored.applied, path = %params_path.display(), "parameters restored");
    for r in &restored.refused {
        tracing::warn!("{}: {r}", params_path.display());
    }
    if let Some(w) = restored.warning {
        tracing::warn!("{w}");
        eprintln!("warning: {w}");
        startup_texts.push((runtime::Severity::Critical, w));
    }
    let key_path = args
        .signing_key
        .clone()
        .unwrap_or_else(|| args.state_dir.join("signing.key"));
    let signing_key = if args.signing_key.is_some() || key_path.exists() {
        Some(bridge::auth::read_key(&key_path).map_err(|e| anyhow::anyhow!("{e}"))?)
    } else {
        None
    };
    if let Some(p) = &args.import_params {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        let (n, refused) = store.apply_qgc(&text);
        for r in &refused {
            eprintln!("{}: refused: {r}", p.display());
        }
        eprintln!("imported {n} parameters from {}", p.display());
        store
            .save(&params_path, bridge::SYSTEM_ID, bridge::COMPONENT_ID)
            .context("persisting the parameters")?;
    }
    if let Some(s) = args.strategy {
        let code = match s {
            StrategyKind::Stsmc => 0.0,
            StrategyKind::Multiplexing => 1.0,
            StrategyKind::Adaptive => 2.0,
        };
        store
            .set("FTC_MODE", code, None)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    if let Some(p) = &args.export_params {
        octoftc::atomic_file::replace(
            p,
            store
                .to_qgc(bridge::SYSTEM_ID, bridge::COMPONENT_ID)
                .as_bytes(),
            Default::default(),
        )
        .with_context(|| format!("writing {}", p.display()))?;
        println!("wrote {} parameters to {}", store.len(), p.display());
        return Ok(None);
    }
    Ok(Some(Prepared {
        store,
        params_path,
        startup_texts,
        key_path,
        signing_key,
    }))
}

/// What the bridge says of the vehicle besides its parameters.
pub struct VehicleFacts {
    /// Printed at start.
    pub banner: String,
    /// The HAL is a simulator (failure injection may exist).
    pub simulation: bool,
    pub max_speed_rad_s: f64,
    pub hover_speed_rad_s: f64,
}

/// Runs `vehicle` on its own thread and the bridge on `addresses` until a signal, the
/// duration or a shutdown command; prints the loop's timing at the end.
#[allow(clippy::too_many_arguments)]
pub fn run<H: FlightHal + 'static>(
    args: &StackArgs,
    prepared: Prepared,
    origin: GeoOrigin,
    addresses: Vec<LinkAddress>,
    vehicle: Vehicle<H>,
    vlinks: VehicleLinks,
    clock: PacedClock,
    facts: VehicleFacts,
) -> anyhow::Result<()> {
    let Prepared {
        store,
        params_path,
        startup_texts,
        key_path,
        signing_key,
    } = prepared;
    let model = store.model().clone();
    let VehicleFacts {
        banner,
        simulation,
        max_speed_rad_s: max_speed,
        hover_speed_rad_s: hover_speed,
    } = facts;
    let exposed = addresses.iter().any(|a| exposed_link(a, !simulation));
    warn_if_unsigned(exposed, signing_key.is_some(), args.require_signing);
    let rt = io_runtime()?;
    let stop = Arc::new(AtomicBool::new(false));
    let control = spawn_control_loop(vehicle, clock, stop.clone(), args.duration)?;

    let result: anyhow::Result<()> = rt.block_on(async {
        let (link_tx, link_rx) = tokio::sync::mpsc::channel(bridge::LINK_EVENT_CAPACITY);
        let limits = link::LinkLimits {
            tcp_max_clients: args.tcp_max_clients,
        };
        let opened = open_links(&addresses, link_tx, limits).await?;
        let log_dir = args.state_dir.join("logs");
        let RunLogs {
            tlog,
            tlog_task,
            csv_task,
            tlog_path,
            csv_path,
        } = open_logs(args.no_logs, &log_dir, &model, vlinks.log)?;
        print_banner(
            &banner,
            &opened,
            &params_path,
            tlog_path.as_deref(),
            csv_path.as_deref(),
        );
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        let store_cfg = BridgeConfig {
            origin,
            params_path: Some(params_path.clone()),
            log_dir: Some(log_dir.clone()),
            current_logs: tlog_path.iter().chain(csv_path.iter()).cloned().collect(),
            max_speed_rad_s: max_speed,
            hover_speed_rad_s: hover_speed,
            simulation,
            gcs_sysids: args.gcs_sysids.0.clone(),
            signing_key,
            signing_key_path: Some(key_path.clone()),
            startup_texts,
            require_signing: args.require_signing,
            warn_unsigned: exposed,
        };
        let bridge = Bridge::new(
            store_cfg,
            store,
            BridgeChannels {
                requests: vlinks.requests,
                telemetry: vlinks.telemetry,
                events: vlinks.events,
                links: link_rx,
            },
            tlog,
        );
        let bridge_task = tokio::spawn(bridge.run(stop_rx));
        wait_for_stop(&stop, &control).await;
        stop.store(true, Ordering::Relaxed);
        arm_shutdown_backstops();
        stop_io(stop_tx, bridge_task, tlog_task, csv_task).await;
        Ok(())
    });
    stop.store(true, Ordering::Relaxed);
    let timing = control
        .join()
        .map_err(|_| anyhow::anyhow!("the control loop panicked"))?;
    print_timing(&timing)?;
    rt.shutdown_timeout(std::time::Duration::from_millis(200));
    result
}

/// Whether anyone else may reach `a`: on a real vehicle (`all_network`) every UDP and TCP
/// link; in the SITL, those on an address other than loopback.
fn exposed_link(a: &LinkAddress, all_network: bool) -> bool {
    let host_port = match a {
        LinkAddress::Serial { .. } => return false,
        LinkAddress::UdpOut(h)
        | LinkAddress::UdpIn(h)
        | LinkAddress::TcpIn(h)
        | LinkAddress::TcpOut(h) => h,
    };
    if all_network {
        return true;
    }
    let host = host_port
        .rsplit_once(':')
        .map_or(host_port.as_str(), |(h, _)| h);
    let host = host.trim_start_matches('[').trim_end_matches(']');
    let loopback = host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback());
    !loopback
}

/// Says loudly at start that an exposed link takes unsigned commands (or, with
/// `--require-signing` and no key, that none will be taken over the network yet).
fn warn_if_unsigned(exposed: bool, keyed: bool, require_signing: bool) {
    if !exposed || keyed {
        return;
    }
    let w = if require_signing {
        "--require-signing and no signing key: no command, parameter write or mission is taken over the network until a key is set (SETUP_SIGNING on a serial link, or --signing-key)"
    } else {
        "MAVLink is unsigned on a network link: anyone who can send on it as an allowed GCS system id can arm, disarm, set parameters and clear the mission; set a signing key (--signing-key, docs/safety.md) and --require-signing"
    };
    tracing::warn!("{w}");
    eprintln!("warning: {w}");
}

/// The runtime of the links, the bridge and the logs: two worker threads.
fn io_runtime() -> std::io::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .thread_name("octoftc-io")
        .build()
}

/// Starts the control loop on its own thread at real-time priority; it runs until `stop` or
/// `duration` and hands back its timing.
fn spawn_control_loop<H: FlightHal + 'static>(
    vehicle: Vehicle<H>,
    mut clock: PacedClock,
    stop_loop: Arc<AtomicBool>,
    duration: Option<f64>,
) -> std::io::Result<std::thread::JoinHandle<TimingSummary>> {
    std::thread::Builder::new()
        .name("control".into())
        .spawn(move || {
            raise_loop_priority();
            let (timing, _hal) = vehicle.run(&mut clock, &stop_loop, duration);
            timing
        })
}

/// Opens every MAVLink link of `addresses`, their events going to `link_tx`; each address with
/// its local socket address (where it has one).
async fn open_links(
    addresses: &[LinkAddress],
    link_tx: tokio::sync::mpsc::Sender<LinkEvent>,
    limits: link::LinkLimits,
) -> anyhow::Result<Vec<(LinkAddress, Option<SocketAddr>)>> {
    let mut opened = Vec::new();
    for a in addresses {
        let local = link::open(a, link_tx.clone(), limits)
            .await
            .with_context(|| format!("opening MAVLink link {a}"))?;
        opened.push((a.clone(), local));
    }
    drop(link_tx);
    Ok(opened)
}

/// This run's .tlog and flight CSV: the tlog for the bridge, the writer tasks to await at the
/// end and the paths (all `None` with `--no-logs`).
struct RunLogs {
    tlog: Option<Tlog>,
    tlog_task: Option<tokio::task::JoinHandle<()>>,
    csv_task: Option<tokio::task::JoinHandle<()>>,
    tlog_path: Option<PathBuf>,
    csv_path: Option<PathBuf>,
}

/// Creates the .tlog and the flight CSV (fed from `log`) in `log_dir`, named after the time
/// (Unix, s) and the process id; with `no_logs` just drops `log`.
fn open_logs(
    no_logs: bool,
    log_dir: &Path,
    model: &Model,
    log: tokio::sync::mpsc::Receiver<LogSample>,
) -> anyhow::Result<RunLogs> {
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (tlog, tlog_task, csv_task, tlog_path, csv_path) = if no_logs {
        drop(log);
        (None, None, None, None, None)
    } else {
        let tp = log_dir.join(format!("{stamp}-{}.tlog", std::process::id()));
        let cp = log_dir.join(format!("{stamp}-{}.csv", std::process::id()));
        let max_bytes = (model.tlog_max_mb * 1e6) as u64;
        let (t, task) =
            Tlog::create(&tp, max_bytes).with_context(|| format!("creating {}", tp.display()))?;
        let csv = runtime::flightlog::spawn_writer(&cp, log)
            .with_context(|| format!("creating {}", cp.display()))?;
        (Some(t), Some(task), Some(csv), Some(tp), Some(cp))
    };
    Ok(RunLogs {
        tlog,
        tlog_task,
        csv_task,
        tlog_path,
        csv_path,
    })
}

/// How a ground station reaches link `a` (bound at `local`): the client's side of it.
fn connect_hint(a: &LinkAddress, local: Option<SocketAddr>) -> String {
    let port_of = |hp: &str| hp.rsplit_once(':').map_or("", |(_, p)| p).to_string();
    match a {
        LinkAddress::UdpOut(hp) => {
            let p = port_of(hp);
            format!(
                "a ground station listening on UDP {p} (QGroundControl's default is 14550); \
                 pymavlink mavutil.mavlink_connection('udpin:0.0.0.0:{p}'), MAVSDK \
                 add_any_connection('udpin://0.0.0.0:{p}')"
            )
        }
        LinkAddress::UdpIn(hp) => {
            let to = local.map_or_else(|| hp.clone(), |l| l.to_string());
            format!(
                "send to UDP {to}: pymavlink mavutil.mavlink_connection('udpout:{to}'), MAVSDK \
                 add_any_connection('udpout://{to}'), QGroundControl a UDP link with server {to}"
            )
        }
        LinkAddress::TcpIn(hp) => {
            let to = local.map_or_else(|| hp.clone(), |l| l.to_string());
            format!(
                "connect to TCP {to}: pymavlink mavutil.mavlink_connection('tcp:{to}'), MAVSDK \
                 add_any_connection('tcpout://{to}'), QGroundControl a TCP link to {to}"
            )
        }
        LinkAddress::TcpOut(hp) => format!("a ground station serving TCP on {hp}"),
        LinkAddress::Serial { port, baud } => {
            format!("the ground station on the other end of {port} at {baud} baud")
        }
    }
}

/// Prints the banner: the links, how to connect, where the parameters and logs are.
fn print_banner(
    banner: &str,
    opened: &[(LinkAddress, Option<SocketAddr>)],
    params_path: &Path,
    tlog_path: Option<&Path>,
    csv_path: Option<&Path>,
) {
    println!("{banner}");
    for (a, local) in opened {
        match local {
            Some(l) => println!("  MAVLink link {a} (local {l})"),
            None => println!("  MAVLink link {a}"),
        }
        println!("    connect: {}", connect_hint(a, *local));
    }
    println!("  parameters: {}", params_path.display());
    if let (Some(t), Some(c)) = (tlog_path, csv_path) {
        println!("  logs: {} and {}", t.display(), c.display());
    }
    println!("  Ctrl-C stops");
    use std::io::Write;
    let _ = std::io::stdout().flush();
}

/// Waits for Ctrl-C, SIGTERM, a stop (a shutdown command) or the end of the control loop.
async fn wait_for_stop<T>(stop: &AtomicBool, control: &std::thread::JoinHandle<T>) {
    tokio::select! {
        _ = tokio::signal::ctrl_c() => tracing::info!("Ctrl-C: stopping"),
        _ = terminate() => tracing::info!("SIGTERM: stopping"),
        _ = async { while !stop.load(Ordering::Relaxed) && !control_finished(control) { tokio::time::sleep(std::time::Duration::from_millis(20)).await } } => {}
    }
}

/// Once stopping: a second signal, or a shutdown that hangs, still ends the process.
fn arm_shutdown_backstops() {
    tokio::spawn(async {
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = terminate() => {}
        }
        eprintln!("second signal: exiting at once");
        std::process::exit(130);
    });
    std::thread::spawn(|| {
        std::thread::sleep(SHUTDOWN_GRACE);
        eprintln!(
            "shutdown took more than {} s: exiting",
            SHUTDOWN_GRACE.as_secs()
        );
        std::process::exit(1);
    });
}

/// Tells the bridge to stop and waits for it and for the log writers to finish.
async fn stop_io<T>(
    stop_tx: tokio::sync::watch::Sender<bool>,
    bridge_task: tokio::task::JoinHandle<T>,
    tlog_task: Option<tokio::task::JoinHandle<()>>,
    csv_task: Option<tokio::task::JoinHandle<()>>,
) {
    let _ = stop_tx.send(true);
    let _ = bridge_task.await;
    if let Some(t) = tlog_task {
        let _ = t.await;
    }
    if let Some(c) = csv_task {
        let _ = c.await;
    }
}

/// Prints the control loop's timing, in words and as JSON.
fn print_timing(timing: &TimingSummary) -> anyhow::Result<()> {
    println!(
        "loop timing: {} steps at {:.0} us, jitter p50 {:.0} us p99 {:.0} us max {:.0} us, compute p99 {:.0} us, overruns {}, skipped {}",
        timing.steps, timing.period_us, timing.jitter_p50_us, timing.jitter_p99_us, timing.jitter_max_us, timing.compute_p99_us, timing.overruns, timing.skipped
    );
    println!("loop timing json: {}", serde_json::to_string(timing)?);
    Ok(())
}

/// How long a stop may take (logs flushed, the loop joined) before the process just exits.
const SHUTDOWN_GRACE: std::time::Duration = std::time::Duration::from_secs(5);

fn control_finished<T>(h: &std::thread::JoinHandle<T>) -> bool {
    h.is_finished()
}

#[cfg(unix)]
async fn terminate() {
    match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
        Ok(mut s) => {
            s.recv().await;
        }
        Err(_) => std::future::pending::<()>().await,
    }
}

#[cfg(not(unix))]
async fn terminate() {
    std::future::pending::<()>().await
}

/// Gives the control-loop thread real-time (FIFO) priority where the OS allows it (root or
/// CAP_SYS_NICE), as a flight controller's loop needs: at normal priority a busy machine can
/// delay a wake-up by a whole scheduler slice. Elsewhere the loop keeps normal priority.
fn raise_loop_priority() {
    use thread_priority::{
        set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy,
        ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
    };
    let Ok(value) = ThreadPriorityValue::try_from(50u8) else {
        return;
    };
    match set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    ) {
        Ok(()) => tracing::info!("control loop runs at real-time priority (SCHED_FIFO 50)"),
        Err(e) => tracing::warn!("control loop keeps normal priority: real-time refused ({e:?})"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_connect_hint_gives_the_client_the_other_side_of_each_link() {
        let bound: SocketAddr = "127.0.0.1:40123".parse().unwrap();
        let hint = connect_hint(&"udpin:127.0.0.1:0".parse().unwrap(), Some(bound));
        assert!(hint.contains("'udpout:127.0.0.1:40123'"), "{hint}");
        assert!(hint.contains("'udpout://127.0.0.1:40123'"), "{hint}");
        let hint = connect_hint(&"udpout:10.0.0.2:14551".parse().unwrap(), Some(bound));
        assert!(hint.contains("'udpin:0.0.0.0:14551'"), "{hint}");
        assert!(hint.contains("'udpin://0.0.0.0:14551'"), "{hint}");
        let hint = connect_hint(&"tcpin:0.0.0.0:5760".parse().unwrap(), None);
        assert!(hint.contains("'tcp:0.0.0.0:5760'"), "{hint}");
    }
}
