//! One physics step allocates nothing on the heap (this test binary counts every allocation).

use octoftc_hal::{Airframe, EscTelemetry, Imu, PositionSource};
use octoftc_sim::{FailureEvent, Fault, MotorFailure, SimConfig, Simulator};
use stats_alloc::{Region, StatsAlloc, INSTRUMENTED_SYSTEM};
use std::alloc::System;

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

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
    let region = Region::new(GLOBAL);
    for n in 0..2000 {
        sim.step();
        if n % 10 == 0 {
            let _ = sim.read_imu();
            let _ = sim.read_position();
            let _ = sim.read_esc();
        }
    }
    let change = region.change();
    assert_eq!(change.allocations, 0, "{change:?}");
    assert_eq!(change.reallocations, 0, "{change:?}");
    // The counter does see allocations.
    let v: Vec<u64> = std::hint::black_box(Vec::with_capacity(16));
    assert!(region.change().allocations > 0);
    drop(v);
}
