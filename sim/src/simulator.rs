//! The simulator: rigid body, motors, wind, ground, sensors and failure injection, stepped at
//! the physics rate, behind the hal device traits.

use nalgebra::Vector3;
use octoftc_hal::{
    Airframe, ErrorKind, ErrorType, EscSample, EscTelemetry, Imu, ImuSample, MotorCommand,
    MotorOutputs, PositionSample, PositionSource, MOTORS,
};

use crate::config::{SimConfig, SimConfigError};
use crate::injector::{FailureInjector, Fault, FaultError, MotorFailure};
use crate::motors::{momentum, MotorBank, MotorMode, RotorModel, RotorWrench, StageSpeeds};
use crate::plant::Plant;
use crate::rigid_body::{MassProperties, RigidBody, Stage, Wrench};
use crate::sensors::{
    stream_rng, EscImperfections, EscSensor, ImuImperfections, ImuSensor, Mocap, STREAM_ACCEL,
    STREAM_ACCEL_VIBRATION, STREAM_AHRS_DRIFT, STREAM_ESC, STREAM_ESC_DROPOUT, STREAM_IMU,
    STREAM_MOCAP, STREAM_PLANT, STREAM_VIBRATION, STREAM_WIND,
};
use crate::wind::WindModel;

/// What really happens, for logging and scoring (a controller must use the sensors instead).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TruthState {
    /// Simulator time, s.
    pub time_s: f64,
    /// Position [x, y, z], m, earth frame, z up.
    pub position_m: [f64; 3],
    /// Velocity, m/s, earth frame.
    pub velocity_m_s: [f64; 3],
    /// Attitude [roll phi, pitch theta, yaw psi], rad, ZYX Euler angles.
    pub attitude_rad: [f64; 3],
    /// Body rates [p, q, r], rad/s.
    pub body_rates_rad_s: [f64; 3],
    /// Specific force (what an accelerometer measures: non-gravitational force over mass),
    /// m/s^2, body frame: rotor thrust and airframe drag in flight, the ground's support on
    /// the ground.
    pub specific_force_m_s2: [f64; 3],
    /// Rotor speeds, rad/s (index 0 = motor 1).
    pub motor_speed_rad_s: [f64; MOTORS],
    /// True motor currents, A: from each motor's shaft torque (see
    /// [`MotorBank::currents`]); `Airframe::motor_current_a` for a healthy motor at a steady
    /// speed.
    pub motor_current_a: [f64; MOTORS],
    /// Effectiveness of each motor: the fraction of its thrust the command still gets (1
    /// healthy, l for a partial loss, 0 for every complete loss).
    pub effectiveness: [f64; MOTORS],
    /// Thrust of each rotor after coaxial interference, N (along body +z).
    pub motor_thrust_n: [f64; MOTORS],
    /// Shaft torque of each motor on its rotor, N m, positive in the rotor's direction of
    /// turning (`Q_m = I_r w' + l Kt w^2`; its reaction acts on the body).
    pub motor_torque_nm: [f64; MOTORS],
    /// Torque of all rotors on the body [roll, pitch, yaw], N m, body frame: thrust moments,
    /// motor reactions and the rotors' gyroscopic torque.
    pub rotor_torque_nm: [f64; 3],
    /// Wind velocity at the vehicle, m/s, earth frame.
    pub wind_m_s: [f64; 3],
    /// Whether the vehicle rests on the ground.
    pub on_ground: bool,
}

/// Error of the simulated devices.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A motor command is NaN, infinite or negative; the whole command was refused and the
    /// previous one stays in force.
    #[error(
        "motor {motor}: command {value} rad/s is not a finite number >= 0 (previous command kept)"
    )]
    InvalidCommand { motor: usize, value: f64 },
    /// No sample of this sensor is old enough to have arrived yet (start-up, within latency).
    #[error("{sensor}: no sample has arrived yet")]
    NoSample { sensor: &'static str },
}

impl octoftc_hal::Error for SimError {
    fn kind(&self) -> ErrorKind {
        match self {
            SimError::InvalidCommand { .. } => ErrorKind::InvalidValue,
            SimError::NoSample { .. } => ErrorKind::Timeout,
        }
    }
}

/// The simulated octorotor. See the crate documentation for the stepping contract.
#[derive(Debug, Clone)]
pub struct Simulator {
    airframe: Airframe,
    config: SimConfig,
    plant: Plant,
    weight_n: f64,
    seed: u64,
    rotor: RotorModel,
    mass: MassProperties,
    motors: MotorBank,
    body: RigidBody,
    command: MotorCommand,
    wind: WindModel,
    mocap: Mocap,
    imu: ImuSensor,
    esc: EscSensor,
    injector: FailureInjector,
    truth: TruthState,
    step: u64,
    /// `step` over the physics rate, s: kept with the counter, read several times a step.
    now_s: f64,
    dt: f64,
    on_ground: bool,
    crashed: bool,
    max_impact_m_s: f64,
    cos_crash_tilt: f64,
    /// The rotors at the end of the last step, where the next one starts.
    last_end: Option<StepEnd>,
    /// The rotors' momentum coefficients ([`MotorBank::momentum_coeffs`]) with the bell-only
    /// flags they were taken for: the inertias change only when a rotor loses its propeller
    /// or gets it back, so they are taken anew only then, not on every physics step.
    momentum_coeffs: Option<([bool; MOTORS], [f64; MOTORS])>,
    /// The physics step's stage speeds, kept between steps (every field written each step):
    /// a fresh buffer would be 384 zeroed bytes a step.
    stages: Option<Box<StageSpeeds>>,
    /// The truth's Euler angles and specific force are behind the body: they are computed
    /// when read (a sensor sample, the end of a step or of `step_to`), not on every physics
    /// step in between; `thrust_n` is the rotors' thrust they were left at.
    attitude_stale: bool,
    thrust_n: f64,
    /// A motor fault came since the truth's effectiveness was written: it follows the motors'
    /// modes and effectiveness, which only a fault changes (a desync's stall cut leaves it 0).
    motors_changed: bool,
}

/// What the rotors gave at the end of a step and what that depended on: a step that starts
/// with the same speeds, effectiveness and inertias starts with the same thrusts and momentum.
#[derive(Debug, Clone, Copy)]
struct StepEnd {
    speed: [f64; MOTORS],
    effectiveness: [f64; MOTORS],
    bell_only: [bool; MOTORS],
    thrusts: RotorWrench,
    momentum: f64,
}

impl StepEnd {
    fn starts(&self, speed: &[f64; MOTORS], motors: &MotorBank) -> bool {
        let same = |a: &[f64; MOTORS], b: &[f64; MOTORS]| {
            a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
        };
        same(&self.speed, speed)
            && same(&self.effectiveness, &motors.effectiveness)
            && self.bell_only == motors.bell_only
    }
}

impl Simulator {
    /// A vehicle resting on the ground at the origin, level, heading 0, motors stopped.
    /// `seed` seeds every random stream (sensor noise, gusts, and the plant drawn from
    /// `config.plant`, see [`Simulator::plant`]).
    pub fn new(airframe: Airframe, config: SimConfig, seed: u64) -> Result<Self, SimConfigError> {
        airframe.validate()?;
        config.validate()?;
        let dt = config.dt_s();
        let plant = Plant::draw(
            &airframe,
            &config.plant,
            &mut stream_rng(seed, STREAM_PLANT),
        );
        let mut rotor = RotorModel::new(&airframe);
        rotor.kf = plant.thrust_coeff;
        rotor.kt = plant.drag_coeff;
        rotor.alpha = plant.coaxial_efficiency;
        for i in 0..MOTORS {
            rotor.x[i] -= plant.cg_offset_m[0];
            rotor.y[i] -= plant.cg_offset_m[1];
        }
        let mut motors = MotorBank::new(&airframe, dt);
        motors.set_motor_constants(
            &plant.torque_constant_nm_per_a,
            &plant.no_load_current_a,
            &plant.rotor_inertia_kg_m2,
            &plant.bell_inertia_kg_m2,
        );
        motors.set_time_constants(&plant.motor_time_constant_s);
        motors.set_drag_coeffs(&plant.drag_coeff);
        let mut aero = config.aero.clone();
        for k in 0..3 {
            aero.wind_mean_m_s[k] += plant.wind_mean_m_s[k];
        }
        let (mocap, imu, esc) = Self::sensors(&config, &plant, seed);
        let mut sim = Simulator {
            rotor,
            mass: MassProperties {
                mass_kg: plant.mass_kg,
                inertia: Vector3::from(plant.inertia_kg_m2),
            },
            weight_n: plant.mass_kg * airframe.gravity_m_s2,
            motors,
            body: RigidBody::default(),
            command: MotorCommand::default(),
            wind: WindModel::new(&aero, dt, stream_rng(seed, STREAM_WIND)),
            mocap,
            imu,
            esc,
            injector: FailureInjector::new(),
            truth: TruthState::default(),
            step: 0,
            now_s: 0.0,
            dt,
            on_ground: true,
            crashed: false,
            max_impact_m_s: 0.0,
            cos_crash_tilt: config.ground.crash_tilt_deg.to_radians().cos(),
            last_end: None,
            momentum_coeffs: None,
            stages: None,
            attitude_stale: false,
            thrust_n: 0.0,
            motors_changed: true,
            airframe,
            config,
            plant,
            seed,
        };
        sim.refresh_truth_now();
        sim.esc.filtered_a = sim.truth.motor_current_a;
        sim.sample_sensors();
        Ok(sim)
    }

    /// Fresh sensors of the plant, each on its own streams of `seed`.
    fn sensors(config: &SimConfig, plant: &Plant, seed: u64) -> (Mocap, ImuSensor, EscSensor) {
        let p = config.physics_rate_hz;
        let mocap = Mocap::new(&config.mocap, p, stream_rng(seed, STREAM_MOCAP));
        let mut imu = ImuSensor::new(&config.imu, p, stream_rng(seed, STREAM_IMU));
        let mut esc = EscSensor::new(
            &config.esc,
            &plant.current_time_constant_scale,
            p,
            stream_rng(seed, STREAM_ESC),
        );
        imu.set_accelerometer(
            Vector3::from(plant.accel_bias_m_s2),
            stream_rng(seed, STREAM_ACCEL),
        );
        let u = &config.plant;
        if !u.is_none() {
            imu.imperfect = Some(ImuImperfections::new(
                Vector3::from(plant.ahrs_bias_rad),
                Vector3::from(plant.gyro_bias_rad_s),
                u.ahrs_drift_std_deg.to_radians(),
                u.ahrs_drift_time_constant_s,
                config.imu.rate_hz,
                u.gyro_vibration_std_rad_s,
                u.accel_vibration_std_m_s2,
                stream_rng(seed, STREAM_AHRS_DRIFT),
                stream_rng(seed, STREAM_VIBRATION),
                stream_rng(seed, STREAM_ACCEL_VIBRATION),
            ));
            esc.imperfect = Some(EscImperfections {
                gain: plant.current_gain,
                offset_a: plant.current_offset_a,
                current_quantum_a: u.esc_current_quantum_a,
                speed_quantum_rad_s: u.esc_speed_quantum_rad_s,
                dropout_probability: u.esc_dropout_probability,
                dropout_rng: stream_rng(seed, STREAM_ESC_DROPOUT),
            });
        }
        (mocap, imu, esc)
    }

    /// A vehicle hovering level at `position_m` (earth frame, heading 0): every motor at the
    /// hover speed ([`Simulator::hover_speed_rad_s`]), commanded to stay there, current sensors
    /// settled on the hover current. At z <= 0 it rests on the ground instead.
    pub fn new_hovering(
        airframe: Airframe,
        config: SimConfig,
        seed: u64,
        position_m: [f64; 3],
    ) -> Result<Self, SimConfigError> {
        if let Some(k) = position_m.iter().position(|v| !v.is_finite()) {
            return Err(SimConfigError::Invalid {
                field: format!("position_m[{k}]"),
                reason: "must be finite".into(),
            });
        }
        let mut sim = Simulator::new(airframe, config, seed)?;
        let w = sim.hover_speed_rad_s().min(sim.motors.max_speed());
        sim.motors.speed = [w; MOTORS];
        sim.command.speed_rad_s = [w; MOTORS];
        sim.body.position = Vector3::from(position_m);
        if position_m[2] < 0.0 {
            sim.body.position.z = 0.0;
        }
        sim.on_ground = sim.body.position.z <= 0.0;
        sim.refresh_truth_now();
        sim.esc.filtered_a = sim.truth.motor_current_a;
        // Replace the start-up samples taken by `new` with ones of the hovering state.
        let filtered = sim.esc.filtered_a;
        (sim.mocap, sim.imu, sim.esc) = Self::sensors(&sim.config, &sim.plant, sim.seed);
        sim.esc.filtered_a = filtered;
        sim.sample_sensors();
        Ok(sim)
    }

    /// Rotor speed at which eight equal healthy motors carry the plant's weight:
    /// `sum alpha_i S Kf_i w^2 = m g` with the plant's values (the nominal airframe's in the
    /// paper's world), rad/s. This is the plant's truth: a controller should use its model.
    pub fn hover_speed_rad_s(&self) -> f64 {
        self.rotor.hover_speed_rad_s(self.weight_n)
    }

    /// The plant this flight flies (drawn from `config.plant` and the seed).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Simulator time, s: the step counter times the physics period.
    pub fn time_s(&self) -> f64 {
        self.now_s
    }

    /// Number of physics steps taken.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Physics period, s.
    pub fn dt_s(&self) -> f64 {
        self.dt
    }

    pub fn airframe(&self) -> &Airframe {
        &self.airframe
    }

    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The true state after the last step.
    pub fn truth(&self) -> &TruthState {
        &self.truth
    }

    /// The rigid body itself (quaternion attitude).
    pub fn rigid_body(&self) -> &RigidBody {
        &self.body
    }

    /// Sets the body rates [p, q, r], rad/s (an initial condition, e.g. for tests); the truth
    /// reflects it at once.
    pub fn set_body_rates(&mut self, rates_rad_s: [f64; 3]) {
        self.body.rates = Vector3::from(rates_rad_s);
        self.refresh_truth_now();
    }

    /// The command in force.
    pub fn command(&self) -> &MotorCommand {
        &self.command
    }

    pub fn injector(&self) -> &FailureInjector {
        &self.injector
    }

    /// Schedule faults or queue immediate ones (applied at the start of the next step).
    pub fn injector_mut(&mut self) -> &mut FailureInjector {
        &mut self.injector
    }

    /// Applies a fault now, at the current time (recorded in the injector's `applied`); the
    /// truth reflects it at once.
    pub fn inject_now(&mut self, fault: Fault) -> Result<(), FaultError> {
        fault.validate()?;
        let t = self.time_s();
        self.apply_fault(t, fault);
        self.refresh_truth_now();
        Ok(())
    }

    /// Sets the motor speed command, rad/s, held until the next command. Values above the
    /// largest speed are clamped by the motors; a NaN, infinite or negative value refuses the
    /// whole command and keeps the previous one.
    pub fn set_command(&mut self, command: &MotorCommand) -> Result<(), SimError> {
        let w = &command.speed_rad_s;
        // `0 <= v < inf` is finite and not negative (NaN fails it): one comparison pair a
        // motor for the valid command of every step, the refused motor searched only then.
        if w.iter().all(|v| (0.0..f64::INFINITY).contains(v)) {
            self.command = *command;
            return Ok(());
        }
        match w.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
            Some(i) => Err(SimError::InvalidCommand {
                motor: i + 1,
                value: w[i],
            }),
            None => {
                self.command = *command;
                Ok(())
            }
        }
    }

    /// Whether the vehicle has crashed: touched down faster than
    /// `sim.ground.crash_impact_speed_m_s` after having been airborne, or tilted beyond
    /// `sim.ground.crash_tilt_deg`. Latched.
    pub fn crashed(&self) -> bool {
        self.crashed
    }

    /// Largest vertical speed at touchdown so far, m/s (0 if it never touched down).
    pub fn max_impact_speed_m_s(&self) -> f64 {
        self.max_impact_m_s
    }

    /// Whether the vehicle rests on the ground.
    pub fn on_ground(&self) -> bool {
        self.on_ground
    }

    /// Advances whole physics steps until `time_s() >= t_s` (a target within a millionth of a
    /// step of a step boundary counts as reached). Does nothing if `t_s` is not later.
    pub fn step_to(&mut self, t_s: f64) {
        let tol = 1e-6 * self.dt;
        while self.time_s() < t_s - tol {
            self.advance();
        }
        self.settle_attitude();
    }

    /// Advances one physics step.
    pub fn step(&mut self) {
        self.advance();
        self.settle_attitude();
    }

    /// The truth's Euler angles and specific force of the body as it is now, if they are
    /// behind it (the body, wind and ground contact are still those of the step's end).
    fn settle_attitude(&mut self) {
        if self.attitude_stale {
            self.truth.attitude_rad = self.body.euler();
            self.truth.specific_force_m_s2 = self.specific_force(self.thrust_n).into();
            self.attitude_stale = false;
        }
    }

    /// What the accelerometers feel under rotor thrust `thrust_n`: on the ground its support
    /// holds the body still (the weight's reaction), in flight the thrust and the drag.
    fn specific_force(&self, thrust_n: f64) -> Vector3<f64> {
        let b = &self.body;
        if self.on_ground {
            b.attitude.inverse() * Vector3::new(0.0, 0.0, self.airframe.gravity_m_s2)
        } else {
            let drag = -(b.velocity - self.wind.velocity()) * self.config.aero.drag_coeff_n_s_m;
            Vector3::new(0.0, 0.0, thrust_n / self.mass.mass_kg)
                + b.attitude.inverse() * (drag / self.mass.mass_kg)
        }
    }

    /// One physics step; the truth's Euler angles are left behind unless a sensor samples them.
    fn advance(&mut self) {
        let t = self.time_s();
        if self.injector.any_due(t) {
            while let Some(f) = self.injector.pop_due(t) {
                self.apply_fault(t, f);
            }
        }

        let mut stages = self.stages.take().unwrap_or_default();
        self.motors
            .stage_speeds_into(&self.command.speed_rad_s, &mut stages);
        let l = self.motors.effectiveness;
        let wind = self.wind.velocity();
        let gravity = Vector3::new(0.0, 0.0, -self.weight_n);
        let c_drag = self.config.aero.drag_coeff_n_s_m;
        // The rotors depend on the speeds only, which are known at the three stage times.
        let hc = match self.momentum_coeffs {
            Some((bell_only, c)) if bell_only == self.motors.bell_only => c,
            _ => {
                let c = self.motors.momentum_coeffs(&self.rotor.yaw_sign);
                self.momentum_coeffs = Some((self.motors.bell_only, c));
                c
            }
        };
        let (thrusts_start, h_start) = match self.last_end {
            Some(e) if e.starts(&stages.start, &self.motors) => (e.thrusts, e.momentum),
            _ => (
                self.rotor.thrusts(&stages.start, &l),
                momentum(&hc, &stages.start),
            ),
        };
        let r_start = self.rotor.with_yaw(thrusts_start, &stages.q_start);
        let r_mid = self.rotor.wrench(&stages.mid, &l, &stages.q_mid);
        let thrusts_end = self.rotor.thrusts(&stages.end, &l);
        let r_end = self.rotor.with_yaw(thrusts_end, &stages.q_end);
        let h_mid = momentum(&hc, &stages.mid);
        let h_end = momentum(&hc, &stages.end);
        self.last_end = Some(StepEnd {
            speed: stages.end,
            effectiveness: l,
            bell_only: self.motors.bell_only,
            thrusts: thrusts_end,
            momentum: h_end,
        });
        let wrench = |stage: Stage, b: &RigidBody| {
            let (r, h) = match stage {
                Stage::Start => (&r_start, h_start),
                Stage::Mid => (&r_mid, h_mid),
                Stage::End => (&r_end, h_end),
            };
            Wrench {
                force_earth: b.thrust_plus_gravity(r.thrust_n, &gravity)
                    - (b.velocity - wind) * c_drag,
                torque_body: r.torque_nm + gyroscopic(&b.rates, h),
            }
        };

        if self.on_ground && wrench(Stage::Start, &self.body).force_earth.z > 0.0 {
            self.on_ground = false;
        }
        if !self.on_ground {
            self.body.rk4_step(self.dt, &self.mass, wrench);
            if self.body.position.z < 0.0 {
                self.touch_down();
            }
        }

        self.motors.finish_step(&stages);
        self.wind.advance();
        self.step += 1;
        self.now_s = self.step as f64 / self.config.physics_rate_hz;
        self.refresh_truth(
            &stages,
            &r_end.motor_thrust_n,
            r_end.thrust_n,
            &r_end.torque_nm,
            h_end,
        );
        self.esc.filter(&self.truth.motor_current_a);
        if self.body.cos_tilt() < self.cos_crash_tilt {
            self.crashed = true;
        }
        self.sample_sensors();
        self.stages = Some(stages);
    }

    /// Ground contact after a step that went below z = 0: the ground stops the vehicle
    /// (no sinking, no bounce) and holds it (no sliding, no rotation).
    fn touch_down(&mut self) {
        let impact = (-self.body.velocity.z).max(0.0);
        self.max_impact_m_s = self.max_impact_m_s.max(impact);
        if impact > self.config.ground.crash_impact_speed_m_s {
            self.crashed = true;
        }
        self.body.position.z = 0.0;
        self.body.velocity = Vector3::zeros();
        self.body.rates = Vector3::zeros();
        self.on_ground = true;
    }

    fn apply_fault(&mut self, t: f64, fault: Fault) {
        self.motors_changed = true;
        match fault {
            Fault::MotorFailure { motor, failure } => {
                let i = motor - 1;
                match failure {
                    MotorFailure::Partial { effectiveness } => {
                        self.motors.set_mode(i, MotorMode::Driven);
                        self.motors.effectiveness[i] = effectiveness;
                    }
                    MotorFailure::Stop => self.motors.set_mode(i, MotorMode::Freewheel),
                    MotorFailure::Brake => self.motors.set_mode(i, MotorMode::Braking),
                    MotorFailure::Seize => self.motors.set_mode(i, MotorMode::Seized),
                    MotorFailure::PropLoss => self.motors.set_mode(i, MotorMode::PropLost),
                    MotorFailure::Desync => self.motors.set_mode(i, MotorMode::Desync),
                }
            }
            Fault::MotorRestore { motor } => self.motors.restore(motor - 1),
            Fault::PositionDropout { duration_s } => {
                self.mocap.dropout_until_s = self.mocap.dropout_until_s.max(t + duration_s);
            }
            Fault::PositionBias { offset_m } => self.mocap.bias = Vector3::from(offset_m),
            Fault::GyroBias { bias_rad_s } => self.imu.gyro_bias = Vector3::from(bias_rad_s),
            Fault::ImuStuck { duration_s } => {
                self.imu.stuck_until_s = self.imu.stuck_until_s.max(t + duration_s);
            }
            Fault::ImuDropout { duration_s } => {
                self.imu.dropout_until_s = self.imu.dropout_until_s.max(t + duration_s);
            }
            Fault::CurrentSensorZero { motor } => self.esc.zeroed[motor - 1] = true,
            Fault::CurrentSensorRestore { motor } => {
                self.esc.zeroed[motor - 1] = false;
                self.esc.current_stuck[motor - 1] = false;
            }
            Fault::CurrentSensorStuck { motor } => self.esc.current_stuck[motor - 1] = true,
            Fault::RpmSensorStuck { motor } => self.esc.rpm_stuck[motor - 1] = true,
            Fault::EscTelemetryLost { motor } => self.esc.lost[motor - 1] = true,
            Fault::EscTelemetryRestore { motor } => self.esc.restore(motor - 1),
        }
        self.injector.record(t, fault);
    }

    /// The truth of the state as it is now, between steps (after construction or an immediate
    /// fault): the stage-start values of the coming step.
    fn refresh_truth_now(&mut self) {
        let stages = self.motors.stage_speeds(&self.command.speed_rad_s);
        let r = self
            .rotor
            .wrench(&stages.start, &self.motors.effectiveness, &stages.q_start);
        let h = self
            .motors
            .angular_momentum(&self.rotor.yaw_sign, &stages.start);
        let stages = StageSpeeds {
            end: self.motors.speed,
            q_end: stages.q_start,
            ..stages
        };
        self.refresh_truth(&stages, &r.motor_thrust_n, r.thrust_n, &r.torque_nm, h);
        self.settle_attitude();
    }

    fn refresh_truth(
        &mut self,
        stages: &StageSpeeds,
        motor_thrust_n: &[f64; MOTORS],
        thrust_n: f64,
        rotor_torque_nm: &Vector3<f64>,
        rotor_momentum: f64,
    ) {
        let b = &self.body;
        let torque = rotor_torque_nm + gyroscopic(&b.rates, rotor_momentum);
        // Written field by field (the exhaustive pattern keeps every field written): a new
        // TruthState built and copied in costs a copy of its few hundred bytes every step.
        let now_s = self.time_s();
        let m = &self.motors;
        let TruthState {
            time_s,
            position_m,
            velocity_m_s,
            // Left to `settle_attitude` (two atan2 and an asin, a rotation; read every other
            // step at most).
            attitude_rad: _,
            body_rates_rad_s,
            specific_force_m_s2: _,
            motor_speed_rad_s,
            motor_current_a,
            effectiveness,
            motor_thrust_n: thrust_of_motor,
            motor_torque_nm,
            rotor_torque_nm: torque_of_rotors,
            wind_m_s,
            on_ground,
        } = &mut self.truth;
        *time_s = now_s;
        *position_m = b.position.into();
        *velocity_m_s = b.velocity.into();
        self.attitude_stale = true;
        self.thrust_n = thrust_n;
        *body_rates_rad_s = b.rates.into();
        *motor_speed_rad_s = m.speed;
        *motor_current_a = m.currents(&stages.end, &stages.q_end);
        if self.motors_changed {
            for (i, e) in effectiveness.iter_mut().enumerate() {
                *e = if m.mode[i] == MotorMode::Driven {
                    m.effectiveness[i]
                } else {
                    0.0
                };
            }
            self.motors_changed = false;
        }
        *thrust_of_motor = *motor_thrust_n;
        *motor_torque_nm = stages.q_end;
        *torque_of_rotors = torque.into();
        *wind_m_s = self.wind.velocity().into();
        *on_ground = self.on_ground;
    }

    fn sample_sensors(&mut self) {
        let t = self.time_s();
        if self.mocap.due(self.step) || self.imu.due(self.step) {
            self.settle_attitude();
        }
        self.mocap.sample(self.step, t, &self.truth);
        self.imu.sample(self.step, t, &self.truth);
        self.esc.sample(self.step, &self.truth);
    }

    /// Newest motion-capture fix that has arrived (`None` before the first).
    pub fn position_sample(&self) -> Option<PositionSample> {
        self.mocap.read(self.step)
    }

    /// Newest IMU sample that has arrived (`None` within the latency after start).
    pub fn imu_sample(&self) -> Option<ImuSample> {
        self.imu.read(self.step)
    }

    /// Newest ESC telemetry that has arrived.
    pub fn esc_sample(&self) -> Option<[EscSample; MOTORS]> {
        self.esc.read(self.step)
    }
}

/// Gyroscopic torque on the body of rotors with angular momentum `h` (N m s) along body +z
/// turning with the body at `rates`: `-omega x (0, 0, h)`.
fn gyroscopic(rates: &Vector3<f64>, h: f64) -> Vector3<f64> {
    Vector3::new(-rates.y * h, rates.x * h, 0.0)
}

impl ErrorType for Simulator {
    type Error = SimError;
}

impl MotorOutputs for Simulator {
    fn set_speeds(&mut self, command: &MotorCommand) -> Result<(), SimError> {
        self.set_command(command)
    }
}

impl EscTelemetry for Simulator {
    fn read_esc(&mut self) -> Result<[EscSample; MOTORS], SimError> {
        self.esc_sample()
            .ok_or(SimError::NoSample { sensor: "esc" })
    }
}

impl Imu for Simulator {
    fn read_imu(&mut self) -> Result<ImuSample, SimError> {
        self.imu_sample()
            .ok_or(SimError::NoSample { sensor: "imu" })
    }
}

impl PositionSource for Simulator {
    fn read_position(&mut self) -> Result<Option<PositionSample>, SimError> {
        Ok(self.position_sample())
    }
}

#[cfg(test)]
mod tests;
