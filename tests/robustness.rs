//! The robustness campaign (`octoftc experiment --faults ...`): its options, the failure
//! sequences it draws, how the FDI is scored, its outputs, determinism, shards and merge.

use octoftc::allocation::{Allocator, Vector8};
use octoftc::config::Config;
use octoftc::experiment::robustness::record::{score, FdiOutput, RobustRecord};
use octoftc::experiment::robustness::report::CLASS_TABLE_HEADER;
use octoftc::experiment::robustness::{
    self, merge, sequence, Controllability, FaultSet, RobustKey, RobustSpec, SequenceKind,
};
use octoftc::experiment::Shard;
use octoftc::fdi::{DetectionKind, Evidence, FaultClass, FdiConfig, FdiMode};
use octoftc::flight::{
    fly, DetectionReport, FailureSpec, FlightReport, FlightSpec, HandBack, TelemetryFault,
};
use octoftc::ftc::{HealthAssessor, HealthDecision, StrategyKind};
use octoftc_mission::Scenario;
use octoftc_sim::{MotorFailure, World};
use std::path::{Path, PathBuf};

mod common;

fn scratch(name: &str) -> PathBuf {
    common::scratch("robustness", name)
}

/// Runs the campaign `spec` with the paper's configuration into `out`.
fn run(spec: &RobustSpec, out: &Path) -> robustness::RobustOutcome {
    robustness::run(&Config::paper(), spec, out, &|_| {}).unwrap()
}

/// Runs `spec` as two shards, into `dir`/shard1 and `dir`/shard2; returns their directories.
fn run_in_two_shards(spec: &RobustSpec, dir: &Path) -> Vec<PathBuf> {
    (1..=2)
        .map(|k| {
            let shard = RobustSpec {
                shard: Shard { index: k, count: 2 },
                ..spec.clone()
            };
            let d = dir.join(format!("shard{k}"));
            run(&shard, &d);
            d
        })
        .collect()
}

/// The files of a campaign's output that a rerun or a merge must write byte for byte again.
const OUTPUT_FILES: [&str; 4] = ["summary.json", "flights.jsonl", "flights.csv", "report.md"];

/// Asserts that the campaign outputs `a` and `b` are the same, file by file.
#[track_caller]
fn assert_same_output(a: &Path, b: &Path) {
    for f in OUTPUT_FILES {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f} differs"
        );
    }
}

/// A hover of STSMC in the paper's world with `failures` (no trace).
fn hover_flight(seed: u64, fdi: FdiMode, failures: Vec<FailureSpec>) -> FlightSpec {
    FlightSpec {
        failures,
        ..common::paper_flight(Scenario::Hover, StrategyKind::Stsmc, fdi, seed, "none")
    }
}

/// One strategy, one scenario: a flight per trial and sequence kind.
fn tiny_spec(trials: usize, faults: FaultSet, sequences: Vec<SequenceKind>) -> RobustSpec {
    RobustSpec {
        world: World::Paper,
        faults: vec![faults],
        sequences,
        scenarios: vec![Scenario::Hover],
        strategies: vec![StrategyKind::Stsmc],
        trials,
        seed: 1,
        fdi: FdiMode::Current,
        shard: Shard::default(),
        traces: false,
        trace_every: 10,
        duration_s: 50.0,
    }
}

#[test]
fn bad_robustness_options_are_refused_with_a_clear_message_and_exit_code_2() {
    let dir = scratch("badopts");
    let cases: [(&[&str], &str); 13] = [
        (&["--faults", "wobble"], "unknown fault class 'wobble'"),
        (
            &["--faults", "sensor", "--sequence", "together"],
            "unknown sequence 'together'",
        ),
        (&["--faults", "stop,stop"], "given twice"),
        (
            &["--faults", "stop", "--sequence", "sideways"],
            "unknown sequence 'sideways'",
        ),
        (
            &["--faults", "stop", "--world", "moon"],
            "unknown world 'moon'",
        ),
        (
            &["--faults", "stop", "--trials", "0"],
            "--trials must be at least 1",
        ),
        (&["--sequence", "random"], "give --faults too"),
        (&["--traces"], "give --faults too"),
        (&["--duration", "60"], "give --faults too"),
        (
            &["--faults", "none", "--duration", "5"],
            "--duration must be in [20, 3600] s",
        ),
        // The issue's resource abuse: each a clear refusal, not an abort or a run forever.
        (
            &["--faults", "stop", "--trials", "1000000000000"],
            "--trials must be at most 100000",
        ),
        (
            &["--trials", "1000000000000"],
            "--trials must be at most 100000",
        ),
        (
            &["--faults", "stop", "--jobs", "100000"],
            "--jobs must be at most",
        ),
    ];
    for (args, message) in cases {
        let mut all = vec!["experiment", "--out", "exp"];
        all.extend_from_slice(args);
        let (code, err) = common::octoftc_in(&all, &dir);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(message), "{args:?}: {err}");
    }
    assert!(!dir.join("exp").exists(), "a refused campaign wrote output");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fault_and_sequence_lists_parse_to_the_documented_sets() {
    use FaultSet as F;
    use SequenceKind as S;
    let fault_lists = [
        (
            "all",
            vec![
                F::Stop,
                F::Brake,
                F::Seize,
                F::PropLoss,
                F::Desync,
                F::Partial,
                F::Mixed,
                F::Sensor,
            ],
        ),
        ("sensor,stop", vec![F::Stop, F::Sensor]),
        ("mixed,none", vec![F::None, F::Mixed]),
    ];
    for (list, sets) in fault_lists {
        assert_eq!(FaultSet::parse_list(list).unwrap(), sets, "{list}");
    }
    let sequence_lists = [
        (
            "all",
            vec![S::Paper, S::Random, S::Beyond, S::Simultaneous, S::Overlap],
        ),
        ("overlap,simultaneous", vec![S::Simultaneous, S::Overlap]),
        ("both", vec![S::Paper, S::Random]),
        ("beyond,paper", vec![S::Paper, S::Beyond]),
    ];
    for (list, kinds) in sequence_lists {
        assert_eq!(SequenceKind::parse_list(list).unwrap(), kinds, "{list}");
    }
    assert!(FaultSet::parse_list("all,desync")
        .unwrap_err()
        .contains("given twice"));
    let err = SequenceKind::parse_list("none").unwrap_err();
    assert!(
        err.contains("simultaneous") && err.contains("overlap"),
        "{err}"
    );
    assert!(FaultSet::parse_list("").is_err());
}

fn fresh_decision(config: &Config, motors: &[usize]) -> HealthDecision {
    let a = &config.airframe;
    let assessor = HealthAssessor::new(a, Allocator::new(a, config.allocation.anti_saturation()));
    let eff = Vector8::from_fn(|i, _| if motors.contains(&(i + 1)) { 0.0 } else { 1.0 });
    assessor.assess(&eff).decision()
}

#[test]
fn every_prefix_of_a_random_sequence_is_controllable_and_a_beyond_sequence_ends_outside() {
    let config = Config::paper();
    let table = Controllability::new(&config);
    assert!(table.random_count() > 1, "{}", table.random_count());
    let mut distinct = std::collections::HashSet::new();
    for seed in 1..=60 {
        let seq = table.random_sequence(seed).unwrap();
        assert_eq!(seq.len(), 4);
        distinct.insert(seq.clone());
        for n in 1..=4 {
            assert_eq!(
                fresh_decision(&config, &seq[..n]),
                HealthDecision::Continue,
                "seed {seed}: {:?}",
                &seq[..n]
            );
        }
        let beyond = table.beyond_sequence(seed).unwrap();
        let n = beyond.len();
        for k in 1..n {
            assert_eq!(
                fresh_decision(&config, &beyond[..k]),
                HealthDecision::Continue
            );
        }
        assert_ne!(
            fresh_decision(&config, &beyond),
            HealthDecision::Continue,
            "{beyond:?}"
        );
    }
    assert!(
        distinct.len() > 10,
        "only {} distinct sequences",
        distinct.len()
    );
    // The same seed always draws the same sequence, and the paper's is the configuration's.
    assert_eq!(table.random_sequence(7), table.random_sequence(7));
    assert_eq!(
        table.motors(&config, SequenceKind::Paper, 7).unwrap(),
        vec![6, 2, 4, 8]
    );
}

#[test]
fn mixed_draws_several_classes_and_partial_effectiveness_stays_in_its_range() {
    let mut classes = std::collections::HashSet::new();
    for seed in 1..=40 {
        for i in 0..4 {
            let p = sequence::failure_class(FaultSet::Partial, seed, i);
            let l = p.effectiveness();
            assert!((0.2..=0.7).contains(&l), "{l}");
            let m = sequence::failure_class(FaultSet::Mixed, seed, i);
            if let Some(MotorFailure::Partial { effectiveness }) = m.motor_failure() {
                assert_eq!(effectiveness, l, "mixed and partial share the draw");
            }
            classes.insert(m.name());
        }
    }
    assert_eq!(classes.len(), 5, "{classes:?}");
}

fn detection(motor: usize, at: f64, kind: DetectionKind) -> DetectionReport {
    DetectionReport {
        motor,
        injected_at_s: None,
        detected_at_s: at,
        latency_s: None,
        kind,
        class: FaultClass::RotorStopped,
        effectiveness: 0.0,
        evidence: Evidence::default(),
    }
}

#[test]
fn a_sensor_fault_verdict_on_a_failed_motor_is_a_miss_and_a_verdict_on_a_healthy_one_a_false_alarm()
{
    let failures = [
        FailureSpec::motor(6, 18.0, MotorFailure::PropLoss),
        FailureSpec::motor(2, 25.0, MotorFailure::Stop),
    ];
    let detections = [
        detection(6, 18.3, DetectionKind::CurrentSensorFault),
        detection(2, 25.4, DetectionKind::Failed),
        detection(3, 30.0, DetectionKind::Failed),
        // Before the injection on motor 2: a false alarm, not its detection.
        detection(2, 20.0, DetectionKind::Partial),
    ];
    let fdi = FdiOutput {
        detections: &detections,
        handbacks: &[],
        effectiveness_end: [1.0; 8],
    };
    let (inj, det) = score(&failures, &[], &fdi, &[], 0.5);
    assert_eq!(
        inj[0].latency_s, None,
        "a sensor-fault verdict is no thrust-loss detection"
    );
    assert!((inj[1].latency_s.unwrap() - 0.4).abs() < 1e-9);
    let alarms: Vec<bool> = det.iter().map(|d| d.false_alarm).collect();
    assert_eq!(alarms, vec![false, false, true, true]);
}

#[test]
fn a_flight_with_a_fault_the_fdi_never_saw_counts_as_a_miss() {
    // A propeller at 95 % of its thrust, and the FDI's decisions replaced by none: a miss in a
    // flight that survived, whatever the detector of the day decides.
    let config = Config::paper();
    let failures = vec![FailureSpec::motor(
        6,
        18.28,
        MotorFailure::Partial {
            effectiveness: 0.95,
        },
    )];
    let spec = hover_flight(3, FdiMode::Current, failures.clone());
    let mut flight = fly(&config, &spec).unwrap();
    flight.report.detections.clear();
    let key = RobustKey {
        faults: FaultSet::Partial,
        sequence: SequenceKind::Paper,
        scenario: Scenario::Hover,
        strategy: StrategyKind::Stsmc,
        trial: 2,
    };
    let r = RobustRecord::new(
        key,
        &failures,
        &["continue".into()],
        &flight.report,
        None,
        config.fdi.min_judged_force_n,
    );
    assert!(r.survived);
    assert_eq!(r.missed, 1);
    assert_eq!(r.injections[0].latency_s, None);
    let g = robustness::GroupStats::of(key.group(), &[&r]);
    assert_eq!((g.injected, g.missed, g.missed_in_survived), (1, 1, 1));
    assert!(g.latency_s.median.is_nan());
}

#[test]
fn a_small_campaign_writes_the_per_class_table_and_the_flight_records() {
    let dir = scratch("small");
    let spec = tiny_spec(1, FaultSet::Brake, vec![SequenceKind::Paper]);
    let out = run(&spec, &dir.join("r"));
    assert_eq!(out.flights, 1);
    let report = std::fs::read_to_string(dir.join("r/report.md")).unwrap();
    assert!(report.contains("## Fault class `brake`"), "{report}");
    let header_line = report
        .lines()
        .find(|l| l.starts_with("| sequence"))
        .unwrap();
    let cells: Vec<&str> = header_line
        .trim_matches('|')
        .split('|')
        .map(str::trim)
        .collect();
    assert_eq!(cells, CLASS_TABLE_HEADER.to_vec());
    for column in [
        "survived",
        "FDI median s",
        "FDI p95 s",
        "FDI max s",
        "missed",
        "missed idled",
        "false alarms",
        "healthy declared /1000",
        "handed back",
        "max ex",
        "RMS ez",
        "sat mean s",
        "crashed",
        "landed",
        "descended",
    ] {
        assert!(cells.contains(&column), "no column {column}");
    }
    let row = report.lines().find(|l| l.starts_with("| paper")).unwrap();
    assert!(row.contains("hover") && row.contains("stsmc"), "{row}");
    let g = &out.summary.groups[0];
    assert_eq!((g.flights, g.injected), (1, 4));
    let csv = std::fs::read_to_string(dir.join("r/flights.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2);
    assert!(
        csv.contains("6@18.28:brake 2@25.8:brake 4@32.8:brake 8@40.8:brake"),
        "{csv}"
    );
    assert!(
        !dir.join("r/flights").exists(),
        "traces written without --traces"
    );
    let jsonl = std::fs::read_to_string(dir.join("r/flights.jsonl")).unwrap();
    let back = robustness::output::read_flights_jsonl(&jsonl).unwrap();
    assert_eq!(back.len(), 1);
    assert_eq!(back[0].key.faults, FaultSet::Brake);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fault_free_flights_last_the_duration_asked_for() {
    let dir = scratch("duration");
    let spec = RobustSpec {
        traces: true,
        trace_every: 250,
        duration_s: 60.0,
        ..tiny_spec(1, FaultSet::None, vec![SequenceKind::Paper])
    };
    let out = run(&spec, &dir.join("r"));
    assert_eq!(out.summary.campaign.duration_s, 60.0);
    let report = std::fs::read_to_string(dir.join("r/report.md")).unwrap();
    assert!(report.contains("flights of 60 s"), "{report}");
    let trace_dir = dir.join("r/flights");
    let file = std::fs::read_dir(&trace_dir)
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
    let trace = std::fs::read_to_string(file.path()).unwrap();
    let last_t: f64 = trace
        .lines()
        .last()
        .and_then(|l| l.split(',').next())
        .and_then(|t| t.parse().ok())
        .unwrap();
    assert!(
        (59.0..=60.1).contains(&last_t),
        "last trace row at {last_t} s"
    );
    assert_eq!(out.summary.groups[0].outcomes.survived, 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_same_seed_gives_the_same_summary_json_byte_for_byte() {
    let dir = scratch("determinism");
    let spec = tiny_spec(1, FaultSet::Mixed, vec![SequenceKind::Random]);
    run(&spec, &dir.join("a"));
    run(&spec, &dir.join("b"));
    assert_same_output(&dir.join("a"), &dir.join("b"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn shards_merged_give_the_same_summary_as_a_single_run() {
    let dir = scratch("shards");
    let whole = tiny_spec(2, FaultSet::Seize, vec![SequenceKind::Random]);
    run(&whole, &dir.join("whole"));
    let shards = run_in_two_shards(&whole, &dir);
    for d in &shards {
        assert!(merge::is_robustness_output(d));
    }
    let merged = merge::merge(&shards, &dir.join("merged")).unwrap();
    assert_eq!(merged.flights, 2);
    assert_same_output(&dir.join("whole"), &dir.join("merged"));
    // Shards of different campaigns do not merge.
    let other = RobustSpec {
        faults: vec![FaultSet::Stop],
        shard: Shard { index: 2, count: 2 },
        ..whole.clone()
    };
    run(&other, &dir.join("other"));
    let err = merge::merge(&[shards[0].clone(), dir.join("other")], &dir.join("bad"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("not shards of one campaign") && err.contains("faults"),
        "{err}"
    );
    assert!(!dir.join("bad").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_beyond_sequence_ending_on_a_set_the_policy_lands_on_is_reported_with_how_it_ended() {
    let dir = scratch("beyond");
    let config = Config::paper();
    let table = Controllability::new(&config);
    let seed = (1..200)
        .find(|&s| {
            let seq = table.beyond_sequence(s).unwrap();
            table.decision_of(&seq) == HealthDecision::Land
        })
        .expect("some seed draws a sequence ending on a set to land on");
    let spec = RobustSpec {
        seed,
        ..tiny_spec(1, FaultSet::Stop, vec![SequenceKind::Beyond])
    };
    let out = run(&spec, &dir.join("b"));
    let g = &out.summary.groups[0];
    assert_eq!(g.beyond_flights, 1);
    let o = g.beyond_land;
    assert_eq!(o.survived + o.landed + o.descended + o.crashed + o.lost, 1);
    assert_eq!(g.beyond_uncontrollable, Default::default());
    let report = std::fs::read_to_string(dir.join("b/report.md")).unwrap();
    assert!(
        report.contains("## Sets the health policy does not continue on"),
        "{report}"
    );
    assert!(report.contains(" land |"), "{report}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_sets_that_fail_together_are_every_set_of_two_to_four_health_continues_on() {
    // On the paper's airframe (arms: motors 1-2 front right, 3-4 rear right, 5-6 rear left,
    // 7-8 front left; odd bottom, even top).
    let config = Config::paper();
    let table = Controllability::new(&config);
    assert_eq!(table.simultaneous_counts(), vec![16, 8, 2]);
    for n in 2..=4 {
        for set in table.continue_sets(n) {
            assert_eq!(set.len(), n);
            assert_eq!(
                fresh_decision(&config, set),
                HealthDecision::Continue,
                "{set:?}"
            );
        }
    }
    let has = |set: &[usize]| table.continue_sets(set.len()).iter().any(|s| s == set);
    // The four top and the four bottom motors.
    assert!(has(&[2, 4, 6, 8]) && has(&[1, 3, 5, 7]));
    // Opposite arms, on one level or across levels; adjacent arms on one level.
    for pair in [
        [2, 6],
        [4, 8],
        [1, 5],
        [3, 7],
        [2, 5],
        [1, 6],
        [2, 4],
        [1, 3],
        [6, 8],
        [3, 5],
    ] {
        assert!(has(&pair), "{pair:?}");
    }
    // Adjacent arms across levels (two motors of one spin) leave too little roll or pitch to
    // hold a centre of gravity 1 cm off with margin: Land, never drawn.
    for pair in [
        [1, 4],
        [2, 3],
        [3, 6],
        [4, 5],
        [5, 8],
        [6, 7],
        [1, 8],
        [2, 7],
    ] {
        assert!(!has(&pair), "{pair:?}");
        assert_eq!(fresh_decision(&config, &pair), HealthDecision::Land);
    }
    // Triples: three top or three bottom motors.
    for triple in [
        [2, 4, 6],
        [2, 4, 8],
        [2, 6, 8],
        [4, 6, 8],
        [1, 3, 5],
        [3, 5, 7],
    ] {
        assert!(has(&triple), "{triple:?}");
    }
    // Not Continue, and so never drawn: a coaxial pair (a whole arm: Land), a triple across
    // levels (about 4 % of the yaw authority left: Land), a triple with a coaxial pair (no
    // hover), four across levels.
    for pair in [[1, 2], [3, 4], [5, 6], [7, 8]] {
        assert!(!has(&pair), "{pair:?}");
        assert_eq!(fresh_decision(&config, &pair), HealthDecision::Land);
    }
    assert!(!has(&[2, 4, 5]) && !has(&[1, 2, 4]) && !has(&[2, 4, 5, 7]));
    assert_eq!(fresh_decision(&config, &[2, 4, 5]), HealthDecision::Land);
    assert_eq!(
        fresh_decision(&config, &[1, 2, 4]),
        HealthDecision::Uncontrollable
    );
}

#[test]
fn a_simultaneous_set_is_drawn_per_seed_with_each_size_a_third_of_the_time_all_at_the_first_failure_time(
) {
    let config = Config::paper();
    let table = Controllability::new(&config);
    let mut sizes = [0usize; 5];
    let mut distinct = std::collections::HashSet::new();
    let trials = 300;
    for seed in 1..=trials {
        let set = table.simultaneous_set(seed).unwrap();
        assert_eq!(
            table.simultaneous_set(seed).unwrap(),
            set,
            "same seed, same set"
        );
        assert_eq!(
            fresh_decision(&config, &set),
            HealthDecision::Continue,
            "{set:?}"
        );
        sizes[set.len()] += 1;
        distinct.insert(set.clone());
        let f = sequence::failures(
            &table,
            &config,
            FaultSet::Stop,
            SequenceKind::Simultaneous,
            seed,
        )
        .unwrap();
        assert_eq!(f.iter().map(|f| f.motor).collect::<Vec<_>>(), set);
        assert!(f.iter().all(|f| f.time_s == 18.28), "{f:?}");
        // The whole set is in force at each of its failures.
        let decisions = sequence::set_decisions(&table, &f);
        assert!(decisions.iter().all(|d| d == "continue"), "{decisions:?}");
    }
    assert_eq!(sizes[0] + sizes[1], 0);
    for n in 2..=4 {
        assert!((70..=130).contains(&sizes[n]), "size {n}: {sizes:?}");
    }
    // Both size-4 sets and most pairs come up.
    assert!(distinct.len() > 25, "{}", distinct.len());
}

#[test]
fn an_overlap_sequence_is_four_controllable_failures_each_005_to_1_s_after_the_last() {
    let config = Config::paper();
    let table = Controllability::new(&config);
    let (mut shortest, mut longest) = (f64::INFINITY, 0.0f64);
    let mut differs = 0;
    let draw = |seed| {
        sequence::failures(
            &table,
            &config,
            FaultSet::Brake,
            SequenceKind::Overlap,
            seed,
        )
        .unwrap()
    };
    for seed in 1..=100 {
        let f = draw(seed);
        assert_eq!(f, draw(seed));
        assert_eq!(f.len(), 4);
        assert_eq!(f[0].time_s, 18.28);
        let motors: Vec<usize> = f.iter().map(|f| f.motor).collect();
        for n in 1..=4 {
            assert_eq!(
                fresh_decision(&config, &motors[..n]),
                HealthDecision::Continue
            );
        }
        for w in f.windows(2) {
            let gap = w[1].time_s - w[0].time_s;
            assert!(
                (0.05 - 1e-9..=1.0 + 1e-9).contains(&gap),
                "seed {seed}: {gap}"
            );
            shortest = shortest.min(gap);
            longest = longest.max(gap);
        }
        differs += usize::from(table.random_sequence(seed).unwrap() != motors);
    }
    assert!(shortest < 0.15 && longest > 0.9, "{shortest} {longest}");
    assert!(
        differs > 80,
        "a draw of its own: {differs} of 100 differ from random"
    );
}

#[test]
fn every_fault_class_combines_with_every_sequence_and_sensor_faults_take_no_thrust() {
    let config = Config::paper();
    let table = Controllability::new(&config);
    let mut seen = std::collections::HashSet::new();
    for seed in 1..=40 {
        for faults in FaultSet::ALL {
            for sequence in SequenceKind::ALL {
                let f = sequence::failures(&table, &config, faults, sequence, seed).unwrap();
                assert!(!f.is_empty(), "{faults} {sequence}");
                assert!(
                    f.iter().all(|f| f.loses_thrust() == faults.loses_thrust()),
                    "{faults} {sequence}: {f:?}"
                );
                if faults == FaultSet::Sensor {
                    seen.extend(f.iter().map(|f| f.name()));
                    assert!(f.iter().all(|f| f.effectiveness() == 1.0));
                    // No thrust lost: the health policy continues whatever the motors.
                    let d = sequence::set_decisions(&table, &f);
                    assert!(d.iter().all(|d| d == "continue"), "{d:?}");
                }
            }
        }
    }
    let mut seen: Vec<&str> = seen.into_iter().collect();
    seen.sort();
    assert_eq!(
        seen,
        [
            "current_stuck",
            "current_zero",
            "rpm_stuck",
            "telemetry_lost"
        ]
    );
}

fn decision(motor: usize, at: f64, kind: DetectionKind, class: FaultClass) -> DetectionReport {
    DetectionReport {
        class,
        ..detection(motor, at, kind)
    }
}

fn no_fdi<'a>(detections: &'a [DetectionReport]) -> FdiOutput<'a> {
    FdiOutput {
        detections,
        handbacks: &[],
        effectiveness_end: [1.0; 8],
    }
}

#[test]
fn a_miss_on_a_motor_commanded_below_the_smallest_judged_force_counts_as_idled() {
    let min = FdiConfig::default().min_judged_force_n;
    let failures = [
        FailureSpec::motor(8, 40.8, MotorFailure::Stop),
        FailureSpec::motor(4, 32.8, MotorFailure::PropLoss),
        FailureSpec::motor(2, 25.8, MotorFailure::Brake),
        FailureSpec::telemetry(6, 18.28, TelemetryFault::CurrentZero),
        FailureSpec::motor(7, 60.0, MotorFailure::Stop),
    ];
    // Motor 8 all but idled, 4 asked for hover thrust (both missed), 2 idled but declared,
    // 6 a telemetry fault (nothing to miss), 7 after the flight's end (no command known).
    let forces = [Some(0.2 * min), Some(2.0), Some(0.0), Some(0.0), None];
    let detections = [decision(
        2,
        25.9,
        DetectionKind::Failed,
        FaultClass::RotorStopped,
    )];
    let (inj, _) = score(&failures, &forces, &no_fdi(&detections), &[], min);
    let idled: Vec<bool> = inj.iter().map(|i| i.idled).collect();
    assert_eq!(idled, [true, false, true, false, false]);
    let missed: Vec<bool> = inj.iter().map(|i| i.missed()).collect();
    assert_eq!(missed, [true, true, false, false, true]);
    assert_eq!(inj[0].commanded_force_n, Some(0.2 * min));
    // The threshold is the configuration's, not a constant.
    let (inj, _) = score(&failures, &forces, &no_fdi(&detections), &[], 3.0);
    assert!(inj[1].idled);
}

#[test]
fn a_healthy_motor_declared_is_handed_back_when_the_fdi_gives_it_back_or_ends_with_it_healthy() {
    let failures = [FailureSpec::motor(6, 19.9, MotorFailure::PropLoss)];
    let detections = [
        // Motor 5 blamed for 6's lost propeller, then given back (the partner declared).
        decision(5, 20.0, DetectionKind::Failed, FaultClass::PropLoss),
        decision(6, 20.1, DetectionKind::Failed, FaultClass::PropLoss),
        // Motor 3 declared partial and kept so; motor 7 declared and healthy at the end.
        decision(3, 30.0, DetectionKind::Partial, FaultClass::Partial),
        decision(7, 35.0, DetectionKind::Failed, FaultClass::ThrustLoss),
        // A sensor verdict on a healthy motor: a false alarm, not a healthy motor declared.
        decision(
            8,
            36.0,
            DetectionKind::CurrentSensorFault,
            FaultClass::CurrentSensorFault,
        ),
        // Motor 1 declared, given back before it (a hand-back of an earlier decision).
        decision(1, 40.0, DetectionKind::Failed, FaultClass::RotorStopped),
    ];
    let mut end = [1.0; 8];
    end[0] = 0.0;
    end[2] = 0.6;
    end[4] = 1.0;
    end[5] = 0.0;
    let handbacks = [
        HandBack {
            motor: 5,
            at_s: 20.1,
        },
        HandBack {
            motor: 1,
            at_s: 39.0,
        },
    ];
    let fdi = FdiOutput {
        detections: &detections,
        handbacks: &handbacks,
        effectiveness_end: end,
    };
    let (_, det) = score(&failures, &[Some(2.0)], &fdi, &[], 0.5);
    let flags: Vec<(usize, bool, bool, bool)> = det
        .iter()
        .map(|d| (d.motor, d.false_alarm, d.healthy_declared, d.handed_back))
        .collect();
    assert_eq!(
        flags,
        [
            (5, true, true, true),
            (6, false, false, false),
            (3, true, true, false),
            (7, true, true, true),
            (8, true, false, false),
            (1, true, true, false),
        ]
    );
}

/// A flight report to hang hand-made FDI output on (its own detections replaced).
fn template_report(config: &Config) -> FlightReport {
    fly(config, &hover_flight(1, FdiMode::Paper, Vec::new()))
        .unwrap()
        .report
}

#[test]
fn telemetry_faults_are_scored_by_what_the_fdi_read_and_the_confusion_matrix_counts_first_decisions(
) {
    let config = Config::paper();
    let table = Controllability::new(&config);
    let failures = vec![
        FailureSpec::telemetry(3, 20.0, TelemetryFault::CurrentZero),
        FailureSpec::telemetry(4, 20.0, TelemetryFault::TelemetryLost),
        FailureSpec::telemetry(5, 20.0, TelemetryFault::RpmStuck),
        FailureSpec::telemetry(7, 20.0, TelemetryFault::CurrentStuck),
        FailureSpec::motor(6, 25.0, MotorFailure::Stop),
        FailureSpec::motor(2, 26.0, MotorFailure::PropLoss),
    ];
    let mut report = template_report(&config);
    report.detections = vec![
        decision(
            3,
            20.3,
            DetectionKind::CurrentSensorFault,
            FaultClass::CurrentSensorFault,
        ),
        // Read first as a thrust loss (a reconfiguration), later as lost telemetry.
        decision(4, 20.2, DetectionKind::Failed, FaultClass::ThrustLoss),
        decision(
            4,
            20.5,
            DetectionKind::TelemetryLost,
            FaultClass::TelemetryLost,
        ),
        decision(
            7,
            21.0,
            DetectionKind::RpmSensorFault,
            FaultClass::RpmSensorFault,
        ),
        decision(6, 25.2, DetectionKind::Failed, FaultClass::RotorStopped),
        // A lost propeller taken for a stopped rotor.
        decision(2, 26.1, DetectionKind::Failed, FaultClass::RotorStopped),
    ];
    report.handbacks.clear();
    report.fdi_effectiveness_end = [1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0];
    let key = RobustKey {
        faults: FaultSet::Sensor,
        sequence: SequenceKind::Simultaneous,
        scenario: Scenario::Hover,
        strategy: StrategyKind::Stsmc,
        trial: 0,
    };
    let decisions = sequence::set_decisions(&table, &failures);
    let r = RobustRecord::new(key, &failures, &decisions, &report, None, 0.5);
    let read: Vec<bool> = r.injections.iter().map(|i| i.read_as_sensor).collect();
    assert_eq!(read, [true, true, false, true, false, false]);
    let decided: Vec<&str> = r.injections.iter().map(|i| i.decided_class()).collect();
    assert_eq!(
        decided,
        [
            "current_sensor_fault",
            "thrust_loss",
            "none",
            "rpm_sensor_fault",
            "rotor_stopped",
            "rotor_stopped"
        ]
    );
    assert!(r.injections[..4]
        .iter()
        .all(|i| i.latency_s.is_none() && !i.missed()));
    assert_eq!((r.missed, r.healthy_declared, r.false_alarms), (0, 0, 0));
    assert!(r.reconfigured);
    let g = robustness::GroupStats::of(key.group(), &[&r]);
    assert_eq!((g.injected, g.thrust_losses, g.missed), (6, 2, 0));
    assert_eq!(
        (g.sensor_faults, g.sensor_read, g.flights_reconfigured),
        (4, 3, 1)
    );
    assert_eq!(g.by_set_size.len(), 1, "a simultaneous group: its set size");
    assert_eq!((g.by_set_size[0].size, g.by_set_size[0].flights), (6, 1));
    let row = |class: &str| g.confusion.iter().find(|c| c.class == class).unwrap();
    assert_eq!(row("current_zero").decided.current_sensor_fault, 1);
    assert_eq!(row("telemetry_lost").decided.thrust_loss, 1);
    assert_eq!(row("rpm_stuck").decided.none, 1);
    assert_eq!(row("current_stuck").decided.rpm_sensor_fault, 1);
    assert_eq!(row("stop").decided.rotor_stopped, 1);
    assert_eq!(row("prop_loss").decided.rotor_stopped, 1);
    assert_eq!(g.confusion.len(), 6, "rows of the classes injected only");
    // The campaign's matrix has a row for every true class, in a fixed order, and the report
    // shows the injected ones.
    let info = robustness::info(
        &config,
        &tiny_spec(1, FaultSet::Sensor, vec![SequenceKind::Simultaneous]),
        &table,
    );
    let summary = robustness::RobustSummary::build(info, std::slice::from_ref(&r));
    let classes: Vec<&str> = summary.confusion.iter().map(|c| c.class.as_str()).collect();
    assert_eq!(classes, robustness::summary::TRUE_CLASSES);
    let report_md = robustness::report::report(&summary);
    assert!(
        report_md.contains("## What the FDI first decided"),
        "{report_md}"
    );
    let cells = |first: &str| -> Option<Vec<String>> {
        report_md.lines().find_map(|l| {
            let c: Vec<String> = l
                .trim_matches('|')
                .split('|')
                .map(|x| x.trim().to_string())
                .collect();
            (c.first().map(String::as_str) == Some(first) && c.len() == 10).then_some(c)
        })
    };
    assert_eq!(
        cells("telemetry_lost").unwrap(),
        [
            "telemetry_lost",
            "1",
            "0",
            "0",
            "1",
            "0",
            "0",
            "0",
            "0",
            "0"
        ]
    );
    assert_eq!(
        cells("true class").unwrap()[2..],
        robustness::summary::DECIDED_CLASSES
    );
    assert!(
        cells("brake").is_none(),
        "only the classes injected: {report_md}"
    );
}

#[test]
fn shards_of_simultaneous_and_overlap_sensor_and_stop_flights_merge_to_the_single_run() {
    let dir = scratch("shards-new");
    let whole = RobustSpec {
        faults: vec![FaultSet::Stop, FaultSet::Sensor],
        fdi: FdiMode::Paper,
        ..tiny_spec(
            2,
            FaultSet::Stop,
            vec![SequenceKind::Simultaneous, SequenceKind::Overlap],
        )
    };
    let one = run(&whole, &dir.join("whole"));
    assert_eq!(one.flights, 8);
    let shards = run_in_two_shards(&whole, &dir);
    let merged = merge::merge(&shards, &dir.join("merged")).unwrap();
    assert_eq!(merged.flights, 8);
    assert_same_output(&dir.join("whole"), &dir.join("merged"));
    // What holds whatever the detector decides: the structure and the counts of injections.
    let s = &merged.summary;
    assert_eq!(s.campaign.simultaneous_sets, vec![16, 8, 2]);
    assert_eq!(s.campaign.overlap_gap_s, [0.05, 1.0]);
    for g in &s.groups {
        let sim = g.key.sequence == SequenceKind::Simultaneous;
        assert_eq!(g.flights, 2);
        assert_eq!(!g.by_set_size.is_empty(), sim, "{:?}", g.key);
        if sim {
            assert_eq!(g.by_set_size.iter().map(|z| z.flights).sum::<usize>(), 2);
            assert!(g.by_set_size.iter().all(|z| (2..=4).contains(&z.size)));
        } else {
            assert_eq!(g.injected, 8, "overlap: four failures a flight");
        }
        let sensor = g.key.faults == FaultSet::Sensor;
        assert_eq!(g.sensor_faults == g.injected, sensor);
        assert_eq!(g.thrust_losses == g.injected, !sensor);
        let rows: usize = g.confusion.iter().map(|c| c.injections).sum();
        assert_eq!(rows, g.injected);
    }
    assert_eq!(s.by_class_sequence.len(), 4);
    let total: usize = s.confusion.iter().map(|c| c.injections).sum();
    assert_eq!(total, s.groups.iter().map(|g| g.injected).sum::<usize>());
    let report = &merged.report;
    for section in [
        "## Fault class `sensor`",
        "## Simultaneous failures by set size",
        "## Largest heading error per fault class and sequence",
        "## What the FDI first decided",
        "| read as sensor |",
    ] {
        assert!(report.contains(section), "{section}: {report}");
    }
    let jsonl = std::fs::read_to_string(dir.join("merged/flights.jsonl")).unwrap();
    for r in robustness::output::read_flights_jsonl(&jsonl).unwrap() {
        if r.key.sequence == SequenceKind::Simultaneous {
            assert!(r.injections.iter().all(|i| i.injected_at_s == 18.28));
        }
        // The paper's FDI declares thrust losses only: nothing on a telemetry fault.
        if r.key.faults == FaultSet::Sensor {
            assert!(r.detections.is_empty(), "{}: {:?}", r.key, r.detections);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
