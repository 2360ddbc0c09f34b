//! PX4's return to launch flown in lockstep by the vehicle SITL flies (`params::Model`: PX4's
//! speeds and return defaults): from 40 m away and 20 m up it climbs to RTL_RETURN_ALT at
//! MPC_Z_V_AUTO_UP, flies home, descends to RTL_DESCEND_ALT at MPC_Z_V_AUTO_DN, then lands,
//! slowing between MPC_LAND_ALT1 and MPC_LAND_ALT2 to MPC_LAND_SPEED, and disarms at home.
//! Every figure checked is read from the parameters the vehicle flies with.

use octoftc::config::Config;
use octoftc::fdi::FdiMode;
use octoftc::flight::controller::FlightController;
use octoftc::ftc::StrategyKind;
use octoftc::params::{Model, ParamStore};
use octoftc::runtime::Vehicle;
use octoftc::runtime::{lockstep_channels, Command, FlightMode, LockstepLinks, Reply, Request};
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

#[test]
fn a_return_from_px4s_60_m_default_climbs_descends_by_altitude_band_and_lands_at_home() {
    let world = World::Paper;
    let config = Config::for_world(world);
    let model = Model::of(&config, StrategyKind::Stsmc);
    let store = ParamStore::new(model.clone());
    let p = |name: &str| f64::from(store.value(store.index_of(name).unwrap()).unwrap());
    let (ret, descend) = (p("RTL_RETURN_ALT"), p("RTL_DESCEND_ALT"));
    let (up, down) = (p("MPC_Z_V_AUTO_UP"), p("MPC_Z_V_AUTO_DN"));
    let (land, alt1, alt2) = (p("MPC_LAND_SPEED"), p("MPC_LAND_ALT1"), p("MPC_LAND_ALT2"));
    // PX4's defaults, served.
    assert_eq!((ret, descend, alt1, alt2), (60.0, 30.0, 10.0, 5.0));
    assert_eq!((up, down), (3.0, 1.5));
    assert!((land - 0.7).abs() < 1e-6);

    let sim = Simulator::new(config.airframe.clone(), config.sim.clone(), 7).unwrap();
    let controller =
        FlightController::new(&config, StrategyKind::Stsmc, FdiMode::default(), vec![]);
    let dt = controller.period_s();
    let (channels, links) = lockstep_channels();
    let mut v = Vehicle::new(sim, controller, model.settings, channels, dt * 1e6);
    let mut user = User {
        links,
        pending: Vec::new(),
    };
    let mut step = |v: &mut Vehicle<Simulator>, user: &mut User| {
        v.step();
        user.check();
        assert!(!v.hal().crashed(), "crashed at {:.2} s", v.time_s());
    };
    let run_until = |v: &mut Vehicle<Simulator>,
                     user: &mut User,
                     step: &mut dyn FnMut(&mut Vehicle<Simulator>, &mut User),
                     limit_s: f64,
                     done: &dyn Fn(&Vehicle<Simulator>) -> bool| {
        let end = v.time_s() + limit_s;
        while !done(v) {
            assert!(v.time_s() < end, "not done within {limit_s} s");
            step(v, user);
        }
    };
    run_until(&mut v, &mut user, &mut step, 1.0, &|v| v.time_s() >= 0.5);
    user.send(Command::Arm { force: false });
    user.send(Command::Takeoff {
        altitude_m: Some(20.0),
    });
    step(&mut v, &mut user);
    run_until(&mut v, &mut user, &mut step, 60.0, &|v| {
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
    run_until(&mut v, &mut user, &mut step, 60.0, &|v| {
        let t = v.hal().truth();
        let [vx, vy, vz] = t.velocity_m_s;
        (t.position_m[0] - 40.0).abs() < 0.2 && vx.hypot(vy).hypot(vz) < 0.05
    });
    let home = v.supervisor().home();
    let start = v.hal().truth().position_m;
    assert!(
        (start[0] - 40.0).abs() < 0.5 && (start[2] - 20.0).abs() < 0.5,
        "{start:?}"
    );

    user.send(Command::ReturnToLaunch);
    step(&mut v, &mut user);
    let mut trace: Vec<Sample> = Vec::new();
    let t0 = v.time_s();
    while v.supervisor().armed() {
        assert!(v.time_s() < t0 + 200.0, "still armed after 200 s");
        step(&mut v, &mut user);
        let t = v.hal().truth();
        trace.push((v.time_s(), t.position_m, t.velocity_m_s));
    }
    let took = v.time_s() - t0;

    // The climb: to RTL_RETURN_ALT above home, at MPC_Z_V_AUTO_UP (not the takeoff's speed).
    let top = trace.iter().map(|s| s.1[2]).fold(f64::MIN, f64::max);
    let climb = trace.iter().map(|s| s.2[2]).fold(f64::MIN, f64::max);
    eprintln!("top {top:.2} m, fastest climb {climb:.2} m/s, {took:.1} s armed");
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
    assert!(!v.supervisor().armed());
}
