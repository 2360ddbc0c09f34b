//! `octoftc`: command-line entry. Parses arguments, sets up logging, and calls into the library.

mod cli;

use clap::{Parser, Subcommand};
use cli::Usage;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "octoftc",
    version,
    about = "Fault-tolerant flight stack for coaxial octorotors"
)]
struct Cli {
    /// Without a subcommand: `sitl` with its defaults (in a build with the simulator).
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
// Parsed once at start-up: the size of the largest arguments does not matter.
#[allow(clippy::large_enum_variant)]
enum Command {
    /// Fly one scenario in lockstep simulation and report the tracking errors and detections.
    #[cfg(feature = "campaign")]
    Simulate(cli::simulate::SimulateArgs),
    /// Run the paper's comparison campaign (strategies x scenarios x trials) and report it beside the paper's tables.
    #[cfg(feature = "campaign")]
    Experiment(cli::experiment::ExperimentArgs),
    /// Check MPC_XY_VEL_MAX's derivation: every set health continues on, lost at full speed
    /// over a range of seeds, against the derived stopping distance.
    #[cfg(feature = "campaign")]
    StoppingCampaign(cli::stopping::StoppingArgs),
    /// Run the stack in real time on the simulated HAL with its MAVLink bridge (like PX4 SITL).
    #[cfg(feature = "sim")]
    Sitl(cli::sitl::SitlArgs),
    /// Fly real devices: DroneCAN ESCs, MAVLink IMU and motion capture (or `octoftc plant`).
    Fly(cli::fly::FlyArgs),
    /// Run the simulated vehicle in real time behind the real protocols (DroneCAN ESCs on a
    /// pseudo-terminal, IMU and motion capture as MAVLink) for `octoftc fly` and its backends.
    #[cfg(all(unix, feature = "sim"))]
    Plant(cli::plant::PlantArgs),
    // (subcommands: one line here and one arm in `main`)
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        #[cfg(feature = "campaign")]
        Some(Command::Simulate(a)) => cli::simulate::run(a),
        #[cfg(feature = "campaign")]
        Some(Command::Experiment(a)) => cli::experiment::run(a),
        #[cfg(feature = "campaign")]
        Some(Command::StoppingCampaign(a)) => cli::stopping::run(a),
        #[cfg(feature = "sim")]
        Some(Command::Sitl(a)) => cli::sitl::run(a),
        Some(Command::Fly(a)) => cli::fly::run(a),
        #[cfg(all(unix, feature = "sim"))]
        Some(Command::Plant(a)) => cli::plant::run(a),
        #[cfg(feature = "sim")]
        None => cli::sitl::run(cli::sitl::SitlArgs::defaults()),
        #[cfg(not(feature = "sim"))]
        None => Err(Usage(
            "this build has no simulator: give a command (octoftc fly --help)".into(),
        )),
    };
    match result {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
        Err(Usage(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
    }
}
