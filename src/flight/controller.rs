//! The flight controller: one control step from measurements and a reference to motor
//! commands. Estimator -> position loop -> shared sliding core -> FTC strategy (with its
//! allocation) -> motor speeds; the FDI watches commands and currents. Pure: the caller owns
//! the clock and the devices, so the same code runs in lockstep simulation and in real time.

use crate::allocation::{speed_for_force, Allocation, Allocator, Vector4, Vector8};
use crate::config::Config;
use crate::control::estimator::{
    euler_rates, thrust_acceleration, AttitudeTrig, PositionEstimator,
};
use crate::control::{
    AxisReference, CoreOutput, PositionLoop, PositionReference, SlidingCore, SubsystemState,
    TiltReference, AXES,
};
use crate::fdi::{Detection, Fdi, FdiInput, FdiMode, FdiStatus, ScheduledFault};
use crate::ftc::{self, FtcStrategy, HealthStatus, StrategyKind};
use octoftc_hal::{Airframe, EscSample, ImuSample, MotorCommand, PositionSample, MOTORS};

/// Estimated altitude above which the vehicle is taken to fly, m.
const AIRBORNE_ABOVE_M: f64 = 0.05;
/// Vertical loop of a blind step (no attitude): stiffness, 1/s^2, and damping, 1/s. Soft
/// (about 1.4 rad/s, damping 1): the thrust only has to follow a slow sink.
const BLIND_KP: f64 = 2.0;
const BLIND_KD: f64 = 2.8;
/// Collective thrust of a blind step, as a share of the weight: never so little that the
/// vehicle falls, never so much that an error of the estimate makes it climb away.
const BLIND_THRUST_RANGE: (f64, f64) = (0.6, 1.15);

/// What the controller reads in one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurements {
    pub imu: ImuSample,
    /// Latest position fix (None before the first).
    pub position: Option<PositionSample>,
    pub esc: [EscSample; MOTORS],
}

/// What one step produced.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    pub command: MotorCommand,
    pub demand: Vector4,
    pub allocation: Allocation,
    pub tilt: TiltReference,
    pub core: CoreOutput,
    /// FDI decisions taken in this step.
    pub detections: Vec<Detection>,
    /// Estimated position and velocity (earth frame, z up).
    pub position: [f64; 3],
    pub velocity: [f64; 3],
}

/// The control pipeline of one vehicle.
pub struct FlightController {
    airframe: Airframe,
    dt: f64,
    estimator: PositionEstimator,
    position_loop: PositionLoop,
    core: SlidingCore,
    strategy: Box<dyn FtcStrategy>,
    fdi: Fdi,
    last_command: MotorCommand,
    model_thrust: f64,
    integrate: [bool; AXES],
    unallocated_tolerance: [f64; AXES],
    engaged: bool,
    /// Allocates the collective thrust of a blind step on the motors the FDI left.
    blind_allocator: Allocator,
}

impl FlightController {
    /// `paper_schedule` feeds the paper-mode FDI (it is told the injections in advance).
    pub fn new(
        config: &Config,
        strategy: StrategyKind,
        fdi_mode: FdiMode,
        paper_schedule: Vec<ScheduledFault>,
    ) -> Self {
        let a = &config.airframe;
        let gains = config.gains.smc();
        let strategy = ftc::build(
            strategy,
            a,
            &gains,
            config.allocation.anti_saturation(),
            &config.ftc(),
        );
        let fdi = Fdi::new(fdi_mode, a, &config.fdi, paper_schedule);
        Self {
            airframe: a.clone(),
            dt: 1.0 / config.control.rate_hz,
            estimator: PositionEstimator::new([0.0; 3], config.control.estimator_noise()),
            position_loop: PositionLoop::new(
                config.position.smc(),
                config.position.max_tilt_deg.to_radians(),
                a.gravity_m_s2,
            ),
            core: SlidingCore::with_trim(
                a,
                gains,
                config.control.trim_time_constant_s,
                config.control.trim_limit,
            ),
            strategy,
            fdi,
            last_command: MotorCommand::default(),
            model_thrust: 0.0,
            integrate: [true; AXES],
            unallocated_tolerance: [
                0.01 * a.weight_n(),
                0.01 * a.max_roll_pitch_torque_nm,
                0.01 * a.max_roll_pitch_torque_nm,
                0.01 * a.max_yaw_torque_nm,
            ],
            engaged: false,
            blind_allocator: Allocator::new(a, config.allocation.anti_saturation()),
        }
    }

    pub fn period_s(&self) -> f64 {
        self.dt
    }

    pub fn strategy(&self) -> StrategyKind {
        self.strategy.kind()
    }

    /// Switches the FTC strategy in flight: the estimator, sliding core and FDI keep their
    /// state; the new strategy reconfigures from the FDI status at its first step.
    pub fn set_strategy(&mut self, strategy: Box<dyn FtcStrategy>) {
        self.strategy = strategy;
    }

    pub fn health(&self) -> Option<&HealthStatus> {
        self.strategy.health()
    }

    /// The health of this airframe with the motors giving `effectiveness` (exact LPs: for a
    /// rare check such as arming with injected failures, never per step).
    pub fn assess(&self, effectiveness: &[f64; MOTORS]) -> HealthStatus {
        crate::ftc::HealthAssessor::new(&self.airframe, self.blind_allocator.clone())
            .assess(&Vector8::from_row_slice(effectiveness))
    }

    pub fn fdi_status(&self) -> &FdiStatus {
        self.fdi.status()
    }

    pub fn detections(&self) -> &[Detection] {
        self.fdi.detections()
    }

    /// The detector itself (for its diagnostics).
    pub fn fdi(&self) -> &Fdi {
        &self.fdi
    }

    pub fn estimate(&self) -> ([f64; 3], [f64; 3]) {
        (self.estimator.position(), self.estimator.velocity())
    }

    /// One control step at time `t`. `active` false (on the ground, disarmed) stops the
    /// motors and keeps the integrators at rest.
    pub fn step(
        &mut self,
        t: f64,
        m: &Measurements,
        reference: &PositionReference,
        yaw_ref: f64,
        active: bool,
    ) -> StepOutput {
        self.step_with_tilt(t, m, reference, yaw_ref, active, None)
    }

    /// As [`step`](Self::step); with `tilt` ([roll, pitch], rad) the position loop is bypassed
    /// and the attitude flown is that one, each angle limited to POS_TILT_MAX as the loop's
    /// own output is (offboard attitude). The altitude is still the reference's.
    pub fn step_with_tilt(
        &mut self,
        t: f64,
        m: &Measurements,
        reference: &PositionReference,
        yaw_ref: f64,
        active: bool,
        tilt: Option<[f64; 2]>,
    ) -> StepOutput {
        let dt = self.dt;
        let att = m.imu.attitude_rad;
        let trig = AttitudeTrig::new(att);
        let (pos, vel) = self.estimate_state(&trig, m, active);
        // The FDI judges the command sent over the last step against what the devices and the
        // body show now; off the ground only is the body's motion evidence.
        let detections = self.fdi.update(&FdiInput {
            t,
            dt,
            command: &self.last_command,
            esc: &m.esc,
            imu: &m.imu,
            airborne: self.engaged && pos[2] > AIRBORNE_ABOVE_M,
        });

        if !active {
            return self.step_inactive(detections, pos, vel);
        }
        self.engaged = true;

        let heading = (trig.sin[2], trig.cos[2]);
        let airborne = pos[2] > AIRBORNE_ABOVE_M;
        let tilt = match tilt.filter(|t| t.iter().all(|a| a.is_finite())) {
            Some(tilt) => self.commanded_tilt(tilt),
            None => self
                .position_loop
                .update(&pos, &vel, reference, heading, dt, airborne),
        };
        let state = SubsystemState {
            z: pos[2],
            dz: vel[2],
            angles: att,
            angle_rates: euler_rates(&trig, m.imu.gyro_rad_s),
        };
        let refs = axis_references(reference, &tilt, yaw_ref);
        let core = self
            .core
            .update(&state, &refs, dt, self.integrate, airborne);
        let out = self.strategy.step(&core, self.fdi.status(), dt);
        let alloc = out.allocation;
        for i in 0..AXES {
            self.integrate[i] = alloc.unallocated[i].abs() <= self.unallocated_tolerance[i];
        }
        let command = self.command_for(&alloc);
        StepOutput {
            command,
            demand: out.demand,
            allocation: alloc,
            tilt,
            core,
            detections,
            position: pos,
            velocity: vel,
        }
    }

    /// Estimation: propagates with the thrust the motors should be giving (none while the
    /// vehicle is inactive and not engaged), then fuses the fix; the estimated position and
    /// velocity.
    fn estimate_state(
        &mut self,
        trig: &AttitudeTrig,
        m: &Measurements,
        active: bool,
    ) -> ([f64; 3], [f64; 3]) {
        let a = &self.airframe;
        let accel = if active || self.engaged {
            thrust_acceleration(trig, self.model_thrust, a.mass_kg, a.gravity_m_s2)
        } else {
            [0.0; 3]
        };
        self.estimator.predict(accel, self.dt);
        if let Some(fix) = m.position {
            self.estimator.correct(fix.position_m, fix.time_s);
        }
        (self.estimator.position(), self.estimator.velocity())
    }

    /// The step when not active (on the ground, disarmed): the motors stopped, the loops and
    /// the modelled thrust at rest; the FDI's `detections` still reported.
    fn step_inactive(
        &mut self,
        detections: Vec<Detection>,
        pos: [f64; 3],
        vel: [f64; 3],
    ) -> StepOutput {
        self.engaged = false;
        self.core.reset();
        self.position_loop.reset();
        self.model_thrust = 0.0;
        self.last_command = MotorCommand::default();
        let zero = self.strategy_step_idle();
        StepOutput {
            command: self.last_command,
            demand: Vector4::zeros(),
            allocation: zero,
            tilt: TiltReference::default(),
            core: CoreOutput::default(),
            detections,
            position: pos,
            velocity: vel,
        }
    }

    /// The attitude of an offboard tilt command ([roll, pitch], rad, finite), each angle
    /// limited as the position loop's own output is; the position loop is put at rest.
    fn commanded_tilt(&mut self, [roll, pitch]: [f64; 2]) -> TiltReference {
        // Its integrators would otherwise hold what they wound before, and kick when
        // position control comes back.
        self.position_loop.reset();
        let max = self.position_loop.max_tilt_rad();
        TiltReference {
            roll: roll.clamp(-max, max),
            pitch: pitch.clamp(-max, max),
            accel: [0.0; 2],
        }
    }

    /// The motor speeds of an allocation; the modelled thrust follows it through the motor lag.
    fn command_for(&mut self, alloc: &Allocation) -> MotorCommand {
        let a = &self.airframe;
        let lag = (self.dt / a.motor_time_constant_s).min(1.0);
        let mut command = MotorCommand::default();
        for i in 0..MOTORS {
            command.speed_rad_s[i] = speed_for_force(a, alloc.forces[i]);
        }
        self.model_thrust += (alloc.achieved[0] - self.model_thrust) * lag;
        self.last_command = command;
        command
    }

    /// One step without attitude feedback (the IMU is lost): attitude cannot be closed on, so
    /// no torque is asked of the motors, and the collective thrust tracks the reference's
    /// altitude on the position estimate (the position fix is still fused). The FDI is not
    /// run: its evidence includes the body's motion from the IMU. The attitude used to
    /// propagate the estimate is the last fresh one the caller passes in `m.imu`.
    pub fn step_blind(&mut self, m: &Measurements, reference: &PositionReference) -> StepOutput {
        let a = &self.airframe;
        let dt = self.dt;
        let trig = AttitudeTrig::new(m.imu.attitude_rad);
        let accel = thrust_acceleration(&trig, self.model_thrust, a.mass_kg, a.gravity_m_s2);
        self.estimator.predict(accel, dt);
        if let Some(fix) = m.position {
            self.estimator.correct(fix.position_m, fix.time_s);
        }
        let pos = self.estimator.position();
        let vel = self.estimator.velocity();
        self.engaged = true;
        // Integrators wound on a frozen attitude would kick when the IMU comes back.
        self.core.reset();
        self.position_loop.reset();
        let az = reference.acceleration[2]
            + BLIND_KP * (reference.position[2] - pos[2])
            + BLIND_KD * (reference.velocity[2] - vel[2]);
        let w = a.weight_n();
        let thrust = (a.mass_kg * (a.gravity_m_s2 + az))
            .clamp(BLIND_THRUST_RANGE.0 * w, BLIND_THRUST_RANGE.1 * w);
        let demand = Vector4::new(thrust, 0.0, 0.0, 0.0);
        let e = Vector8::from(self.fdi.status().effectiveness);
        let w_inv = Allocator::weights_from_effectiveness(&e);
        let alloc = self.blind_allocator.allocate(&demand, &e, &w_inv, None);
        let command = self.command_for(&alloc);
        StepOutput {
            command,
            demand,
            allocation: alloc,
            tilt: TiltReference::default(),
            core: CoreOutput::default(),
            detections: Vec::new(),
            position: pos,
            velocity: vel,
        }
    }

    fn strategy_step_idle(&self) -> Allocation {
        Allocation {
            forces: Default::default(),
            achieved: Vector4::zeros(),
            unallocated: Vector4::zeros(),
            saturated: false,
        }
    }
}

/// The references of the four subsystems: the altitude (with its velocity and acceleration)
/// from `reference`, roll and pitch from `tilt`, and `yaw_ref`.
fn axis_references(
    reference: &PositionReference,
    tilt: &TiltReference,
    yaw_ref: f64,
) -> [AxisReference; AXES] {
    [
        AxisReference {
            x: reference.position[2],
            dx: reference.velocity[2],
            ddx: reference.acceleration[2],
        },
        AxisReference {
            x: tilt.roll,
            ..Default::default()
        },
        AxisReference {
            x: tilt.pitch,
            ..Default::default()
        },
        AxisReference {
            x: yaw_ref,
            ..Default::default()
        },
    ]
}
