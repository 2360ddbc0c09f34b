//! Closed-loop flights for the FDI tests: `octoftc::flight::FlightController` flying an
//! `octoftc_sim::Simulator` in lockstep. The simulator is built from a **perturbed** airframe
//! (the plant is not the controller's model) with sensor noise and gusts; the controller and its
//! FDI get the nominal airframe. The FDI never sees a measurement made with its own model.

#![allow(dead_code)]

use octoftc::config::Config;
use octoftc::fdi::{Detection, FdiMode};
use octoftc::flight::{FlightController, Measurements};
use octoftc_hal::{
    Airframe, EscSample, EscTelemetry, Imu, ImuSample, MotorOutputs, PositionSource, MOTORS,
};
use octoftc_mission::{MissionFollower, MissionPlan, Scenario};
use octoftc_sim::{FailureEvent, Fault, SimConfig, Simulator};

/// The plant: the nominal airframe with the model mismatch (mass +10 %, inertia +20 %,
/// Kf -5 %, Kt +5 %, motor time constant 60 ms instead of 30 ms, coaxial efficiency 0.80
/// instead of 0.85).
pub fn perturbed_airframe(nominal: &Airframe) -> Airframe {
    let mut a = nominal.clone();
    a.mass_kg *= 1.10;
    a.inertia_kg_m2 = a.inertia_kg_m2.map(|v| v * 1.20);
    a.thrust_coeff *= 0.95;
    a.drag_coeff *= 1.05;
    a.motor_time_constant_s = 0.06;
    a.coaxial_efficiency = 0.80;
    a
}

/// The simulated world: default sensor noise (gyro 0.008 rad/s, current 0.05 A, speed 2 rad/s)
/// plus a steady 1 m/s wind and 0.7 m/s gusts.
pub fn gusty_world() -> SimConfig {
    let mut c = SimConfig::default();
    c.aero.wind_mean_m_s = [1.0, 0.5, 0.0];
    c.aero.gust_std_m_s = 0.7;
    c
}

/// A telemetry fault the simulator does not model yet, applied to what the controller reads
/// (the HAL behaviour of a link that stopped: the last sample is kept with its old time).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TelemetryFault {
    /// From `time_s`, motor `motor`'s ESC sends nothing: its last sample stays.
    Lost { motor: usize, time_s: f64 },
    /// From `time_s`, motor `motor`'s speed reading is stuck at its value then.
    RpmStuck { motor: usize, time_s: f64 },
}

/// What to fly.
#[derive(Debug, Clone)]
pub struct Setup {
    pub seed: u64,
    pub scenario: Scenario,
    pub duration_s: f64,
    pub faults: Vec<FailureEvent>,
    pub telemetry: Vec<TelemetryFault>,
    pub fdi: FdiMode,
}

impl Setup {
    pub fn hover(seed: u64, duration_s: f64) -> Self {
        Setup {
            seed,
            scenario: Scenario::Hover,
            duration_s,
            faults: Vec::new(),
            telemetry: Vec::new(),
            fdi: FdiMode::Fused,
        }
    }

    pub fn with_fault(mut self, time_s: f64, fault: Fault) -> Self {
        self.faults.push(FailureEvent { time_s, fault });
        self
    }

    pub fn with_telemetry(mut self, fault: TelemetryFault) -> Self {
        self.telemetry.push(fault);
        self
    }
}

/// What a flight showed.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub detections: Vec<Detection>,
    /// Largest distance from the reference after the climb, m.
    pub max_error_m: f64,
    pub crashed: bool,
    /// Largest missing share of a healthy judged motor the fused detector saw (0 for the
    /// other detectors).
    pub peak_share: f64,
}

/// Flies `setup` in lockstep and returns the FDI's decisions.
pub fn fly(setup: &Setup) -> Outcome {
    let config = Config::paper();
    let plant = perturbed_airframe(&config.airframe);
    let mut sim = Simulator::new(plant, gusty_world(), setup.seed).expect("valid simulator");
    for f in &setup.faults {
        sim.injector_mut().schedule(*f).expect("valid fault");
    }
    let mut controller = FlightController::new(
        &config,
        octoftc::ftc::StrategyKind::Stsmc,
        setup.fdi,
        Vec::new(),
    );
    let e = &config.experiment;
    let items = setup
        .scenario
        .items_for(e.hover_altitude_m, e.square_side_m);
    let plan = MissionPlan::new(items, config.trajectory).expect("valid plan");
    let mut follower = MissionFollower::new(plan, [0.0; 3]);
    let dt = controller.period_s();
    let steps = (setup.duration_s / dt).round() as u64;
    let mut last_imu = ImuSample::default();
    let mut held: [Option<EscSample>; MOTORS] = [None; MOTORS];
    let mut max_error: f64 = 0.0;
    for k in 0..=steps {
        let t = k as f64 * dt;
        sim.step_to(t);
        let imu = sim.read_imu().unwrap_or(last_imu);
        last_imu = imu;
        let position = sim.read_position().unwrap_or(None);
        let mut esc = sim.read_esc().unwrap_or_default();
        for f in &setup.telemetry {
            match *f {
                TelemetryFault::Lost { motor, time_s } if t >= time_s => {
                    let h = held[motor - 1].get_or_insert(esc[motor - 1]);
                    esc[motor - 1] = *h;
                }
                TelemetryFault::RpmStuck { motor, time_s } if t >= time_s => {
                    let h = held[motor - 1].get_or_insert(esc[motor - 1]);
                    esc[motor - 1].speed_rad_s = h.speed_rad_s;
                }
                _ => {}
            }
        }
        let (p, v) = controller.estimate();
        let reference = follower.update(t, p, v);
        let active = t >= octoftc_mission::scenario::TAKEOFF_TIME_S && !sim.crashed();
        let m = Measurements { imu, position, esc };
        let out = controller.step(t, &m, &reference, 0.0, active);
        let _ = sim.set_speeds(&out.command);
        if t >= 10.0 {
            let truth = sim.truth();
            let err: f64 = (0..3)
                .map(|i| (truth.position_m[i] - reference.position[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            max_error = max_error.max(err);
        }
    }
    Outcome {
        detections: controller.detections().to_vec(),
        max_error_m: max_error,
        crashed: sim.crashed(),
        peak_share: match controller.fdi() {
            octoftc::fdi::Fdi::Fused(f) => f.peak_missing_share(),
            _ => 0.0,
        },
    }
}

/// Median, 95th percentile and largest of `v` (sorted in place).
pub fn stats(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let med = if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    };
    let p95 = v[((0.95 * n as f64).ceil() as usize).clamp(1, n) - 1];
    (med, p95, v[n - 1])
}
