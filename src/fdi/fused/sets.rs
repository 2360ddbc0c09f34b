//! The isolation's sets of motors and the fit of their shares: which motors a hypothesis
//! holds, and the bounded weighted least squares that says how much of each one's force is
//! missing (see [`super::isolation`] for the method).

use nalgebra::{SMatrix, SVector};

use super::isolation::{MAX_CANDIDATES, MAX_SET};
use super::residual::Wrench;

/// A set of motors (0-based indices), at most [`MAX_SET`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MotorSet {
    pub motors: [usize; MAX_SET],
    pub len: usize,
}

impl MotorSet {
    pub fn iter(&self) -> impl Iterator<Item = usize> + '_ {
        self.motors[..self.len].iter().copied()
    }

    pub fn contains(&self, i: usize) -> bool {
        self.iter().any(|m| m == i)
    }

    pub(super) fn push(&mut self, i: usize) {
        self.motors[self.len] = i;
        self.len += 1;
    }
}

/// The fit of one set.
#[derive(Debug, Clone, Copy, Default)]
pub struct SetFit {
    pub set: MotorSet,
    /// Missing share of each motor of the set, in [0, 1].
    pub theta: [f64; MAX_SET],
    /// Standard deviation of each share (from the fit's information).
    pub theta_std: [f64; MAX_SET],
    /// `chi2(none) - chi2(S)`.
    pub reduction: f64,
    /// `reduction` less the penalty.
    pub score: f64,
    /// Members held at the full share while the residual asks for more along their column
    /// (by two standard deviations): the set cannot explain what is missing, some motor is
    /// left out of it.
    pub saturated: [bool; MAX_SET],
}

impl SetFit {
    /// The share fitted to motor `i`, if it is in the set.
    pub fn share_of(&self, i: usize) -> Option<(f64, f64)> {
        self.set
            .iter()
            .position(|m| m == i)
            .map(|k| (self.theta[k], self.theta_std[k]))
    }
}

/// Up to [`MAX_CANDIDATES`] motors.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CandidateSet {
    pub motors: [usize; MAX_CANDIDATES],
    pub len: usize,
}

impl CandidateSet {
    pub fn iter(&self) -> impl Iterator<Item = usize> + '_ {
        self.motors[..self.len].iter().copied()
    }

    pub fn contains(&self, i: usize) -> bool {
        self.iter().any(|m| m == i)
    }

    /// Adds `i` if there is room and it is not in yet.
    pub fn add(&mut self, i: usize) {
        if self.len < MAX_CANDIDATES && !self.contains(i) {
            self.motors[self.len] = i;
            self.len += 1;
        }
    }
}

/// One motor's own row in a hypothesis: `y ~ coef * theta` with weight `w` (1/sigma^2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub coef: f64,
    pub y: f64,
    pub w: f64,
}

/// One motor's telemetry as the isolation reads it.
#[derive(Debug, Clone, Copy, Default)]
pub struct MotorRows {
    /// The rotor turns slower than commanded: a loss would be of the rotor class.
    pub rotor_class: bool,
    /// The share its measured speed says is lost, and its standard deviation (NaN: none).
    pub speed_share: f64,
    pub speed_share_std: f64,
    /// Measured minus expected current, A, its standard deviation (NaN: none), and when the
    /// sample was taken, s.
    pub current_residual_a: f64,
    pub current_std_a: f64,
    pub sample_s: f64,
    /// The modelled drag current now, A (what a lost propeller's current loses).
    pub drag_current_a: f64,
    /// The rotor follows its command as the bell alone would: it lost its load (the share is
    /// all of it).
    pub unloaded: bool,
}

/// The normal equations' matrix of the shares (and its right-hand side).
type Gram = SMatrix<f64, MAX_SET, MAX_SET>;
type Rhs = SVector<f64, MAX_SET>;

/// Weighted bounded least squares for up to four shares: minimise `|W^(1/2) (e - Phi theta)|^2`
/// plus each share's own row, over `0 <= theta <= 1`. `phi[k]` are the body columns, `w` the
/// body weights (1/sigma^2 per axis), `rows[k]` share k's own row. Returns (theta, std of each,
/// chi2 reduction against theta = 0).
pub fn fit_shares(
    phi: &[Wrench],
    e: &Wrench,
    w: &Wrench,
    rows: &[[Option<Row>; 2]],
) -> ([f64; MAX_SET], [f64; MAX_SET], f64) {
    let n = phi.len().min(MAX_SET);
    let (g, b) = normal_equations(&phi[..n], e, w, rows);
    if n == 1 {
        return fit_one_share(g[(0, 0)], b[0]);
    }
    // Unconstrained first; if a share leaves [0, 1], projected Gauss-Seidel from the clamped
    // solution (the objective is convex: it converges, slowly only along directions the data
    // cannot tell apart, where the shares are uncertain anyway).
    let mut reg = g;
    for a in 0..n {
        reg[(a, a)] += 1e-9 * (1.0 + g[(a, a)]);
    }
    for a in n..MAX_SET {
        reg[(a, a)] = 1.0;
    }
    let inv = reg.try_inverse();
    let mut theta = [0.0; MAX_SET];
    let mut inside = false;
    if let Some(inv) = &inv {
        let sol = inv * b;
        inside = (0..n).all(|a| (0.0..=1.0).contains(&sol[a]));
        for a in 0..n {
            theta[a] = sol[a].clamp(0.0, 1.0);
        }
    }
    if !inside {
        project_gauss_seidel(&g, &b, n, &mut theta);
    }
    // Every share free: the free set's information is the whole (already inverted).
    let whole_inv = inside.then_some(inv).flatten();
    let std = share_std(&theta, &g, &reg, whole_inv, n);
    (theta, std, reduction(&theta, &g, &b, n))
}

/// The normal equations of the shares of the columns `phi`, each share's own rows included.
fn normal_equations(
    phi: &[Wrench],
    e: &Wrench,
    w: &Wrench,
    rows: &[[Option<Row>; 2]],
) -> (Gram, Rhs) {
    let n = phi.len();
    let mut g = Gram::zeros();
    let mut b = Rhs::zeros();
    for a in 0..n {
        let wa = phi[a].component_mul(w);
        b[a] = wa.dot(e);
        for c in 0..n {
            g[(a, c)] = wa.dot(&phi[c]);
        }
        for r in rows.get(a).into_iter().flatten().flatten() {
            b[a] += r.coef * r.y * r.w;
            g[(a, a)] += r.coef * r.coef * r.w;
        }
    }
    (g, b)
}

/// One motor (the onset choice, the ranking, each motor alone): the scalar case of the fit,
/// without the matrix inverses.
fn fit_one_share(g0: f64, b0: f64) -> ([f64; MAX_SET], [f64; MAX_SET], f64) {
    let mut theta = [0.0; MAX_SET];
    let mut std = [f64::INFINITY; MAX_SET];
    if g0 > 0.0 {
        theta[0] = (b0 / (g0 + 1e-9 * (1.0 + g0))).clamp(0.0, 1.0);
        std[0] = (1.0 / g0).sqrt();
        if theta[0] > 1e-9 && theta[0] < 1.0 - 1e-9 {
            std[0] = (1.0 / (g0 + 1e-9 * (1.0 + g0))).sqrt();
        }
    }
    let red = 2.0 * theta[0] * b0 - theta[0] * g0 * theta[0];
    (theta, std, red)
}

/// Projected Gauss-Seidel on the first `n` shares, from `theta`, each held within [0, 1].
fn project_gauss_seidel(g: &Gram, b: &Rhs, n: usize, theta: &mut [f64; MAX_SET]) {
    for _ in 0..40 {
        for a in 0..n {
            if g[(a, a)] <= 0.0 {
                theta[a] = 0.0;
                continue;
            }
            let mut r = b[a];
            for c in 0..n {
                if c != a {
                    r -= g[(a, c)] * theta[c];
                }
            }
            theta[a] = (r / g[(a, a)]).clamp(0.0, 1.0);
        }
    }
}

/// The standard deviation of each share: of the free shares from the information of the free
/// set (`whole_inv`: the inverse of all of it, when every share is free), of a share at a
/// bound from its own information.
fn share_std(
    theta: &[f64; MAX_SET],
    g: &Gram,
    reg: &Gram,
    whole_inv: Option<Gram>,
    n: usize,
) -> [f64; MAX_SET] {
    // Uncertainty of the free shares from the information of the free set; a share at a bound
    // from its own information.
    let mut std = [f64::INFINITY; MAX_SET];
    let mut free = Gram::identity();
    let mut idx = [usize::MAX; MAX_SET];
    let mut m = 0;
    for a in 0..n {
        if theta[a] > 1e-9 && theta[a] < 1.0 - 1e-9 {
            idx[m] = a;
            m += 1;
        }
    }
    for x in 0..m {
        for y in 0..m {
            free[(x, y)] = reg[(idx[x], idx[y])];
        }
    }
    let free_inv = if m == n && whole_inv.is_some() {
        whole_inv
    } else {
        free.try_inverse()
    };
    for a in 0..n {
        std[a] = if g[(a, a)] > 0.0 {
            (1.0 / g[(a, a)]).sqrt()
        } else {
            f64::INFINITY
        };
    }
    if let Some(fi) = free_inv {
        for x in 0..m {
            std[idx[x]] = fi[(x, x)].max(0.0).sqrt();
        }
    }
    std
}

/// `chi2(0) - chi2(theta) = 2 theta.b - theta^T G theta` of the first `n` shares.
fn reduction(theta: &[f64; MAX_SET], g: &Gram, b: &Rhs, n: usize) -> f64 {
    let mut red = 0.0;
    for a in 0..n {
        red += 2.0 * theta[a] * b[a];
        for c in 0..n {
            red -= theta[a] * g[(a, c)] * theta[c];
        }
    }
    red
}
