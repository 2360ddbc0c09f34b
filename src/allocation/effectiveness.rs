//! The control effectiveness matrix B (eq. 12-13), built from the airframe by a pure function.
//!
//! We allocate in motor **forces** `F_i = Kf w_i^2` (N) rather than in `w_i^2`: the rows are the
//! paper's divided by Kf, which keeps the matrix well conditioned; `w_i^2 = F_i / Kf` converts.
//! Rows: thrust `alpha S`, roll `alpha S y_i`, pitch `-alpha S x_i` (= `+-alpha S d sqrt2/2`
//! on the X frame), yaw `+-Kt/Kf`.

use nalgebra::{SMatrix, SVector};
use octoftc_hal::{Airframe, MOTORS};

pub type Matrix4x8 = SMatrix<f64, 4, MOTORS>;
pub type Matrix8x4 = SMatrix<f64, MOTORS, 4>;
pub type Vector8 = SVector<f64, MOTORS>;
pub type Vector4 = SVector<f64, 4>;

/// B in force units: virtual input `[uf, tau_phi, tau_theta, tau_psi] = B F`.
pub fn effectiveness_matrix(airframe: &Airframe) -> Matrix4x8 {
    let a = airframe.coaxial_efficiency * airframe.shape_factor;
    let yaw_per_newton = airframe.drag_coeff / airframe.thrust_coeff;
    Matrix4x8::from_fn(|row, i| {
        let [x, y] = airframe.motor_position(i);
        match row {
            0 => a,
            1 => a * y,
            2 => -a * x,
            _ => airframe.motors[i].spin.yaw_sign() * yaw_per_newton,
        }
    })
}

/// Rotor speed (rad/s) that produces force `f` (N); 0 for f <= 0.
pub fn speed_for_force(airframe: &Airframe, f: f64) -> f64 {
    if f > 0.0 {
        (f / airframe.thrust_coeff).sqrt()
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signs_follow_eq_3() {
        // Eq. (3): roll, pitch, yaw signs of motors 1..8.
        let roll = [-1., -1., -1., -1., 1., 1., 1., 1.];
        let pitch = [-1., -1., 1., 1., 1., 1., -1., -1.];
        let yaw = [-1., 1., 1., -1., -1., 1., 1., -1.];
        let b = effectiveness_matrix(&Airframe::paper());
        for i in 0..MOTORS {
            assert!(b[(0, i)] > 0.0);
            assert_eq!(b[(1, i)].signum(), roll[i], "roll of motor {}", i + 1);
            assert_eq!(b[(2, i)].signum(), pitch[i], "pitch of motor {}", i + 1);
            assert_eq!(b[(3, i)].signum(), yaw[i], "yaw of motor {}", i + 1);
        }
    }

    #[test]
    fn moment_arms_are_d_sqrt2_over_2() {
        let a = Airframe::paper();
        let b = effectiveness_matrix(&a);
        let arm = a.coaxial_efficiency * a.arm_length_m * std::f64::consts::FRAC_1_SQRT_2;
        for i in 0..MOTORS {
            assert!((b[(1, i)].abs() - arm).abs() < 1e-12);
            assert!((b[(2, i)].abs() - arm).abs() < 1e-12);
        }
    }
}
