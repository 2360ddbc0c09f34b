//! The `octoftc simulate` command as a user runs it.

mod common;

use common::{octoftc, stderr};

/// Runs `octoftc ARGS` (with `--json` among them), asserts it succeeded and returns the one
/// JSON object it printed.
#[track_caller]
fn json_report(args: &[&str]) -> serde_json::Value {
    let out = octoftc(args);
    assert!(out.status.success(), "{}", stderr(&out));
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

/// The JSON report of `octoftc simulate --fdi paper --failures FAILURES`.
#[track_caller]
fn paper_fdi_report(failures: &str) -> serde_json::Value {
    json_report(&[
        "simulate",
        "--fdi",
        "paper",
        "--failures",
        failures,
        "--json",
    ])
}

/// Runs `octoftc ARGS`, asserts it exited with code 2 (a usage error) saying `needle`, and
/// returns what it said.
#[track_caller]
fn usage_error(args: &[&str], needle: &str) -> String {
    let out = octoftc(args);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: {err}");
    err
}

#[test]
fn simulate_json_reports_the_documented_fields() {
    let v = json_report(&[
        "simulate",
        "--scenario",
        "square",
        "--strategy",
        "multiplexing",
        "--seed",
        "3",
        "--fdi",
        "paper",
        "--json",
    ]);
    assert_eq!(v["strategy"], "multiplexing");
    assert_eq!(v["scenario"], "square");
    assert_eq!(v["seed"], 3);
    assert_eq!(v["survived"], true);
    assert_eq!(v["outcome"], "survived");
    assert_eq!(v["world"], "paper");
    for axis in ["ex", "ey", "ez"] {
        assert!(v["rms"][axis].as_f64().unwrap() >= 0.0);
        assert!(v["max"][axis].as_f64().unwrap() >= v["rms"][axis].as_f64().unwrap());
    }
    assert!(v["min_altitude_m"].as_f64().unwrap() > 0.5);
    assert!(v["saturated_steps"].as_u64().is_some());
    let d = v["detections"].as_array().unwrap();
    assert_eq!(d.len(), 4);
    for (det, (m, t)) in d.iter().zip([(6, 18.28), (2, 25.8), (4, 32.8), (8, 40.8)]) {
        assert_eq!(det["motor"], m);
        assert!(det["class"].is_string(), "{det}");
        assert_eq!(det["injected_at_s"].as_f64().unwrap(), t);
        let at = det["detected_at_s"].as_f64().unwrap();
        assert!(
            (at - t - 0.5).abs() < 0.005,
            "paper FDI decides 0.5 s later: {at}"
        );
    }
}

#[test]
fn simulate_prints_a_short_summary_without_json() {
    let out = octoftc(&["simulate", "--failures", "6@18.28"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("survived") && text.contains("motor 6"),
        "{text}"
    );
}

#[test]
fn a_bad_config_file_exits_2_naming_the_field() {
    let dir = common::scratch("cli", "config");
    let path = dir.join("bad.toml");
    let refused = |config: &std::path::Path, needle| {
        usage_error(&["simulate", "--config", config.to_str().unwrap()], needle)
    };
    std::fs::write(&path, "[gains]\nepsilon = nan\n").unwrap();
    refused(&path, "gains.epsilon");
    std::fs::write(&path, "[airframe]\nmass = 2\n").unwrap();
    refused(&path, "mass");
    refused(&dir.join("missing.toml"), "missing.toml");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_arguments_exit_2_with_a_clear_message() {
    for (args, needle) in [
        (&["simulate", "--strategy", "pid"][..], "pid"),
        (&["simulate", "--scenario", "circle"][..], "circle"),
        (&["simulate", "--fdi", "oracle"][..], "oracle"),
        (&["simulate", "--failures", "9@10"][..], "9@10"),
        (&["simulate", "--world", "mars"][..], "mars"),
    ] {
        usage_error(args, needle);
    }
}

#[test]
fn the_papers_setup_file_is_a_valid_config() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/reference/paper-setup.toml");
    json_report(&["simulate", "--config", path, "--failures", "none", "--json"]);
}

#[test]
fn the_world_is_chosen_on_the_command_line_and_a_config_file_applies_on_top_of_it() {
    let dir = common::scratch("cli", "world");
    let path = dir.join("imu.toml");
    let realistic = [
        "simulate",
        "--world",
        "realistic",
        "--config",
        path.to_str().unwrap(),
    ];
    std::fs::write(&path, "[sim.imu]\nrate_hz = 400.0\n").unwrap();
    let v = json_report(&[&realistic[..], &["--failures", "none", "--json"]].concat());
    assert_eq!(v["world"], "realistic");
    std::fs::write(&path, "[sim.imu]\nrate = 400.0\n").unwrap();
    usage_error(&realistic, "rate");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_arm_loss_is_reported_landed() {
    let v = json_report(&["simulate", "--failures", "2@20,1@20.5", "--json"]);
    assert_eq!(v["outcome"], "landed");
    assert_eq!(v["failsafe"], "land");
    assert_eq!(v["survived"], false);
}

#[test]
fn telemetry_faults_parse_to_the_simulators_sensor_faults_and_keep_the_motors_thrust() {
    use octoftc::flight::{parse_failures, InjectedFault, TelemetryFault};
    use octoftc_sim::{Fault, MotorFailure};
    let c = octoftc::config::Config::paper();
    let f = parse_failures(
        "3@20:current_zero,5@21:current_stuck,2@22:RPM_STUCK,7@23:telemetry_lost,6@30:desync,4@31:0.4,8@32",
        &c,
    )
    .unwrap();
    let faults: Vec<Fault> = f.iter().map(|f| f.fault()).collect();
    assert_eq!(
        faults,
        [
            Fault::CurrentSensorZero { motor: 3 },
            Fault::CurrentSensorStuck { motor: 5 },
            Fault::RpmSensorStuck { motor: 2 },
            Fault::EscTelemetryLost { motor: 7 },
            Fault::MotorFailure {
                motor: 6,
                failure: MotorFailure::Desync
            },
            Fault::MotorFailure {
                motor: 4,
                failure: MotorFailure::Partial { effectiveness: 0.4 }
            },
            Fault::MotorFailure {
                motor: 8,
                failure: MotorFailure::Stop
            },
        ]
    );
    let names: Vec<&str> = f.iter().map(|f| f.name()).collect();
    assert_eq!(
        names,
        [
            "current_zero",
            "current_stuck",
            "rpm_stuck",
            "telemetry_lost",
            "desync",
            "partial",
            "stop"
        ]
    );
    let effectiveness: Vec<f64> = f.iter().map(|f| f.effectiveness()).collect();
    assert_eq!(effectiveness, [1.0, 1.0, 1.0, 1.0, 0.0, 0.4, 0.0]);
    let thrust: Vec<bool> = f.iter().map(|f| f.loses_thrust()).collect();
    assert_eq!(thrust, [false, false, false, false, true, true, true]);
    assert_eq!(
        f[0].failure,
        InjectedFault::Telemetry(TelemetryFault::CurrentZero)
    );
    // In JSON a telemetry fault is its class, a motor failure reads as it always did.
    assert_eq!(
        serde_json::to_string(&f[0].failure).unwrap(),
        r#"{"class":"current_zero"}"#
    );
    assert_eq!(
        serde_json::to_string(&f[5].failure).unwrap(),
        r#"{"class":"partial","effectiveness":0.4}"#
    );
    for x in &f {
        let back: InjectedFault =
            serde_json::from_str(&serde_json::to_string(&x.failure).unwrap()).unwrap();
        assert_eq!(back, x.failure);
    }
}

#[test]
fn an_unknown_failure_class_is_refused_listing_every_class_with_exit_code_2() {
    let args = ["simulate", "--failures", "3@20:current_low"];
    let err = usage_error(&args, "3@20:current_low");
    for class in [
        "stop",
        "brake",
        "seize",
        "prop_loss",
        "desync",
        "current_zero",
        "current_stuck",
        "rpm_stuck",
        "telemetry_lost",
        "(0, 1)",
    ] {
        assert!(err.contains(class), "{class} not listed: {err}");
    }
}

#[test]
fn the_papers_fdi_declares_the_thrust_loss_and_not_the_telemetry_fault() {
    let v = paper_fdi_report("3@20:current_zero,6@25");
    let d = v["detections"].as_array().unwrap();
    assert_eq!(d.len(), 1, "{d:?}");
    assert_eq!(d[0]["motor"], 6);
    assert!((d[0]["detected_at_s"].as_f64().unwrap() - 25.5).abs() < 0.005);
    assert_eq!(v["survived"], true);
}

#[test]
fn the_json_report_gives_each_injected_motors_command_when_its_failure_came() {
    let v = paper_fdi_report("6@18.28,3@20:rpm_stuck");
    let inj = v["injections"].as_array().unwrap();
    assert_eq!(inj.len(), 2);
    assert_eq!(
        (inj[0]["motor"].clone(), inj[0]["class"].clone()),
        (6.into(), "stop".into())
    );
    assert_eq!(inj[1]["class"], "rpm_stuck");
    assert_eq!(inj[1]["effectiveness"], 1.0);
    let kf = octoftc::config::Config::paper().airframe.thrust_coeff;
    for i in &inj[..2] {
        let w = i["commanded_rad_s"].as_f64().unwrap();
        let f = i["commanded_force_n"].as_f64().unwrap();
        assert!((f - kf * w * w).abs() < 1e-9, "{i}");
        // Hovering on eight motors: each carries about an eighth of the weight.
        assert!((1.0..4.0).contains(&f), "{i}");
    }
    // A failure after the flight's end is refused now (see
    // a_motor_listed_twice_or_a_failure_after_the_flight_exits_2_naming_the_entry).
    let end = v["fdi_effectiveness_end"].as_array().unwrap();
    assert_eq!(end.len(), 8);
    assert_eq!(end[5], 0.0, "motor 6 declared failed");
    assert_eq!(end[2], 1.0, "a telemetry fault takes no thrust");
    assert!(v["handbacks"].as_array().unwrap().is_empty());
}

#[test]
fn a_motor_listed_twice_or_a_failure_after_the_flight_exits_2_naming_the_entry() {
    // Three stops of one motor would fly one failure: refused, both entries named.
    let e = usage_error(
        &["simulate", "--failures", "3@10,3@10,3@10"],
        "motor 3 is listed twice",
    );
    assert!(e.contains("'3@10:stop'"), "{e}");
    // A stop then a later partial loss of the same motor: refused too (only a partial loss
    // may come first).
    usage_error(
        &["simulate", "--failures", "3@10,3@20:0.5"],
        "motor 3 is listed twice",
    );
    // Two partial losses at one instant: refused (the second must come later).
    usage_error(
        &["simulate", "--failures", "3@10:0.5,3@10:0.3"],
        "motor 3 is listed twice",
    );
    // The hover scenario lasts 50 s: a failure at or after it is never injected.
    let e = usage_error(&["simulate", "--failures", "6@18.28,2@60"], "'2@60'");
    assert!(e.contains("after the flight's end at 50 s"), "{e}");
    usage_error(&["simulate", "--failures", "2@50"], "'2@50'");
    // An absurd time, whatever the flight: refused with the bound.
    let e = usage_error(&["simulate", "--failures", "3@1e308"], "'3@1e308'");
    assert!(e.contains("[0, 1e6]"), "{e}");
    usage_error(&["simulate", "--failures", "3@inf"], "'3@inf'");
}

#[test]
fn a_partial_loss_then_a_later_failure_of_the_same_motor_flies_both() {
    let v = paper_fdi_report("3@20:0.5,3@30");
    let inj = v["injections"].as_array().unwrap();
    assert_eq!(inj.len(), 2, "{inj:?}");
    assert_eq!(inj[0]["class"], "partial");
    assert_eq!(inj[1]["class"], "stop");
    assert!(inj.iter().all(|i| i["motor"] == 3), "{inj:?}");
}
