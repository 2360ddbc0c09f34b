//! Measurements of the fused FDI over many seeds (not assertions): run with
//! `cargo test --release --test fdi_measure -- --ignored --nocapture`.
//! Tuning seeds are 1001 and up; the behaviour tests (`fdi_fused.rs`) accept on seeds 1-N.

mod fdi_common;

use fdi_common::{fly, stats, Setup};
use octoftc::fdi::DetectionKind;
use octoftc_sim::{Fault, MotorFailure};

fn seeds() -> std::ops::Range<u64> {
    let from: u64 = std::env::var("FDI_SEEDS_FROM")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1001);
    let n: u64 = std::env::var("FDI_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    from..from + n
}

#[test]
#[ignore]
fn measure_latencies_per_class() {
    let classes: [(&str, Fault); 4] = [
        (
            "stop",
            Fault::MotorFailure {
                motor: 6,
                failure: MotorFailure::Stop,
            },
        ),
        (
            "brake",
            Fault::MotorFailure {
                motor: 6,
                failure: MotorFailure::Brake,
            },
        ),
        (
            "seize",
            Fault::MotorFailure {
                motor: 6,
                failure: MotorFailure::Seize,
            },
        ),
        (
            "prop_loss",
            Fault::MotorFailure {
                motor: 6,
                failure: MotorFailure::PropLoss,
            },
        ),
    ];
    for (name, fault) in classes {
        let mut lat = Vec::new();
        let mut misses = 0;
        let mut wrong = 0;
        for seed in seeds() {
            let o = fly(&Setup::hover(seed, 16.0).with_fault(12.0, fault));
            let failed: Vec<_> = o
                .detections
                .iter()
                .filter(|d| d.kind == DetectionKind::Failed)
                .collect();
            wrong += failed.iter().filter(|d| d.motor != 6).count();
            match failed.iter().find(|d| d.motor == 6) {
                Some(d) => lat.push(d.time_s - 12.0),
                None => misses += 1,
            }
            for d in &o.detections {
                println!(
                    "  {name} seed {seed}: {:?} m{} {:?} at {:.3} ev {:?}",
                    d.kind,
                    d.motor,
                    d.class,
                    d.time_s - 12.0,
                    d.evidence
                );
            }
        }
        let (m, p, x) = stats(&mut lat);
        println!("{name}: median {m:.3} p95 {p:.3} max {x:.3} over {} detected, {misses} missed, {wrong} healthy declared failed", lat.len());
    }
}

#[test]
#[ignore]
fn measure_false_alarms() {
    let mut seconds = 0.0;
    let mut alarms = 0;
    let mut peaks = Vec::new();
    for seed in seeds() {
        for scenario in octoftc_mission::Scenario::ALL {
            let mut s = Setup::hover(seed, 50.0);
            s.scenario = scenario;
            let o = fly(&s);
            seconds += 49.0;
            peaks.push(o.peak_share);
            for d in &o.detections {
                alarms += 1;
                println!(
                    "  seed {seed} {scenario:?}: {:?} m{} {:?} at {:.3} ev {:?}",
                    d.kind, d.motor, d.class, d.time_s, d.evidence
                );
            }
        }
    }
    let (m, p, x) = stats(&mut peaks);
    println!("false alarms: {alarms} over {seconds} flight-seconds; peak missing share per flight: median {m:.3} p95 {p:.3} max {x:.3}");
}

#[test]
#[ignore]
fn measure_partial_losses() {
    for l in [0.3, 0.5, 0.7] {
        let mut est = Vec::new();
        let mut wrong = 0;
        for seed in seeds() {
            let o = fly(&Setup::hover(seed, 16.0).with_fault(
                12.0,
                Fault::MotorFailure {
                    motor: 6,
                    failure: MotorFailure::Partial { effectiveness: l },
                },
            ));
            wrong += o.detections.iter().filter(|d| d.motor != 6).count();
            for d in &o.detections {
                println!(
                    "  l {l} seed {seed}: {:?} m{} {:?} at {:.3} eff {:.2} arm {:.2}",
                    d.kind,
                    d.motor,
                    d.class,
                    d.time_s - 12.0,
                    d.effectiveness,
                    d.evidence.torque_missing_ratio
                );
            }
            if let Some(d) = o.detections.iter().rfind(|d| d.motor == 6) {
                est.push(if d.kind == DetectionKind::Failed {
                    0.0
                } else {
                    d.effectiveness
                });
            }
        }
        let n = est.len();
        let (m, _, _) = stats(&mut est);
        println!("partial {l}: {n} detected, median declared effectiveness {m:.2}, {wrong} decisions on other motors");
    }
}

/// A trace of one flight's residuals for inspection: `FDI_TRACE_SEED`, `FDI_TRACE_FAILURES`
/// (the `--failures` grammar), `FDI_TRACE_SCENARIO` (hover/square), `FDI_TRACE_OUT` (CSV),
/// `FDI_TRACE_FROM`/`FDI_TRACE_TO` (s).
#[test]
#[ignore]
fn trace_one_flight() {
    use octoftc::config::Config;
    use octoftc::fdi::Fdi;
    use octoftc_mission::Scenario;
    use std::io::Write;
    let env = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.to_string());
    let seed: u64 = env("FDI_TRACE_SEED", "1001").parse().unwrap();
    let config = Config::paper();
    let failures =
        octoftc::flight::parse_failures(&env("FDI_TRACE_FAILURES", "6@20:stop"), &config).unwrap();
    let from: f64 = env("FDI_TRACE_FROM", "19.5").parse().unwrap();
    let to: f64 = env("FDI_TRACE_TO", "21.5").parse().unwrap();
    let mut s = Setup::hover(seed, to + 0.5);
    if env("FDI_TRACE_SCENARIO", "hover") == "square" {
        s.scenario = Scenario::Square;
    }
    for f in &failures {
        s = s.with_fault(f.time_s, f.fault());
    }
    let mut out = std::fs::File::create(env("FDI_TRACE_OUT", "/tmp/fdi_trace.csv")).unwrap();
    let mut head = "t,eT,eR,eP,eY,sT,sR,sP,sY,chi2,alarm,best,score".to_string();
    for i in 1..=8 {
        head += &format!(",th{i},zs{i},zi{i},ir{i},w{i},wlo{i},whi{i},cmd{i},tw{i},F{i},I{i},ilo{i},ihi{i},tI{i},mg{i},ul{i},fl{i},eff{i},ld{i}");
    }
    writeln!(out, "{head}").unwrap();
    let o = fdi_common::fly_with(&s, |t, sim, c| {
        if t < from || t > to {
            return;
        }
        let Fdi::Fused(f) = c.fdi() else { return };
        let b = f.body_residual();
        let iso = f.isolation();
        let m = f.motor_residuals();
        let best: Vec<String> = iso.best.set.iter().map(|i| (i + 1).to_string()).collect();
        let mut line = format!(
            "{t:.3},{:.4},{:.4},{:.4},{:.5},{:.3},{:.4},{:.4},{:.5},{:.1},{},{},{:.1}",
            b.e[0],
            b.e[1],
            b.e[2],
            b.e[3],
            b.sigma[0],
            b.sigma[1],
            b.sigma[2],
            b.sigma[3],
            iso.chi2_none,
            iso.alarm as u8,
            best.join("+"),
            iso.best.score
        );
        let truth = sim.truth();
        for i in 0..8 {
            let th = iso.best.share_of(i).map_or(f64::NAN, |x| x.0);
            line += &format!(
                ",{:.2},{:.1},{:.1},{:.3},{:.1},{:.1},{:.1},{:.1},{:.1},{:.3},{:.2},{:.2},{:.2},{:.2},{:.1},{},{},{:.3},{}",
                th,
                m[i].z_slow,
                m[i].z_current_low,
                m[i].current_ratio,
                m[i].speed_rad_s,
                m[i].model_lo,
                m[i].model_hi,
                sim.command().speed_rad_s[i],
                truth.motor_speed_rad_s[i],
                truth.motor_thrust_n[i],
                m[i].current_a,
                m[i].current_lo,
                m[i].current_hi,
                truth.motor_current_a[i],
                iso.best.score - iso.best_without[i],
                m[i].unloaded as u8,
                f.decision_flags()[i],
                c.fdi_status().effectiveness[i],
                m[i].loaded as u8,
            );
        }
        writeln!(out, "{line}").unwrap();
    });
    for d in &o.detections {
        println!(
            "{:.3} motor {} {:?} {:?} eff {:.2} share {:.2}",
            d.time_s, d.motor, d.kind, d.class, d.effectiveness, d.evidence.torque_missing_ratio
        );
    }
    println!("crashed {} max error {:.3}", o.crashed, o.max_error_m);
}

/// When each of the partial-loss decision's gates first held after a partial loss, per
/// effectiveness: in the best set, pair told, current low (z), partial, declared.
/// `FDI_SEEDS_FROM`/`FDI_SEEDS` as above; motors 2, 3, 5, 6 in turn.
#[test]
#[ignore]
fn measure_partial_gates() {
    use octoftc::fdi::fused::decision::flags;
    use octoftc::fdi::Fdi;
    for eff in [0.25, 0.45, 0.65] {
        let mut rows: Vec<[f64; 5]> = Vec::new();
        // `FDI_GATES_SET` (e.g. "2,4,6,8"): that set fails at once; else motors 2, 3, 5, 6 in
        // turn, alone.
        let set: Option<Vec<usize>> = std::env::var("FDI_GATES_SET")
            .ok()
            .map(|v| v.split(',').map(|m| m.trim().parse().unwrap()).collect());
        for (k, seed) in seeds().enumerate() {
            let motors = set.clone().unwrap_or_else(|| vec![[2, 3, 5, 6][k % 4]]);
            let mut s = Setup::hover(seed, 22.5);
            for &motor in &motors {
                s = s.with_fault(
                    20.0,
                    Fault::MotorFailure {
                        motor,
                        failure: MotorFailure::Partial { effectiveness: eff },
                    },
                );
            }
            let mut first = vec![[f64::NAN; 5]; motors.len()];
            fdi_common::fly_with(&s, |t, _sim, c| {
                if t < 20.0 {
                    return;
                }
                let Fdi::Fused(f) = c.fdi() else { return };
                for (k, &motor) in motors.iter().enumerate() {
                    let i = motor - 1;
                    let fl = f.decision_flags()[i];
                    let z = f.motor_residuals()[i].z_current_low;
                    let conds = [
                        fl & flags::IN_BEST != 0,
                        fl & flags::PAIR_OK != 0,
                        z >= 4.0,
                        fl & flags::PARTIAL != 0,
                        c.fdi_status().effectiveness[i] < 1.0,
                    ];
                    for (n, ok) in conds.iter().enumerate() {
                        if *ok && first[k][n].is_nan() {
                            first[k][n] = t - 20.0;
                        }
                    }
                }
            });
            rows.extend(first);
        }
        let med = |n: usize| {
            let mut v: Vec<f64> = rows
                .iter()
                .map(|r| r[n])
                .filter(|x| x.is_finite())
                .collect();
            v.sort_by(f64::total_cmp);
            (v.get(v.len() / 2).copied().unwrap_or(f64::NAN), v.len())
        };
        println!(
            "eff {eff}: in_best {:?} pair_ok {:?} current_z4 {:?} partial {:?} declared {:?}",
            med(0),
            med(1),
            med(2),
            med(3),
            med(4)
        );
    }
}
