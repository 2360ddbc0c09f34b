//! `octoftc simulate`: one lockstep simulated flight.

use super::{load_config_in_world, parse_fdi, parse_scenario, parse_strategy, parse_world, Usage};
use anyhow::Context;
use octoftc::fdi::FdiMode;
use octoftc::flight::{fly, parse_failures_within, FlightOutcome, FlightReport, FlightSpec};
use octoftc::ftc::StrategyKind;
use octoftc_mission::Scenario;
use octoftc_sim::World;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct SimulateArgs {
    /// hover or square.
    #[arg(long, default_value = "hover", value_parser = parse_scenario)]
    scenario: Scenario,
    /// stsmc, multiplexing or adaptive.
    #[arg(long, default_value = "stsmc", value_parser = parse_strategy)]
    strategy: StrategyKind,
    /// Seed of the sensor noise and disturbances.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// fused (current, rpm and the body's motion against the model), current (the paper's 80 %
    /// current drop) or paper (the decision a fixed 0.5 s after each injection).
    #[arg(long, default_value = "fused", value_parser = parse_fdi)]
    fdi: FdiMode,
    /// paper, none, or MOTOR@TIME[:CLASS],... with CLASS stop (default), brake, seize,
    /// prop_loss, desync, an effectiveness in (0, 1), or a telemetry fault (current_zero,
    /// current_stuck, rpm_stuck, telemetry_lost: no thrust lost), e.g. "6@18.28,2@25.8:brake",
    /// "3@20:0.5" or "3@20:current_zero".
    #[arg(long, default_value = "paper")]
    failures: String,
    /// The simulated world: paper (the plant is the controller's model) or realistic (plant
    /// uncertainty, realistic sensors, gusts).
    #[arg(long, default_value = "paper", value_parser = parse_world)]
    world: World,
    /// Configuration file (TOML; tables of reference/paper-setup.toml plus ours), applied on top
    /// of the world.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
}

pub fn run(args: SimulateArgs) -> Result<Result<(), anyhow::Error>, Usage> {
    let config = load_config_in_world(&args.config, args.world)?;
    // A failure at or after the scenario's end would never be injected: refused.
    let failures = parse_failures_within(&args.failures, &config, Some(args.scenario.duration_s()))
        .map_err(Usage)?;
    let spec = FlightSpec {
        scenario: args.scenario,
        strategy: args.strategy,
        seed: args.seed,
        fdi: args.fdi,
        world: args.world,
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
    let outcome = match r.outcome {
        FlightOutcome::Survived => "survived".to_string(),
        FlightOutcome::Landed => format!(
            "LANDED (health said land at {:.2} s)",
            r.failsafe_at_s.unwrap_or(f64::NAN)
        ),
        FlightOutcome::Descended => format!(
            "DESCENDED (health said hover is impossible at {:.2} s: emergency descent)",
            r.failsafe_at_s.unwrap_or(f64::NAN)
        ),
        FlightOutcome::Crashed => "CRASHED".to_string(),
        FlightOutcome::Lost => "LOST".to_string(),
    };
    println!(
        "{} / {} / seed {} / FDI {:?} / world {}: {outcome}",
        r.scenario, r.strategy, r.seed, r.fdi, r.world
    );
    println!(
        "errors over {:.0}-{:.0} s (m):  RMS ex {:.3} ey {:.3} ez {:.3}   max ex {:.3} ey {:.3} ez {:.3}",
        r.metrics_window_s[0], r.metrics_window_s[1], r.rms.ex, r.rms.ey, r.rms.ez, r.max.ex, r.max.ey, r.max.ez
    );
    println!(
        "lowest altitude after the climb: {:.3} m; saturated steps: {} of {}",
        r.min_altitude_m, r.saturated_steps, r.control_steps
    );
    for i in &r.injections {
        match (i.commanded_rad_s, i.commanded_force_n) {
            (Some(w), Some(f)) => println!(
                "motor {} {} at {:.2} s (commanded {w:.0} rad/s, {f:.2} N)",
                i.motor, i.class, i.injected_at_s
            ),
            _ => println!(
                "motor {} {} at {:.2} s (after the flight's end: not injected)",
                i.motor, i.class, i.injected_at_s
            ),
        }
    }
    for d in &r.detections {
        match (d.injected_at_s, d.latency_s) {
            (Some(i), Some(l)) => println!(
                "motor {} {:?} ({:?}) at {:.3} s (injected {:.2} s, latency {:.3} s)",
                d.motor, d.kind, d.class, d.detected_at_s, i, l
            ),
            _ => println!(
                "motor {} {:?} at {:.3} s (no injection: false alarm)",
                d.motor, d.kind, d.detected_at_s
            ),
        }
    }
    for h in &r.handbacks {
        println!(
            "motor {} declared healthy again at {:.3} s",
            h.motor, h.at_s
        );
    }
    if let Some(h) = &r.health {
        println!(
            "health: {} motors, hover margin {:.2}, authority thrust {:.2} roll {:.2} pitch {:.2} yaw {:.2} -> {:?}",
            h.healthy_motors, h.hover_margin, h.authority[0], h.authority[1], h.authority[2], h.authority[3], h.decision()
        );
    }
}
