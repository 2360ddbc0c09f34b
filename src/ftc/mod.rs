//! Fault-tolerant control: three strategies behind one interface, sharing the sliding core
//! (eq. 24, 30) and the allocator, so a comparison measures only the recovery mechanism.
//!
//! - [`Stsmc`]: self-tuning SMC (Section 6.1), gains and allocation retuned from the FDI.
//! - [`Multiplexing`]: offline laws per failure set (Section 6.2), switched by the FDI.
//! - [`Adaptive`]: ASMCA (Section 6.3), adapts `1/g_i` online, needs no FDI.

pub mod adaptive;
pub mod health;
pub mod multiplexing;
pub mod recovery;
pub mod stopping;
pub mod stsmc;

pub use adaptive::{Adaptive, AdaptiveConfig};
pub use health::{HealthAssessor, HealthDecision, HealthStatus};
pub use multiplexing::{Multiplexing, MultiplexingConfig, MultiplexingTable};
pub use recovery::RecoveryWindow;
pub use stsmc::{Stsmc, StsmcConfig};

use crate::allocation::{Allocation, Vector4};
use crate::control::CoreOutput;
use crate::fdi::FdiStatus;
use octoftc_hal::Airframe;
use serde::{Deserialize, Serialize};

/// The strategies, by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StrategyKind {
    Stsmc,
    Multiplexing,
    Adaptive,
}

impl StrategyKind {
    pub const ALL: [StrategyKind; 3] = [Self::Stsmc, Self::Multiplexing, Self::Adaptive];

    pub fn name(self) -> &'static str {
        match self {
            Self::Stsmc => "stsmc",
            Self::Multiplexing => "multiplexing",
            Self::Adaptive => "adaptive",
        }
    }

    /// The paper's spelling (its tables).
    pub fn paper_name(self) -> &'static str {
        match self {
            Self::Stsmc => "STSMC",
            Self::Multiplexing => "Multiplexing",
            Self::Adaptive => "Adaptive",
        }
    }
}

impl std::fmt::Display for StrategyKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for StrategyKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "stsmc" => Ok(Self::Stsmc),
            "multiplexing" => Ok(Self::Multiplexing),
            "adaptive" | "asmca" => Ok(Self::Adaptive),
            _ => Err(format!(
                "unknown strategy '{s}' (expected stsmc, multiplexing or adaptive)"
            )),
        }
    }
}

/// What a strategy produces in one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FtcStep {
    /// Virtual input asked of the allocator `[uf N, tau_phi, tau_theta, tau_psi N m]`.
    pub demand: Vector4,
    pub allocation: Allocation,
}

/// One fault-tolerant control strategy.
pub trait FtcStrategy: Send {
    fn kind(&self) -> StrategyKind;
    /// Closes the sliding law on the shared core's output and allocates it.
    fn step(&mut self, core: &CoreOutput, fdi: &FdiStatus, dt: f64) -> FtcStep;
    /// Health status, where the strategy has one (the adaptive one has none: it needs no FDI).
    fn health(&self) -> Option<&HealthStatus>;
    /// Back to the fault-free configuration (new flight).
    fn reset(&mut self);
}

/// Parameters of all strategies.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FtcConfig {
    pub stsmc: StsmcConfig,
    pub multiplexing: MultiplexingConfig,
    pub adaptive: AdaptiveConfig,
}

/// Clamps a virtual demand to what the airframe may be asked (Table 5 torque limits; thrust
/// between 0 and all motors at their limit).
pub fn limit_demand(airframe: &Airframe, u: [f64; 4]) -> Vector4 {
    limit_demand_scaled(airframe, u, [1.0; 4])
}

/// As [`limit_demand`], with each axis' limit multiplied by `scale` (a strategy whose demand is
/// inflated to make up for lost effectiveness limits what the motors produce, not the demand).
pub fn limit_demand_scaled(airframe: &Airframe, u: [f64; 4], scale: [f64; 4]) -> Vector4 {
    let t_max = 8.0
        * airframe.max_motor_force_n
        * airframe.coaxial_efficiency
        * airframe.shape_factor
        * scale[0];
    let rp = airframe.max_roll_pitch_torque_nm;
    let (r, p) = (rp * scale[1], rp * scale[2]);
    let y = airframe.max_yaw_torque_nm * scale[3];
    let f = |v: f64, lo: f64, hi: f64| if v.is_finite() { v.clamp(lo, hi) } else { 0.0 };
    Vector4::new(
        f(u[0], 0.0, t_max),
        f(u[1], -r, r),
        f(u[2], -p, p),
        f(u[3], -y, y),
    )
}

/// Builds a strategy by kind.
pub fn build(
    kind: StrategyKind,
    airframe: &Airframe,
    core_gains: &[crate::control::SmcGains; 4],
    allocation: crate::allocation::AntiSaturation,
    config: &FtcConfig,
) -> Box<dyn FtcStrategy> {
    match kind {
        StrategyKind::Stsmc => Box::new(Stsmc::new(
            airframe,
            core_gains,
            allocation,
            config.stsmc.clone(),
        )),
        StrategyKind::Multiplexing => Box::new(Multiplexing::new(
            airframe,
            core_gains,
            allocation,
            config.multiplexing.clone(),
        )),
        StrategyKind::Adaptive => Box::new(Adaptive::new(
            airframe,
            core_gains,
            allocation,
            config.adaptive.clone(),
        )),
    }
}
