//! Configuration, commands and the clock.

mod common;

use common::{all, hovering_at};
use octoftc_hal::{Airframe, Error, ErrorKind, MotorCommand, MotorOutputs};
use octoftc_sim::{SimConfig, SimConfigError, SimError, Simulator};

fn field_of(err: SimConfigError) -> String {
    match err {
        SimConfigError::Invalid { field, .. } => field,
        other => panic!("unexpected {other}"),
    }
}

#[test]
fn config_validation_names_the_bad_field() {
    type Breaker = fn(&mut SimConfig);
    let cases: [(&str, Breaker); 8] = [
        ("sim.physics_rate_hz", |c| c.physics_rate_hz = 0.0),
        ("sim.mocap.rate_hz", |c| c.mocap.rate_hz = 2000.0),
        ("sim.mocap.latency_s", |c| c.mocap.latency_s = -0.01),
        ("sim.imu.gyro_noise_std_rad_s", |c| {
            c.imu.gyro_noise_std_rad_s = f64::NAN
        }),
        ("sim.esc.current_time_constant_s", |c| {
            c.esc.current_time_constant_s = 0.0
        }),
        ("sim.aero.wind_mean_m_s[1]", |c| {
            c.aero.wind_mean_m_s[1] = f64::INFINITY
        }),
        ("sim.aero.gust_time_constant_s", |c| {
            c.aero.gust_time_constant_s = -2.0
        }),
        ("sim.ground.crash_tilt_deg", |c| {
            c.ground.crash_tilt_deg = 200.0
        }),
    ];
    for (field, break_it) in cases {
        let mut c = SimConfig::default();
        break_it(&mut c);
        let err = c.validate().unwrap_err();
        assert!(err.to_string().starts_with(field), "{err}");
        assert_eq!(field_of(err), field);
        let err = Simulator::new(Airframe::paper(), c, 0).unwrap_err();
        assert!(err.to_string().starts_with(field), "{err}");
    }
}

fn err_text(toml: &str) -> String {
    SimConfig::from_toml_str(toml).unwrap_err().to_string()
}

#[test]
fn an_unknown_config_field_is_refused_by_name() {
    let err = SimConfig::from_toml_str("[imu]\nrate_hzz = 100.0\n").unwrap_err();
    assert_eq!(field_of(err), "sim.imu.rate_hzz");
    let err = SimConfig::from_toml_str("physics_rate = 100.0\n").unwrap_err();
    assert_eq!(field_of(err), "sim.physics_rate");
    let err = SimConfig::from_toml_str("[aero]\ngust_std_m_s = \"x\"\n").unwrap_err();
    assert_eq!(field_of(err), "sim.aero.gust_std_m_s");
    assert!(err_text("[aero]\ngust_std_m_s = \"x\"\n").contains("expected f64"));
    let err = SimConfig::from_toml_str("[wind]\nmean = 1.0\n").unwrap_err();
    assert!(err.to_string().contains("wind"), "{err}");
}

#[test]
fn a_partial_config_keeps_the_other_defaults_and_round_trips() {
    let c =
        SimConfig::from_toml_str("physics_rate_hz = 2000.0\n[aero]\ngust_std_m_s = 0.3\n").unwrap();
    assert_eq!(c.physics_rate_hz, 2000.0);
    assert_eq!(c.aero.gust_std_m_s, 0.3);
    assert_eq!(c.imu, SimConfig::default().imu);
    let text = toml::to_string(&c).unwrap();
    assert_eq!(SimConfig::from_toml_str(&text).unwrap(), c);
}

#[test]
fn an_invalid_airframe_is_refused_by_name() {
    let a = Airframe {
        mass_kg: -1.0,
        ..Airframe::paper()
    };
    let err = Simulator::new(a, SimConfig::default(), 0).unwrap_err();
    assert!(err.to_string().contains("airframe.mass_kg"), "{err}");
}

#[test]
fn a_nan_or_negative_command_is_refused_and_the_previous_command_stays() {
    let mut sim = hovering_at(10.0);
    let before = *sim.command();
    for bad in [f64::NAN, -1.0, f64::INFINITY] {
        let mut cmd = before;
        cmd.speed_rad_s[2] = bad;
        let err = sim.set_speeds(&cmd).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::InvalidValue);
        assert!(
            matches!(err, SimError::InvalidCommand { motor: 3, .. }),
            "{err}"
        );
        assert_eq!(sim.command(), &before);
    }
    sim.step_to(0.5);
    assert!(
        (sim.truth().position_m[2] - 10.0).abs() < 1e-6,
        "still hovering"
    );
}

#[test]
fn commands_above_the_largest_speed_are_clamped_by_the_motors() {
    let mut sim = hovering_at(10.0);
    sim.set_command(&all(1e5)).unwrap();
    sim.step_to(0.5);
    let wmax = Airframe::paper().max_motor_speed_rad_s();
    for w in sim.truth().motor_speed_rad_s {
        assert!(w <= wmax && w > 0.99 * wmax, "{w}");
    }
}

#[test]
fn step_to_takes_whole_steps_and_its_clock_does_not_drift() {
    let mut sim = Simulator::new(Airframe::paper(), SimConfig::default(), 0).unwrap();
    sim.step_to(0.0);
    assert_eq!(sim.step_count(), 0);
    sim.step_to(0.0005);
    assert_eq!(
        sim.step_count(),
        1,
        "to the first step at or after the target"
    );
    sim.step_to(0.3);
    assert_eq!(sim.step_count(), 300);
    assert_eq!(sim.time_s(), 0.3);
    // A caller adding 0.01 s ten thousand times drifts; the simulator's clock does not.
    let mut t = 0.3;
    for _ in 0..10_000 {
        t += 0.01;
        sim.step_to(t);
    }
    assert_eq!(sim.step_count(), 100_300);
    assert_eq!(sim.time_s(), 100.3);
    sim.step_to(50.0);
    assert_eq!(sim.step_count(), 100_300, "never backwards");
}

#[test]
fn motor_command_is_held_between_steps() {
    let mut sim = Simulator::new(Airframe::paper(), SimConfig::noiseless(), 0).unwrap();
    sim.set_command(&MotorCommand {
        speed_rad_s: [100.0; 8],
    })
    .unwrap();
    sim.step_to(0.5);
    assert!(sim
        .truth()
        .motor_speed_rad_s
        .iter()
        .all(|w| (w - 100.0).abs() < 1e-3));
}

#[test]
fn failure_events_read_from_toml_and_refuse_unknown_fields() {
    use octoftc_sim::{FailureEvent, Fault, MotorFailure};
    let e: FailureEvent = toml::from_str(
        "time_s = 18.28\nfault = { kind = \"motor_failure\", motor = 6, failure = { class = \"seize\" } }\n",
    )
    .unwrap();
    assert_eq!(
        e,
        FailureEvent {
            time_s: 18.28,
            fault: Fault::MotorFailure {
                motor: 6,
                failure: MotorFailure::Seize
            }
        }
    );
    let e: FailureEvent =
        toml::from_str("time_s = 1.0\nfault = { kind = \"position_dropout\", duration_s = 0.5 }\n")
            .unwrap();
    assert_eq!(e.fault, Fault::PositionDropout { duration_s: 0.5 });
    let bad = toml::from_str::<FailureEvent>(
        "time_s = 1.0\nfault = { kind = \"motor_failure\", motor = 6, failure = { class = \"partial\", effectivness = 0.5 } }\n",
    );
    assert!(bad.is_err());
    let bad = toml::from_str::<FailureEvent>(
        "time_s = 1.0\nfault = { kind = \"motor_restore\", motor = 6, extra = 1 }\n",
    );
    assert!(bad.is_err(), "{bad:?}");
}
