//! One physics step allocates nothing on the heap. The allocations are counted on this test's
//! thread only (`allocation_counter`): a process-wide count also saw the test harness's own
//! threads, which allocate when the scheduler lets them (4 allocations, 900 bytes, once in a
//! loaded CI run).

use octoftc_hal::{Airframe, EscTelemetry, Imu, PositionSource};
use octoftc_sim::{FailureEvent, Fault, MotorFailure, SimConfig, Simulator};

#[test]
fn stepping_and_reading_sensors_do_not_allocate() {
    let mut cfg = SimConfig::default();
    cfg.aero.gust_std_m_s = 0.5;
    let mut sim = Simulator::new_hovering(Airframe::paper(), cfg, 7, [0.0, 0.0, 5.0]).unwrap();
    sim.injector_mut()
        .schedule(FailureEvent {
            time_s: 10.0,
            fault: Fault::MotorFailure {
                motor: 6,
                failure: MotorFailure::Brake,
            },
        })
        .unwrap();
    sim.step_to(0.1); // warm up
    let steps = allocation_counter::measure(|| {
        for n in 0..2000 {
            sim.step();
            if n % 10 == 0 {
                let _ = sim.read_imu();
                let _ = sim.read_position();
                let _ = sim.read_esc();
            }
        }
    });
    assert_eq!(
        steps.count_total, 0,
        "{} allocations, {} bytes",
        steps.count_total, steps.bytes_total
    );
    // The counter does see allocations.
    let seen = allocation_counter::measure(|| {
        let v: Vec<u64> = std::hint::black_box(Vec::with_capacity(16));
        drop(v);
    });
    assert!(seen.count_total > 0);
}
