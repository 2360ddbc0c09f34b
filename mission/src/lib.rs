//! Missions for the octoftc flight stack: the paper's trajectory generator (Hamadi et al. 2020,
//! Algorithm 1), a general mission follower, and the paper's two flight scenarios.
//!
//! Frames and units: earth frame with z up (x forward, y left), metres, seconds; the ground is
//! the plane z = 0.
//!
//! # Layout
//!
//! * Module [`limits`]: [`TrajectoryLimits`], the `[trajectory]` table of a configuration file
//!   (`max_accel_m_s2`, `max_speed_m_s`, `step_s`).
//! * Module [`trajectory`]: [`SegmentGenerator`], Algorithm 1 along one straight 3-D segment, driven by
//!   time with fixed steps, and its output [`Reference`] (position, velocity, feed-forward
//!   acceleration). Its module documentation lists where and why it departs from the paper (the
//!   creep floor that lets the reference reach the goal, among others).
//! * Module [`plan`]: [`MissionItem`] (takeoff, waypoint, change speed, delay, hold-until, land, return
//!   to launch) and [`MissionPlan`], a validated item list with its limits.
//! * Module [`follower`]: [`MissionFollower`], which flies a plan at any control rate and reports
//!   reached items ([`ItemReached`], for MISSION_ITEM_REACHED) and landing.
//! * Module [`scenario`]: [`Scenario`], the paper's hover and square flights as plans.
//! * Module [`error`]: [`MissionError`].
//!
//! ```
//! use octoftc_mission::{MissionFollower, Scenario, TrajectoryLimits};
//!
//! let scenario = Scenario::from_name("square").unwrap();
//! let mut follower = MissionFollower::new(scenario.plan(TrajectoryLimits::default()), [0.0; 3]);
//! let mut r = follower.reference();
//! for i in 1..=5000 {
//!     // A vehicle that tracks perfectly.
//!     r = follower.update(f64::from(i) * 0.01, r.position, r.velocity);
//! }
//! assert!(follower.is_finished());
//! assert_eq!(r.position, [0.0, 0.0, 1.0]);
//! ```

pub mod error;
pub mod follower;
pub mod limits;
pub mod plan;
pub mod scenario;
pub mod trajectory;

pub use error::MissionError;
pub use follower::{ItemReached, MissionFollower, DEFAULT_ACCEPTANCE_RADIUS_M, LANDED_ALTITUDE_M};
pub use limits::{
    Climb, LandSlowdown, TrajectoryLimits, VerticalSpeeds, MAX_SLOWDOWN_ALTITUDE_M,
    MAX_SPEED_LIMIT_M_S, MAX_STEP_S,
};
pub use plan::{MissionItem, MissionPlan};
pub use scenario::Scenario;
pub use trajectory::{Reference, SegmentGenerator, CREEP_FLOOR_FACTOR, SNAP_DISTANCE_M};
