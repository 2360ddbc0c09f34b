use super::own_commands::motor_test_command;
use super::*;
use crate::config::Config;
use crate::fdi::FdiMode;
use crate::ftc::StrategyKind;
use octoftc_mission::{MissionItem, DEFAULT_ACCEPTANCE_RADIUS_M};
use octoftc_sim::Simulator;

fn vehicle(strategy: StrategyKind) -> (Vehicle<Simulator>, VehicleLinks) {
    let config = Config::paper();
    let sim = Simulator::new(config.airframe.clone(), config.sim.clone(), 3).unwrap();
    let controller = FlightController::new(&config, strategy, FdiMode::default(), Vec::new());
    let (ch, links) = channels(Vehicle::<Simulator>::initial_telemetry(&controller));
    let period = controller.period_s() * 1e6;
    (
        Vehicle::new(sim, controller, VehicleSettings::default(), ch, period),
        links,
    )
}

fn send(v: &mut Vehicle<Simulator>, links: &VehicleLinks, c: Command) -> Reply {
    let (req, mut rx) = Request::new(c);
    links.requests.try_send(req).unwrap();
    v.step();
    rx.try_recv().unwrap()
}

/// Sends `c` and asserts that the vehicle accepted it.
#[track_caller]
fn accept(v: &mut Vehicle<Simulator>, links: &VehicleLinks, c: Command) {
    assert_eq!(send(v, links, c), Reply::Accepted);
}

/// Arms (not forced) and asserts that the vehicle accepted it.
#[track_caller]
fn arm(v: &mut Vehicle<Simulator>, links: &VehicleLinks) {
    accept(v, links, Command::Arm { force: false });
}

/// Runs `n` control steps.
fn steps(v: &mut Vehicle<Simulator>, n: usize) {
    for _ in 0..n {
        v.step();
    }
}

/// Steps until the vehicle time reaches `t_s`.
fn step_until(v: &mut Vehicle<Simulator>, t_s: f64) {
    while v.time_s() < t_s {
        v.step();
    }
}

/// Steps for `duration_s` of vehicle time.
fn step_for(v: &mut Vehicle<Simulator>, duration_s: f64) {
    let until = v.time_s() + duration_s;
    step_until(v, until);
}

/// Gives `v` a reboot that powers on the simulator of [`vehicle`] afresh; returns the
/// configuration it was built with.
fn rebootable(v: &mut Vehicle<Simulator>) -> Config {
    let config = Config::paper();
    let power_on = Simulator::new(config.airframe.clone(), config.sim.clone(), 3).unwrap();
    v.set_reboot_hal(move || power_on.clone());
    config
}

/// Fails `motors` outright (no thrust left).
fn motor_off(motors: Motors) -> Command {
    Command::InjectMotorFailure {
        motors,
        effectiveness: 0.0,
    }
}

/// STSMC armed, taken off to `altitude_m` (None: the takeoff altitude) and hovering until 12 s.
fn hovering_vehicle(altitude_m: Option<f64>) -> (Vehicle<Simulator>, VehicleLinks) {
    let (mut v, links) = vehicle(StrategyKind::Stsmc);
    steps(&mut v, 100);
    arm(&mut v, &links);
    accept(&mut v, &links, Command::Takeoff { altitude_m });
    step_until(&mut v, 12.0);
    (v, links)
}

fn wp(p: [f64; 3]) -> MissionItem {
    MissionItem::Waypoint {
        position_m: p,
        hold_s: 0.5,
        acceptance_radius_m: DEFAULT_ACCEPTANCE_RADIUS_M,
        yaw_rad: None,
    }
}

/// Distance from the square's outline A(0,0) B(2,0) C(2,2) D(0,2) in the horizontal plane.
fn off_square(p: [f64; 3]) -> f64 {
    let edges = [
        ([0.0, 0.0], [2.0, 0.0]),
        ([2.0, 0.0], [2.0, 2.0]),
        ([2.0, 2.0], [0.0, 2.0]),
        ([0.0, 2.0], [0.0, 0.0]),
    ];
    edges
        .iter()
        .map(|(a, b)| {
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let s =
                (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
            (p[0] - a[0] - s * dx).hypot(p[1] - a[1] - s * dy)
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn square_mission_with_four_top_motor_failures_finishes_and_disarms() {
    let (mut v, mut links) = vehicle(StrategyKind::Stsmc);
    steps(&mut v, 100);
    let items = vec![
        MissionItem::Takeoff { altitude_m: 1.0 },
        wp([0.0, 0.0, 1.0]),
        wp([2.0, 0.0, 1.0]),
        wp([2.0, 2.0, 1.0]),
        wp([0.0, 2.0, 1.0]),
        wp([0.0, 0.0, 1.0]),
        MissionItem::ReturnToLaunch,
    ];
    accept(&mut v, &links, Command::SetMission(items));
    arm(&mut v, &links);
    accept(&mut v, &links, Command::SetMode(FlightMode::Mission));
    let failures = [(18.28, 6), (25.8, 2), (32.8, 4), (40.8, 8)];
    let mut worst: f64 = 0.0;
    let mut reached = Vec::new();
    let mut texts = Vec::new();
    while v.time_s() < 120.0 {
        let t = v.time_s();
        if let Some(&(_, m)) = failures.iter().find(|(ft, _)| (t - ft).abs() < 0.5 * v.dt) {
            accept(&mut v, &links, motor_off(Motors::One(m)));
        } else {
            v.step();
        }
        let tel = *v.telemetry();
        let truth = *v.hal().truth();
        if (1..=4).contains(&tel.mission_seq)
            && tel.mission_state == crate::runtime::MissionState::Active
            && truth.position_m[2] > 0.8
        {
            worst = worst.max(off_square(truth.position_m));
        }
        while let Ok(e) = links.events.try_recv() {
            match e {
                Event::ItemReached(s) => reached.push(s),
                Event::Text(_, s) => texts.push(s),
                _ => {}
            }
        }
        if !tel.armed && tel.mission_state == crate::runtime::MissionState::Complete {
            break;
        }
    }
    let tel = *v.telemetry();
    assert!(!v.hal().crashed());
    assert_eq!(
        tel.mission_state,
        crate::runtime::MissionState::Complete,
        "{texts:#?}"
    );
    assert!(!tel.armed, "{texts:#?}");
    assert_eq!(reached, [0, 1, 2, 3, 4, 5]);
    assert_eq!(
        tel.motor_failed.iter().filter(|f| **f).count(),
        4,
        "{texts:#?}"
    );
    assert!(
        texts
            .iter()
            .any(|t| t == "motor 6 failed, reconfigured: STSMC, 7 motors left"),
        "{texts:#?}"
    );
    assert!(worst < 0.5, "strayed {worst} m from the square");
    eprintln!("worst distance from the square: {worst:.3} m; {texts:#?}");
}

#[test]
fn the_strategy_changes_in_flight_and_the_vehicle_keeps_its_altitude() {
    let (mut v, links) = hovering_vehicle(Some(1.0));
    accept(&mut v, &links, motor_off(Motors::One(6)));
    step_until(&mut v, 15.0);
    let c = Config::paper();
    for kind in [
        StrategyKind::Multiplexing,
        StrategyKind::Adaptive,
        StrategyKind::Stsmc,
    ] {
        let s = crate::ftc::build(
            kind,
            &c.airframe,
            &c.gains.smc(),
            c.allocation.anti_saturation(),
            &c.ftc(),
        );
        accept(&mut v, &links, Command::SetStrategy(s));
        let until = v.time_s() + 5.0;
        let mut lowest = f64::INFINITY;
        while v.time_s() < until {
            v.step();
            lowest = lowest.min(v.hal().truth().position_m[2]);
        }
        assert_eq!(v.telemetry().strategy, kind);
        assert!(lowest > 0.85, "{kind}: sank to {lowest} m after the switch");
    }
    assert!(v.telemetry().motor_failed[5]);
}

/// Appends the texts said since the last call to `texts` (and drops the other events).
fn take_texts(links: &mut VehicleLinks, texts: &mut Vec<String>) {
    while let Ok(e) = links.events.try_recv() {
        if let Event::Text(_, s) = e {
            texts.push(s);
        }
    }
}

/// How many of `texts` start with `prefix`.
fn said(texts: &[String], prefix: &str) -> usize {
    texts.iter().filter(|t| t.starts_with(prefix)).count()
}

/// Steps until disarmed or `until_s`; returns the texts said.
fn fly_down(v: &mut Vehicle<Simulator>, links: &mut VehicleLinks, until_s: f64) -> Vec<String> {
    let mut texts = Vec::new();
    while v.time_s() < until_s && v.telemetry().armed {
        v.step();
        take_texts(links, &mut texts);
    }
    texts
}

#[test]
fn a_position_dropout_in_flight_is_said_once_and_the_vehicle_descends_level_and_lands() {
    let (mut v, mut links) = hovering_vehicle(None);
    let start = v.hal().truth().position_m;
    v.hal
        .inject_now(octoftc_sim::Fault::PositionDropout { duration_s: 1000.0 })
        .unwrap();
    let t0 = v.time_s();
    let mut tilt_max: f64 = 0.0;
    let mut texts = Vec::new();
    let mut descend_at = None;
    while v.time_s() < t0 + 30.0 && v.telemetry().armed {
        v.step();
        let truth = v.hal().truth();
        if truth.position_m[2] > 0.05 {
            tilt_max = tilt_max.max(tilt(truth.attitude_rad));
        }
        if descend_at.is_none() && v.telemetry().mode == FlightMode::Descend {
            descend_at = Some(v.time_s());
        }
        take_texts(&mut links, &mut texts);
    }
    // The last fix is the one of about t0 (minus the 10 ms latency); COM_POS_FS_DELAY 1 s.
    let at = descend_at.expect("no descent") - t0;
    assert!(
        (0.95..1.1).contains(&at),
        "descent {at} s after the dropout"
    );
    assert!(!v.telemetry().position_ok, "not latched");
    assert_eq!(said(&texts, "position fix stale"), 1, "{texts:#?}");
    assert_eq!(said(&texts, "position lost"), 1, "{texts:#?}");
    assert!(!v.telemetry().armed, "landed and disarmed: {texts:#?}");
    assert!(!v.hal().crashed(), "{texts:#?}");
    let end = v.hal().truth().position_m;
    let drift = (end[0] - start[0]).hypot(end[1] - start[1]);
    assert!(drift < 1.0, "drifted {drift} m");
    assert!(tilt_max < 0.1, "tilted {tilt_max} rad");
    eprintln!(
        "position loss: drift {drift:.2} m, tilt {tilt_max:.3} rad, touchdown {:.2} m/s at {:.1} s; {texts:#?}",
        v.hal().max_impact_speed_m_s(),
        v.time_s()
    );
    // Arming is refused while the fix is stale (no latched position_ok).
    steps(&mut v, 300);
    let r = send(&mut v, &links, Command::Arm { force: false });
    assert_eq!(r, Reply::Denied("arming refused: no position fix".into()));
}

#[test]
fn an_imu_dropout_in_flight_descends_blind_and_lands_without_a_crash() {
    let (mut v, mut links) = hovering_vehicle(None);
    v.hal
        .inject_now(octoftc_sim::Fault::ImuDropout { duration_s: 1000.0 })
        .unwrap();
    let t0 = v.time_s();
    let texts = fly_down(&mut v, &mut links, t0 + 30.0);
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("IMU lost: blind descent")),
        "{texts:#?}"
    );
    assert_eq!(said(&texts, "IMU sample stale"), 1, "{texts:#?}");
    assert!(!v.telemetry().armed, "landed and disarmed: {texts:#?}");
    assert!(
        !v.hal().crashed(),
        "touchdown at {} m/s: {texts:#?}",
        v.hal().max_impact_speed_m_s()
    );
    eprintln!(
        "IMU loss: touchdown {:.2} m/s at {:.1} s; {texts:#?}",
        v.hal().max_impact_speed_m_s(),
        v.time_s()
    );
}

#[test]
fn a_motor_test_drives_only_its_motor_only_disarmed_and_only_until_its_end() {
    let cmd = octoftc_hal::MotorCommand {
        speed_rad_s: [5.0; MOTORS],
    };
    let test = MotorTest {
        motor: 3,
        speed_rad_s: 300.0,
        until_s: 2.0,
    };
    let c = motor_test_command(cmd, Some(&test), false, 1.0);
    let mut want = [0.0; MOTORS];
    want[2] = 300.0;
    assert_eq!(c.speed_rad_s, want);
    assert_eq!(
        motor_test_command(cmd, Some(&test), true, 1.0),
        cmd,
        "armed"
    );
    assert_eq!(
        motor_test_command(cmd, Some(&test), false, 2.0),
        cmd,
        "ended"
    );
    assert_eq!(motor_test_command(cmd, None, false, 1.0), cmd);
}

#[test]
fn an_injection_of_all_motors_fails_each_of_the_eight_and_a_bad_one_touches_none() {
    use octoftc_sim::{Fault, MotorFailure};
    let (mut v, links) = vehicle(StrategyKind::Stsmc);
    v.step();
    let bad = Command::InjectMotorFailure {
        motors: Motors::All,
        effectiveness: 1.5,
    };
    assert!(matches!(send(&mut v, &links, bad), Reply::Denied(_)));
    assert!(v.hal().injector().applied().is_empty(), "all or nothing");
    accept(&mut v, &links, motor_off(Motors::All));
    let failed: Vec<Fault> = v
        .hal()
        .injector()
        .applied()
        .iter()
        .map(|e| e.fault)
        .collect();
    let want: Vec<Fault> = (1..=MOTORS)
        .map(|motor| Fault::MotorFailure {
            motor,
            failure: MotorFailure::Stop,
        })
        .collect();
    assert_eq!(failed, want);
    let restore = Command::RestoreMotor {
        motors: Motors::All,
    };
    accept(&mut v, &links, restore);
    let restored: Vec<Fault> = v.hal().injector().applied()[MOTORS..]
        .iter()
        .map(|e| e.fault)
        .collect();
    let want: Vec<Fault> = (1..=MOTORS)
        .map(|motor| Fault::MotorRestore { motor })
        .collect();
    assert_eq!(restored, want);
}

#[test]
fn the_simulated_motor_under_test_spins_and_the_others_stay_still_and_armed_it_is_refused() {
    let (mut v, mut links) = vehicle(StrategyKind::Stsmc);
    steps(&mut v, 200);
    let motor_5 = || Command::MotorTest {
        motor: 5,
        speed_rad_s: 300.0,
        duration_s: 1.0,
    };
    accept(&mut v, &links, motor_5());
    step_for(&mut v, 0.7);
    let esc = v.telemetry().esc;
    assert!(esc[4].speed_rad_s > 200.0, "{esc:?}");
    for (i, e) in esc.iter().enumerate().filter(|(i, _)| *i != 4) {
        // Sensor noise only.
        assert!(e.speed_rad_s.abs() < 5.0, "motor {} {e:?}", i + 1);
    }
    step_for(&mut v, 2.0);
    assert!(
        v.telemetry().esc[4].speed_rad_s < 20.0,
        "stopped after its time"
    );
    while links.events.try_recv().is_ok() {}
    arm(&mut v, &links);
    let r = send(&mut v, &links, motor_5());
    assert!(
        matches!(r, Reply::Denied(ref w) if w.contains("armed")),
        "{r:?}"
    );
}

#[test]
fn a_reboot_restarts_the_vehicle_time_and_state_and_is_refused_armed() {
    let (mut v, links) = vehicle(StrategyKind::Stsmc);
    let config = rebootable(&mut v);
    let ctl = || {
        Box::new(FlightController::new(
            &config,
            StrategyKind::Stsmc,
            FdiMode::default(),
            Vec::new(),
        ))
    };
    steps(&mut v, 200);
    arm(&mut v, &links);
    let r = send(&mut v, &links, Command::Reboot(ctl()));
    assert!(
        matches!(r, Reply::Denied(ref w) if w.contains("armed")),
        "{r:?}"
    );
    send(&mut v, &links, Command::Disarm { force: false });
    assert!(v.time_s() > 0.1);
    accept(&mut v, &links, Command::Reboot(ctl()));
    assert!(v.time_s() < 0.01, "vehicle time from 0: {}", v.time_s());
    assert!(!v.telemetry().armed);
    steps(&mut v, 200);
    arm(&mut v, &links);
}

/// Steps until the answer to a request arrives (a rebuild builds on a thread of its own).
fn answer(v: &mut Vehicle<Simulator>, rx: &mut tokio::sync::oneshot::Receiver<Reply>) -> Reply {
    let start = Instant::now();
    loop {
        v.step();
        if let Ok(r) = rx.try_recv() {
            return r;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "no answer");
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn a_rebuild_switches_the_strategy_replaces_the_controller_and_reboots_with_what_it_built() {
    let (mut v, links) = vehicle(StrategyKind::Stsmc);
    let config = rebootable(&mut v);
    let ask = |v: &mut Vehicle<Simulator>, strategy, then| {
        let (req, mut rx) = Request::new(Command::Rebuild {
            config: Box::new(config.clone()),
            strategy,
            then,
        });
        links.requests.try_send(req).unwrap();
        answer(v, &mut rx)
    };
    assert_eq!(
        ask(&mut v, StrategyKind::Adaptive, Rebuild::Strategy),
        Reply::Accepted
    );
    assert_eq!(v.controller().strategy(), StrategyKind::Adaptive);
    assert_eq!(
        ask(&mut v, StrategyKind::Adaptive, Rebuild::Controller),
        Reply::Accepted
    );
    steps(&mut v, 50);
    assert_eq!(v.controller().strategy(), StrategyKind::Adaptive);
    steps(&mut v, 200);
    assert!(v.time_s() > 0.1);
    assert_eq!(
        ask(&mut v, StrategyKind::Multiplexing, Rebuild::Reboot),
        Reply::Accepted
    );
    assert!(v.time_s() < 0.01, "vehicle time from 0: {}", v.time_s());
    assert_eq!(v.controller().strategy(), StrategyKind::Multiplexing);
}

#[test]
fn bat1_v_load_drop_is_the_battery_models_drop_per_cell_at_full_throttle() {
    // QGroundControl's power page reads BAT1_V_LOAD_DROP: the served (fixed) value is this
    // model's, eight motors at the speed of their largest force and the avionics through the
    // pack's resistance, per cell.
    let a = octoftc_hal::Airframe::paper();
    let full = (a.max_motor_force_n / a.thrust_coeff).sqrt();
    let current = MOTORS as f64 * a.motor_current_a(full, 1.0) + AVIONICS_A;
    let per_cell = BATTERY_RESISTANCE_OHM * current / BATTERY_CELLS;
    let served = crate::params::PARAMS
        .iter()
        .find(|p| p.name == "BAT1_V_LOAD_DROP")
        .unwrap()
        .default;
    assert!(
        (per_cell - served).abs() < 0.005,
        "{per_cell} V, served {served}"
    );
    assert!((90.0..100.0).contains(&current), "{current} A");
}
