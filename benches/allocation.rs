//! The allocator alone on the demands that take its slowest paths: the four bottom motors
//! lost, more thrust asked than the top four give, with a roll and a pitch torque; balanced
//! (the paper's trade of the axes) and attitude-first (the bisection on thrust at which roll
//! and pitch fit, the first 1.5 s after a loss).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use octoftc::allocation::{Allocator, AntiSaturation, Vector4, Vector8};
use octoftc_hal::Airframe;

fn saturated(c: &mut Criterion) {
    let a = Airframe::paper();
    let al = Allocator::new(&a, AntiSaturation::default());
    let mut eff = Vector8::repeat(1.0);
    for m in [1, 3, 5, 7] {
        eff[m - 1] = 0.0;
    }
    let w = Allocator::weights_from_effectiveness(&eff);
    let full = 4.0 * a.max_motor_force_n;
    let demands = [
        Vector4::new(1.05 * full, 0.4, -0.3, 0.02),
        // Roll beyond what any thrust allows: the mid-range try, then the balanced answer.
        Vector4::new(1.05 * full, 3.0 * a.max_roll_pitch_torque_nm, -0.3, 0.02),
    ];
    for (label, v) in ["roll_fits", "roll_beyond"].iter().zip(demands) {
        for (mode, first) in [("balanced", false), ("attitude_first", true)] {
            c.bench_function(
                &format!("allocation/four_bottom_lost/{label}/{mode}"),
                |b| {
                    b.iter(|| {
                        al.allocate_prioritised(black_box(&v), &eff, &w, None, first.then_some(0.0))
                    })
                },
            );
        }
    }
}

criterion_group!(benches, saturated);
criterion_main!(benches);
