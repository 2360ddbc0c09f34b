//! The comparison campaign (`octoftc experiment`): metrics, output schema, determinism,
//! shards and merge, and refusing bad input without leaving anything half-written.

use octoftc::config::Config;
use octoftc::experiment::campaign::Failure;
use octoftc::experiment::record::{num, Axes, DetectionRecord};
use octoftc::experiment::stats::WindowBoxes;
use octoftc::experiment::summary::detection_summary;
use octoftc::experiment::timing::StepHistogram;
use octoftc::experiment::{
    self, trace, BoxStats, CampaignInfo, CampaignSpec, FlightRecord, PaperFigures, Shard, Summary,
};
use octoftc::fdi::FdiMode;
use octoftc::flight::TraceSample;
use octoftc::ftc::StrategyKind;
use octoftc_mission::Scenario;
use std::path::{Path, PathBuf};

mod common;

/// A fresh scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    common::scratch("experiment", name)
}

fn paper() -> PaperFigures {
    PaperFigures::read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("reference")).unwrap()
}

fn small_spec(trials: usize) -> CampaignSpec {
    CampaignSpec {
        scenarios: vec![Scenario::Hover],
        strategies: StrategyKind::ALL.to_vec(),
        trials,
        seed: 1,
        fdi: FdiMode::Current,
        world: octoftc_sim::World::Paper,
        shard: Shard::default(),
        trace_every: 10,
    }
}

fn run(spec: &CampaignSpec, out: &Path) -> experiment::Outcome {
    experiment::run(&Config::paper(), spec, out, Some(&paper()), &|_| {}).unwrap()
}

/// Entries of `dir` whose name starts with `prefix`.
fn entries_starting(dir: &Path, prefix: &str) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(prefix))
        .collect()
}

fn sample(t: f64, position: [f64; 3], reference: [f64; 3]) -> TraceSample {
    TraceSample {
        t,
        position,
        reference,
        velocity: [0.0; 3],
        attitude: [0.0; 3],
        command_rad_s: [0.0; 8],
        speed_rad_s: [0.0; 8],
        current_a: [0.0; 8],
        fdi_effectiveness: [1.0; 8],
    }
}

#[test]
fn rms_and_max_over_the_window_of_a_synthetic_trace_have_the_known_values() {
    // e_x = 0.2 sin(2 pi t) over whole periods of the window, e_y = -0.05, z = 1 + 0.01 sign;
    // huge values outside the window must not count.
    let rows: Vec<TraceSample> = (0..=5000)
        .map(|k| {
            let t = k as f64 * 0.01;
            let inside = (17.0..=45.0).contains(&t);
            let ex = if inside {
                0.2 * (std::f64::consts::TAU * t).sin()
            } else {
                9.0
            };
            let ey = if inside { -0.05 } else { 9.0 };
            let z = if inside {
                1.0 + if k % 2 == 0 { 0.01 } else { -0.01 }
            } else {
                50.0
            };
            sample(t, [1.0 + ex, 2.0 + ey, z], [1.0, 2.0, 1.0])
        })
        .collect();
    let w = trace::window_boxes(&rows, [17.0, 45.0]);
    assert_eq!(w.ex.n, 2801);
    assert!((w.ex.rms - 0.2 / 2f64.sqrt()).abs() < 1e-4, "{:?}", w.ex);
    assert!(
        (w.ex.max_abs - 0.2).abs() < 1e-9
            && (w.ex.max - 0.2).abs() < 1e-9
            && (w.ex.min + 0.2).abs() < 1e-9
    );
    assert!(w.ex.mean.abs() < 1e-9 && w.ex.median.abs() < 1e-9);
    assert!((w.ey.rms - 0.05).abs() < 1e-12 && (w.ey.max_abs - 0.05).abs() < 1e-12);
    assert!(
        (w.z.median - 1.01).abs() < 1e-12
            && (w.z.q1 - 0.99).abs() < 1e-12
            && (w.z.q3 - 1.01).abs() < 1e-12
    );
    assert!((w.ez.rms - 0.01).abs() < 1e-12 && (w.ez.max_abs - 0.01).abs() < 1e-12);
}

#[test]
fn box_statistics_use_linear_quartiles_and_extremes() {
    let b = BoxStats::of(&[5.0, 1.0, 4.0, 2.0, 3.0]);
    assert_eq!(
        (b.min, b.q1, b.median, b.q3, b.max),
        (1.0, 2.0, 3.0, 4.0, 5.0)
    );
    assert_eq!(b.mean, 3.0);
    assert!((b.rms - 11f64.sqrt()).abs() < 1e-12);
    let b = BoxStats::of(&[0.0, 10.0]);
    assert_eq!((b.q1, b.median, b.q3), (2.5, 5.0, 7.5));
}

fn record(trial: usize, rms: [f64; 3], max: [f64; 3], survived: bool) -> FlightRecord {
    FlightRecord {
        scenario: Scenario::Hover,
        strategy: StrategyKind::Stsmc,
        trial,
        seed: 1 + trial as u64,
        survived,
        crashed: !survived,
        rms: Axes::from_array(rms),
        max: Axes::from_array(max),
        min_altitude_m: 0.9,
        max_yaw_error_deg: 1.0,
        max_tilt_deg: 2.0,
        saturated_steps: 10,
        control_steps: 100,
        detections: Vec::new(),
        healthy_motors: Some(4),
        health_decision: Some("continue".into()),
        csv: String::new(),
        window: WindowBoxes::default(),
    }
}

fn info(strategies: Vec<StrategyKind>, trials: usize) -> CampaignInfo {
    let config = Config::paper();
    let spec = CampaignSpec {
        strategies,
        ..small_spec(trials)
    };
    CampaignInfo::new(
        &spec,
        &config,
        &experiment::campaign::campaign_failures(&config).unwrap(),
    )
}

#[test]
fn tables_are_the_mean_over_trials_of_each_flights_rms_and_max_beside_the_paper() {
    let flights = vec![
        record(1, [0.02, 0.04, 0.01], [0.1, 0.2, 0.05], true),
        record(0, [0.04, 0.02, 0.03], [0.3, 0.1, 0.05], false),
    ];
    let p = paper();
    let s = Summary::build(
        info(vec![StrategyKind::Stsmc], 2),
        flights,
        &|_, _| WindowBoxes::default(),
        Some(&p),
    );
    let g = &s.scenarios[0].strategies[0];
    assert_eq!((g.trials, g.survived, g.crashed), (2, 1, 1));
    assert!(
        (g.rms.ex - 0.03).abs() < 1e-12
            && (g.rms.ey - 0.03).abs() < 1e-12
            && (g.rms.ez - 0.02).abs() < 1e-12
    );
    assert!((g.max.ex - 0.2).abs() < 1e-12 && (g.max.ey - 0.15).abs() < 1e-12);
    // Paper Table 7, STSMC: 0.0835 0.0777 0.0453.
    let paper_rms = g.paper_rms.unwrap();
    assert_eq!(paper_rms, Axes::new(0.0835, 0.0777, 0.0453));
    assert!((g.rms_ratio.unwrap().ex - 0.03 / 0.0835).abs() < 1e-12);
    assert_eq!(s.scenarios[0].paper_tables.rms, Some(7));
    assert_eq!(s.scenarios[0].paper_tables.max, Some(8));
    assert!((g.saturated_fraction - 0.1).abs() < 1e-12);
    // Flights come out in canonical order whatever order they went in.
    assert_eq!(
        s.flights.iter().map(|r| r.trial).collect::<Vec<_>>(),
        vec![0, 1]
    );
}

#[test]
fn strategies_are_ranked_by_the_sum_of_their_errors_beside_the_papers_ranking() {
    let strategies = StrategyKind::ALL.to_vec();
    let flights: Vec<FlightRecord> = strategies
        .iter()
        .enumerate()
        .map(|(i, &k)| FlightRecord {
            strategy: k,
            ..record(0, [0.01 * (3 - i) as f64; 3], [0.1; 3], true)
        })
        .collect();
    let s = Summary::build(
        info(strategies, 1),
        flights,
        &|_, _| WindowBoxes::default(),
        Some(&paper()),
    );
    let rms = &s.scenarios[0].rankings[0];
    assert_eq!(rms.metric, "rms");
    assert_eq!(
        rms.paper.as_deref(),
        Some(
            &[
                StrategyKind::Multiplexing,
                StrategyKind::Stsmc,
                StrategyKind::Adaptive
            ][..]
        )
    );
    assert_eq!(
        rms.ours,
        vec![
            StrategyKind::Adaptive,
            StrategyKind::Multiplexing,
            StrategyKind::Stsmc
        ]
    );
    assert_eq!(rms.agrees_with_paper, Some(false));
}

#[test]
fn detection_latency_counts_first_detections_misses_and_false_alarms() {
    let det = |motor, injected: Option<f64>, at: f64| DetectionRecord {
        motor,
        injected_at_s: injected,
        detected_at_s: at,
        latency_s: injected.map(|i| at - i),
        kind: "failed".into(),
        effectiveness: 0.0,
    };
    let mut a = record(0, [0.0; 3], [0.0; 3], true);
    a.detections = vec![
        det(6, Some(18.28), 18.78),
        det(6, Some(18.28), 19.0),
        det(2, Some(25.8), 26.0),
        det(3, None, 30.0),
    ];
    let mut b = record(1, [0.0; 3], [0.0; 3], true);
    b.detections = vec![det(6, Some(18.28), 18.48)];
    let d = detection_summary(&[&a, &b], &info(vec![StrategyKind::Stsmc], 2));
    assert_eq!(
        (d.injected, d.detected, d.missed, d.false_alarms),
        (8, 3, 5, 1)
    );
    assert!((d.latency_mean_s.unwrap() - (0.5 + 0.2 + 0.2) / 3.0).abs() < 1e-9);
    assert!((d.latency_max_s.unwrap() - 0.5).abs() < 1e-9);
}

#[test]
fn lost_flights_infinite_errors_survive_the_json_round_trip() {
    #[derive(serde::Serialize, serde::Deserialize)]
    struct V {
        #[serde(with = "num")]
        v: f64,
    }
    let a = Axes::new(f64::INFINITY, f64::NEG_INFINITY, 0.25);
    let text = serde_json::to_string(&a).unwrap();
    assert_eq!(text, r#"{"ex":"inf","ey":"-inf","ez":0.25}"#);
    assert_eq!(serde_json::from_str::<Axes>(&text).unwrap(), a);
    let nan: V = serde_json::from_str(&serde_json::to_string(&V { v: f64::NAN }).unwrap()).unwrap();
    assert!(nan.v.is_nan());
}

#[test]
fn a_flight_csv_reads_back_exactly_as_written() {
    let dir = scratch("csv");
    let rows: Vec<TraceSample> = (0..20)
        .map(|k| {
            let mut s = sample(
                k as f64 * 0.04,
                [0.123_456_789, -1.0 / 3.0, 1.0],
                [0.1, 0.2, 1.0],
            );
            s.speed_rad_s[3] = 456.789_123;
            s.current_a[7] = 4.567_891;
            s.fdi_effectiveness[5] = 0.0;
            s
        })
        .collect();
    let p = dir.join("a.csv");
    trace::write_csv(&p, &rows).unwrap();
    let back = trace::read_csv(&p).unwrap();
    assert_eq!(back.len(), 20);
    assert_eq!(back[1].t, 0.04);
    assert_eq!(back[0].position, [0.123457, -0.333333, 1.0]);
    assert_eq!(back[0].speed_rad_s[3], 456.79);
    assert_eq!(back[0].current_a[7], 4.568);
    // Written again, the file is the same: what is read is what was written.
    let q = dir.join("b.csv");
    trace::write_csv(&q, &back).unwrap();
    assert_eq!(std::fs::read(&p).unwrap(), std::fs::read(&q).unwrap());
    std::fs::write(&q, "t,x\n0,1\n").unwrap();
    assert!(trace::read_csv(&q)
        .unwrap_err()
        .contains("not an octoftc flight trace"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn step_time_quantiles_are_within_a_bin_and_merge_exactly() {
    let times: Vec<f64> = (1..=1000).map(|k| k as f64 * 1e-6).collect();
    let h = StepHistogram::of(&times);
    let median = h.quantile(0.5).unwrap();
    let p99 = h.quantile(0.99).unwrap();
    assert!((median / 500e-6 - 1.0).abs() < 0.012, "{median}");
    assert!((p99 / 990e-6 - 1.0).abs() < 0.012, "{p99}");
    let mut a = StepHistogram::of(&times[..300]);
    a.merge(&StepHistogram::of(&times[300..]));
    assert_eq!(a, h);
    assert_eq!(StepHistogram::default().quantile(0.5), None);
}

#[test]
fn shard_k_of_n_gets_a_contiguous_block_and_the_shards_cover_every_trial() {
    let trials = 10;
    let blocks: Vec<_> = (1..=3)
        .map(|k| Shard { index: k, count: 3 }.trials(trials))
        .collect();
    assert_eq!(blocks, vec![0..3, 3..6, 6..10]);
    assert_eq!(Shard::parse(" 2/8 ").unwrap(), Shard { index: 2, count: 8 });
    for bad in ["0/2", "3/2", "1/0", "2", "a/b"] {
        assert!(Shard::parse(bad).is_err(), "{bad}");
    }
    // More shards than trials: some are empty, none overlaps.
    let all: Vec<usize> = (1..=4)
        .flat_map(|k| Shard { index: k, count: 4 }.trials(2))
        .collect();
    assert_eq!(all, vec![0, 1]);
}

#[test]
fn a_campaign_writes_the_csv_and_json_schema() {
    let dir = scratch("schema");
    let out = dir.join("exp");
    let spec = small_spec(2);
    let outcome = run(&spec, &out);
    for f in [
        "report.md",
        "summary.json",
        "timing.json",
        "config.toml",
        ".octoftc-experiment",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    assert!(
        entries_starting(&dir, ".exp.").is_empty(),
        "temporary directory left behind"
    );
    // One CSV per flight, with the documented columns, 25 rows a second over 50 s.
    let csvs = entries_starting(&out.join("flights"), "hover-");
    assert_eq!(csvs.len(), 6);
    let text =
        std::fs::read_to_string(out.join("flights/hover-multiplexing-trial0001.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let mut expected = vec![
        "t_s",
        "x_m",
        "y_m",
        "z_m",
        "x_ref_m",
        "y_ref_m",
        "z_ref_m",
        "vx_m_s",
        "vy_m_s",
        "vz_m_s",
        "roll_rad",
        "pitch_rad",
        "yaw_rad",
    ];
    let motors: Vec<String> = [
        "cmd{}_rad_s",
        "speed{}_rad_s",
        "current{}_a",
        "fdi{}_effectiveness",
    ]
    .iter()
    .flat_map(|p| (1..=8).map(move |i| p.replace("{}", &i.to_string())))
    .collect();
    expected.extend(motors.iter().map(String::as_str));
    assert_eq!(header, expected);
    assert_eq!(lines.count(), 1251);
    // summary.json: the campaign, per-scenario tables and a record per flight; no timing.
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(v["campaign"]["trials"], 2);
    assert_eq!(v["campaign"]["seed"], 1);
    assert_eq!(v["campaign"]["trials_covered"], serde_json::json!([0, 1]));
    assert_eq!(
        v["campaign"]["metrics_window_s"],
        serde_json::json!([17.0, 45.0])
    );
    let g = &v["scenarios"][0]["strategies"][0];
    for key in [
        "rms",
        "max",
        "paper_rms",
        "paper_max",
        "rms_ratio",
        "max_ratio",
    ] {
        for axis in ["ex", "ey", "ez"] {
            assert!(g[key][axis].is_number(), "{key}.{axis}");
        }
    }
    assert!(
        g["detection"]["latency_mean_s"].is_number() && g["detection"]["latency_max_s"].is_number()
    );
    assert_eq!(g["survived"], 2);
    assert!(v["scenarios"][0]["rankings"][0]["ours"].is_array());
    let flights = v["flights"].as_array().unwrap();
    assert_eq!(flights.len(), 6);
    assert_eq!(flights[1]["trial"], 1);
    assert_eq!(flights[1]["seed"], 2);
    assert_eq!(flights[1]["csv"], "flights/hover-stsmc-trial0001.csv");
    for key in ["z", "ex", "ey"] {
        for stat in ["min", "q1", "median", "q3", "max", "mean"] {
            assert!(
                flights[0]["window"][key][stat].is_number(),
                "window.{key}.{stat}"
            );
        }
    }
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(!text.contains("controller") && !text.contains("step_median"));
    // timing.json: Table 11's analogue, with the paper's ratios.
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("timing.json")).unwrap()).unwrap();
    let stsmc = &t["per_strategy"][0];
    assert_eq!(stsmc["strategy"], "stsmc");
    assert!(stsmc["window_s_mean"].as_f64().unwrap() > 0.0);
    assert!(
        stsmc["step_median_s"].as_f64().unwrap() > 0.0
            && stsmc["step_p99_s"].as_f64().unwrap() > 0.0
    );
    assert!((stsmc["paper_ratio_to_multiplexing"].as_f64().unwrap() - 1.465).abs() < 0.001);
    assert!(
        (t["per_strategy"][2]["paper_ratio_to_multiplexing"]
            .as_f64()
            .unwrap()
            - 1.533)
            .abs()
            < 0.001
    );
    // Figures: SVG and PNG of each, real PNGs.
    let figures = out.join("figures");
    for stem in [
        "hover-box-trials-stsmc",
        "hover-box-means",
        "hover-altitude",
        "hover-xy-position",
        "hover-attitude",
        "hover-motor-speeds-adaptive",
    ] {
        let png = std::fs::read(figures.join(format!("{stem}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{stem}");
        let svg = std::fs::read_to_string(figures.join(format!("{stem}.svg"))).unwrap();
        assert!(
            svg.contains("<svg")
                && (svg.contains("(m)") || svg.contains("(rad/s)") || svg.contains("(deg)")),
            "{stem}"
        );
    }
    // The report: side-by-side tables, survival, ranking, timing.
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in [
        "paper Table 7",
        "paper Table 8",
        "e_x paper",
        "ratio",
        "survived",
        "FDI latency",
        "Ranking",
        "Table 11",
        "not deterministic",
    ] {
        assert!(report.contains(needle), "report lacks '{needle}'");
    }
    assert!(outcome.tables.contains("Multiplexing"));
    // The configuration written reads back as the one flown.
    assert_eq!(
        Config::load(&out.join("config.toml")).unwrap(),
        Config::paper()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn shards_merged_give_the_same_summary_as_a_single_run() {
    let dir = scratch("shards");
    let spec = small_spec(3);
    let whole = run(&spec, &dir.join("whole"));
    let shard_dirs: Vec<PathBuf> = (1..=2)
        .map(|k| {
            let d = dir.join(format!("shard{k}"));
            run(
                &CampaignSpec {
                    shard: Shard { index: k, count: 2 },
                    ..spec.clone()
                },
                &d,
            );
            d
        })
        .collect();
    let part: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(shard_dirs[0].join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(part["campaign"]["trials_covered"], serde_json::json!([0]));
    // In reverse order, to show that the order of the inputs does not matter.
    let merged_dir = dir.join("merged");
    let merged = experiment::merge::merge(
        &[shard_dirs[1].clone(), shard_dirs[0].clone()],
        &merged_dir,
        Some(&paper()),
    )
    .unwrap();
    assert_eq!(merged.summary_json, whole.summary_json);
    assert_eq!(
        std::fs::read(merged_dir.join("summary.json")).unwrap(),
        std::fs::read(dir.join("whole/summary.json")).unwrap()
    );
    for f in entries_starting(&dir.join("whole/flights"), "hover-") {
        assert_eq!(
            std::fs::read(merged_dir.join("flights").join(&f)).unwrap(),
            std::fs::read(dir.join("whole/flights").join(&f)).unwrap(),
            "{f}"
        );
    }
    let timing: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(merged_dir.join("timing.json")).unwrap())
            .unwrap();
    assert_eq!(timing["flights"].as_array().unwrap().len(), 9);
    // A shard merged with itself overlaps; a shard of another campaign does not belong.
    let err = experiment::merge::merge(
        &[shard_dirs[0].clone(), shard_dirs[0].clone()],
        &dir.join("m2"),
        None,
    )
    .unwrap_err();
    assert!(err.to_string().contains("must not overlap"), "{err}");
    let other = dir.join("other");
    run(
        &CampaignSpec {
            seed: 7,
            shard: Shard { index: 3, count: 3 },
            ..spec.clone()
        },
        &other,
    );
    let err = experiment::merge::merge(&[shard_dirs[0].clone(), other], &dir.join("m3"), None)
        .unwrap_err();
    assert!(
        err.to_string().contains("not shards of one campaign") && err.to_string().contains("seed"),
        "{err}"
    );
    assert!(!dir.join("m2").exists() && !dir.join("m3").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_failure_while_writing_leaves_no_partial_output_and_keeps_the_previous_one() {
    let dir = scratch("atomic");
    let spec = CampaignSpec {
        strategies: vec![StrategyKind::Stsmc],
        ..small_spec(1)
    };
    let shard = dir.join("shard");
    run(&spec, &shard);
    // A previous merge result, then a merge that fails midway on a damaged trace.
    let out = dir.join("merged");
    experiment::merge::merge(std::slice::from_ref(&shard), &out, None).unwrap();
    let before = std::fs::read(out.join("summary.json")).unwrap();
    std::fs::write(shard.join("flights/hover-stsmc-trial0000.csv"), "garbage\n").unwrap();
    let err = experiment::merge::merge(std::slice::from_ref(&shard), &out, None).unwrap_err();
    assert!(
        err.to_string().contains("hover-stsmc-trial0000.csv"),
        "{err}"
    );
    assert_eq!(std::fs::read(out.join("summary.json")).unwrap(), before);
    assert!(
        entries_starting(&dir, ".merged.").is_empty(),
        "temporary directory left behind"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs `octoftc experiment ARGS` in `dir`, asserts it exited with `code` saying `needle` on
/// stderr.
#[track_caller]
fn assert_experiment_refused(dir: &Path, args: &[&str], code: i32, needle: &str) {
    let (got, err) = common::octoftc_in(&[&["experiment"], args].concat(), dir);
    assert_eq!(got, code, "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: {err}");
}

#[test]
fn a_bad_config_is_a_usage_error_that_writes_nothing() {
    let dir = scratch("badconfig");
    std::fs::write(dir.join("bad.toml"), "[airframe]\nmass_kg = -1\n").unwrap();
    let bad = ["--trials", "1", "--config", "bad.toml", "--out", "exp"];
    assert_experiment_refused(&dir, &bad, 2, "bad.toml");
    let missing = ["--config", "missing.toml", "--out", "exp"];
    assert_experiment_refused(&dir, &missing, 2, "missing.toml");
    assert_eq!(entries_starting(&dir, ""), vec!["bad.toml".to_string()]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_endless_or_huge_config_file_is_refused_without_reading_it_all() {
    // `--config /dev/zero` used to read until memory ran out.
    let dir = scratch("hugeconfig");
    let huge = dir.join("huge.toml");
    std::fs::write(&huge, "#".repeat(2 << 20)).unwrap();
    for path in ["/dev/zero", huge.to_str().unwrap()] {
        let args = ["--trials", "1", "--config", path, "--out", "exp"];
        assert_experiment_refused(&dir, &args, 2, "not a configuration file");
    }
    assert!(!dir.join("exp").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unwritable_or_foreign_out_is_refused_before_flying_and_leaves_nothing() {
    let dir = scratch("badout");
    std::fs::write(dir.join("a-file"), "x").unwrap();
    let hover_into = |out| ["--trials", "1", "--scenario", "hover", "--out", out];
    assert_experiment_refused(
        &dir,
        &hover_into("a-file/exp"),
        1,
        "cannot use output directory a-file/exp",
    );
    // A directory that is not ours is never replaced.
    std::fs::create_dir(dir.join("mine")).unwrap();
    std::fs::write(dir.join("mine/thesis.tex"), "precious").unwrap();
    assert_experiment_refused(
        &dir,
        &hover_into("mine"),
        1,
        "not an octoftc experiment output",
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("mine/thesis.tex")).unwrap(),
        "precious"
    );
    let mut left = entries_starting(&dir, "");
    left.sort();
    assert_eq!(left, vec!["a-file".to_string(), "mine".to_string()]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_default_campaign_gives_the_same_summary_json_twice() {
    let dir = scratch("determinism");
    let config = Config::paper();
    let spec = CampaignSpec::paper(&config);
    assert_eq!(spec.flights().len(), 60);
    let started = std::time::Instant::now();
    let a = run(&spec, &dir.join("a"));
    eprintln!("default campaign: {:.1} s", started.elapsed().as_secs_f64());
    let b = run(&spec, &dir.join("b"));
    assert_eq!(a.summary.flights.len(), 60);
    assert_eq!(
        std::fs::read(dir.join("a/summary.json")).unwrap(),
        std::fs::read(dir.join("b/summary.json")).unwrap()
    );
    assert_eq!(a.summary_json, b.summary_json);
    // Four failures each, all flights survive them in our simulation.
    for s in &a.summary.scenarios {
        for g in &s.strategies {
            assert_eq!(g.survived, 10, "{:?} {:?}", s.scenario, g.strategy);
            assert_eq!(g.detection.injected, 40);
        }
    }
    assert_eq!(
        a.summary.campaign.failures[0],
        Failure {
            motor: 6,
            time_s: 18.28,
            failure: octoftc_sim::MotorFailure::Stop.into()
        }
    );
    let _ = std::fs::remove_dir_all(&dir);
}
