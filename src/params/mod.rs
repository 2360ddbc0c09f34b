//! The stack's parameters: every gain, the FTC strategy, the FDI thresholds, the loop rate and the
//! supervisor's settings, by name, with type, range and effect. No MAVLink here: the bridge
//! serves this table over the parameter protocol.
//!
//! Values live in a [`Model`] (the [`Config`] and the [`VehicleSettings`]); each parameter reads
//! and writes one field of it, so a parameter can never disagree with the configuration that is
//! flown. The parts:
//! - [`table`]: the declarative table [`PARAMS`], every parameter served with its type, group,
//!   default, range, unit, decimal places, descriptions, enum labels and the field it lives in;
//! - [`store`]: [`ParamStore`], the values of one vehicle by name and index, and the hash
//!   QGroundControl checks its cache with;
//! - [`validate`]: what a set must pass before anything changes (type, finiteness, range, then
//!   the whole configuration's own validation);
//! - [`persist`]: QGroundControl's `.params` text format for persistence and import/export,
//!   written atomically (temporary file, fsync, rename), and the restore at start.

use crate::config::Config;
use crate::ftc::StrategyKind;
use crate::runtime::{AutoSpeeds, RtlSettings, VehicleSettings};

pub mod persist;
pub mod store;
pub mod table;
pub mod validate;

#[cfg(test)]
mod tests;

pub use persist::{backup_path, restore, Restored, END_MARKER};
pub(crate) use store::crc32_part;
pub use store::{name_from_bytes, ParamStore};
pub(crate) use table::QGC_VOLATILE;
pub use table::{Effect, Group, ParamDef, ParamType, PARAMS, VOLATILE};
pub use validate::ParamError;

/// Everything the parameters describe.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub config: Config,
    pub settings: VehicleSettings,
    pub strategy: StrategyKind,
    /// MAV_CMD_INJECT_FAILURE is carried out only when this is set (PX4's SYS_FAILURE_EN). Never
    /// saved: every start is without it.
    pub failure_injection: bool,
    /// Who may command the vehicle over MAVLink (MAV_SIGN_CFG, MAV_SIGN_RO).
    pub link: LinkPolicy,
    /// Largest telemetry log (.tlog) of one run, MB (TLOG_MAX_MB).
    pub tlog_max_mb: f64,
    /// What GPS_RAW_INT says (MAV_GPS_RAW): 0 none, 1 no fix, 2 the estimate as a 3D fix.
    pub gps_raw: u8,
}

/// The MAVLink signing policy (read by the bridge).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkPolicy {
    /// MAV_SIGN_CFG: 0 off, 1 required except on serial links, 2 required on every link.
    pub mode: u8,
    /// MAV_SIGN_RO: unsigned read-only requests are answered when signing is required.
    pub unsigned_read_only: bool,
}

impl Default for LinkPolicy {
    fn default() -> Self {
        Self {
            mode: 1,
            unsigned_read_only: true,
        }
    }
}

impl Model {
    /// The model of a configuration flown with `strategy`: the configuration's trajectory
    /// limits, everything else the configuration does not hold (the supervisor's other
    /// settings, the link policy, logging) at its built-in default.
    pub fn of(config: &Config, strategy: StrategyKind) -> Self {
        // Guided flight at PX4's speeds, takeoff altitude and return (the paper's lockstep
        // flights keep their trajectory's and a straight return, `flight::simulate`).
        let settings = VehicleSettings {
            trajectory: config.trajectory,
            auto_speeds: Some(AutoSpeeds::PX4),
            takeoff_altitude_m: 2.5,
            rtl_altitude_m: 60.0,
            rtl: RtlSettings::PX4,
            ..Default::default()
        };
        Self {
            config: config.clone(),
            settings,
            strategy,
            failure_injection: false,
            link: Default::default(),
            // Far above a long flight's log at the default stream rates; a flood cannot fill a
            // disk.
            tlog_max_mb: 100.0,
            gps_raw: 1,
        }
    }
}

/// The built-in model: the paper's configuration ([`Config::paper`], what `fly` flies without a
/// configuration file) with STSMC; every [`ParamDef::default`] is what it reads.
impl Default for Model {
    fn default() -> Self {
        Self::of(&Config::paper(), StrategyKind::Stsmc)
    }
}
