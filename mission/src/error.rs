//! The one error type of this crate.

/// Why a limit, a mission item, or a scenario name was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionError {
    /// A field of [`TrajectoryLimits`](crate::TrajectoryLimits) is out of range; `field` is the
    /// full configuration path (`trajectory.max_speed_m_s`).
    #[error("{field}: {reason}")]
    InvalidLimit { field: String, reason: String },
    /// A field of the mission item at `index` (0-based) is out of range; `field` is the item's
    /// field name, with an element index for vectors (`position_m[0]`).
    #[error("mission item {index} ({kind}): {field}: {reason}")]
    InvalidItem {
        index: usize,
        kind: &'static str,
        field: String,
        reason: String,
    },
    /// [`Scenario::from_name`](crate::Scenario::from_name) got a name it does not know.
    #[error("unknown scenario {name:?} (expected one of: hover, square)")]
    UnknownScenario { name: String },
}
