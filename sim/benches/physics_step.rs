//! Cost of one physics step (RK4, motors, wind, current filter, sensor sampling).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use octoftc_hal::{Airframe, MOTORS};
use octoftc_sim::{RigidBody, RotorModel, SimConfig, Simulator, World};

fn bench(c: &mut Criterion) {
    let mut cfg = SimConfig::default();
    cfg.aero.gust_std_m_s = 0.5;
    let mut sim = Simulator::new_hovering(Airframe::paper(), cfg, 1, [0.0, 0.0, 1000.0]).unwrap();
    c.bench_function("simulator_step_with_sensors_and_gusts", |b| {
        b.iter(|| {
            sim.step();
            black_box(sim.truth().position_m)
        })
    });

    let mut sim = Simulator::new_hovering(
        Airframe::paper(),
        SimConfig::for_world(World::Realistic),
        1,
        [0.0, 0.0, 1000.0],
    )
    .unwrap();
    c.bench_function("simulator_step_realistic_world", |b| {
        b.iter(|| {
            sim.step();
            black_box(sim.truth().position_m)
        })
    });

    let mut sim = Simulator::new_hovering(
        Airframe::paper(),
        SimConfig::noiseless(),
        1,
        [0.0, 0.0, 1000.0],
    )
    .unwrap();
    c.bench_function("simulator_step_noiseless", |b| {
        b.iter(|| {
            sim.step();
            black_box(sim.truth().position_m)
        })
    });

    let a = Airframe::paper();
    let rotor = RotorModel::new(&a);
    let mp = octoftc_sim::MassProperties {
        mass_kg: a.mass_kg,
        inertia: a.inertia_kg_m2.into(),
    };
    let mut body = RigidBody::default();
    let w = [270.0; MOTORS];
    let l = [1.0; MOTORS];
    let q = rotor.steady_torques(&w, &l);
    c.bench_function("rk4_rigid_body_and_rotors_only", |b| {
        b.iter(|| {
            body.rk4_step(1e-3, &mp, |_, s| {
                let r = rotor.wrench(black_box(&w), &l, &q);
                octoftc_sim::Wrench {
                    force_earth: s.attitude * nalgebra::Vector3::new(0.0, 0.0, r.thrust_n)
                        - nalgebra::Vector3::new(0.0, 0.0, a.mass_kg * a.gravity_m_s2),
                    torque_body: r.torque_nm,
                }
            });
            black_box(body.position)
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
