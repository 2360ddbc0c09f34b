//! `octoftc`: command-line entry. Parses arguments, sets up logging, and calls into the library.

use anyhow::Context;
use clap::{Parser, Subcommand};
use octoftc::config::Config;
use octoftc::fdi::FdiMode;
use octoftc::flight::{fly, parse_failures, FlightReport, FlightSpec};
use octoftc::ftc::StrategyKind;
use octoftc_mission::Scenario;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "octoftc", version, about = "Fault-tolerant flight stack for coaxial octorotors")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Fly one scenario in lockstep simulation and report the tracking errors and detections.
    Simulate(SimulateArgs),
}

#[derive(clap::Args)]
struct SimulateArgs {
    /// hover or square.
    #[arg(long, default_value = "hover", value_parser = parse_scenario)]
    scenario: Scenario,
    /// stsmc, multiplexing or adaptive.
    #[arg(long, default_value = "stsmc", value_parser = parse_strategy)]
    strategy: StrategyKind,
    /// Seed of the sensor noise and disturbances.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// current (model-based detection) or paper (fixed 0.5 s after each injection).
    #[arg(long, default_value = "current", value_parser = parse_fdi)]
    fdi: FdiMode,
    /// paper, none, or MOTOR@TIME[:EFFECTIVENESS],... e.g. "6@18.28,2@25.8" or "3@20:0.5".
    #[arg(long, default_value = "paper")]
    failures: String,
    /// Configuration file (TOML; tables of reference/paper-setup.toml plus ours).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
}

fn parse_scenario(s: &str) -> Result<Scenario, String> {
    Scenario::from_name(s).map_err(|e| e.to_string())
}

fn parse_strategy(s: &str) -> Result<StrategyKind, String> {
    s.parse()
}

fn parse_fdi(s: &str) -> Result<FdiMode, String> {
    s.parse()
}

/// A usage error: message on stderr, exit code 2 (as clap does for bad arguments).
struct Usage(String);

fn load_config(path: &Option<PathBuf>) -> Result<Config, Usage> {
    match path {
        Some(p) => Config::load(p).map_err(|e| Usage(e.to_string())),
        None => Ok(Config::paper()),
    }
}

fn simulate(args: SimulateArgs) -> Result<Result<(), anyhow::Error>, Usage> {
    let config = load_config(&args.config)?;
    let failures = parse_failures(&args.failures, &config).map_err(Usage)?;
    let spec = FlightSpec {
        scenario: args.scenario,
        strategy: args.strategy,
        seed: args.seed,
        fdi: args.fdi,
        failures,
        trace_every: 0,
    };
    Ok((|| {
        let flight = fly(&config, &spec).context("simulation failed")?;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&flight.report)?);
        } else {
            print_summary(&flight.report);
        }
        Ok(())
    })())
}

fn print_summary(r: &FlightReport) {
    println!(
        "{} / {} / seed {} / FDI {:?}: {}",
        r.scenario,
        r.strategy,
        r.seed,
        r.fdi,
        if r.survived { "survived" } else { "LOST" }
    );
    println!(
        "errors over {:.0}-{:.0} s (m):  RMS ex {:.3} ey {:.3} ez {:.3}   max ex {:.3} ey {:.3} ez {:.3}",
        r.metrics_window_s[0], r.metrics_window_s[1], r.rms.ex, r.rms.ey, r.rms.ez, r.max.ex, r.max.ey, r.max.ez
    );
    println!("lowest altitude after the climb: {:.3} m; saturated steps: {} of {}", r.min_altitude_m, r.saturated_steps, r.control_steps);
    for d in &r.detections {
        match (d.injected_at_s, d.latency_s) {
            (Some(i), Some(l)) => println!(
                "motor {} {:?} at {:.3} s (injected {:.2} s, latency {:.3} s)",
                d.motor, d.kind, d.detected_at_s, i, l
            ),
            _ => println!("motor {} {:?} at {:.3} s (no injection: false alarm)", d.motor, d.kind, d.detected_at_s),
        }
    }
    if let Some(h) = &r.health {
        println!(
            "health: {} motors, hover margin {:.2}, authority thrust {:.2} roll {:.2} pitch {:.2} yaw {:.2} -> {:?}",
            h.healthy_motors, h.hover_margin, h.authority[0], h.authority[1], h.authority[2], h.authority[3], h.decision()
        );
    }
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(a) => simulate(a),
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
