//! A companion computer that is descheduled now and then (a loaded host) stalls its control
//! loop. On real devices the loop then skips the steps it missed, and the ESCs hold the last
//! command meanwhile (`runtime::clock`). Here the lockstep simulator stands in for the devices:
//! skipped steps move the simulated world on under the last command, as real ESCs would.
//!
//! The fault detector must not read those stalls as motor failures. The FDI models are
//! nominal; the simulator is the realistic world, with its own plant and telemetry.

use octoftc::config::Config;
use octoftc::fdi::FdiMode;
use octoftc::flight::FlightController;
use octoftc::ftc::StrategyKind;
use octoftc::runtime::vehicle::channels;
use octoftc::runtime::{Command, Motors, Reply, Request, Vehicle, VehicleLinks, VehicleSettings};
use octoftc_sim::{Simulator, World};

fn vehicle(seed: u64) -> (Vehicle<Simulator>, VehicleLinks) {
    let config = Config::for_world(World::Realistic);
    let sim = Simulator::new(config.airframe.clone(), config.sim.clone(), seed).unwrap();
    let controller =
        FlightController::new(&config, StrategyKind::Stsmc, FdiMode::default(), Vec::new());
    let (ch, links) = channels(Vehicle::<Simulator>::initial_telemetry(&controller));
    let period_us = controller.period_s() * 1e6;
    (
        Vehicle::new(sim, controller, VehicleSettings::default(), ch, period_us),
        links,
    )
}

fn send(v: &mut Vehicle<Simulator>, links: &VehicleLinks, command: Command) -> Reply {
    let (req, mut rx) = Request::new(command);
    links.requests.try_send(req).unwrap();
    v.step();
    rx.try_recv().unwrap()
}

/// Flies a 1 m hover; motors 6 and 2 (top motors, the paper's first two) fail at 12 s and
/// 22 s; from 12.5 s the loop stalls for `stall_steps` steps every 0.35 s. Returns the motors
/// declared failed, whether the vehicle crashed, its lowest altitude after the first failure
/// and the steps skipped.
fn hover_through_stalls(seed: u64, stall_steps: u64) -> (Vec<usize>, bool, f64, u64) {
    let (mut v, links) = vehicle(seed);
    while v.time_s() < 2.0 {
        v.step();
    }
    assert_eq!(
        send(&mut v, &links, Command::Arm { force: false }),
        Reply::Accepted
    );
    let takeoff = Command::Takeoff {
        altitude_m: Some(1.0),
    };
    assert_eq!(send(&mut v, &links, takeoff), Reply::Accepted);
    let mut failures = vec![(22.0, 2), (12.0, 6)];
    let mut next_stall = 12.5;
    let mut lowest = f64::INFINITY;
    while v.time_s() < 32.0 && !v.hal().crashed() {
        let t = v.time_s();
        if failures.last().is_some_and(|&(at, _)| t >= at) {
            let (_, m) = failures.pop().unwrap();
            let inject = Command::InjectMotorFailure {
                motors: Motors::One(m),
                effectiveness: 0.0,
            };
            assert_eq!(send(&mut v, &links, inject), Reply::Accepted);
            continue;
        }
        if t >= next_stall {
            next_stall += 0.35;
            v.skip_steps(stall_steps);
        }
        v.step();
        if t > 12.0 {
            lowest = lowest.min(v.hal().truth().position_m[2]);
        }
    }
    let declared = (1..=8)
        .filter(|&m| v.telemetry().motor_failed[m - 1])
        .collect();
    (declared, v.hal().crashed(), lowest, v.timing().skipped)
}

#[test]
fn a_loop_that_stalls_for_100_ms_every_third_of_a_second_declares_only_the_motors_that_failed() {
    for seed in [3, 11] {
        // 25 steps of the 250 Hz loop: 100 ms, the longest stall seen on the loaded CI host.
        let (declared, crashed, lowest, skipped) = hover_through_stalls(seed, 25);
        assert_eq!(declared, [2, 6], "seed {seed}");
        assert!(!crashed, "seed {seed}");
        // Attitude first after each loss may give up ALLOC_RECOV_DZ of the 1 m climbed; the
        // stalls' frozen commands a little more.
        let floor = 1.0 - octoftc::allocation::RECOVERY_HEIGHT_M - 0.1;
        assert!(lowest > floor, "seed {seed}: down to {lowest:.2} m");
        assert!(skipped >= 55 * 25, "seed {seed}: {skipped} steps skipped");
    }
}
