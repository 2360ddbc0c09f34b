//! Motors and rotors: each motor's speed and shaft torque in every fault class, thrust with
//! coaxial interference, and the torques the rotors put on the body. Geometry and coefficients
//! come from the [`Airframe`] (the plant's own copy, perturbed by the plant uncertainty).
//!
//! # Torques on the body
//! The motor's stator is fixed to the airframe, so the body feels the reaction of the motor's
//! torque on its rotor, `Q_m`, not the air's drag on the propeller. From the rotor's equation
//! `I_r w' = Q_m - l Kt w^2`, `Q_m = I_r w' + l Kt w^2`: the drag torque of a driven rotor
//! (what the controller's model has) plus the reaction of its acceleration. A freewheeling
//! rotor has `Q_m` = its bearing friction only, so its drag no longer yaws the body; a braked
//! or seized rotor's large negative `Q_m` puts its angular momentum into the body. With the
//! rotors' angular momentum `h = sum s_i I_r w_i` along body z (s_i = +1 counter-clockwise) the
//! body also feels the gyroscopic torque `-omega x h` (added by the simulator, which knows the
//! body rates).
//!
//! # Coaxial interference
//! The lower rotor of a pair works in the upper rotor's contracted, accelerated wake and loses
//! most; the upper rotor is nearly unaffected at usual spacings (Coleman 1997, NASA TP-3675, a
//! survey of coaxial rotor aerodynamics; Leishman, *Principles of Helicopter Aerodynamics*,
//! the momentum theory of a lower rotor in the upper's fully developed wake; coaxial thrust
//! stands of small propellers, e.g. Tyto Robotics' coaxial study: "the upstream propeller is
//! usually more efficient than the downstream propeller", with negative downstream thrust at
//! large speed differences). Each rotor has its own efficiency `alpha_i` at equal thrusts:
//! alpha on both in the paper's model (eq. 5, what the controller allocates with, so the pair's
//! total equals the controller's), a lower `alpha_lower < alpha_upper` with the same mean in
//! the realistic world (`sim.plant.coaxial_lower_ratio`). At unequal thrusts the interaction
//! fades linearly with `2 min / sum` of the two free-air thrusts, to none when one rotor gives
//! none.
//!
//! A windmilling (freewheeling) rotor gives `Kf w^2` at its own speed as it spins down, and
//! interferes through that thrust. This is a simplification: a rotor windmilling in its
//! partner's wake takes energy from that wake (a small download on the pair) and a stopped
//! lower rotor blocks part of the upper's wake (a few percent of its thrust); neither is
//! modelled, so a stopped partner leaves the other rotor its free-air thrust.

use nalgebra::Vector3;
use octoftc_hal::{Airframe, Level, MOTORS};

/// Per-motor constants read once from the [`Airframe`] (no trigonometry per step).
#[derive(Debug, Clone, PartialEq)]
pub struct RotorModel {
    /// Motor positions relative to the centre of mass, body frame, m (x forward, y left):
    /// `Airframe::motor_position` less the plant's centre-of-gravity offset.
    pub x: [f64; MOTORS],
    pub y: [f64; MOTORS],
    /// Sign of each motor's reaction torque about body +z (`Spin::yaw_sign`).
    pub yaw_sign: [f64; MOTORS],
    /// Index (0-based) of each motor's coaxial partner (`Airframe::pair_of`).
    pub pair: [usize; MOTORS],
    /// Thrust coefficient Kf of each motor's propeller, N s^2/rad^2.
    pub kf: [f64; MOTORS],
    /// Drag-torque coefficient Kt of each motor's propeller, N m s^2/rad^2.
    pub kt: [f64; MOTORS],
    /// Coaxial efficiency of each motor's rotor with its partner turning equally: alpha on both
    /// in the paper's model; a plant may give the lower rotor less than the upper.
    pub alpha: [f64; MOTORS],
    /// Shape factor S.
    pub shape: f64,
}

/// Total rotor thrust (along body +z) and torque (body frame) of all motors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorWrench {
    /// Total thrust, N, along body +z.
    pub thrust_n: f64,
    /// Torque [roll, pitch, yaw], N m, body frame (without the gyroscopic term).
    pub torque_nm: Vector3<f64>,
    /// Each motor's share of the thrust after coaxial interference, N.
    pub motor_thrust_n: [f64; MOTORS],
}

impl RotorModel {
    /// The nominal rotors of `airframe` (alpha on both rotors of a pair, no offset).
    pub fn new(airframe: &Airframe) -> Self {
        let mut x = [0.0; MOTORS];
        let mut y = [0.0; MOTORS];
        let mut yaw_sign = [0.0; MOTORS];
        let mut pair = [0; MOTORS];
        for i in 0..MOTORS {
            [x[i], y[i]] = airframe.motor_position(i);
            yaw_sign[i] = airframe.motors[i].spin.yaw_sign();
            pair[i] = airframe.pair_of(i);
        }
        RotorModel {
            x,
            y,
            yaw_sign,
            pair,
            kf: [airframe.thrust_coeff; MOTORS],
            kt: [airframe.drag_coeff; MOTORS],
            alpha: [airframe.coaxial_efficiency; MOTORS],
            shape: airframe.shape_factor,
        }
    }

    /// Gives the upper and lower rotors of every pair the efficiencies `upper` and `lower`.
    pub fn set_coaxial(&mut self, airframe: &Airframe, upper: f64, lower: f64) {
        for i in 0..MOTORS {
            self.alpha[i] = match airframe.motors[i].level {
                Level::Top => upper,
                Level::Bottom => lower,
            };
        }
    }

    /// Coaxial efficiency of a rotor of coaxial efficiency `alpha` giving free-air thrust `fi`
    /// next to its partner's `fj`: `1 - (1 - alpha) * 2 min(fi, fj) / (fi + fj)`; alpha when
    /// both are equal, 1 when one is stopped (no wake interaction).
    pub fn pair_efficiency_with(alpha: f64, fi: f64, fj: f64) -> f64 {
        let sum = fi + fj;
        if sum <= 0.0 {
            return 1.0;
        }
        1.0 - (1.0 - alpha) * 2.0 * fi.min(fj) / sum
    }

    /// [`RotorModel::pair_efficiency_with`] for motor 1's alpha (the nominal pair's).
    pub fn pair_efficiency(&self, fi: f64, fj: f64) -> f64 {
        Self::pair_efficiency_with(self.alpha[0], fi, fj)
    }

    /// Thrust and torques for rotor speeds `w` (rad/s), effectiveness `l` and motor shaft
    /// torques `q_motor` (N m, positive in the rotor's direction of turning).
    /// Per motor `F_i = l_i Kf_i w_i^2`; the pair (i, j) interferes through
    /// [`RotorModel::pair_efficiency_with`] (`F_i' = alpha_eff,i S F_i`); roll = sum y_i F_i',
    /// pitch = sum -x_i F_i', yaw = sum yaw_sign_i Q_m,i (the reaction of each motor's torque).
    pub fn wrench(
        &self,
        w: &[f64; MOTORS],
        l: &[f64; MOTORS],
        q_motor: &[f64; MOTORS],
    ) -> RotorWrench {
        self.with_yaw(self.thrusts(w, l), q_motor)
    }

    /// The thrust part of [`RotorModel::wrench`] (thrust, roll, pitch, each motor's thrust),
    /// the yaw torque 0: it depends on the speeds and effectiveness alone.
    pub fn thrusts(&self, w: &[f64; MOTORS], l: &[f64; MOTORS]) -> RotorWrench {
        let mut fp = [0.0; MOTORS];
        let mut thrust = 0.0;
        let mut roll = 0.0;
        let mut pitch = 0.0;
        // Pairs are (0, 1), (2, 3), ... (`Airframe::pair_of` is `i ^ 1`).
        for i in (0..MOTORS).step_by(2) {
            let j = i + 1;
            let fi = l[i] * self.kf[i] * w[i] * w[i];
            let fj = l[j] * self.kf[j] * w[j] * w[j];
            // The wake interaction of the pair: 1 at equal thrusts, 0 with a stopped partner
            // (see `pair_efficiency_with`).
            let sum = fi + fj;
            let g = if sum > 0.0 {
                2.0 * fi.min(fj) / sum
            } else {
                0.0
            };
            fp[i] = (1.0 - (1.0 - self.alpha[i]) * g) * self.shape * fi;
            fp[j] = (1.0 - (1.0 - self.alpha[j]) * g) * self.shape * fj;
        }
        for i in 0..MOTORS {
            thrust += fp[i];
            roll += self.y[i] * fp[i];
            pitch -= self.x[i] * fp[i];
        }
        RotorWrench {
            thrust_n: thrust,
            torque_nm: Vector3::new(roll, pitch, 0.0),
            motor_thrust_n: fp,
        }
    }

    /// `thrusts` with the yaw torque of the motor shaft torques `q_motor`.
    pub fn with_yaw(&self, mut r: RotorWrench, q_motor: &[f64; MOTORS]) -> RotorWrench {
        let mut yaw = 0.0;
        for i in 0..MOTORS {
            yaw += self.yaw_sign[i] * q_motor[i];
        }
        r.torque_nm.z = yaw;
        r
    }

    /// Shaft torques of motors turning steadily at `w` with effectiveness `l`: `l Kt w^2`.
    pub fn steady_torques(&self, w: &[f64; MOTORS], l: &[f64; MOTORS]) -> [f64; MOTORS] {
        std::array::from_fn(|i| l[i] * self.kt[i] * w[i] * w[i])
    }

    /// Speed of every motor that holds `weight_n` with all eight motors healthy and equal:
    /// `sum alpha_i S Kf_i w^2 = weight`.
    pub fn hover_speed_rad_s(&self, weight_n: f64) -> f64 {
        let k: f64 = (0..MOTORS).map(|i| self.alpha[i] * self.kf[i]).sum();
        (weight_n / (k * self.shape)).sqrt()
    }
}

/// What drives a motor's rotor (the physical state behind each [`crate::MotorFailure`] class).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MotorMode {
    /// The ESC's speed loop follows the command (healthy, or a partial loss: effectiveness < 1).
    #[default]
    Driven,
    /// No drive (`stop`, and a desync or a seizure once the ESC's stall protection has cut
    /// the drive): the rotor slows under its drag and bearing friction; no current.
    Freewheel,
    /// ESC active braking (`brake`): the current limit against the rotation until it stops,
    /// then held at zero.
    Braking,
    /// The rotor is stopped at once (`seize`) and stays stopped.
    Seized,
    /// The propeller is gone (`prop_loss`): the speed loop turns the bell alone.
    PropLost,
    /// The ESC has lost commutation sync (`desync`): current at its limit, the torque of
    /// mistimed commutation brakes the rotor, until the stall protection cuts the drive.
    Desync,
}

/// The eight motors' speeds and health. A driven motor follows its command with the
/// first-order response `w' = (w_target - w) / tau`, solved exactly over each physics step; an
/// undriven or braked one decelerates under `I w' = -(Q + Kt w^2)` (Q: bearing friction or the
/// braking torque), also solved exactly.
#[derive(Debug, Clone, PartialEq)]
pub struct MotorBank {
    /// Rotor speeds, rad/s.
    pub speed: [f64; MOTORS],
    /// Effectiveness l_i of the propeller (thrust and drag factor): 1 healthy, 0 gone.
    pub effectiveness: [f64; MOTORS],
    /// What drives each rotor.
    pub mode: [MotorMode; MOTORS],
    /// Physics steps left with the ESC pushing its current limit (stall, desync).
    pub spike_steps: [u32; MOTORS],
    /// Speed a seized rotor had when it seized, rad/s: stopped over the coming step.
    seize_from: [f64; MOTORS],
    /// Rotors that lost their propeller (the bell alone turns), whatever happens next.
    pub(crate) bell_only: [bool; MOTORS],
    max_speed: f64,
    /// Speed-loop time constant of each motor with its propeller, s, and exp(-dt/(2 tau)),
    /// exp(-dt/tau).
    tau: [f64; MOTORS],
    decay_half: [f64; MOTORS],
    decay_full: [f64; MOTORS],
    /// The same for the bell alone (a motor that lost its propeller): tau scaled by the
    /// inertia ratio, the mechanical time constant being proportional to the inertia.
    bell_decay_half: [f64; MOTORS],
    bell_decay_full: [f64; MOTORS],
    bell_tau: [f64; MOTORS],
    /// `I / tau` of each motor's speed loop, by [propeller lost][bell only] (the inertia and
    /// time constant [`MotorBank::stage_speeds_into`] takes for each state), taken with the
    /// constants instead of divided on every physics step.
    i_over_tau: [[[f64; 2]; 2]; MOTORS],
    kt: [f64; MOTORS],
    /// Inertia of each rotor (propeller and bell) and of its bell alone, kg m^2.
    rotor_inertia: [f64; MOTORS],
    bell_inertia: [f64; MOTORS],
    friction: f64,
    /// Each motor's braking torque at the ESC's current limit, `Km I_lim`, N m.
    brake_torque: [f64; MOTORS],
    /// Torque constant Km of each motor, N m/A, its no-load current I0, A, and the ESC's
    /// current limit, A.
    km: [f64; MOTORS],
    no_load_a: [f64; MOTORS],
    limit_a: f64,
    /// Shaft torque range of a driven motor at the ESC's current limit, N m: the current
    /// `I0 + Q / Km` stays within `[-I_lim, I_lim]` (driving and regenerating).
    q_max: [f64; MOTORS],
    q_min: [f64; MOTORS],
    stall_steps: u32,
    dt: f64,
}

/// `x.clamp(lo, hi)` (the same comparisons, NaN kept) without its check that `lo <= hi`,
/// which the torque range of every motor is by construction (`q_min < 0 <= q_max`).
fn within(x: f64, lo: f64, hi: f64) -> f64 {
    let x = if x < lo { lo } else { x };
    if x > hi {
        hi
    } else {
        x
    }
}

/// The rotors' angular momentum for their coefficients `c` ([`MotorBank::momentum_coeffs`]).
pub fn momentum(c: &[f64; MOTORS], w: &[f64; MOTORS]) -> f64 {
    (0..MOTORS).map(|i| c[i] * w[i]).sum()
}

/// Rotor speeds and motor shaft torques at the three RK4 stage times of one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageSpeeds {
    pub start: [f64; MOTORS],
    pub mid: [f64; MOTORS],
    pub end: [f64; MOTORS],
    /// Motor shaft torque `Q_m = I w' + l Kt w^2` at each stage, N m.
    pub q_start: [f64; MOTORS],
    pub q_mid: [f64; MOTORS],
    pub q_end: [f64; MOTORS],
}

/// [`decelerate_at`] at one time.
#[cfg(test)]
fn decelerate(w0: f64, q: f64, k: f64, inertia: f64, t: f64) -> f64 {
    decelerate_at(w0, q, k, inertia, [t])[0]
}

/// Speed after each `t` of a rotor of inertia `inertia` decelerating under `I w' = -(q + k
/// w^2)` from `w0 > 0`, stopping at 0: `w = a tan(atan(w0 / a) - t sqrt(q k) / I)`, `a =
/// sqrt(q / k)`. The terms without `t` (the `atan` among them) are computed once for all.
fn decelerate_at<const N: usize>(w0: f64, q: f64, k: f64, inertia: f64, t: [f64; N]) -> [f64; N] {
    if w0 <= 0.0 {
        return [0.0; N];
    }
    if q <= 0.0 {
        return t.map(|t| w0 / (1.0 + w0 * t * k / inertia));
    }
    if k <= 0.0 {
        return t.map(|t| (w0 - q * t / inertia).max(0.0));
    }
    let a = (q / k).sqrt();
    let (start, rate) = ((w0 / a).atan(), (q * k).sqrt());
    t.map(|t| {
        let phase = start - t * rate / inertia;
        if phase <= 0.0 {
            0.0
        } else {
            a * phase.tan()
        }
    })
}

/// [`accelerate_at`] at one time.
#[cfg(test)]
fn accelerate(w0: f64, q: f64, k: f64, inertia: f64, t: f64) -> f64 {
    accelerate_at(w0, q, k, inertia, [t])[0]
}

/// Speed after each `t` of a rotor of inertia `inertia` driven by a constant torque `q > 0`
/// against its drag `k w^2`, from `w0 >= 0`: `I w' = q - k w^2`, so `w = a tanh(atanh(w0 /
/// a) + t sqrt(q k) / I)` with `a = sqrt(q / k)` (the speed where the torque only holds the
/// drag). The terms without `t` are computed once for all.
fn accelerate_at<const N: usize>(w0: f64, q: f64, k: f64, inertia: f64, t: [f64; N]) -> [f64; N] {
    if q <= 0.0 {
        return decelerate_at(w0, -q, k, inertia, t);
    }
    if k <= 0.0 {
        return t.map(|t| w0 + q * t / inertia);
    }
    let a = (q / k).sqrt();
    if w0 >= a {
        // Already at or above the speed this torque holds: it cannot accelerate further.
        return [w0; N];
    }
    let (start, rate) = ((w0 / a).atanh(), (q * k).sqrt());
    t.map(|t| a * (start + t * rate / inertia).tanh())
}

impl MotorBank {
    /// The nominal motors of `airframe`.
    pub fn new(airframe: &Airframe, dt: f64) -> Self {
        let mut m = MotorBank {
            speed: [0.0; MOTORS],
            effectiveness: [1.0; MOTORS],
            mode: [MotorMode::Driven; MOTORS],
            spike_steps: [0; MOTORS],
            seize_from: [0.0; MOTORS],
            bell_only: [false; MOTORS],
            max_speed: airframe.max_motor_speed_rad_s(),
            tau: [airframe.motor_time_constant_s; MOTORS],
            decay_half: [0.0; MOTORS],
            decay_full: [0.0; MOTORS],
            bell_decay_half: [0.0; MOTORS],
            bell_decay_full: [0.0; MOTORS],
            bell_tau: [0.0; MOTORS],
            i_over_tau: [[[0.0; 2]; 2]; MOTORS],
            kt: [airframe.drag_coeff; MOTORS],
            rotor_inertia: [airframe.rotor_inertia_kg_m2; MOTORS],
            bell_inertia: [airframe.rotor_bell_inertia_kg_m2; MOTORS],
            friction: airframe.rotor_bearing_friction_nm,
            brake_torque: [0.0; MOTORS],
            km: [airframe.motor_torque_constant_nm_per_a; MOTORS],
            no_load_a: [airframe.motor_no_load_current_a; MOTORS],
            limit_a: airframe.esc_current_limit_a,
            q_max: [0.0; MOTORS],
            q_min: [0.0; MOTORS],
            stall_steps: (airframe.esc_stall_protection_s / dt).round() as u32,
            dt,
        };
        m.refresh();
        m
    }

    /// Recomputes what follows from the per-motor constants: the exact decay factors of the
    /// speed loop (with the propeller, and with the bell alone: the mechanical time constant
    /// is proportional to the inertia) and the torque range at the current limit.
    fn refresh(&mut self) {
        for i in 0..MOTORS {
            let tau = self.tau[i];
            self.decay_half[i] = (-0.5 * self.dt / tau).exp();
            self.decay_full[i] = (-self.dt / tau).exp();
            self.bell_tau[i] = tau * self.bell_inertia[i] / self.rotor_inertia[i];
            self.bell_decay_half[i] = (-0.5 * self.dt / self.bell_tau[i]).exp();
            self.bell_decay_full[i] = (-self.dt / self.bell_tau[i]).exp();
            let inertia = [self.rotor_inertia[i], self.bell_inertia[i]];
            self.i_over_tau[i] = [
                inertia.map(|j| j / tau),
                inertia.map(|j| j / self.bell_tau[i]),
            ];
            self.brake_torque[i] = self.km[i] * self.limit_a;
            self.q_max[i] = self.km[i] * (self.limit_a - self.no_load_a[i]).max(0.0);
            self.q_min[i] = -self.km[i] * (self.limit_a + self.no_load_a[i]);
        }
    }

    /// Sets each motor's speed-loop time constant, s (with its propeller).
    pub fn set_time_constants(&mut self, tau: &[f64; MOTORS]) {
        self.tau = *tau;
        self.refresh();
    }

    /// Sets each motor's electrical and inertial constants (the plant's): torque constant Km,
    /// N m/A, no-load current I0, A, rotor inertia (propeller and bell) and bell inertia,
    /// kg m^2.
    pub fn set_motor_constants(
        &mut self,
        km: &[f64; MOTORS],
        no_load_a: &[f64; MOTORS],
        rotor_inertia: &[f64; MOTORS],
        bell_inertia: &[f64; MOTORS],
    ) {
        self.km = *km;
        self.no_load_a = *no_load_a;
        self.rotor_inertia = *rotor_inertia;
        self.bell_inertia = *bell_inertia;
        self.refresh();
    }

    /// Sets each propeller's drag-torque coefficient Kt, N m s^2/rad^2 (the plant's).
    pub fn set_drag_coeffs(&mut self, kt: &[f64; MOTORS]) {
        self.kt = *kt;
    }

    /// Largest rotor speed, rad/s.
    pub fn max_speed(&self) -> f64 {
        self.max_speed
    }

    /// Whether the ESC's speed loop follows the command (healthy, partial, propeller lost).
    pub fn follows_command(&self, i: usize) -> bool {
        matches!(self.mode[i], MotorMode::Driven | MotorMode::PropLost)
    }

    /// Speed a motor is heading for under `command` (rad/s): the command clamped to
    /// [0, max speed] for a motor that follows its command, else 0.
    pub fn target(&self, i: usize, command: f64) -> f64 {
        if self.follows_command(i) {
            command.clamp(0.0, self.max_speed)
        } else {
            0.0
        }
    }

    /// Rotor inertia of motor `i`, kg m^2 (the bell alone once its propeller is lost).
    pub fn inertia(&self, i: usize) -> f64 {
        if self.bell_only[i] {
            self.bell_inertia[i]
        } else {
            self.rotor_inertia[i]
        }
    }

    /// Puts motor `i` into `mode` (with the effectiveness it implies for `PropLost`).
    pub fn set_mode(&mut self, i: usize, mode: MotorMode) {
        self.mode[i] = mode;
        self.spike_steps[i] = 0;
        match mode {
            MotorMode::Seized => {
                self.seize_from[i] = self.speed[i];
                self.spike_steps[i] = self.stall_steps;
            }
            MotorMode::Desync => self.spike_steps[i] = self.stall_steps,
            MotorMode::PropLost => {
                self.effectiveness[i] = 0.0;
                self.bell_only[i] = true;
            }
            _ => {}
        }
    }

    /// Healthy again: driven, effectiveness 1.
    pub fn restore(&mut self, i: usize) {
        self.set_mode(i, MotorMode::Driven);
        self.effectiveness[i] = 1.0;
        self.seize_from[i] = 0.0;
        self.bell_only[i] = false;
    }

    fn shaft_torque(&self, i: usize, w: f64, w_dot: f64) -> f64 {
        self.inertia(i) * w_dot + self.effectiveness[i] * self.kt[i] * w * w
    }

    /// Speeds and shaft torques at the start, middle and end of the coming step under
    /// `command`. A motor that follows its command: `w(t) = target + (w0 - target) exp(-t/tau)`
    /// while the shaft torque this asks, `I (target - w) / tau + l Kt w^2`, is within what the
    /// ESC's current limit allows; beyond it the rotor accelerates (or brakes) at the limit
    /// (`I w' = Q_lim - l Kt w^2`, solved exactly) until the first-order response asks less.
    /// `stop`: freewheels down under its drag and bearing friction (about a second for a
    /// 12-inch propeller, not the driven motor's 30 ms). `brake` and `desync`: the braking
    /// torque of the current limit (half of it for mistimed commutation) adds to the drag.
    /// `seize`: from its speed to 0 over this one step.
    pub fn stage_speeds(&self, command: &[f64; MOTORS]) -> StageSpeeds {
        let mut s = StageSpeeds::default();
        self.stage_speeds_into(command, &mut s);
        s
    }

    /// [`MotorBank::stage_speeds`] written into `s` (every field of every motor): the
    /// physics step's own, which spares the copy of the returned 384 bytes.
    pub fn stage_speeds_into(&self, command: &[f64; MOTORS], s: &mut StageSpeeds) {
        s.start = self.speed;
        if self.mode.iter().all(|&m| m == MotorMode::Driven) {
            self.stage_driven(command, s);
        } else {
            self.stage_any(command, s);
        }
    }

    /// [`MotorBank::stage_speeds_into`] for motors in any mode, motor by motor (`s.start` set).
    fn stage_any(&self, command: &[f64; MOTORS], s: &mut StageSpeeds) {
        let h = 0.5 * self.dt;
        for (i, &c) in command.iter().enumerate() {
            let w0 = self.speed[i].max(0.0);
            match self.mode[i] {
                MotorMode::Driven | MotorMode::PropLost => {
                    let target = self.target(i, c);
                    let tau_is_bell = self.mode[i] == MotorMode::PropLost;
                    let (half, full) = if tau_is_bell {
                        (self.bell_decay_half[i], self.bell_decay_full[i])
                    } else {
                        (self.decay_half[i], self.decay_full[i])
                    };
                    let d = self.speed[i] - target;
                    s.mid[i] = target + d * half;
                    s.end[i] = target + d * full;
                    let i_over_tau = self.i_over_tau[i][usize::from(tau_is_bell)]
                        [usize::from(self.bell_only[i])];
                    let k = self.effectiveness[i] * self.kt[i];
                    let (q_min, q_max) = (self.q_min[i], self.q_max[i]);
                    let q = |w: f64| within(i_over_tau * (target - w) + k * w * w, q_min, q_max);
                    let asked = i_over_tau * (target - w0) + k * w0 * w0;
                    if asked > q_max {
                        // At the current limit, until the first-order response catches up (the
                        // slower of the two from the same start is the motor's path within a
                        // step far shorter than tau).
                        let ir = self.inertia(i);
                        let [mid, end] = accelerate_at(w0, q_max, k, ir, [h, self.dt]);
                        s.mid[i] = s.mid[i].min(mid);
                        s.end[i] = s.end[i].min(end);
                    } else if asked < q_min {
                        let ir = self.inertia(i);
                        let [mid, end] = decelerate_at(w0, -q_min, k, ir, [h, self.dt]);
                        s.mid[i] = s.mid[i].max(mid);
                        s.end[i] = s.end[i].max(end);
                    }
                    // At the start the speed is w0 (unless negative): the torque asked there.
                    s.q_start[i] = if self.speed[i] >= 0.0 {
                        within(asked, q_min, q_max)
                    } else {
                        q(s.start[i])
                    };
                    s.q_mid[i] = q(s.mid[i]);
                    s.q_end[i] = q(s.end[i]);
                }
                MotorMode::Seized => {
                    let w_from = self.seize_from[i];
                    if w_from > 0.0 {
                        s.start[i] = w_from;
                        s.mid[i] = 0.5 * w_from;
                        s.end[i] = 0.0;
                        let w_dot = -w_from / self.dt;
                        s.q_start[i] = self.shaft_torque(i, w_from, w_dot);
                        s.q_mid[i] = self.shaft_torque(i, 0.5 * w_from, w_dot);
                        s.q_end[i] = self.shaft_torque(i, 0.0, w_dot);
                    } else {
                        s.start[i] = 0.0;
                        s.mid[i] = 0.0;
                        s.end[i] = 0.0;
                        s.q_start[i] = 0.0;
                        s.q_mid[i] = 0.0;
                        s.q_end[i] = 0.0;
                    }
                }
                MotorMode::Freewheel | MotorMode::Braking | MotorMode::Desync => {
                    let q = match self.mode[i] {
                        MotorMode::Braking => self.brake_torque[i],
                        MotorMode::Desync => 0.5 * self.brake_torque[i],
                        _ => self.friction,
                    };
                    let k = self.effectiveness[i] * self.kt[i];
                    let ir = self.inertia(i);
                    [s.mid[i], s.end[i]] = decelerate_at(w0, q, k, ir, [h, self.dt]);
                    // Q_m = I w' + k w^2 = -q while turning, 0 once stopped.
                    for (w, qm) in [
                        (w0, &mut s.q_start[i]),
                        (s.mid[i], &mut s.q_mid[i]),
                        (s.end[i], &mut s.q_end[i]),
                    ] {
                        *qm = if w > 0.0 { -q } else { 0.0 };
                    }
                }
            }
        }
    }

    /// [`MotorBank::stage_speeds_into`] with every motor driven (the common case), as the
    /// same operations in the same order, motor by motor, but in passes without the
    /// per-motor branching on the mode: the current limit's rare fix-ups in a pass of their own.
    fn stage_driven(&self, command: &[f64; MOTORS], s: &mut StageSpeeds) {
        let h = 0.5 * self.dt;
        let mut target = [0.0; MOTORS];
        let mut i_over_tau = [0.0; MOTORS];
        let mut k = [0.0; MOTORS];
        let mut asked = [0.0; MOTORS];
        for i in 0..MOTORS {
            let t = command[i].clamp(0.0, self.max_speed);
            let d = self.speed[i] - t;
            s.mid[i] = t + d * self.decay_half[i];
            s.end[i] = t + d * self.decay_full[i];
            i_over_tau[i] = self.i_over_tau[i][0][usize::from(self.bell_only[i])];
            k[i] = self.effectiveness[i] * self.kt[i];
            let w0 = self.speed[i].max(0.0);
            asked[i] = i_over_tau[i] * (t - w0) + k[i] * w0 * w0;
            target[i] = t;
        }
        for i in 0..MOTORS {
            let w0 = self.speed[i].max(0.0);
            if asked[i] > self.q_max[i] {
                let ir = self.inertia(i);
                let [mid, end] = accelerate_at(w0, self.q_max[i], k[i], ir, [h, self.dt]);
                s.mid[i] = s.mid[i].min(mid);
                s.end[i] = s.end[i].min(end);
            } else if asked[i] < self.q_min[i] {
                let ir = self.inertia(i);
                let [mid, end] = decelerate_at(w0, -self.q_min[i], k[i], ir, [h, self.dt]);
                s.mid[i] = s.mid[i].max(mid);
                s.end[i] = s.end[i].max(end);
            }
        }
        for i in 0..MOTORS {
            let (q_min, q_max) = (self.q_min[i], self.q_max[i]);
            let q = |w: f64| within(i_over_tau[i] * (target[i] - w) + k[i] * w * w, q_min, q_max);
            s.q_start[i] = if self.speed[i] >= 0.0 {
                within(asked[i], q_min, q_max)
            } else {
                q(s.start[i])
            };
            s.q_mid[i] = q(s.mid[i]);
            s.q_end[i] = q(s.end[i]);
        }
    }

    /// Ends a step: takes the end speeds and advances the ESC's stall-protection timers.
    pub fn finish_step(&mut self, stages: &StageSpeeds) {
        self.speed = stages.end;
        for i in 0..MOTORS {
            if self.mode[i] == MotorMode::Seized {
                self.seize_from[i] = 0.0;
            }
            if self.spike_steps[i] > 0 {
                self.spike_steps[i] -= 1;
                if self.spike_steps[i] == 0 && self.mode[i] == MotorMode::Desync {
                    self.mode[i] = MotorMode::Freewheel;
                }
            }
        }
    }

    /// Angular momentum of the rotors along body +z, N m s: `sum s_i I_i w_i` with s_i = +1 for
    /// a counter-clockwise rotor (`-yaw_sign`).
    pub fn angular_momentum(&self, yaw_sign: &[f64; MOTORS], w: &[f64; MOTORS]) -> f64 {
        momentum(&self.momentum_coeffs(yaw_sign), w)
    }

    /// Each rotor's `s_i I_i` of [`MotorBank::angular_momentum`] (the same products), to take
    /// once for a step's three stages.
    pub fn momentum_coeffs(&self, yaw_sign: &[f64; MOTORS]) -> [f64; MOTORS] {
        std::array::from_fn(|i| -yaw_sign[i] * self.inertia(i))
    }

    /// Current of each motor, A, from its shaft torque `q` (N m) at speed `w`:
    /// - following its command: `I0 + Q_m / Km` while turning (the nominal
    ///   `Airframe::motor_current_a` for a healthy motor at a steady speed; only the no-load
    ///   current once its propeller is gone; more while it accelerates);
    /// - braking: the current limit while the rotor turns, 0 once it is held stopped;
    /// - seized or desynchronised: the current limit until the stall protection cuts the drive,
    ///   then 0;
    /// - freewheeling: 0 (no drive).
    pub fn currents(&self, w: &[f64; MOTORS], q: &[f64; MOTORS]) -> [f64; MOTORS] {
        if self.mode.iter().all(|&m| m == MotorMode::Driven) {
            // The common case without the branch on the mode: every lane divided, then chosen.
            return std::array::from_fn(|i| {
                let driven = self.no_load_a[i] + q[i] / self.km[i];
                if w[i] > 0.0 {
                    driven
                } else {
                    0.0
                }
            });
        }
        std::array::from_fn(|i| match self.mode[i] {
            MotorMode::Driven | MotorMode::PropLost => {
                if w[i] > 0.0 {
                    self.no_load_a[i] + q[i] / self.km[i]
                } else {
                    0.0
                }
            }
            MotorMode::Braking => {
                if w[i] > 0.0 {
                    self.limit_a
                } else {
                    0.0
                }
            }
            MotorMode::Seized | MotorMode::Desync => {
                if self.spike_steps[i] > 0 {
                    self.limit_a
                } else {
                    0.0
                }
            }
            MotorMode::Freewheel => 0.0,
        })
    }
}

#[cfg(test)]
mod tests;
