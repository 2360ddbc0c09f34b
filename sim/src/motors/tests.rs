//! Unit tests of the motor and rotor models.

use super::*;

/// A bank at 2 kHz whose motors differ from one another in rotor and bell inertia and in
/// time constant, so that a lane mixed up with another shows.
fn unequal_bank() -> MotorBank {
    let mut m = MotorBank::new(&Airframe::paper(), 0.0005);
    let rotor = std::array::from_fn(|i| 3e-4 * (1.0 + 0.07 * i as f64));
    let bell = std::array::from_fn(|i| 4e-5 * (1.0 + 0.11 * i as f64));
    m.set_motor_constants(&[0.01; MOTORS], &[0.4; MOTORS], &rotor, &bell);
    m.set_time_constants(&std::array::from_fn(|i| 0.03 + 0.003 * i as f64));
    m
}

#[test]
fn the_kept_inertia_over_tau_and_the_unchecked_clamp_have_the_bits_of_the_plain_ones() {
    let mut m = unequal_bank();
    for i in 0..MOTORS {
        for mode in [MotorMode::Driven, MotorMode::PropLost] {
            for bell_only in [false, true] {
                (m.mode[i], m.bell_only[i]) = (mode, bell_only);
                let tau = if mode == MotorMode::PropLost {
                    m.bell_tau[i]
                } else {
                    m.tau[i]
                };
                let kept = m.i_over_tau[i][usize::from(mode == MotorMode::PropLost)]
                    [usize::from(bell_only)];
                assert_eq!(kept.to_bits(), (m.inertia(i) / tau).to_bits());
            }
        }
    }
    let (nan, inf) = (f64::NAN, f64::INFINITY);
    for x in [
        0.0, -0.0, -2.0, -1.0, -0.5, 0.5, 1.0, 3.0, nan, inf, -inf, 1e-300,
    ] {
        for (lo, hi) in [(-1.0, 1.0), (-0.0, 0.0), (0.0, 0.0), (-2.0, 0.5)] {
            let (a, b) = (within(x, lo, hi), x.clamp(lo, hi));
            let same = a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
            assert!(same, "{x} in [{lo}, {hi}]");
        }
    }
}

#[test]
fn the_driven_motors_pass_gives_the_bits_of_the_motor_by_motor_one() {
    // Speeds below, at and above their commands, a negative one, a command beyond the
    // maximum and a NaN, and both current limits reached (a full step up from rest, a drop
    // from full speed): the fast path of every driven motor against the general loop.
    let mut m = unequal_bank();
    let w_max = m.max_speed;
    let cases: [([f64; MOTORS], [f64; MOTORS]); 3] = [
        (
            [300.0, 310.0, 0.0, -5.0, 250.0, w_max, 100.0, 280.0],
            [
                310.0,
                300.0,
                w_max,
                200.0,
                250.0,
                0.0,
                2.0 * w_max,
                f64::NAN,
            ],
        ),
        ([0.0; MOTORS], [w_max; MOTORS]),
        ([w_max; MOTORS], [0.0; MOTORS]),
    ];
    for (speed, command) in cases {
        for partial in [1.0, 0.4] {
            m.speed = speed;
            m.effectiveness = std::array::from_fn(|i| if i % 3 == 0 { partial } else { 1.0 });
            m.bell_only[5] = partial < 1.0;
            let (mut fast, mut general) = (StageSpeeds::default(), StageSpeeds::default());
            m.stage_speeds_into(&command, &mut fast);
            general.start = m.speed;
            m.stage_any(&command, &mut general);
            for (name, a, b) in [
                ("mid", fast.mid, general.mid),
                ("end", fast.end, general.end),
                ("q_start", fast.q_start, general.q_start),
                ("q_mid", fast.q_mid, general.q_mid),
                ("q_end", fast.q_end, general.q_end),
            ] {
                let bits = |x: [f64; MOTORS]| x.map(f64::to_bits);
                assert_eq!(bits(a), bits(b), "{name} from {speed:?} to {command:?}");
            }
        }
    }
}

#[test]
fn pair_efficiency_is_alpha_for_equal_motors_and_one_for_a_stopped_partner() {
    let r = RotorModel::new(&Airframe::paper());
    let alpha = r.alpha[0];
    assert!((r.pair_efficiency(2.0, 2.0) - alpha).abs() < 1e-15);
    assert_eq!(r.pair_efficiency(2.0, 0.0), 1.0);
    assert_eq!(r.pair_efficiency(0.0, 2.0), 1.0);
    assert_eq!(r.pair_efficiency(0.0, 0.0), 1.0);
    let mid = r.pair_efficiency(2.0, 1.0);
    assert!(mid > alpha && mid < 1.0);
}

#[test]
fn equal_speeds_give_pure_thrust_alpha_kf_s() {
    let a = Airframe::paper();
    let r = RotorModel::new(&a);
    let w = [300.0; MOTORS];
    let l = [1.0; MOTORS];
    let out = r.wrench(&w, &l, &r.steady_torques(&w, &l));
    let expected = 8.0 * a.coaxial_efficiency * a.shape_factor * a.thrust_coeff * 300.0 * 300.0;
    assert!((out.thrust_n - expected).abs() < 1e-12);
    assert!(out.torque_nm.norm() < 1e-12, "{:?}", out.torque_nm);
}

#[test]
fn motor_speed_reaches_63_percent_of_a_small_step_after_one_time_constant() {
    // A step small enough that the ESC's current limit is never reached: the first-order
    // response exactly.
    let a = Airframe::paper();
    let dt = 1e-3;
    let mut m = MotorBank::new(&a, dt);
    m.speed = [250.0; MOTORS];
    let cmd = [270.0; MOTORS];
    let steps = (a.motor_time_constant_s / dt).round() as usize;
    for _ in 0..steps {
        let s = m.stage_speeds(&cmd);
        assert!(m.currents(&s.end, &s.q_end)[0] < a.esc_current_limit_a);
        m.finish_step(&s);
    }
    let ratio = (m.speed[0] - 250.0) / 20.0;
    assert!((ratio - (1.0 - (-1f64).exp())).abs() < 1e-9, "{ratio}");
}

#[test]
fn a_full_command_step_is_limited_by_the_escs_current() {
    // From rest to full speed the first-order response would ask I w_max / tau = 2.4 N m,
    // about 236 A; the ESC gives at most its 50 A: the rotor accelerates at
    // (Km (I_lim - I0) - Kt w^2) / I and the current never exceeds the limit.
    let a = Airframe::paper();
    let dt = 1e-3;
    let mut m = MotorBank::new(&a, dt);
    let w_max = a.max_motor_speed_rad_s();
    let cmd = [w_max; MOTORS];
    let q_max =
        a.motor_torque_constant_nm_per_a * (a.esc_current_limit_a - a.motor_no_load_current_a);
    let s = m.stage_speeds(&cmd);
    let expected_first = q_max / a.rotor_inertia_kg_m2 * dt;
    assert!(
        (s.end[0] - expected_first).abs() < 1e-3 * expected_first,
        "{} vs {expected_first}",
        s.end[0]
    );
    let mut peak: f64 = 0.0;
    let mut reached_90 = None;
    for k in 0..1000 {
        let s = m.stage_speeds(&cmd);
        for c in m.currents(&s.end, &s.q_end) {
            peak = peak.max(c);
        }
        m.finish_step(&s);
        if reached_90.is_none() && m.speed[0] >= 0.9 * w_max {
            reached_90 = Some((k + 1) as f64 * dt);
        }
    }
    assert!(peak <= a.esc_current_limit_a + 1e-9, "peak {peak} A");
    assert!(
        peak > 0.99 * a.esc_current_limit_a,
        "the limit is reached: {peak} A"
    );
    // Unlimited, 90 % is reached after tau ln 10 = 69 ms; at the limit it takes longer.
    let t90 = reached_90.expect("reaches 90 %");
    assert!(t90 > 0.1, "{t90} s");
    assert!((m.speed[0] - w_max).abs() < 1e-6, "settles on the command");
}

#[test]
fn a_hard_slow_down_regenerates_at_most_the_current_limit() {
    let a = Airframe::paper();
    let mut m = MotorBank::new(&a, 1e-3);
    m.speed = [a.max_motor_speed_rad_s(); MOTORS];
    let mut lowest = f64::INFINITY;
    for _ in 0..300 {
        let s = m.stage_speeds(&[0.0; MOTORS]);
        for c in m.currents(&s.end, &s.q_end) {
            lowest = lowest.min(c);
        }
        m.finish_step(&s);
    }
    assert!(lowest >= -a.esc_current_limit_a - 1e-9, "{lowest} A");
    assert!(lowest < -0.99 * a.esc_current_limit_a, "{lowest} A");
}

/// A rotor's speed after 20 ms of `w' = dw(w)` from `w0`, by Euler steps of 0.1 us (the
/// reference the closed forms are held to).
fn euler_over_20_ms(w0: f64, dw: impl Fn(f64) -> f64) -> f64 {
    let h = 1e-7;
    let mut w = w0;
    for _ in 0..(0.02 / h) as usize {
        w += h * dw(w);
    }
    w
}

#[test]
fn the_closed_form_acceleration_matches_a_fine_euler_integration() {
    let (w0, q, k, i) = (100.0, 0.5, 7e-7, 1.8e-4);
    let w = euler_over_20_ms(w0, |w| (q - k * w * w) / i);
    let exact = accelerate(w0, q, k, i, 0.02);
    assert!((w - exact).abs() < 1e-3, "{w} vs {exact}");
}

#[test]
fn commands_are_clamped_to_the_speed_range() {
    let a = Airframe::paper();
    let m = MotorBank::new(&a, 1e-3);
    assert_eq!(m.target(0, 1e6), a.max_motor_speed_rad_s());
    assert_eq!(m.target(0, -5.0), 0.0);
}

#[test]
fn the_closed_form_deceleration_matches_a_fine_euler_integration() {
    let (w0, q, k, i) = (280.0, 0.3, 7e-7, 1.8e-4);
    let w = euler_over_20_ms(w0, |w| -(q + k * w * w) / i);
    let exact = decelerate(w0, q, k, i, 0.02);
    assert!((w - exact).abs() < 1e-3, "{w} vs {exact}");
    assert_eq!(decelerate(w0, q, k, i, 1.0), 0.0);
}
