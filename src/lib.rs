//! octoftc: a companion flight stack for coaxial octorotors that keeps flying through successive
//! motor failures (Hamadi et al. 2020, see `../shared/paper/NOTES.md` for the reading we build).
//!
//! # Layout
//! - [`control`]: integral sliding manifold, subsystem models, baseline SMC, position loop,
//!   estimator (pure).
//! - [`allocation`]: effectiveness matrix, weighted pseudo-inverse, anti-saturation, limits,
//!   feasibility (pure).
pub mod allocation; pub mod control;
pub mod fdi;
pub mod ftc;
pub mod config; pub mod flight;
