//! Control allocation: the effectiveness matrix from the airframe, the weighted pseudo-inverse,
//! the paper's anti-saturation with motor limits, and exact feasibility checks. Pure math.

pub mod allocator;
pub mod effectiveness;
pub mod feasibility;
pub mod pinv;

pub use allocator::{
    Allocation, Allocator, AntiSaturation, PreparedSolve, DEAD_EFFECTIVENESS, RECOVERY_HEIGHT_M,
    RECOVERY_S,
};
pub use effectiveness::{
    effectiveness_matrix, speed_for_force, Matrix4x8, Matrix8x4, Vector4, Vector8,
};
pub use pinv::WeightedLeastNorm;
