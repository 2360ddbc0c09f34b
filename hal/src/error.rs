//! One error vocabulary for all devices: each driver has its own error type, and every such type
//! says which [`ErrorKind`] it is, so the control loop can decide without knowing the driver.

use core::fmt::Debug;

/// What went wrong with a device, in terms the control loop can act on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The device does not answer (cable, bus, link lost).
    Disconnected,
    /// No fresh sample within the device's deadline.
    Timeout,
    /// The device answered with a value outside its physical range (NaN, out of range).
    InvalidValue,
    /// The device reports a hardware fault of its own.
    Hardware,
    /// Anything else.
    Other,
}

/// A device error.
pub trait Error: Debug {
    fn kind(&self) -> ErrorKind;
}

impl Error for ErrorKind {
    fn kind(&self) -> ErrorKind {
        *self
    }
}

/// Ties a device to its error type.
pub trait ErrorType {
    type Error: Error;
}
