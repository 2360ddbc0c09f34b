//! Flights: the control pipeline ([`controller`]), lockstep simulated flights of the deployed
//! vehicle step (`runtime::Vehicle`, [`simulate`]) and their metrics ([`metrics`]).

pub mod controller;
#[cfg(feature = "sim")]
pub mod failures;
pub mod metrics;
#[cfg(feature = "sim")]
pub mod report;
#[cfg(feature = "sim")]
pub mod simulate;
#[cfg(feature = "sim")]
pub mod stop_after_failure;
#[cfg(feature = "sim")]
pub mod stopping_campaign;

pub use controller::{FlightController, Measurements, StepOutput};
pub use metrics::{AxisErrors, ErrorWindow};
#[cfg(feature = "sim")]
pub use simulate::{
    fly, fly_for, parse_failures, parse_failures_within, DetectionReport, FailureSpec, Flight,
    FlightError, FlightOutcome, FlightReport, FlightSpec, HandBack, InjectedFault, InjectionReport,
    LockstepFlight, TelemetryFault, TraceSample, FAILURE_CLASSES, MAX_FAILURE_TIME_S,
};
