//! `octoftc stopping-campaign`: the failure campaign at cruise speed behind `MPC_XY_VEL_MAX`
//! (`flight::stopping_campaign`).

use super::{load_config_in_world, parse_world, Usage};
use octoftc::flight::stopping_campaign::{
    continuable_sets, derived_distance_m, quantile, run as run_campaign, STATED_DISTANCE_M,
};
use octoftc::runtime::Envelope;
use octoftc_hal::MOTORS;
use octoftc_sim::World;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct StoppingArgs {
    /// The simulated world: realistic (plant uncertainty, realistic sensors, gusts) or paper.
    #[arg(long, default_value = "realistic", value_parser = parse_world)]
    world: World,
    /// Seeds, FIRST-LAST (each set is flown once with each).
    #[arg(long, default_value = "31001-31010")]
    seeds: String,
    /// The commanded horizontal speed, m/s (default: the envelope's MPC_XY_VEL_MAX).
    #[arg(long)]
    speed: Option<f64>,
    /// The altitude flown, m above home.
    #[arg(long, default_value_t = 10.0)]
    altitude: f64,
    /// all (every set health continues on) or sets like "1+5,6" (motors 1-8).
    #[arg(long, default_value = "all")]
    sets: String,
    /// Configuration file (TOML), applied on top of the world.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print every flight, one line each (flights lost are always printed).
    #[arg(long)]
    flights: bool,
}

fn parse_seeds(s: &str) -> Result<std::ops::RangeInclusive<u64>, Usage> {
    let bad = || {
        Usage(format!(
            "--seeds must be FIRST-LAST (FIRST <= LAST), got {s:?}"
        ))
    };
    let (a, b) = s.split_once('-').ok_or_else(bad)?;
    let (a, b): (u64, u64) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if a > b || b - a >= 100_000 {
        return Err(bad());
    }
    Ok(a..=b)
}

fn parse_sets(s: &str, all: Vec<Vec<usize>>) -> Result<Vec<Vec<usize>>, Usage> {
    if s.trim() == "all" {
        return Ok(all);
    }
    s.split(',')
        .map(|set| {
            let mut motors = set
                .split('+')
                .map(|m| match m.trim().parse::<usize>() {
                    Ok(m) if (1..=MOTORS).contains(&m) => Ok(m),
                    _ => Err(Usage(format!(
                        "--sets: motor {m:?} is not 1-{MOTORS} (sets are like \"1+5,6\")"
                    ))),
                })
                .collect::<Result<Vec<_>, _>>()?;
            motors.sort_unstable();
            motors.dedup();
            Ok(motors)
        })
        .collect()
}

pub fn run(args: StoppingArgs) -> Result<Result<(), anyhow::Error>, Usage> {
    let config = load_config_in_world(&args.config, args.world)?;
    let seeds = parse_seeds(&args.seeds)?;
    let sets = parse_sets(&args.sets, continuable_sets(&config))?;
    let speed = args.speed.unwrap_or(Envelope::default().max_xy_speed_m_s);
    if !(speed.is_finite() && speed > 0.0 && speed <= 30.0) {
        return Err(Usage(format!(
            "--speed must be in (0, 30] m/s, got {speed}"
        )));
    }
    if !(args.altitude.is_finite() && (2.0..=100.0).contains(&args.altitude)) {
        return Err(Usage(format!(
            "--altitude must be in [2, 100] m, got {}",
            args.altitude
        )));
    }
    let flights = run_campaign(
        &config,
        args.world,
        &sets,
        seeds.clone(),
        speed,
        args.altitude,
    );
    let (braking, bound) = derived_distance_m(&config, speed);
    println!(
        "stopping campaign: world {}, seeds {}-{}, {} sets, {speed} m/s commanded, {} m up, pause 1 s after the failure",
        args.world,
        seeds.start(),
        seeds.end(),
        sets.len(),
        args.altitude
    );
    println!(
        "derived: braking {braking:.2} m/s^2, {bound:.1} m from {speed} m/s (stated {STATED_DISTANCE_M} m)"
    );
    println!(
        "set        flights survived  dist max  p95   stopped max  lost (survivors)  FDI other  failsafes"
    );
    let mut all = Vec::new();
    let mut errors = 0;
    let mut misdeclared = 0;
    let (mut survived, mut over, mut lost_max, mut v_min) = (0, 0, 0.0_f64, f64::INFINITY);
    for set in &sets {
        let mine: Vec<_> = flights.iter().filter(|f| &f.motors == set).collect();
        let ok: Vec<_> = mine.iter().filter_map(|f| f.result.as_ref().ok()).collect();
        errors += mine.len() - ok.len();
        let d: Vec<f64> = ok.iter().map(|r| r.distance_m).collect();
        let stopped = ok
            .iter()
            .map(|r| r.stopped_at_m.unwrap_or(f64::NAN))
            .fold(f64::NAN, f64::max);
        let lost = ok
            .iter()
            .filter(|r| r.survived)
            .map(|r| r.height_lost_m)
            .fold(0.0, f64::max);
        let s = ok.iter().filter(|r| r.survived).count();
        let misread = ok.iter().filter(|r| &r.declared != set).count();
        misdeclared += misread;
        let mut fs: Vec<String> = ok.iter().filter_map(|r| r.failsafe.clone()).collect();
        fs.sort();
        fs.dedup();
        survived += s;
        over += d.iter().filter(|x| **x > STATED_DISTANCE_M).count();
        lost_max = lost_max.max(lost);
        v_min = ok
            .iter()
            .map(|r| r.speed_at_failure_m_s)
            .fold(v_min, f64::min);
        all.extend(d.iter().copied());
        let name: Vec<String> = set.iter().map(|m| m.to_string()).collect();
        println!(
            "{:<10} {:>7} {:>8} {:>9.1} {:>5.1} {:>12.1} {:>16.2} {:>10}  {}",
            name.join("+"),
            mine.len(),
            s,
            d.iter().copied().fold(f64::NAN, f64::max),
            quantile(&d, 0.95),
            stopped,
            lost,
            misread,
            if fs.is_empty() {
                "-".into()
            } else {
                fs.join(",")
            }
        );
        if args.flights || s < mine.len() {
            for f in &mine {
                if !args.flights && f.result.as_ref().is_ok_and(|r| r.survived) {
                    continue;
                }
                match &f.result {
                    Ok(r) => println!("  seed {}: {r:?}", f.seed),
                    Err(e) => println!("  seed {}: error: {e}", f.seed),
                }
            }
        }
    }
    let n = flights.len() - errors;
    println!(
        "all: {n} flights ({errors} not flown), {survived} survived, distance max {:.1} m, p95 {:.1} m, {over} beyond {STATED_DISTANCE_M} m; height lost by survivors max {lost_max:.2} m; slowest at the failure {v_min:.2} m/s; FDI ended on another set than the one lost in {misdeclared}",
        all.iter().copied().fold(f64::NAN, f64::max),
        quantile(&all, 0.95),
    );
    Ok(if errors > 0 {
        Err(anyhow::anyhow!("{errors} flights were not flown"))
    } else {
        Ok(())
    })
}
