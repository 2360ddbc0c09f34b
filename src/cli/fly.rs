//! `octoftc fly`: the flight stack on real devices (or a plant process that emulates them):
//! DroneCAN ESCs behind an SLCAN adapter, IMU/attitude and motion-capture position over
//! MAVLink, an optional battery monitor over MAVLink; the ground station as in `sitl`.

use super::stack::{self, StackArgs, VehicleFacts};
use super::Usage;
use octoftc::config::Config;
use octoftc::fdi::FdiMode;
use octoftc::flight::FlightController;
use octoftc::ftc::StrategyKind;
use octoftc::runtime::{self, DeviceHal, NoBattery, PacedClock, Vehicle};
use octoftc_hal::can::{open_esc, EscConfig, EscDevice};
use octoftc_hal::mavlink_source::{
    BatteryParser, ImuParser, LinkOptions, LinkSpec, MavlinkBattery, MavlinkImu, MavlinkPosition,
    MonotonicClock, PositionParser, RateSource, Receiver, SampleClock,
};
use std::sync::Arc;
use std::time::Instant;

/// The ESC backend as opened from a device string.
type Esc =
    octoftc_hal::can::DroneCanEsc<octoftc_hal::can::SerialLink, Box<dyn FnMut() -> f64 + Send>>;

#[derive(clap::Args, Debug, Clone)]
pub struct FlyArgs {
    #[command(flatten)]
    stack: StackArgs,
    /// ESCs (outputs and telemetry): dronecan:slcan:<serial device>[@baud][,bitrate=<CAN
    /// bit/s>][,node=<our node id>], e.g. dronecan:slcan:/dev/ttyACM0@1000000.
    #[arg(long)]
    esc: String,
    /// IMU and attitude (HIGHRES_IMU or SCALED_IMU, with ATTITUDE_QUATERNION or ATTITUDE):
    /// mavlink:serial:<device>:<baud>, mavlink:udpin:<host>:<port>, mavlink:udpout:<host>:<port>
    /// or mavlink:tcpout:<host>:<port>, e.g. mavlink:serial:/dev/ttyAMA0:921600.
    #[arg(long)]
    imu: String,
    /// Motion-capture position (ODOMETRY, ATT_POS_MOCAP or VISION_POSITION_ESTIMATE), as --imu,
    /// e.g. mavlink:udpin:0.0.0.0:14560.
    #[arg(long)]
    position: String,
    /// Battery monitor (BATTERY_STATUS or SYS_STATUS), as --imu. Without it the low-battery
    /// failsafes have nothing to act on.
    #[arg(long)]
    battery: Option<String>,
}

/// The device strings, checked: a bad one is a usage error naming the option and the part.
struct Devices {
    esc: EscDevice,
    imu: LinkSpec,
    position: LinkSpec,
    battery: Option<LinkSpec>,
}

fn parse_devices(args: &FlyArgs) -> Result<Devices, Usage> {
    let esc: EscDevice = args
        .esc
        .parse()
        .map_err(|e: octoftc_hal::can::DeviceError| {
            Usage(format!("--esc: '{}': {} (the {})", args.esc, e, e.part()))
        })?;
    let link =
        |option: &str, text: &str| LinkSpec::parse(text).map_err(|e| Usage(e.for_option(option)));
    Ok(Devices {
        esc,
        imu: link("--imu", &args.imu)?,
        position: link("--position", &args.position)?,
        battery: args
            .battery
            .as_deref()
            .map(|b| link("--battery", b))
            .transpose()?,
    })
}

pub fn run(args: FlyArgs) -> Result<Result<(), anyhow::Error>, Usage> {
    let devices = parse_devices(&args)?;
    let config = match &args.stack.config {
        Some(p) => Config::load(p).map_err(|e| Usage(e.to_string()))?,
        None => Config::paper(),
    };
    let (origin, addresses) = stack::check(&args.stack)?;
    Ok(serve(args, devices, config, origin, addresses))
}

fn serve(
    args: FlyArgs,
    devices: Devices,
    config: Config,
    origin: octoftc::bridge::frames::GeoOrigin,
    addresses: Vec<octoftc::bridge::link::LinkAddress>,
) -> anyhow::Result<()> {
    let Some(prepared) = stack::prepare(&args.stack, &config)? else {
        return Ok(());
    };
    let model = prepared.store.model().clone();
    let config = model.config.clone();
    // One clock origin for every device and for the loop's paced clock.
    let start = Instant::now();
    let device_clock: Arc<dyn SampleClock> = Arc::new(MonotonicClock::starting_at(start));
    let options = LinkOptions::default();
    let OpenedDevices { esc, imu, position } =
        open_devices(&devices, &config, &device_clock, options)?;
    // The banner names the links as opened: a udpin on port 0 by the port it was given.
    let devices = Devices {
        imu: LinkSpec::parse(imu.link()).unwrap_or(devices.imu),
        position: LinkSpec::parse(position.link()).unwrap_or(devices.position),
        ..devices
    };
    let controller = FlightController::new(&config, model.strategy, FdiMode::default(), Vec::new());
    let period_s = controller.period_s();
    // Real devices: a late loop skips the steps it missed (runtime::clock).
    let clock = PacedClock::for_devices(start);
    let facts = |kind: &str| vehicle_facts(kind, model.strategy, period_s, &devices, &config);
    let (vch, vlinks) = runtime::vehicle::channels(Vehicle::<
        DeviceHal<Esc, MavlinkImu, MavlinkPosition, NoBattery>,
    >::initial_telemetry(&controller));
    match &devices.battery {
        Some(spec) => {
            let battery = MavlinkBattery::spawn(
                spec,
                Receiver::new(BatteryParser::new()),
                device_clock.clone(),
                options,
            )
            .map_err(|e| anyhow::anyhow!("--battery {spec}: {e}"))?;
            let hal = DeviceHal::new(esc, imu, position, Some(battery), start);
            let vehicle =
                Vehicle::new(hal, controller, model.settings.clone(), vch, period_s * 1e6);
            stack::run(
                &args.stack,
                prepared,
                origin,
                addresses,
                vehicle,
                vlinks,
                clock,
                facts("devices"),
            )
        }
        None => {
            let hal = DeviceHal::new(esc, imu, position, None::<NoBattery>, start);
            let vehicle =
                Vehicle::new(hal, controller, model.settings.clone(), vch, period_s * 1e6);
            stack::run(
                &args.stack,
                prepared,
                origin,
                addresses,
                vehicle,
                vlinks,
                clock,
                facts("devices (no battery monitor)"),
            )
        }
    }
}

/// The devices opened, every one stamping its samples with the same clock.
struct OpenedDevices {
    esc: Esc,
    imu: MavlinkImu,
    position: MavlinkPosition,
}

/// Opens the ESCs, the IMU and the position source of `devices` (the battery monitor is
/// opened with the vehicle); an error names the option.
fn open_devices(
    devices: &Devices,
    config: &Config,
    device_clock: &Arc<dyn SampleClock>,
    options: LinkOptions,
) -> anyhow::Result<OpenedDevices> {
    let esc_clock: Box<dyn FnMut() -> f64 + Send> = {
        let c = device_clock.clone();
        Box::new(move || c.now_s())
    };
    let esc = open_esc(
        &devices.esc,
        EscConfig::for_airframe(&config.airframe),
        esc_clock,
    )
    .map_err(|e| anyhow::anyhow!("--esc {}: {e}", devices.esc))?;
    let imu = MavlinkImu::spawn(
        &devices.imu,
        Receiver::new(ImuParser::new(RateSource::Auto)),
        device_clock.clone(),
        options,
    )
    .map_err(|e| anyhow::anyhow!("--imu {}: {e}", devices.imu))?;
    let position = MavlinkPosition::spawn(
        &devices.position,
        Receiver::new(PositionParser::default()),
        device_clock.clone(),
        options,
    )
    .map_err(|e| anyhow::anyhow!("--position {}: {e}", devices.position))?;
    Ok(OpenedDevices { esc, imu, position })
}

/// What the bridge says of the vehicle, flying on `kind` of devices.
fn vehicle_facts(
    kind: &str,
    strategy: StrategyKind,
    period_s: f64,
    devices: &Devices,
    config: &Config,
) -> VehicleFacts {
    VehicleFacts {
        banner: format!(
            "octoftc: coaxial octorotor on {kind}, strategy {}, loop {:.0} Hz\n  ESCs {}\n  IMU {}\n  position {}",
            strategy.paper_name(),
            1.0 / period_s,
            devices.esc,
            devices.imu,
            devices.position
        ),
        simulation: false,
        max_speed_rad_s: config.airframe.max_motor_speed_rad_s(),
        hover_speed_rad_s: config.airframe.hover_speed_rad_s(),
    }
}
