//! PX4's return to launch flown in lockstep by the vehicle SITL flies (`params::Model`: PX4's
//! speeds and return defaults): from 40 m away and 20 m up it climbs to RTL_RETURN_ALT at
//! MPC_Z_V_AUTO_UP, flies home, descends to RTL_DESCEND_ALT at MPC_Z_V_AUTO_DN, then lands,
//! slowing between MPC_LAND_ALT1 and MPC_LAND_ALT2 to MPC_LAND_SPEED, and disarms at home.
//! Every figure checked is read from the parameters the vehicle flies with. And the worst set
//! of motors health continues on for a sink (`ftc::stopping::sink_arrest`), lost in the fast
//! descent in the realistic world, is arrested and the return lands.

use octoftc::config::Config;
use octoftc::fdi::FdiMode;
use octoftc::flight::controller::FlightController;
use octoftc::ftc::StrategyKind;
use octoftc::params::{Model, ParamStore};
use octoftc::runtime::Vehicle;
use octoftc::runtime::{
    lockstep_channels, Command, FlightMode, LockstepLinks, Motors, Reply, Request,
};
use octoftc_sim::{Simulator, World};
use tokio::sync::oneshot;

/// The user's commands and their answers (read after the step that takes them).
struct User {
    links: LockstepLinks,
    pending: Vec<(String, oneshot::Receiver<Reply>)>,
}

impl User {
    fn send(&mut self, command: Command) {
        let name = format!("{command:?}");
        let (request, reply) = Request::new(command);
        self.links
            .requests
            .try_send(request)
            .expect("request channel");
        self.pending.push((name, reply));
    }

    fn check(&mut self) {
        for (name, mut rx) in self.pending.drain(..) {
            assert_eq!(rx.try_recv(), Ok(Reply::Accepted), "{name}");
        }
        while self.links.events.try_recv().is_ok() {}
    }
}

/// One sample of the simulator's truth: time, position, velocity.
type Sample = (f64, [f64; 3], [f64; 3]);

/// Mean sink rate (m/s, down positive) of the samples whose altitude is in [low, high].
fn mean_sink(trace: &[Sample], low: f64, high: f64) -> f64 {
    let band: Vec<f64> = trace
        .iter()
        .filter(|s| (low..=high).contains(&s.1[2]))
        .map(|s| -s.2[2])
        .collect();
    assert!(!band.is_empty(), "no samples in [{low}, {high}] m");
    band.iter().sum::<f64>() / band.len() as f64
}

/// A return flown: the parameters, home, the truth from the RTL command on, and the seconds it
/// stayed armed.
struct Return {
    store: ParamStore,
    home: [f64; 3],
    trace: Vec<Sample>,
    armed_s: f64,
    crashed: bool,
}

impl Return {
    fn p(&self, name: &str) -> f64 {
        f64::from(
            self.store
                .value(self.store.index_of(name).unwrap())
                .unwrap(),
        )
    }
}

/// In `world` with `seed`: takes off to 20 m, flies 40 m north (beyond RTL_MIN_DIST), returns
/// with the defaults SITL starts with; `fail`: these motors stop once the return descends
/// below this altitude (m).
fn fly_return(world: World, seed: u64, fail: Option<(&[usize], f64)>) -> Return {
    let config = Config::for_world(world);
    let model = Model::of(&config, StrategyKind::Stsmc);
    let store = ParamStore::new(model.clone());
    let sim = Simulator::new(config.airframe.clone(), config.sim.clone(), seed).unwrap();
    let controller =
        FlightController::new(&config, StrategyKind::Stsmc, FdiMode::default(), vec![]);
    let dt = controller.period_s();
    let (channels, links) = lockstep_channels();
    let mut v = Vehicle::new(sim, controller, model.settings, channels, dt * 1e6);
    let mut user = User {
        links,
        pending: Vec::new(),
    };
    let step = |v: &mut Vehicle<Simulator>, user: &mut User| {
        v.step();
        user.check();
    };
    let until = |v: &mut Vehicle<Simulator>,
                 user: &mut User,
                 limit_s: f64,
                 done: &dyn Fn(&Vehicle<Simulator>) -> bool| {
        let end = v.time_s() + limit_s;
        while !done(v) {
            assert!(v.time_s() < end, "not done within {limit_s} s");
            assert!(!v.hal().crashed(), "crashed at {:.2} s", v.time_s());
            step(v, user);
        }
    };
    until(&mut v, &mut user, 1.0, &|v| v.time_s() >= 0.5);
    user.send(Command::Arm { force: false });
    user.send(Command::Takeoff {
        altitude_m: Some(20.0),
    });
    step(&mut v, &mut user);
    until(&mut v, &mut user, 60.0, &|v| {
        v.supervisor().mode() == FlightMode::Hold
    });
    user.send(Command::Reposition {
        xy_m: Some([40.0, 0.0]),
        altitude_m: None,
        yaw_rad: None,
        speed_m_s: None,
        change_mode: true,
    });
    step(&mut v, &mut user);
    until(&mut v, &mut user, 60.0, &|v| {
        let t = v.hal().truth();
        let [vx, vy, vz] = t.velocity_m_s;
        (t.position_m[0] - 40.0).abs() < 0.3 && vx.hypot(vy).hypot(vz) < 0.1
    });
    let home = v.supervisor().home();
    let start = v.hal().truth().position_m;
    assert!((start[2] - 20.0).abs() < 0.5, "{start:?}");

    user.send(Command::ReturnToLaunch);
    step(&mut v, &mut user);
    let mut trace: Vec<Sample> = Vec::new();
    let t0 = v.time_s();
    let mut failed = false;
    let mut top = 0.0_f64;
    while v.supervisor().armed() && !v.hal().crashed() {
        assert!(v.time_s() < t0 + 200.0, "still armed after 200 s");
        let t = v.hal().truth();
        top = top.max(t.position_m[2]);
        if let Some((motors, below)) = fail {
            if !failed && top > 50.0 && t.position_m[2] < below {
                for &m in motors {
                    user.send(Command::InjectMotorFailure {
                        motors: Motors::One(m),
                        effectiveness: 0.0,
                    });
                }
                failed = true;
            }
        }
        step(&mut v, &mut user);
        let t = v.hal().truth();
        trace.push((v.time_s(), t.position_m, t.velocity_m_s));
    }
    assert!(fail.is_none() || failed, "the failure was never injected");
    Return {
        store,
        home,
        trace,
        armed_s: v.time_s() - t0,
        crashed: v.hal().crashed(),
    }
}

#[test]
fn a_return_from_px4s_60_m_default_climbs_descends_by_altitude_band_and_lands_at_home() {
    let r = fly_return(World::Paper, 7, None);
    let (ret, descend) = (r.p("RTL_RETURN_ALT"), r.p("RTL_DESCEND_ALT"));
    let (up, down) = (r.p("MPC_Z_V_AUTO_UP"), r.p("MPC_Z_V_AUTO_DN"));
    let (land, alt1, alt2) = (
        r.p("MPC_LAND_SPEED"),
        r.p("MPC_LAND_ALT1"),
        r.p("MPC_LAND_ALT2"),
    );
    // PX4's defaults, served.
    assert_eq!((ret, descend, alt1, alt2), (60.0, 30.0, 10.0, 5.0));
    assert_eq!((up, down), (3.0, 1.5));
    assert!((land - 0.7).abs() < 1e-6);
    let (home, trace) = (r.home, &r.trace);
    assert!(!r.crashed);

    // The climb: to RTL_RETURN_ALT above home, at MPC_Z_V_AUTO_UP (not the takeoff's speed).
    let top = trace.iter().map(|s| s.1[2]).fold(f64::MIN, f64::max);
    let climb = trace.iter().map(|s| s.2[2]).fold(f64::MIN, f64::max);
    eprintln!(
        "top {top:.2} m, fastest climb {climb:.2} m/s, {:.1} s armed",
        r.armed_s
    );
    assert!((top - (home[2] + ret)).abs() < 0.5, "top {top}");
    assert!(climb > 0.9 * up && climb < 1.1 * up, "climb {climb} m/s");
    // Home is reached at the return altitude: nothing descends before it.
    let over_home = trace
        .iter()
        .position(|s| (s.1[0] - home[0]).hypot(s.1[1] - home[1]) < 0.5)
        .unwrap();
    let before = &trace[..over_home];
    assert!(
        before.iter().all(|s| s.1[2] > 20.0 - 0.5),
        "descended before home"
    );
    assert!(trace[over_home].1[2] > home[2] + ret - 0.5);
    let descent = &trace[over_home..];
    assert!(descent
        .iter()
        .all(|s| (s.1[0] - home[0]).hypot(s.1[1] - home[1]) < 0.5));

    // The descent, by altitude band, on the simulator's truth (each band away from its ends,
    // where the speed changes): MPC_Z_V_AUTO_DN down to RTL_DESCEND_ALT, a stop there, then the
    // landing: MPC_Z_V_AUTO_DN down to MPC_LAND_ALT1, between the two speeds down to
    // MPC_LAND_ALT2, MPC_LAND_SPEED below it.
    let to_descend = mean_sink(descent, descend + 3.0, ret - 3.0);
    let to_alt1 = mean_sink(descent, alt1 + 2.0, descend - 3.0);
    let between = mean_sink(descent, alt2 + 0.5, alt1 - 0.5);
    let low = mean_sink(descent, 0.5, alt2 - 0.5);
    let fastest_low = descent
        .iter()
        .filter(|s| s.1[2] < alt2 - 0.3)
        .map(|s| -s.2[2])
        .fold(f64::MIN, f64::max);
    eprintln!(
        "sink {to_descend:.3} m/s to RTL_DESCEND_ALT, {to_alt1:.3} to MPC_LAND_ALT1, \
         {between:.3} between, {low:.3} below MPC_LAND_ALT2 (fastest {fastest_low:.3})"
    );
    for (what, got, want) in [
        ("to RTL_DESCEND_ALT", to_descend, down),
        ("to MPC_LAND_ALT1", to_alt1, down),
        ("below MPC_LAND_ALT2", low, land),
    ] {
        assert!(
            (got - want).abs() < 0.05 * want,
            "{what}: {got} m/s, want {want}"
        );
    }
    assert!(between > land && between < down, "between: {between}");
    assert!(
        fastest_low < 1.1 * land,
        "fastest below MPC_LAND_ALT2 {fastest_low}"
    );
    let paused = descent
        .iter()
        .filter(|s| (s.1[2] - descend).abs() < 0.5)
        .any(|s| s.2[2].abs() < 0.1);
    assert!(paused, "no stop at RTL_DESCEND_ALT");

    // Landed and disarmed at home.
    let last = trace.last().unwrap();
    let off = (last.1[0] - home[0]).hypot(last.1[1] - home[1]);
    eprintln!("landed {off:.3} m from home");
    assert!(off < 0.3 && last.1[2] < 0.1, "{last:?}");
}

#[test]
fn the_worst_sink_failure_in_the_fast_descent_is_arrested_and_the_return_lands() {
    // Motors 3 and 7: the continuable set with the least spare thrust (sink_arrest), lost at
    // MPC_Z_V_AUTO_DN 15 m up (above MPC_LAND_ALT1) in the realistic world.
    let r = fly_return(World::Realistic, 31001, Some((&[3, 7], 15.0)));
    let (home, trace) = (r.home, &r.trace);
    let i = trace.iter().position(|s| s.1[2] < 15.0).unwrap();
    let sink_at_failure = -trace[i].2[2];
    let fastest_after = trace[i..].iter().map(|s| -s.2[2]).fold(f64::MIN, f64::max);
    let last = trace.last().unwrap();
    let touchdown = trace
        .iter()
        .rev()
        .find(|s| s.1[2] > 0.2)
        .map_or(0.0, |s| -s.2[2]);
    let off = (last.1[0] - home[0]).hypot(last.1[1] - home[1]);
    eprintln!(
        "sink {sink_at_failure:.2} m/s at the failure, fastest after {fastest_after:.2}, \
         touchdown {touchdown:.2} m/s, {off:.2} m from home, {:.1} s armed",
        r.armed_s
    );
    assert!(!r.crashed, "crashed");
    assert!(sink_at_failure > 1.3, "{sink_at_failure}");
    assert!(touchdown < r.p("MPC_LAND_SPEED") + 0.2, "{touchdown}");
    assert!(off < 1.0 && last.1[2] < 0.1, "{last:?}");
}
